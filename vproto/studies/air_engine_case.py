"""One case of an air-engine study, and the air engine as a model of ``vproto study``.

:func:`engine_case` runs one engine (its whole description flat, :func:`flatten`) to its steady
state and returns the steady indicators: the case function of every air-engine study, top-level
and JSON in / JSON out for :func:`vproto.studies.doe.run_cases`.

For :mod:`vproto.studies.study`: :data:`OBJECTIVES` names the indicators a case gives (``ideal_power_w``,
``efficiency``, ...), each the steady value of one run of ``[air_engine_runs] duration`` from the file's
start (:func:`evaluate`); the factors are the fields of the air engine's machine file, as of any machine.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from vproto.model.air_engine import AirEngine

__all__ = ["flatten", "case_engine", "engine_case", "OBJECTIVES", "evaluate"]

_RUN_SECTIONS = ("geometry", "gas", "supply", "exhaust", "intake_valve", "exhaust_valve", "load", "friction",
                 "start", "settings")

#: the indicators of one case a study can take as objectives: name -> (unit, what it is)
OBJECTIVES: dict[str, tuple[str, str]] = {
    "ideal_power_w": ("W", "ideal (indicated) power of the steady cycle"),
    "efficiency": ("1", "indicated work over the isothermal exergy of the air admitted"),
    "mean_gas_temperature_k": ("K", "mean cylinder gas temperature over the steady cycle"),
    "mean_speed_rpm": ("rev/min", "mean crank speed of the steady cycle"),
    "mean_torque_nm": ("N m", "mean indicated torque of the steady cycle"),
    "load_torque_nm": ("N m", "mean load torque of the steady cycle"),
    "speed_fluctuation_rpm": ("rev/min", "speed amplitude (n_max - n_min)/2 over the steady cycle"),
    "peak_pressure_mpa": ("MPa", "peak cylinder pressure of the steady cycle"),
    "intake_mass_per_cycle_g": ("g", "air admitted per cycle"),
    "peak_push_force_in_n": ("N", "peak intake push-rod force over the last three cycles"),
    "peak_seat_force_in_n": ("N", "peak intake valve seat force over the last three cycles"),
}


def flatten(engine: AirEngine) -> dict[str, Any]:
    """Everything a run depends on as ``{"section.field": value}`` (JSON-able; the studies' levels left out)."""
    from dataclasses import fields

    out: dict[str, Any] = {"name": engine.name}
    for sec in _RUN_SECTIONS:
        obj = getattr(engine, sec)
        for f in fields(obj):
            if not f.name.startswith("_"):
                out[f"{sec}.{f.name}"] = getattr(obj, f.name)
    return out


def case_engine(engine: Mapping[str, Any]) -> AirEngine:
    """The engine of a case from its flat description (:func:`flatten`)."""
    flat = dict(engine)
    name = flat.pop("name", "air_engine")
    return AirEngine(name=name).replace(**flat)


def engine_case(engine: dict, duration: float, until_steady: bool = True, curves: bool = False) -> dict:
    """Run one case and return its steady indicators (and the per-cycle curves if ``curves``).

    A case that starts spinning without a starter torque first finds its steady speed
    (:func:`vproto.sim.air_engine.steady_speed`) and starts there.
    """
    from vproto.sim.air_engine import simulate, steady_speed

    e = case_engine(engine)
    found = None
    if until_steady and e.start.torque == 0.0 and e.start.speed > 0.0:  # a steady-state case: start there
        w, found = steady_speed(e, e.start.speed)
        e = e.replace(**{"start.speed": w})
    r = simulate(e, duration=duration, until_steady=until_steady, progress=False)
    s = r.steady()
    out = r.summary()
    out.update({
        "load_linear": e.load.linear, "peak_push_force_in_n": _peak_last(r, "push_force_in"),
        "peak_cam_force_in_n": _peak_last(r, "cam_force_in"), "peak_seat_force_in_n": _peak_last(r, "seat_force_in"),
        "simulated_s": float(r.t[-1]), "steps": r.steps, "wall_s": r.wall_time, "mass_balance_kg": s.mass_change,
        "exhaust_mass_per_cycle_g": s.exhaust_mass * 1e3,
    })
    if found is not None:
        out["steady_speed_search"] = found
    if curves:
        cyc = r.cycles()
        out["cycle_end_s"] = [c.start + c.period for c in cyc]
        out["cycle_speed_rpm"] = [c.mean_speed_rpm for c in cyc]
    return out


def _peak_last(r, name: str, n: int = 3) -> float:
    b = r.cycle_bounds()[-n:]
    if not b:
        return float(np.max(r.signal(name)))
    return float(np.max(r.signal(name)[b[0][0]: b[-1][1]]))


def evaluate(engine: AirEngine, names: list[str]) -> dict[str, float]:
    """The objectives ``names`` of one run of ``engine`` to its steady state (``[air_engine_runs] duration``)."""
    out = engine_case(flatten(engine), engine.settings.duration, until_steady=True)
    return {n: float(out[n]) for n in names}

