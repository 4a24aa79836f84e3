"""Order-analysis results of a time-domain steady state (``vproto simulate --json``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from vproto.errors import UnknownNameError
from vproto.results.base import Result
from vproto.results.sweep import order_key
from vproto.units import RAD2DEG

if TYPE_CHECKING:  # pragma: no cover
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = ["OrderResult", "SPEED_TOLERANCE"]

SPEED_TOLERANCE = 1e-3  # a measured mean speed further than this from the request is reported


@dataclass(frozen=True, eq=False)
class OrderResult(Result):
    """Order phasors of one steady-state run (``Re(X e^{i n θ_ref})``)."""

    KIND: ClassVar[str] = "orders"
    PLOT: ClassVar[str] = "vproto.output.time_plots:plot_order_amplitudes"

    machine_name: str
    rpm: float  # mean speed of the crank (the first node) over the window, measured [rev/min]
    orders: tuple[float, ...]
    node_names: tuple[str, ...]
    shaft_names: tuple[str, ...]
    response: np.ndarray  # (n_orders, n_nodes) [rad]
    shaft_torque: np.ndarray  # (n_orders, n_shafts) [N m]
    cycles: int  # whole cycles analysed
    discarded_cycles: int  # start-up cycles left out
    window: tuple[float, float]  # [s]
    requested_rpm: float = float("nan")  # the driver's (reference) speed [rev/min]
    warnings: tuple[str, ...] = ()
    meta: dict = field(default_factory=dict)

    def amplitude_deg(self, node: str, order: float | None = None) -> np.ndarray | float:
        a = np.abs(self.response[:, self.node_names.index(node)]) * RAD2DEG
        return a if order is None else float(a[self._k(order)])

    def shaft_torque_nm(self, shaft: str, order: float | None = None) -> np.ndarray | float:
        a = np.abs(self.shaft_torque[:, self.shaft_names.index(shaft)])
        return a if order is None else float(a[self._k(order)])

    def _k(self, order: float) -> int:
        for k, o in enumerate(self.orders):
            if abs(o - order) < 1e-9:
                return k
        raise UnknownNameError(f"order {order:g} not analysed; orders are {[order_key(o) for o in self.orders]}")

    def to_dict(self) -> dict:
        """The JSON contract of ``vproto simulate --json``."""
        amp = np.abs(self.response) * RAD2DEG
        tq = np.abs(self.shaft_torque)
        return {
            "rpm": self.requested_rpm,
            "mean_rpm": self.rpm,
            "amplitude_deg": {n: {order_key(o): float(amp[k, i]) for k, o in enumerate(self.orders)}
                              for i, n in enumerate(self.node_names)},
            "shaft_torque_nm": {s: {order_key(o): float(tq[k, i]) for k, o in enumerate(self.orders)}
                                for i, s in enumerate(self.shaft_names)},
            "cycles_used": self.cycles,
            "cycles_discarded": self.discarded_cycles,
            "window_s": list(self.window),
            "warnings": list(self.warnings),
        }

    def to_xarray(self) -> "xr.Dataset":
        """An ``xarray.Dataset`` on ``order``, ``node``, ``shaft`` (optional extra ``vproto[data]``)."""
        from vproto.results.labelled import orders_dataset

        return orders_dataset(self)

    def plot(self, node: str | None = None) -> "Figure":
        """Bar chart of the order amplitudes of a node (:func:`vproto.output.time_plots.plot_order_amplitudes`)."""
        return Result.plot(self, node)
