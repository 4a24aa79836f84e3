"""The runs of a CVT powertrain (``[cvt_runs]``, Zhang & Dutta-Roy 2004) in MuJoCo, and the damping of its
global modes along each run.

Cases (:data:`CASES`): ``nominal`` (the model's damping, lock-up clutch open), ``low_damping`` (the tyres'
and both variator contacts' damping lowered to ``[cvt_runs]``'s values, lock-up open) and
``low_damping_lockup`` (low damping, the lock-up clutch engaged by its profile).  Each runs from standstill
to the end of the ratio map at the engine map's constant throttle; ``throttle_map`` adds a varied-throttle
run with the nominal damping.

**Roller growth** (:func:`roller_growth`): the roller speed's oscillation, the RMS of its departure from
its running mean over :data:`DETREND` s (the acceleration of the whole train taken out), over the last
``window`` of the run against the ``window`` that starts ``settle`` after the clutch change ends.  Above 1
the oscillation builds up.

**Damping along the run** (:func:`damping_along_run`): the lumped twin frozen at points of the run — the
variator at the map's ratio, every clutch locked where its engagement is at least ½ (the lock-up clutch
open but in the lock-up case), the road load linearised at the run's vehicle speed — and the damping
ratios of its lowest :data:`GLOBAL_MODES` flexible (global) modes; a damping ratio below
:data:`MARGIN` is flagged.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from vproto.errors import ModelError
from vproto.model.machine import Machine

if TYPE_CHECKING:  # pragma: no cover
    from vproto.results.cvt import CvtResult
    from vproto.results.sim import SimResult

__all__ = ["CASES", "case_machine", "run_controllers", "run_case", "run_duration", "clutch_change", "detrended",
           "oscillation",
           "roller_growth", "damping_along_run", "engine_torque_of", "GLOBAL_MODES", "MARGIN", "DETREND",
           "SAMPLE_RATE", "cvt_study"]

CASES = ("nominal", "low_damping", "low_damping_lockup")
GLOBAL_MODES = 4  # the paper's zeta_1 ... zeta_4
MARGIN = 0.01  # a damping ratio below 1 % of critical is flagged (vproto.lumped.parametric's margin)
DETREND = 0.05  # [s] running mean taken out of the roller speed (the train's acceleration, below 20 Hz)
SAMPLE_RATE = 2000.0  # [Hz]


def _runs(machine: Machine):
    if machine.cvt_runs is None:
        raise ModelError(file=machine.source, element="model file", field="cvt_runs",
                         allowed="a [cvt_runs] table (tyre, lockup, low damping values) to run the CVT powertrain",
                         given="none")
    return machine.cvt_runs


def case_machine(machine: Machine, case: str) -> Machine:
    """The machine of a case: ``low_damping*`` lowers the tyres' and the variator contacts' damping."""
    if case not in CASES:
        raise ModelError(file=machine.source, element="cvt run", field="case", allowed=f"one of {CASES}", given=case)
    if case == "nominal":
        return machine
    cr = _runs(machine)
    shafts = tuple(replace(s, damping=cr.low_tyre_damping) if s.name == cr.tyre else s for s in machine.shafts)
    variators = tuple(replace(v, input_damping=cr.low_contact_damping, output_damping=cr.low_contact_damping)
                      for v in machine.variators)
    return replace(machine, shafts=shafts, variators=variators)


def run_controllers(machine: Machine, case: str, *, throttle_map: tuple = (), form: str = "velocity") -> list:
    """The kernel's controllers of a run: contacts (in ``form``, :class:`~vproto.sim.elements.variator.VariatorContacts`),
    clutches (lock-up open but in the lock-up case), road load, engine map with its harmonics, reference
    (here absolute) damping."""
    from vproto.sim.elements.clutch import ClutchFriction
    from vproto.sim.elements.engine import EngineDrive
    from vproto.sim.elements.reference_damping import ReferenceDamping
    from vproto.sim.elements.road_load import RoadLoad
    from vproto.sim.elements.variator import VariatorContacts

    cr = _runs(machine)
    em = machine.engine_map
    forced = () if case == "low_damping_lockup" else ((cr.lockup, False),)
    return [ReferenceDamping(), VariatorContacts(form=form), ClutchFriction(engaged=forced), RoadLoad(),
            EngineDrive(throttle_map=throttle_map, harmonics=tuple((h.order, h.amplitude) for h in em.harmonics))]


def run_duration(machine: Machine) -> float:
    """``[cvt_runs] duration``, else the end of the (time) ratio map."""
    cr = _runs(machine)
    if cr.duration is not None:
        return cr.duration
    sch = machine.variators[0].schedule
    if sch.axis != "time" or sch.x[-1] <= 0:
        raise ModelError(file=machine.source, element="[cvt_runs]", field="duration",
                         allowed="a duration (the ratio map is not in time)", given=None)
    return float(sch.x[-1])


def run_case(machine: Machine, case: str, *, throttle_map: tuple = (), form: str = "velocity",
             progress: bool = False) -> "SimResult":
    """One run from standstill (MuJoCo, RK4 at ``[cvt_runs] timestep``; the contacts in ``form``)."""
    from vproto.sim.runtime import SimConfig, simulate

    cr = _runs(machine)
    m = case_machine(machine, case)
    cfg = SimConfig(rpm=0.0, duration=run_duration(machine), start="rest", timestep=cr.timestep, integrator="RK4",
                    sample_rate=SAMPLE_RATE, progress=progress)
    res = simulate(m, cfg, controllers=run_controllers(m, case, throttle_map=throttle_map, form=form))
    res.meta.update({"case": case, "throttle_map": [list(p) for p in throttle_map], "contact_form": form})
    return res


def clutch_change(machine: Machine) -> tuple[float, float]:
    """``(start, end)`` [s] of the clutch change: the span over which the clutches with time profiles (but the
    lock-up clutch) change their engagement."""
    cr = _runs(machine)
    starts, ends = [], []
    for c in machine.clutches:
        prof = c.profile
        if c.name == cr.lockup or prof is None or prof.axis != "time":
            continue
        moving = [k for k in range(len(prof.x) - 1) if prof.y[k + 1] != prof.y[k]]
        if moving:
            starts.append(prof.x[moving[0]])
            ends.append(prof.x[moving[-1] + 1])
    if not starts:
        raise ModelError(file=machine.source, element="[[clutch]]", field="engagement",
                         allowed="clutches with time profiles that change (the clutch change of the run)", given=None)
    return min(starts), max(ends)


def detrended(time: np.ndarray, x: np.ndarray, detrend: float = DETREND) -> tuple[np.ndarray, np.ndarray]:
    """``x`` minus its centred running mean over ``detrend`` seconds, and where that mean is whole (a mask)."""
    n = max(1, int(round(detrend / float(np.median(np.diff(time))))))
    inner = np.zeros(x.size, bool)
    inner[n:x.size - n] = True
    return x - np.convolve(x, np.ones(n) / n, mode="same"), inner


def oscillation(time: np.ndarray, x: np.ndarray, t0: float, t1: float, detrend: float = DETREND) -> float:
    """RMS over ``[t0, t1)`` of ``x`` minus its centred running mean over ``detrend`` seconds."""
    y, inner = detrended(time, x, detrend)
    sel = (time >= t0) & (time < t1) & inner
    if not sel.any():
        raise ModelError(file=None, element="cvt run", field="window",
                         allowed=f"a window inside the run (0 to {time[-1]:.3g} s)", given=[t0, t1])
    return float(np.sqrt(np.mean(y[sel] ** 2)))


def roller_growth(machine: Machine, res: "SimResult") -> dict:
    """The roller's speed oscillation after the clutch change and at the end of the run, and their ratio."""
    cr = _runs(machine)
    v = machine.variators[0]
    t, w = res.time, res[f"node/{v.roller}/speed"]
    _, end = clutch_change(machine)
    early = (end + cr.settle, end + cr.settle + cr.window)
    stop = float(t[-1]) - 2 * DETREND
    late = (stop - cr.window, stop)
    a, b = oscillation(t, w, *early), oscillation(t, w, *late)
    return {"early_window_s": list(early), "late_window_s": list(late), "early_rms_rad_s": a, "late_rms_rad_s": b,
            "ratio": b / a}


def damping_along_run(machine: Machine, case: str, res: "SimResult", *, points: int = 40) -> dict:
    """Damping ratios of the lowest :data:`GLOBAL_MODES` flexible modes of the twin frozen at ``points``
    times of the run (module docstring): times, ratios, vehicle speeds, frequencies, damping ratios."""
    from vproto.lumped.parametric import at_ratio, with_clutch_states
    from vproto.lumped.twin import LumpedTwin

    cr = _runs(machine)
    m = case_machine(machine, case)
    v = m.variators[0]
    veh = m.vehicle
    t = res.time
    grid = np.linspace(t[0], t[-1], points)
    speeds = np.interp(grid, t, res[f"node/{veh.name}/speed"]) * veh.wheel_radius
    ratios, f_out, z_out = [], [], []
    sch = v.schedule
    profiles = {c.name: c.profile for c in m.clutches}
    for x, vel in zip(grid, speeds):
        s = sch(x if sch.axis == "time" else vel)[0]
        states = {}
        for c in m.clutches:
            prof = profiles[c.name]
            if c.name == cr.lockup and case != "low_damping_lockup":
                states[c.name] = "open"
            elif prof is not None:
                states[c.name] = "locked" if prof(x if prof.axis == "time" else vel)[0] >= 0.5 else "open"
        frozen = with_clutch_states(at_ratio(m, s), states)
        frozen = replace(frozen, vehicle=replace(frozen.vehicle, speed=float(max(vel, 0.0))))
        modes = LumpedTwin.from_machine(frozen).modes()
        ratios.append(s)
        f_out.append(list(modes.frequencies_hz[:GLOBAL_MODES]))
        z_out.append(list(modes.damping_ratios[:GLOBAL_MODES]))
    z = np.array(z_out)
    return {"time_s": grid.tolist(), "ratio": ratios, "vehicle_speed_m_s": speeds.tolist(),
            "frequencies_hz": f_out, "damping_ratios": z.tolist(), "min_damping_ratio": float(z.min()),
            "flagged": int(np.sum(z < MARGIN))}


def engine_torque_of(machine: Machine, res: "SimResult", throttle_map: tuple = ()) -> np.ndarray:
    """The engine's torque [N m] over the run (the kernel's law, recomputed from the recorded speed and angle)."""
    from vproto.controllers.driveline import schedule

    em = machine.engine_map
    w = res[f"node/{em.at}/speed"]
    th = res[f"node/{em.at}/angle"]
    pts = throttle_map or ((0.0, em.throttle),)
    xs, ys = np.array([p[0] for p in pts], float), np.array([p[1] for p in pts], float)
    thr = np.array([schedule(x, xs, ys, len(xs)) for x in res.time])
    torque = np.array([em.torque(a, b) for a, b in zip(w, thr)])
    return torque * (1.0 + sum(h.amplitude * np.cos(h.order * th) for h in em.harmonics))


def cvt_study(machine: Machine, *, progress=None, paper_form: bool = True) -> "CvtResult":
    """Every run of ``[cvt_runs]``, their roller growth and damping along the run, and the summary.

    ``progress(step, total, message)``; ``paper_form``: one more run of the low-damping case with the
    paper's contact form (:class:`vproto.sim.elements.variator.VariatorContacts`) for comparison."""
    import time as _time

    from vproto.results.cvt import CvtResult

    cr = _runs(machine)
    say = progress or (lambda k, n, msg: None)
    t_wall = _time.perf_counter()
    throttle = tuple((p.time, p.throttle) for p in cr.throttle_map)
    total = len(CASES) + bool(throttle) + bool(paper_form)
    runs, growth, damping, torque = {}, {}, {}, {}
    for k, case in enumerate(CASES, start=1):
        say(k, total, f"{case}: standstill to {run_duration(machine):g} s")
        runs[case] = run_case(machine, case)
        growth[case] = roller_growth(machine, runs[case])
        damping[case] = damping_along_run(machine, case, runs[case])
        torque[case] = engine_torque_of(machine, runs[case])
    if throttle:
        say(len(CASES) + 1, total, "nominal, varied throttle")
        runs["throttle_map"] = run_case(machine, "nominal", throttle_map=throttle)
        torque["throttle_map"] = engine_torque_of(machine, runs["throttle_map"], throttle)
    if paper_form:
        say(total, total, "low damping, the paper's contact form")
        runs["paper_form"] = run_case(machine, "low_damping", form="paper")
        growth["paper_form"] = roller_growth(machine, runs["paper_form"])
    start, end = clutch_change(machine)
    veh = machine.vehicle
    nominal = runs["nominal"]

    def at(res, t: float, label: str) -> float:
        return float(np.interp(t, res.time, res[label]))

    speed = f"node/{veh.name}/speed"
    summary = {
        "model": machine.name, "source_file": machine.source,
        "clutch_change_s": start, "clutch_change_end_s": end,
        "vehicle_speed_at_clutch_change_km_h": 3.6 * veh.wheel_radius * at(nominal, start, speed),
        "final_vehicle_speed_km_h": 3.6 * veh.wheel_radius * float(nominal[speed][-1]),
        "min_damping_ratio": {c: damping[c]["min_damping_ratio"] for c in CASES},
        "roller_growth_ratio": {c: growth[c]["ratio"] for c in CASES},
        "stable": {c: damping[c]["min_damping_ratio"] > 0 and growth[c]["ratio"] < 1 for c in CASES},
        "margin": MARGIN, "global_modes": GLOBAL_MODES,
        "peak_engine_torque_nm": float(np.max(torque["nominal"])),
        "wall_time_s": _time.perf_counter() - t_wall,
    }
    if paper_form:
        summary["paper_form"] = {"roller_growth_ratio": growth["paper_form"]["ratio"],
                                 "final_vehicle_speed_km_h": 3.6 * veh.wheel_radius * float(runs["paper_form"][speed][-1])}
    return CvtResult(machine_name=machine.name, summary=summary, runs=runs, growth=growth, damping=damping,
                     engine_torque=torque, meta={"machine": machine.name, "source": machine.source,
                                                 "vehicle": veh.name, "wheel_radius": veh.wheel_radius})
