"""Time-domain studies of a crank train: time vs frequency domain, run-up, misfire.

- :func:`compare_with_sweep`: steady-state order amplitudes of the MuJoCo
  model (real slider-cranks: variable inertia, exact kinematics) at several
  speeds against the linear sweep of the lumped twin (mean inertia).
- :func:`run_up`: a driver ramp through the resonances with order tracking
  (least-squares harmonics over a sliding window of crank angle).
- :func:`misfire`: one cylinder on its motored trace at constant speed.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from vproto.model.machine import Machine
from vproto.lumped.order_analysis import order_analysis, settling_cycles
from vproto.results.crank import Comparison, Misfire, RunUp  # the result classes live in the results layer
from vproto.results.sim import SimResult
from vproto.sim.runtime import SimConfig, simulate
from vproto.lumped.sweep import sweep
from vproto.units import RPM_PER_RAD_S, RAD2DEG

__all__ = ["Comparison", "compare_with_sweep", "RunUp", "run_up", "order_tracking", "Misfire", "misfire"]



def _twist(machine: Machine, X: np.ndarray, nodes: Sequence[str]) -> np.ndarray:
    a, b = machine.twist_nodes
    return X[..., list(nodes).index(a)] - X[..., list(nodes).index(b)]


def compare_with_sweep(machine: Machine, rpms: Sequence[float], *, orders: Sequence[float] = (2, 4, 6, 8),
                       cycles: int = 8, fine_rpm: np.ndarray | None = None) -> Comparison:
    """Steady-state time-domain order amplitudes at ``rpms`` next to the sweep's."""
    rpms = np.asarray(rpms, float)
    td_n, td_t, used = [], [], []
    for r in rpms:
        d = settling_cycles(machine, r)
        res = simulate(machine, SimConfig(rpm=float(r), cycles=d + cycles))
        oa = order_analysis(res, machine, orders=orders, discard=d)
        td_n.append(np.abs(oa.response[:, oa.node_names.index(machine.nose)]) * RAD2DEG)
        td_t.append(np.abs(_twist(machine, oa.response, oa.node_names)) * RAD2DEG)
        used.append(oa.cycles)
    at = sweep(machine, rpms, orders=orders)
    fine = sweep(machine, fine_rpm if fine_rpm is not None else np.arange(rpms.min() - 250, rpms.max() + 251, 50.0),
                 orders=orders)
    return Comparison(machine_name=machine.name, rpm=rpms, orders=tuple(float(o) for o in orders), nose=machine.nose,
                      twist_nodes=machine.twist_nodes, td_nose=np.array(td_n), td_twist=np.array(td_t),
                      fd_nose=at.amplitude_deg(machine.nose), fd_twist=at.twist_deg(), cycles=tuple(used), sweep=fine,
                      meta={"model": machine.name})


def order_tracking(result: SimResult, machine: Machine, orders: Sequence[float], *,
                   window_cycles: float = 2.0, step_cycles: float = 0.5) -> dict:
    """Order amplitudes along a run (sliding least-squares harmonic fit in crank angle).

    Returns ``{"rpm": (n,), "twist_deg": {order: (n,)}, "nose_deg": {order: (n,)}}``.
    """
    th = result["driver/driver/angle"]
    cyc = machine.cycle_angle
    f = result.meta.get("node_factors") or [1.0] * len(machine.node_names)
    idx = {n: i for i, n in enumerate(machine.node_names)}
    a, b = machine.twist_nodes
    twist = result[f"node/{a}/angle"] - result[f"node/{b}/angle"] - (f[idx[a]] - f[idx[b]]) * th
    nose = result[f"node/{machine.nose}/angle"] - f[idx[machine.nose]] * th
    from vproto.lumped.excitation import excited_orders

    fit = sorted(set(float(x) for x in orders) | set(excited_orders(machine)))  # fit every order: no leakage
    o = np.asarray(fit, float)
    pick = [fit.index(float(x)) for x in orders]
    starts = np.arange(th[0], th[-1] - window_cycles * cyc, step_cycles * cyc)
    rpm, tw, no = [], {x: [] for x in orders}, {x: [] for x in orders}
    for s in starts:
        sel = (th >= s) & (th < s + window_cycles * cyc)
        phase = th[sel]
        tau = (phase - phase.mean()) / (window_cycles * cyc)
        B = np.concatenate([np.cos(np.outer(phase, o)), np.sin(np.outer(phase, o)),
                            np.stack([np.ones_like(tau), tau, tau**2], 1)], 1)
        coef, *_ = np.linalg.lstsq(B, np.stack([twist[sel], nose[sel]], 1), rcond=None)
        amp = np.hypot(coef[:len(o)], coef[len(o):2 * len(o)]) * RAD2DEG
        t = result.time[sel]
        rpm.append((phase[-1] - phase[0]) / (t[-1] - t[0]) * RPM_PER_RAD_S)
        for k, x in zip(pick, orders):
            tw[x].append(amp[k, 0])
            no[x].append(amp[k, 1])
    return {"rpm": np.array(rpm), "twist_deg": {x: np.array(v) for x, v in tw.items()},
            "nose_deg": {x: np.array(v) for x, v in no.items()}}


def run_up(machine: Machine, rpm_start: float, rpm_end: float, ramp_time: float, *,
           orders: Sequence[float] = (4, 6, 8)) -> RunUp:
    """Ramp the driver from ``rpm_start`` to ``rpm_end`` in ``ramp_time`` seconds; track orders."""
    res = simulate(machine, SimConfig(rpm=rpm_start, rpm_end=rpm_end, ramp_time=ramp_time, duration=ramp_time))
    track = order_tracking(res, machine, orders)
    track["flywheel"] = machine.flywheel
    fine = sweep(machine, np.arange(rpm_start, rpm_end + 1, 50.0), orders=orders)
    return RunUp(machine_name=machine.name, result=res, tracking=track, sweep=fine, orders=tuple(orders),
                 rpm_range=(rpm_start, rpm_end), ramp_rate_rpm_s=(rpm_end - rpm_start) / ramp_time,
                 meta={"model": machine.name})


def misfire(machine: Machine, rpm: float, cylinder: str, *, cycles: int = 8) -> Misfire:
    """Constant speed with ``cylinder`` on its motored trace, next to the normal run."""
    from vproto.lumped.excitation import excited_orders

    d = max(settling_cycles(machine, rpm), 4)
    orders = [o for o in excited_orders(machine) if o <= 8]
    normal = simulate(machine, SimConfig(rpm=rpm, cycles=d + cycles))
    bad = simulate(machine, SimConfig(rpm=rpm, cycles=d + cycles, misfire=(cylinder,)))
    return Misfire(machine_name=machine.name, cylinder=cylinder, rpm=rpm,
                   normal=order_analysis(normal, machine, orders=orders, discard=d),
                   misfiring=order_analysis(bad, machine, orders=orders, discard=d),
                   normal_run=normal, misfire_run=bad, flywheel=machine.flywheel,
                   meta={"model": machine.name})
