"""Results of the crank train's time-domain studies: time vs frequency domain, run-up, misfire."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from vproto.results.base import Result
from vproto.results.orders import OrderResult
from vproto.results.sim import SimResult
from vproto.results.sweep import SweepResult, order_key
from vproto.units import RPM_PER_RAD_S

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["Comparison", "RunUp", "Misfire"]


@dataclass(frozen=True, eq=False)
class Comparison(Result):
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
    meta: dict = field(default_factory=dict)

    KIND: ClassVar[str] = "comparison"
    PLOT: ClassVar[str] = "vproto.output.time_plots:plot_time_vs_sweep"

    def to_dict(self) -> dict:
        return {"machine": self.machine_name, "cycles": list(self.cycles), "table": self.table()}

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
        """Time-domain order amplitudes on the sweep's curves (:func:`vproto.output.time_plots.plot_time_vs_sweep`)."""
        return Result.plot(self)


@dataclass(frozen=True, eq=False)
class RunUp(Result):
    machine_name: str
    result: SimResult
    tracking: dict
    sweep: SweepResult
    orders: tuple[float, ...]
    rpm_range: tuple[float, float]
    ramp_rate_rpm_s: float
    meta: dict = field(default_factory=dict)

    KIND: ClassVar[str] = "run_up"
    PLOT: ClassVar[str] = "vproto.output.time_plots:plot_run_up"

    def to_dict(self) -> dict:
        return {"machine": self.machine_name, "rpm_range": list(self.rpm_range),
                "ramp_rate_rpm_s": self.ramp_rate_rpm_s, "peaks": self.peaks()}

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
        """Tracked order amplitudes against the steady-state sweep, and the speeds (:func:`vproto.output.time_plots.plot_run_up`)."""
        return Result.plot(self)


@dataclass(frozen=True, eq=False)
class Misfire(Result):
    machine_name: str
    cylinder: str
    rpm: float
    normal: OrderResult
    misfiring: OrderResult
    normal_run: SimResult
    misfire_run: SimResult
    flywheel: str
    meta: dict = field(default_factory=dict)

    KIND: ClassVar[str] = "misfire"
    PLOT: ClassVar[str] = "vproto.output.time_plots:plot_misfire"

    def to_dict(self) -> dict:
        return self.summary()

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
        """Flywheel speed and order amplitudes, normal against misfiring (:func:`vproto.output.time_plots.plot_misfire`)."""
        return Result.plot(self)
