"""Time-domain runs of the air engine: :func:`simulate` and its :class:`AirEngineResult`.

A run is the common run of every machine (:func:`vproto.sim.runtime.simulate`) on the air engine's
:class:`~vproto.model.machine.Machine` of element kinds (:func:`vproto.model.air_engine_machine.air_engine_machine`,
:mod:`vproto.model.kinds` air_cylinder, air_valve, crank_load, starter): the common MuJoCo build, the compiled kernel on the kinds' force laws
(the valve trains, the cylinder gas, the load and friction, the starter; RK4, the gas state as activations)
and the one step loop, free of any driver, from the ``[start]`` state — at rest with a starting torque,
or spinning at ``start.speed`` — recorded every ``record_interval``.

Cycles are counted from TDC to TDC (crank angle passing 2πk, one working
cycle per revolution).  The indicators of a cycle come from the integrated
activations, so they carry no sampling error: ideal power
``P = ∮p dV / τ``, efficiency ``η = ∮p dV / (m_in R T_in ln(p_in/p_atm))``
with ``m_in`` the net intake mass of the cycle, mean gas temperature
``∫T dθ / 2π``, and the mass balance ``m_in − m_out`` against the change of
the cylinder's gas mass.

The run's health check (:class:`vproto.sim.loop.Health`, in the air engine's words: remedies name the
model file's tables) stops it with a :class:`~vproto.errors.SimulationError` naming the cause and a remedy:
NaN or non-physical gas state, the crank turning backwards past one revolution, runaway speed, an open
slider-crank loop or slipped timing gears.  Before a run, the time step is checked against the stiffest
contact of the valve train and the gas filling rate (RK4's stability limit 2.78/ω).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from functools import cached_property
from typing import Callable, Sequence

import numpy as np

from vproto.errors import SimulationError
from vproto.model.air_engine import AirEngine
from vproto.model.air_engine_machine import air_engine_machine
from vproto.model.rigid_motion import rigid_motion
from vproto.results.air_engine import PROBES, AirEngineResult, CycleIndicators  # the results' contract
from vproto.units import RPM_PER_RAD_S

__all__ = ["simulate", "AirEngineResult", "CycleIndicators", "Mechanism", "stiffest_rates", "RK4_LIMIT",
           "steady_speed", "check_timestep", "JOINTS", "SIGNALS"]

RK4_LIMIT = 2.785  # |λ h| on the imaginary axis; 2.785 also bounds the negative real axis
SAFETY = 0.8

#: the result's joint names (:class:`AirEngineResult`'s signals) -> the joints of the MuJoCo model
JOINTS = {"crank": "crank/hinge", "rod": "cylinder/rod", "piston": "cylinder/piston", "camshaft": "camshaft/hinge",
          **{f"{v}/{part}": f"{v}/{part}" for v in ("intake", "exhaust") for part in ("follower", "rocker", "valve")}}
#: the result's probes (:data:`~vproto.results.air_engine.PROBES`) -> the run's signals (a sum of several)
SIGNALS = {
    **{p: (f"air_cylinder/cylinder/{p}",) for p in ("pressure", "volume", "dvdt", "flow_in", "flow_out", "gas_force")},
    "area_in": ("air_valve/intake/area",), "area_out": ("air_valve/exhaust/area",),
    **{f"{what}_{end}": (f"air_valve/{side}/{what}",) for side, end in (("intake", "in"), ("exhaust", "ex"))
       for what in ("cam_force", "push_force", "valve_force", "seat_force", "lift", "cam_lift")},
    "cam_torque": ("air_valve/intake/cam_torque", "air_valve/exhaust/cam_torque"),
    "load_torque": ("crank_load/crank_load/load_torque",), "friction_torque": ("crank_load/crank_load/friction_torque",),
    "start_torque": ("starter/starter/torque",),
}


@dataclass(frozen=True, eq=False)
class Mechanism:
    """The air engine's MuJoCo model as its runs build it (the common build of its
    :func:`~vproto.model.air_engine_machine.air_engine_machine`, RK4, absolute angles, with the driver; ``visuals`` for
    pictures and recordings, the same joints either way) and the kernel's plan on it: the mechanism's
    states and its force laws at one state (tests, the recording, the picture)."""

    engine: AirEngine
    machine: object  # vproto.model.machine.Machine
    build: object  # vproto.mujoco.build.MujocoBuild
    model: object  # mujoco.MjModel
    plan: object  # vproto.sim.kernel.KernelPlan

    @classmethod
    def of(cls, engine: AirEngine, *, timestep: float | None = None, visuals: bool = False) -> Mechanism:
        from vproto.mujoco.build import build_spec
        from vproto.sim.runtime import element_controllers, kernel_plan

        machine = air_engine_machine(engine)
        h = float(engine.settings.timestep if timestep is None else timestep)
        build = build_spec(machine, timestep=h, integrator="RK4", driver=True, formulation="absolute",
                           visuals=visuals)
        model = build.compile()
        return cls(engine, machine, build, model, kernel_plan(machine, build, model, element_controllers(machine)))

    @cached_property
    def joints(self) -> dict[str, tuple[int, int]]:
        """The result's joint names (:data:`JOINTS`) -> (qpos address, dof address)."""
        m = self.model
        return {name: (int(m.jnt_qposadr[m.joint(j).id]), int(m.jnt_dofadr[m.joint(j).id])) for name, j in JOINTS.items()}

    def qadr(self, name: str) -> int:
        """The qpos address of a joint, by the result's name (``"crank"``, ``"intake/valve"``)."""
        return self.joints[name][0]

    def dadr(self, name: str) -> int:
        return self.joints[name][1]

    def qpos(self, theta: float) -> np.ndarray:
        """The joints with the crank at ``theta`` [rad]: the loop closed exactly, each follower on its cam, each
        rocker on its pushrod and each valve on its rocker."""
        return self.build.qpos(self.model, self.angles(theta))

    def qvel(self, theta: float, speed: float) -> np.ndarray:
        """The joint speeds with the crank turning at ``speed`` [rad/s] at ``theta``, the valve trains riding
        their cams."""
        return self.build.qvel(self.model, self.angles(theta), self.angles(speed))

    def act(self, theta: float) -> np.ndarray:
        """The activations at ``theta``: ambient gas in the cylinder, its integrals at 0."""
        return self.build.act(self.model, self.angles(theta), {})

    def angles(self, theta: float) -> dict[str, float]:
        """Each node's angle (or speed) with the crank at ``theta``: the rigid train's (camshaft at −θ)."""
        return dict(zip(self.machine.node_names, rigid_motion(self.machine) * float(theta)))

    def probe(self, qpos: np.ndarray, qvel: np.ndarray, act: np.ndarray,
              t: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The kernel at one state (no MuJoCo involved): ``(qfrc, activation derivatives, probes)``, the
        probes in the order of :data:`~vproto.results.air_engine.PROBES`."""
        from vproto.sim.kernel import kernel_state

        qfrc, dact, out = kernel_state(self.plan, qpos, qvel, act, t)
        return qfrc, dact, np.array([out[0][n] for n in PROBES])


def stiffest_rates(engine: AirEngine, machine=None) -> dict[str, float]:
    """Fastest rates [1/s] the integrator must resolve: each contact's ω = sqrt(k/m) and the gas filling λ
    (``machine``: the engine's machine of kinds, when the caller has it)."""
    machine = air_engine_machine(engine) if machine is None else machine
    valves = machine.of_kind("air_valve")
    out: dict[str, float] = {}
    for v in valves:
        out.update(v.contact_rates())
    out.update(machine.of_kind("air_cylinder")[0].filling_rates(valves))
    return out


def check_timestep(engine: AirEngine, h: float, rates: dict[str, float] | None = None) -> None:
    """Refuse a step beyond RK4's stability limit for the stiffest of ``rates`` (default :func:`stiffest_rates`)."""
    rates = stiffest_rates(engine) if rates is None else rates
    name, lam = max(rates.items(), key=lambda kv: kv[1])
    if lam * h > SAFETY * RK4_LIMIT:
        h_ok = SAFETY * RK4_LIMIT / lam
        what = ("lower contact_stiffness or raise the moving masses" if "gas" not in name
                else "move the [[air_cylinder]]'s linear_ratio further from 1 (e.g. 0.95) or lower the valve area")
        raise SimulationError(
            f"{engine.source or engine.name}: [air_engine_runs] timestep {h:g} s is beyond RK4's stability limit for "
            f"the stiffest rate, {name} ({lam:.4g} 1/s: λh = {lam * h:.3g} > {SAFETY * RK4_LIMIT:.3g}); "
            f"remedy: timestep <= {h_ok:.3g} s, or {what}")


def simulate(engine: AirEngine, *, duration: float | None = None, until_steady: bool = False,
             steady_tolerance: float = 2e-3, steady_cycles: int = 4, progress: bool | None = None,
             max_rpm: float = 6000.0, callbacks: Sequence[Callable] = ()) -> AirEngineResult:
    """Run the air engine from its ``[start]`` state.

    ``duration`` [s] (default ``[air_engine_runs] duration``); ``until_steady``: stop
    early once the mean speed of ``steady_cycles`` consecutive cycles changes by
    less than ``steady_tolerance`` (relative) from cycle to cycle; ``callbacks``: user torque
    functions on the nodes ``crank`` and ``camshaft``, as in every run (:func:`vproto.sim.runtime.simulate`).
    """
    from vproto.sim.runtime import SimConfig, element_controllers
    from vproto.sim.runtime import simulate as run

    e = engine
    h = e.settings.timestep
    machine = air_engine_machine(e)
    rates = stiffest_rates(e, machine)
    check_timestep(e, h, rates)
    every = max(1, int(round(e.settings.record_interval / h)))
    T_end = float(e.settings.duration if duration is None else duration)
    samples = int(math.ceil(T_end / (every * h) - 1e-9))  # "20 us" reads as 1.9999999999999998e-05
    show = sys.stderr.isatty() if progress is None else progress
    config = SimConfig(rpm=0.0, start="rest", duration=samples * every * h, timestep=h, integrator="RK4",
                       sample_rate=1.0 / (every * h), formulation="absolute", progress=show, check_timestep=False)
    theta, w = e.start.angle, e.start.speed
    cyc_speeds: list[float] = []
    last: list = [math.floor(theta / (2 * math.pi)), None]  # revolution and time of the last TDC

    def steady(t: float, angles: np.ndarray, speeds: np.ndarray) -> bool:
        """Stop once the cycle-mean speed settled (the sample just taken closes the cycle)."""
        k = math.floor(angles[0] / (2 * math.pi))
        if k <= last[0]:
            return False
        if last[1] is not None:
            cyc_speeds.append(2 * math.pi * (k - last[0]) / (t - last[1]))
        last[:] = k, t
        if len(cyc_speeds) > steady_cycles:
            sp = np.array(cyc_speeds[-steady_cycles - 1:])
            return bool(np.max(np.abs(np.diff(sp))) < steady_tolerance * sp[-1] and t > e.start.duration)
        return False

    f = rigid_motion(machine)  # each node's turn per crank turn: the flywheel 1, the camshaft −1
    r = run(machine, config, controllers=element_controllers(machine), initial=(f * theta, f * w),
            until=steady if until_steady else None, wording="air_engine", max_rpm=max_rpm, callbacks=callbacks)
    joints = {name: tuple(r.meta["joints"][j]) for name, j in JOINTS.items()}
    first = r.meta["actuators"]["cylinder/gas/mass"]
    probes = np.column_stack([sum(r[s] for s in SIGNALS[p]) for p in PROBES])
    meta = {"timestep": h, "integrator": "RK4", "record_every": every, "stiffest": max(rates.items(), key=lambda kv: kv[1]),
            "model": e.name, "wall_time_s": r.meta["wall_time_s"], "cpu_time_s": r.meta["cpu_time_s"]}
    return AirEngineResult(engine=e, t=r.time, qpos=r.qpos, qvel=r.qvel, act=r.act[:, first:first + 6].copy(),
                           probes=probes, joints=joints, wall_time=r.meta["wall_time_s"], steps=r.meta["steps"],
                           meta=meta, probe_names=tuple(PROBES))


def steady_speed(engine: AirEngine, guess: float, *, cycles: int = 6, iterations: int = 4,
                 tolerance: float = 2e-3) -> tuple[float, list[dict]]:
    """Mean crank speed [rad/s] at which the load absorbs what the engine delivers (secant method).

    Short runs of ``cycles`` cycles started spinning at a trial speed give the mean net torque
    ``J dω̄/dt`` (the slope of the cycle-mean speed, ``J`` the crank train's inertia); the secant
    on net torque against speed finds its zero.  The first step uses the load's own slope.
    Returns the speed and the iterations (speed, net torque).  Used to start steady-state studies
    at their operating point instead of waiting several mechanical time constants.
    """
    J = engine.geometry.crank_train_inertia + 0.5 * engine.geometry.reciprocating_mass * engine.geometry.crank_radius**2
    hist: list[dict] = []
    w = float(guess)
    slope = -(engine.load.linear + 2 * engine.load.quadratic * abs(w) + engine.friction.viscous) or -1e-3
    for _ in range(iterations):
        e = engine.replace(**{"start.speed": w, "start.torque": 0.0})
        r = simulate(e, duration=(cycles + 1.5) * 2 * math.pi / max(w, 1.0), progress=False)
        cyc = r.cycles()[1:]
        if len(cyc) < 2:
            break
        tt = np.array([c.start + 0.5 * c.period for c in cyc])
        ww = np.array([c.mean_speed for c in cyc])
        net = J * float(np.polyfit(tt, ww, 1)[0])
        w_mean = float(np.mean(ww))
        hist.append({"speed_rpm": w_mean * RPM_PER_RAD_S, "net_torque_nm": net})
        if len(hist) >= 2 and hist[-1]["speed_rpm"] != hist[-2]["speed_rpm"]:
            w0 = hist[-2]["speed_rpm"] / RPM_PER_RAD_S
            n0 = hist[-2]["net_torque_nm"]
            d = (net - n0) / (w_mean - w0)
            if d < 0:
                slope = d
        w_new = w_mean - net / slope
        w_new = min(max(w_new, 0.5 * w_mean), 2.0 * w_mean)
        if abs(w_new - w_mean) < tolerance * w_mean:
            return w_new, hist
        w = w_new
    return w, hist
