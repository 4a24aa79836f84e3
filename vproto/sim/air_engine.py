"""Time-domain runs of the air engine: :func:`simulate` and its :class:`AirEngineResult`.

A run starts the MuJoCo mechanism of :mod:`vproto.mujoco.air_engine` with the
compiled kernel of :mod:`vproto.sim.air_engine_kernel` (RK4, the gas state as
activations) from the ``[start]`` state — at rest with a starting torque, or
spinning at ``start.speed`` — and records every ``record_interval``.

Cycles are counted from TDC to TDC (crank angle passing 2πk, one working
cycle per revolution).  The indicators of a cycle come from the integrated
activations, so they carry no sampling error: ideal power
``P = ∮p dV / τ``, efficiency ``η = ∮p dV / (m_in R T_in ln(p_in/p_atm))``
with ``m_in`` the net intake mass of the cycle, mean gas temperature
``∫T dθ / 2π``, and the mass balance ``m_in − m_out`` against the change of
the cylinder's gas mass.

Health checks after every recorded chunk stop a run with a
:class:`~vproto.errors.SimulationError` naming the cause and a remedy: NaN or
non-physical gas state, runaway speed, an open slider-crank loop, the crank
turning backwards past one revolution.  Before a run, the time step is
checked against the stiffest contact of the valve train and the gas filling
rate (RK4's stability limit 2.78/ω).
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from vproto.mujoco.air_engine import (
    GAS_STATES,
    VALVES,
    AirEngineBuild,
    build,
    initial_qpos,
)
from vproto.sim.air_engine_kernel import NOUT, P_NAMES, PROBES, V_NAMES, KernelData
from vproto.model.air_engine import AirEngine
from vproto.errors import SimulationError
from vproto.results.air_engine import AirEngineResult, CycleIndicators  # the result classes live in the results layer
from vproto.units import RPM_PER_RAD_S

__all__ = ["simulate", "AirEngineResult", "CycleIndicators", "kernel_data", "stiffest_rates", "RK4_LIMIT",
           "steady_speed"]

RK4_LIMIT = 2.785  # |λ h| on the imaginary axis; 2.785 also bounds the negative real axis
SAFETY = 0.8


def kernel_data(b: AirEngineBuild) -> KernelData:
    """The kernel's flat parameter arrays for a build."""
    e = b.engine
    g = e.geometry
    names = ["crank", "piston", "camshaft"] + [f"{v}/{p}" for v in VALVES for p in ("follower", "rocker", "valve")]
    I = np.array([b.model.nv] + [b.dadr(n) for n in names], dtype=np.int64)
    for n in names:
        if b.qadr(n) != b.dadr(n):  # pragma: no cover - no free/ball joints in this model
            raise SimulationError(f"joint {n!r}: qpos and dof addresses differ; the kernel assumes 1-dof joints")
    vals = {
        "piston_area": g.piston_area, "clearance": g.clearance_volume, "p_atm": e.atmosphere, "k": e.gas.k,
        "R": e.gas.R, "T_wall": e.gas.wall_temperature, "h_wall": e.gas.heat_transfer_coefficient, "bore": g.bore,
        "p_supply": e.supply.pressure, "T_supply": e.supply.temperature, "p_exhaust": e.exhaust.pressure,
        "T_exhaust": e.exhaust.temperature, "r_lin": e.settings.linear_ratio, "load_c0": e.load.constant,
        "load_c1": e.load.linear, "load_c2": e.load.quadratic, "fric_c0": e.friction.constant,
        "fric_c1": e.friction.viscous, "w_smooth": e.friction.smoothing_speed, "start_torque": 0.0,
    }
    P = [vals[n] for n in P_NAMES]
    for v in VALVES:
        valve = getattr(e, f"{v}_valve")
        t = valve.timing(0.0 if v == "intake" else math.pi)
        a, bb = valve.pushrod_arm, valve.valve_arm
        k = valve.contact_stiffness
        cd = valve.contact_damping()
        vv = {
            "rise": t.rise_angle, "ret": t.return_angle, "whole": t.duration, "advance": t.advance,
            "lift": t.lift, "ratio1": 1.0, "reference": t.reference, "a": a, "b": bb, "lash": valve.lash,
            "k_contact": k, "c_cam": cd["cam"], "c_push": cd["push"], "c_valve": cd["valve"],
            "c_seat": cd["seat"], "diameter": valve.diameter,
            "seat_angle": valve.seat_angle, "port_area": valve.port_area, "cd": valve.discharge_coefficient,
        }
        P += [vv[n] for n in V_NAMES]
    return KernelData(I=I, P=np.array(P, dtype=np.float64), scratch=np.zeros(6), out=np.zeros(NOUT))


def stiffest_rates(engine: AirEngine) -> dict[str, float]:
    """Fastest rates [1/s] the integrator must resolve: each contact's ω = sqrt(k/m) and the gas filling λ."""
    from vproto.controllers.air_engine import nozzle_mass_flow, valve_area

    out: dict[str, float] = {}
    for v in VALVES:
        valve = getattr(engine, f"{v}_valve")
        k = valve.contact_stiffness
        m_push = 1.0 / (1.0 / valve.follower_mass + valve.pushrod_arm**2 / valve.rocker_inertia)
        m_valve = 1.0 / (1.0 / valve.valve_mass + valve.valve_arm**2 / valve.rocker_inertia)
        for what, m in (("cam on follower", valve.follower_mass), ("pushrod on rocker", m_push),
                        ("rocker on valve", m_valve), ("valve seat", valve.valve_mass)):
            # damping raises the magnitude of the eigenvalue pair only slightly for ζ < 1
            out[f"{v} {what}"] = math.sqrt(k / m) * math.sqrt(1.0 + valve.contact_damping_ratio**2)
    g, gas = engine.geometry, engine.gas
    r = engine.settings.linear_ratio
    for v, reservoir in (("intake", engine.supply), ("exhaust", engine.exhaust)):
        valve = getattr(engine, f"{v}_valve")
        A = valve.discharge_coefficient * valve_area(valve.max_valve_lift, valve.diameter, valve.seat_angle,
                                                     valve.port_area)
        p_hi = max(engine.supply.pressure, engine.exhaust.pressure)
        T = max(reservoir.temperature, gas.wall_temperature)
        slope = nozzle_mass_flow(A, p_hi, T, r * p_hi, gas.k, gas.R) / ((1.0 - r) * p_hi)  # dG/dp near Δp = 0
        out[f"{v} gas flow"] = gas.k * gas.R * T / g.clearance_volume * slope
    return out


def check_timestep(engine: AirEngine, h: float) -> None:
    rates = stiffest_rates(engine)
    name, lam = max(rates.items(), key=lambda kv: kv[1])
    if lam * h > SAFETY * RK4_LIMIT:
        h_ok = SAFETY * RK4_LIMIT / lam
        what = ("lower contact_stiffness or raise the moving masses" if "gas" not in name
                else "raise [simulation] linear_ratio's distance from 1 (e.g. 0.95) or lower the valve area")
        raise SimulationError(
            f"{engine.source or engine.name}: [simulation] timestep {h:g} s is beyond RK4's stability limit for "
            f"the stiffest rate, {name} ({lam:.4g} 1/s: λh = {lam * h:.3g} > {SAFETY * RK4_LIMIT:.3g}); "
            f"remedy: timestep <= {h_ok:.3g} s, or {what}")


def _velocity(b: AirEngineBuild, theta: float, w: float) -> np.ndarray:
    eps = 1e-6
    qp, qm = initial_qpos(b, theta + eps), initial_qpos(b, theta - eps)
    return (qp - qm) / (2 * eps) * w


def simulate(engine: AirEngine, *, duration: float | None = None, until_steady: bool = False,
             steady_tolerance: float = 2e-3, steady_cycles: int = 4, progress: bool | None = None,
             max_rpm: float = 6000.0) -> AirEngineResult:
    """Run the air engine from its ``[start]`` state.

    ``duration`` [s] (default ``[simulation] duration``); ``until_steady``: stop
    early once the mean speed of ``steady_cycles`` consecutive cycles changes by
    less than ``steady_tolerance`` (relative) from cycle to cycle.
    """
    import mujoco

    from vproto.sim import air_engine_kernel as kernel

    e = engine
    h = e.settings.timestep
    check_timestep(e, h)
    T_end = float(e.settings.duration if duration is None else duration)
    b = build(e, h)
    m = b.model
    kd = kernel_data(b)
    d = mujoco.MjData(m)
    d.qpos[:] = initial_qpos(b, e.start.angle)
    d.qvel[:] = _velocity(b, e.start.angle, e.start.speed)
    V0 = e.geometry.clearance_volume + e.geometry.piston_area * d.qpos[b.qadr("piston")]
    d.act[:] = [e.atmosphere * V0 / (e.gas.R * e.gas.wall_temperature), e.gas.wall_temperature, 0, 0, 0, 0]
    start_on = e.start.torque > 0 and e.start.duration > 0
    kd.set("start_torque", e.start.torque if start_on else 0.0)
    every = max(1, int(round(e.settings.record_interval / h)))
    n_rec = int(math.ceil(T_end / (every * h) - 1e-9)) + 1  # "20 us" reads as 1.9999999999999998e-05
    t = np.empty(n_rec)
    Q = np.empty((n_rec, m.nq))
    W = np.empty((n_rec, m.nv))
    A = np.empty((n_rec, 6))
    PR = np.empty((n_rec, NOUT))
    crank = b.dadr("crank")
    pis = b.dadr("piston")
    show = sys.stderr.isatty() if progress is None else progress
    from vproto.progress import Progress

    bar = Progress(T_end, label=e.name, enabled=show)
    kernel.compile_kernel()
    w_lim = max_rpm / RPM_PER_RAD_S
    tic = time.perf_counter()
    kernel.install(m, d, kd)
    n = 0
    steps = 0
    cyc_speeds: list[float] = []
    last_cycle_k = math.floor(d.qpos[crank] / (2 * math.pi))
    last_cycle_t = None
    try:
        while True:
            t[n] = d.time
            Q[n] = d.qpos
            W[n] = d.qvel
            A[n] = d.act
            PR[n] = kernel.probe(kd, d.qpos, d.qvel, d.act)[2]
            _health(e, b, d, n, w_lim)
            n += 1
            if n >= n_rec:
                break
            todo = every
            if start_on:  # switch the starting torque off at its step, not at a record boundary
                k_off = int(round((e.start.duration - d.time) / h))
                if k_off <= every:
                    if k_off > 0:
                        mujoco.mj_step(m, d, k_off)
                        todo -= k_off
                    kd.set("start_torque", 0.0)
                    start_on = False
            if todo > 0:
                mujoco.mj_step(m, d, todo)
            steps += every
            bar.update(d.time, f"t = {d.time:6.2f} s  n = {d.qvel[crank] * RPM_PER_RAD_S:7.1f} rev/min")
            k = math.floor(d.qpos[crank] / (2 * math.pi))
            if until_steady and k > last_cycle_k:
                if last_cycle_t is not None:
                    cyc_speeds.append(2 * math.pi * (k - last_cycle_k) / (d.time - last_cycle_t))
                last_cycle_k, last_cycle_t = k, d.time
                if len(cyc_speeds) > steady_cycles:
                    s = np.array(cyc_speeds[-steady_cycles - 1:])
                    if np.max(np.abs(np.diff(s))) < steady_tolerance * s[-1] and d.time > e.start.duration:
                        # one more sample after this TDC so the cycle closes in the record
                        t[n], Q[n], W[n], A[n] = d.time, d.qpos, d.qvel, d.act
                        PR[n] = kernel.probe(kd, d.qpos, d.qvel, d.act)[2]
                        n += 1
                        break
    finally:
        kernel.uninstall()
        bar.close()
    wall = time.perf_counter() - tic
    del pis
    meta = {"timestep": h, "integrator": "RK4", "record_every": every,
            "stiffest": max(stiffest_rates(e).items(), key=lambda kv: kv[1])}
    meta["model"] = e.name
    return AirEngineResult(engine=e, t=t[:n].copy(), qpos=Q[:n].copy(), qvel=W[:n].copy(), act=A[:n].copy(),
                           probes=PR[:n].copy(), joints=b.joints, wall_time=wall, steps=steps, meta=meta,
                           probe_names=tuple(PROBES), gas_states=tuple(GAS_STATES))


def _health(e: AirEngine, b: AirEngineBuild, d, n: int, w_lim: float) -> None:
    where = f"{e.source or e.name}: t = {d.time:.4g} s"
    if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)) and np.all(np.isfinite(d.act))):
        raise SimulationError(f"{where}: the state became NaN/inf; cause: an unstable step — the time step "
                              f"{e.settings.timestep:g} s against the stiffest rate {max(stiffest_rates(e).values()):.4g} 1/s; "
                              "remedy: a smaller [simulation] timestep")
    m, T = d.act[0], d.act[1]
    if m <= 0.0 or not 20.0 < T < 3000.0:
        raise SimulationError(f"{where}: non-physical cylinder gas (m = {m:.3g} kg, T = {T:.4g} K); cause: the gas "
                              "filling or emptying is faster than the step resolves; remedy: a smaller [simulation] "
                              "timestep or linear_ratio further from 1")
    w = d.qvel[b.dadr("crank")]
    if abs(w) > w_lim:
        raise SimulationError(f"{where}: runaway crank speed {w * RPM_PER_RAD_S:.0f} rev/min (limit "
                              f"{w_lim * RPM_PER_RAD_S:.0f}); cause: the load cannot hold the engine; remedy: a larger "
                              "[load] linear or constant, or a lower supply pressure")
    if d.qpos[b.qadr("crank")] < e.start.angle - 2 * math.pi:
        raise SimulationError(f"{where}: the crank turned backwards a whole revolution; cause: the starting torque "
                              "cannot overcome the gas and load torque at the start angle; remedy: a larger [start] "
                              "torque or another start angle")
    if d.nefc and n % 50 == 0:
        viol = float(np.max(np.abs(d.efc_pos[:3]))) if d.nefc >= 3 else 0.0
        if viol > 5e-4:
            raise SimulationError(f"{where}: slider-crank loop open by {viol * 1e3:.3g} mm; remedy: a smaller timestep")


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
