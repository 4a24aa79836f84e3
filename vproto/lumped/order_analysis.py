"""Order analysis of a time-domain steady state: the same quantities as the sweep.

The run is held at constant mean speed Ω by the governor; the driver's angle
θ_ref = Ω t is the crank-angle reference.  Over a window of whole working
cycles each signal (node angle minus θ_ref, shaft torque) is fitted by least
squares with the harmonics of every order plus a quadratic drift (which takes
up what is left of the slow governor mode), so an order-n component
``Re(X e^{i n θ_ref})`` is the same phasor the frequency-domain sweep gives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

from vproto.errors import ModelError, UnknownNameError
from vproto.model.machine import Machine
from vproto.results.sim import SimResult
from vproto.lumped.sweep import order_key
from vproto.units import RPM_PER_RAD_S, RAD2DEG

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["OrderResult", "order_analysis", "settling_cycles", "SPEED_TOLERANCE"]

SPEED_TOLERANCE = 1e-3  # a measured mean speed further than this from the request is reported


@dataclass(frozen=True, eq=False)
class OrderResult:
    """Order phasors of one steady-state run (``Re(X e^{i n θ_ref})``)."""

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

    def to_json(self, path=None) -> str:
        from vproto.io import json_text, write_text_atomic

        text = json_text(self.to_dict(), indent=2)
        if path is not None:
            write_text_atomic(path, text + "\n")
        return text

    def plot(self, node: str | None = None) -> "Figure":
        """Bar chart of the order amplitudes of a node."""
        from matplotlib.figure import Figure

        node = node or self.node_names[0]
        fig = Figure(figsize=(9, 4.5), dpi=110, layout="constrained")
        ax = fig.subplots()
        ax.bar([order_key(o) for o in self.orders], self.amplitude_deg(node), color="tab:blue")
        ax.set_xlabel("order [per revolution]")
        ax.set_ylabel(f"{node} amplitude [deg]")
        ax.set_title(f"{self.machine_name}: order amplitudes at {self.rpm:.0f} rev/min "
                     f"({self.cycles} cycles after {self.discarded_cycles})")
        ax.grid(True, axis="y", alpha=0.3)
        return fig


def settling_cycles(machine: Machine, rpm: float, *, decay: float = 0.01) -> int:
    """Whole cycles for the slowest transient of a constant-speed run to decay to ``decay``.

    The transients: the free vibration of every flexible mode of the lumped
    twin, and the mean-speed control: the model's ``[governor]`` (the rigid
    train on its spring and damper, with the train's absolute dampers) or the
    default cycle-mean hold (:func:`vproto.lumped.governor.hold_settling_cycles`).
    """
    from vproto.lumped.governor import hold_settling_cycles
    from vproto.lumped.twin import LumpedTwin

    twin = LumpedTwin.cached(machine)
    modes = twin.modes()
    rates = [2 * math.pi * m.frequency_hz * max(m.damping_ratio, 1e-4) for m in modes.modes]
    cycle = machine.cycle_angle / (rpm / RPM_PER_RAD_S)
    n_modes = math.ceil(math.log(1.0 / decay) / min(rates) / cycle) if rates else 1
    gov = machine.governor
    if gov is None:
        return max(1, n_modes, hold_settling_cycles(decay))
    from vproto.model.rigid_motion import rigid_motion

    u = rigid_motion(machine)
    u = u / u[machine.node_names.index(gov.at)]
    J, c = float(twin.J @ u**2), float(u @ twin.C @ u) + gov.damping  # the rigid train on the governor
    roots = np.roots([J, c, gov.stiffness])
    rate = float(np.min(-roots.real)) if gov.stiffness > 0 else c / J
    n_gov = math.ceil(math.log(1.0 / decay) / max(rate, 1e-300) / cycle)
    return max(1, n_modes, n_gov)


def order_analysis(result: SimResult, machine: Machine, *, orders: Sequence[float] | None = None,
                   discard: int | None = None, cycles: int | None = None) -> OrderResult:
    """Order phasors of a constant-speed run over whole cycles after ``discard`` cycles.

    ``discard`` defaults to :func:`settling_cycles`; ``cycles`` to all whole
    cycles that remain.
    """
    from vproto.lumped.excitation import check_orders, excited_orders

    meta = result.meta
    if meta.get("rpm_end") is not None or not meta.get("samples_per_cycle"):
        raise ModelError(file=None, element="order analysis", field="result",
                         allowed="a constant-speed run (no ramp)", given="a ramp")
    S = int(meta["samples_per_cycle"])
    rpm = float(meta["rpm"])
    total = (result.time.size - 1) // S
    d = settling_cycles(machine, rpm) if discard is None else int(discard)
    n = total - d if cycles is None else int(cycles)
    if n < 1 or d + n > total:
        raise ModelError(file=None, element="order analysis", field="cycles",
                         allowed=f"at least one whole cycle after {d} settling cycles "
                                 f"(the run has {total}); simulate more cycles", given=n)
    orders = check_orders(orders, machine) if orders is not None else excited_orders(machine)
    i0 = result.time.size - 1 - n * S  # use the last n cycles
    sl = slice(i0, i0 + n * S)
    theta_ref = result["driver/driver/angle"][sl]
    phase = theta_ref - theta_ref[0]
    o = np.asarray(orders)
    tau = (phase - phase.mean()) / (phase[-1] - phase[0] + 1e-300)
    basis = np.concatenate([np.cos(np.outer(phase, o)), np.sin(np.outer(phase, o)),
                            np.stack([np.ones_like(tau), tau, tau**2], axis=1)], axis=1)
    nodes = machine.node_names
    f = meta.get("node_factors") or [1.0] * len(nodes)
    Y = [result[f"node/{nd}/angle"][sl] - fk * theta_ref for nd, fk in zip(nodes, f)]
    Y += [result[f"shaft/{s.name}/torque"][sl] for s in machine.shafts]
    coef, *_ = np.linalg.lstsq(basis, np.stack(Y, axis=1), rcond=None)
    X = coef[:len(o)] - 1j * coef[len(o):2 * len(o)]  # a cos + b sin = Re((a − i b) e^{iφ})
    span = result.time[sl][-1] - result.time[sl][0]
    crank = result[f"node/{nodes[0]}/angle"][sl]
    rpm_mean = float((crank[-1] - crank[0]) / span * RPM_PER_RAD_S)  # whole cycles: the periodic part cancels
    notes = []
    if abs(rpm_mean / rpm - 1.0) > SPEED_TOLERANCE:
        notes.append(f"the crank's measured mean speed {rpm_mean:.6g} rev/min differs from the requested {rpm:.6g} "
                     f"by {100 * (rpm_mean / rpm - 1):+.3g} % (more than {100 * SPEED_TOLERANCE:g} %): the mean-speed "
                     "control does not hold the train (check the [governor] or the loads)")
    return OrderResult(
        machine_name=machine.name, rpm=rpm_mean, orders=tuple(float(x) for x in o),
        node_names=tuple(nodes), shaft_names=tuple(s.name for s in machine.shafts),
        response=X[:, :len(nodes)], shaft_torque=X[:, len(nodes):], cycles=n, discarded_cycles=total - n,
        window=(float(result.time[sl][0]), float(result.time[sl][-1])), requested_rpm=rpm, warnings=tuple(notes),
    )
