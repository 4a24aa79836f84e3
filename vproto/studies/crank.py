"""Time-domain studies of a crank train: time vs frequency domain, run-up, misfire.

- :func:`compare_with_sweep`: steady-state order amplitudes of the MuJoCo
  model (real slider-cranks: variable inertia, exact kinematics) at several
  speeds against the linear sweep of the lumped twin (mean inertia).
- :func:`run_up`: a driver ramp through the resonances with order tracking
  (least-squares harmonics over a sliding window of crank angle).
- :func:`misfire`: one cylinder on its motored trace at constant speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

from vproto.model.machine import Machine
from vproto.lumped.order_analysis import OrderResult, order_analysis, settling_cycles
from vproto.results.sim import SimResult
from vproto.sim.runtime import SimConfig, simulate
from vproto.lumped.sweep import SweepResult, order_key, sweep
from vproto.units import RPM_PER_RAD_S, RAD2DEG

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["Comparison", "compare_with_sweep", "RunUp", "run_up", "order_tracking", "Misfire", "misfire"]

ORDER_COLORS = {2: "tab:blue", 4: "tab:green", 6: "tab:orange", 8: "tab:purple", 0.5: "tab:red", 1: "tab:brown"}


def _twist(machine: Machine, X: np.ndarray, nodes: Sequence[str]) -> np.ndarray:
    a, b = machine.twist_nodes
    return X[..., list(nodes).index(a)] - X[..., list(nodes).index(b)]


@dataclass(frozen=True, eq=False)
class Comparison:
    """Order amplitudes [deg] from the time domain and the sweep at the same speeds."""

    machine_name: str
    rpm: np.ndarray
    orders: tuple[float, ...]
    nose: str
    twist_nodes: tuple[str, str]
    td_nose: np.ndarray  # (n_rpm, n_orders) [deg]
    fd_nose: np.ndarray
    td_twist: np.ndarray
    fd_twist: np.ndarray
    cycles: tuple[int, ...]
    sweep: SweepResult  # the fine frequency-domain sweep for the plot

    def table(self) -> list[dict]:
        rows = []
        for i, r in enumerate(self.rpm):
            for k, o in enumerate(self.orders):
                rows.append({"rpm": float(r), "order": order_key(o),
                             "twist_time_deg": float(self.td_twist[i, k]), "twist_sweep_deg": float(self.fd_twist[i, k]),
                             "twist_diff": float(self.td_twist[i, k] / self.fd_twist[i, k] - 1.0),
                             "nose_time_deg": float(self.td_nose[i, k]), "nose_sweep_deg": float(self.fd_nose[i, k]),
                             "nose_diff": float(self.td_nose[i, k] / self.fd_nose[i, k] - 1.0)})
        return rows

    def markdown(self) -> str:
        head = "| rev/min | order | twist time [deg] | twist sweep [deg] | diff | nose time [deg] | nose sweep [deg] | diff |"
        out = [head, "|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in self.table():
            out.append(f"| {r['rpm']:.0f} | {r['order']} | {r['twist_time_deg']:.4f} | {r['twist_sweep_deg']:.4f} | "
                       f"{100 * r['twist_diff']:+.1f} % | {r['nose_time_deg']:.4f} | {r['nose_sweep_deg']:.4f} | "
                       f"{100 * r['nose_diff']:+.1f} % |")
        return "\n".join(out)

    def plot(self) -> "Figure":
        from matplotlib.figure import Figure

        fig = Figure(figsize=(11, 5.2), dpi=120, layout="constrained")
        axes = fig.subplots(1, 2)
        for ax, (what, td, fd_fun) in zip(axes, [
            ("crank twist", self.td_twist, lambda o: self.sweep.twist_deg(o)),
            (f"nose '{self.nose}'", self.td_nose, lambda o: self.sweep.amplitude_deg(self.nose, o)),
        ]):
            for k, o in enumerate(self.orders):
                c = ORDER_COLORS.get(o, None)
                ax.plot(self.sweep.rpm, fd_fun(o), color=c, lw=1.6, label=f"order {order_key(o)}, sweep (lumped)")
                ax.plot(self.rpm, td[:, k], "o", color=c, ms=7, mfc="white", mew=2,
                        label=f"order {order_key(o)}, time domain (MuJoCo)")
            ax.set_xlabel("engine speed [rev/min]")
            ax.set_ylabel(f"{what} amplitude [deg]")
            ax.grid(True, alpha=0.3)
            ax.set_title(what)
        axes[1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
        fig.suptitle(f"{self.machine_name}: time domain (real slider-cranks) vs frequency domain (mean inertia)")
        return fig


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
                      fd_nose=at.amplitude_deg(machine.nose), fd_twist=at.twist_deg(), cycles=tuple(used), sweep=fine)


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


@dataclass(frozen=True, eq=False)
class RunUp:
    machine_name: str
    result: SimResult
    tracking: dict
    sweep: SweepResult
    orders: tuple[float, ...]
    rpm_range: tuple[float, float]
    ramp_rate_rpm_s: float

    def peaks(self) -> dict:
        out = {}
        for o in self.orders:
            k = int(np.argmax(self.tracking["twist_deg"][o]))
            s = self.sweep.twist_deg(o)
            j = int(np.argmax(s))
            out[order_key(o)] = {"run_up_deg": float(self.tracking["twist_deg"][o][k]),
                                 "at_rpm": float(self.tracking["rpm"][k]),
                                 "steady_state_deg": float(s[j]), "steady_at_rpm": float(self.sweep.rpm[j])}
        return out

    def plot(self) -> "Figure":
        from matplotlib.figure import Figure

        fig = Figure(figsize=(11, 7.5), dpi=120, layout="constrained")
        ax, ax2 = fig.subplots(2, 1, sharex=False, height_ratios=[2.2, 1])
        for o in self.orders:
            c = ORDER_COLORS.get(o, None)
            ax.plot(self.tracking["rpm"], self.tracking["twist_deg"][o], color=c, lw=1.8,
                    label=f"order {order_key(o)}, run-up ({self.ramp_rate_rpm_s:.0f} rev/min/s)")
            ax.plot(self.sweep.rpm, self.sweep.twist_deg(o), color=c, lw=1.0, ls="--",
                    label=f"order {order_key(o)}, steady state (sweep)")
        ax.set_xlabel("engine speed [rev/min]")
        ax.set_ylabel("crank twist amplitude [deg]")
        ax.set_title(f"{self.machine_name}: order tracking through the first-mode resonances")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=8, ncols=2)
        r = self.result
        ax2.plot(r.time, r[f"node/{self.tracking['flywheel']}/speed"] * RPM_PER_RAD_S, lw=0.8, label="flywheel")
        ax2.plot(r.time, r["driver/driver/speed"] * RPM_PER_RAD_S, lw=1.2, ls="--", color="k", label="driver (set)")
        ax2.set_xlabel("time [s]")
        ax2.set_ylabel("speed [rev/min]")
        ax2.grid(True, alpha=0.3)
        ax2.legend(loc="upper left", fontsize=8)
        return fig


def run_up(machine: Machine, rpm_start: float, rpm_end: float, ramp_time: float, *,
           orders: Sequence[float] = (4, 6, 8)) -> RunUp:
    """Ramp the driver from ``rpm_start`` to ``rpm_end`` in ``ramp_time`` seconds; track orders."""
    res = simulate(machine, SimConfig(rpm=rpm_start, rpm_end=rpm_end, ramp_time=ramp_time, duration=ramp_time))
    track = order_tracking(res, machine, orders)
    track["flywheel"] = machine.flywheel
    fine = sweep(machine, np.arange(rpm_start, rpm_end + 1, 50.0), orders=orders)
    return RunUp(machine_name=machine.name, result=res, tracking=track, sweep=fine, orders=tuple(orders),
                 rpm_range=(rpm_start, rpm_end), ramp_rate_rpm_s=(rpm_end - rpm_start) / ramp_time)


@dataclass(frozen=True, eq=False)
class Misfire:
    machine_name: str
    cylinder: str
    rpm: float
    normal: OrderResult
    misfiring: OrderResult
    normal_run: SimResult
    misfire_run: SimResult
    flywheel: str

    def summary(self) -> dict:
        def speed_range(r: SimResult) -> float:
            w = r[f"node/{self.flywheel}/speed"] * RPM_PER_RAD_S
            n = len(w) // 2
            return float(w[n:].max() - w[n:].min())

        return {"cylinder": self.cylinder, "rpm": self.rpm,
                "flywheel_speed_range_rpm": {"normal": speed_range(self.normal_run),
                                             "misfire": speed_range(self.misfire_run)},
                "nose_deg": {order_key(o): {"normal": float(self.normal.amplitude_deg(self.normal.node_names[0], o)),
                                            "misfire": float(self.misfiring.amplitude_deg(self.normal.node_names[0], o))}
                             for o in self.normal.orders if o <= 4}}

    def plot(self) -> "Figure":
        from matplotlib.figure import Figure

        fig = Figure(figsize=(11, 7.5), dpi=120, layout="constrained")
        ax, ax2 = fig.subplots(2, 1)
        for run, name, ls in ((self.normal_run, "all cylinders firing", "-"),
                              (self.misfire_run, f"{self.cylinder} misfiring", "-")):
            th = run["driver/driver/angle"]
            w = run[f"node/{self.flywheel}/speed"] * RPM_PER_RAD_S
            cyc = 4 * math.pi
            sel = th >= th[-1] - 2 * cyc
            ax.plot(np.degrees(th[sel] - th[sel][0]), w[sel], ls, lw=1.2, label=name)
        ax.set_xlabel("crank angle over the last two cycles [deg]")
        ax.set_ylabel(f"{self.flywheel} speed [rev/min]")
        ax.set_title(f"{self.machine_name}: single-cylinder misfire at {self.rpm:.0f} rev/min")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        o = np.asarray(self.normal.orders)
        n = self.normal.node_names[0]
        wdt = 0.2
        ax2.bar(o - wdt / 2, self.normal.amplitude_deg(n), wdt, label="all firing")
        ax2.bar(o + wdt / 2, self.misfiring.amplitude_deg(n), wdt, label=f"{self.cylinder} misfiring")
        ax2.set_xlabel("order [per revolution]")
        ax2.set_ylabel(f"{n} amplitude [deg]")
        ax2.set_yscale("log")
        ax2.grid(True, axis="y", alpha=0.3)
        ax2.legend(fontsize=8)
        return fig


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
                   normal_run=normal, misfire_run=bad, flywheel=machine.flywheel)
