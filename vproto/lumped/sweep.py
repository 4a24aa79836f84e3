"""Order-response speed sweep in the frequency domain.

At each speed Ω and order n the lumped twin is solved for the steady
harmonic response ``(K(1 + i·loss) − (nΩ)² J + i nΩ C) X = T_n``; node
angles are ``θ(t) = Re(X e^{i n Ω t})`` about the mean rotation.  "Total"
values synthesise all orders with their phases over one cycle and report
half the peak-to-peak.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Sequence

import numpy as np

from vproto.lumped.excitation import check_orders, excitation_vectors, excited_orders
from vproto.errors import ModelError
from vproto.lumped.twin import LumpedTwin
from vproto.model.machine import MAX_RPM, MAX_SPEEDS, MIN_RPM, Machine
from vproto.units import RAD2DEG, rpm_to_rad_s

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["SweepResult", "sweep", "order_key", "parse_rpm_range", "MAX_SWEEP_BYTES"]

MAX_SWEEP_BYTES = 2 * 2**30

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


def order_key(order: float) -> str:
    """Decimal string of an order for JSON keys: ``0.5``, ``2``, ``10.5``."""
    return f"{float(order):.10g}"


def parse_rpm_range(text: str, *, field: str = "--rpm") -> np.ndarray:
    """``START:STOP:STEP`` (STOP included) or a comma list, in rev/min; at most ``MAX_SPEEDS`` speeds
    from 0 to ``MAX_RPM``."""
    allowed = (f"START:STOP:STEP with {MIN_RPM:g} <= START <= STOP <= {MAX_RPM:g} and STEP > 0 (rev/min), or a "
               f"comma list of speeds from {MIN_RPM:g} to {MAX_RPM:g}")
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            start, stop, step = parts
            if not all(math.isfinite(x) for x in parts) or step <= 0 or stop < start or start < MIN_RPM \
                    or stop > MAX_RPM:
                raise ValueError
            n = (stop - start) / step + 1
            if n > MAX_SPEEDS:
                raise ModelError(file=None, element="command line", field=field,
                                 allowed=f"at most {MAX_SPEEDS} speeds ((STOP - START) / STEP + 1 = {n:.3g}): "
                                         "a larger STEP", given=text)
            return start + step * np.arange(int(math.floor(n - 1 + 1e-9)) + 1)
        vals = np.array([float(p) for p in text.split(",") if p.strip()])
        if vals.size == 0 or np.any(~np.isfinite(vals)) or np.any(vals < MIN_RPM) or np.any(vals > MAX_RPM):
            raise ValueError
        if vals.size > MAX_SPEEDS:
            raise ModelError(file=None, element="command line", field=field,
                             allowed=f"at most {MAX_SPEEDS} speeds", given=f"<{vals.size} speeds>")
        return vals
    except ModelError:
        raise
    except ValueError:
        raise ModelError(file=None, element="command line", field=field, allowed=allowed, given=text) from None


def _half_peak_to_peak(spectrum: np.ndarray, cycle_index: np.ndarray, n_samples: int) -> np.ndarray:
    """Half peak-to-peak over the cycle of ``Σ Re(X_j e^{i j φ})`` (last axis: orders)."""
    shape = spectrum.shape[:-1]
    rows = spectrum.reshape(-1, spectrum.shape[-1])
    out = np.empty(rows.shape[0])
    block = max(1, 2**22 // n_samples)  # bounded memory (about 64 MB of waves) for any sweep size
    for i in range(0, rows.shape[0], block):
        full = np.zeros((min(block, rows.shape[0] - i), n_samples // 2 + 1), dtype=complex)
        np.add.at(full, (slice(None), cycle_index), rows[i:i + block])  # duplicates summed (orders given twice)
        wave = np.fft.irfft(full * (n_samples / 2.0), n=n_samples, axis=-1)
        out[i:i + block] = 0.5 * (wave.max(axis=-1) - wave.min(axis=-1))
    return out.reshape(shape)


@dataclass(frozen=True, eq=False)
class SweepResult:
    """Per speed, order and node the complex response; shaft torques; totals.

    Arrays are speed-first: ``response[i_rpm, i_order, i_node]`` [rad],
    ``shaft_torque[i_rpm, i_order, i_shaft]`` [N m] (phasors, ``Re(X e^{inΩt})``).
    """

    machine_name: str
    rpm: np.ndarray
    orders: tuple[float, ...]
    node_names: tuple[str, ...]
    shaft_names: tuple[str, ...]
    response: np.ndarray
    shaft_torque: np.ndarray
    cycle_angle: float
    nose: str
    flywheel: str
    twist_nodes: tuple[str, str]
    nose_limit: float  # [rad]
    natural_frequencies_hz: tuple[float, ...] = ()
    meta: dict = field(default_factory=dict)

    # ----- indexing helpers
    def _node(self, name: str) -> int:
        try:
            return self.node_names.index(name)
        except ValueError:
            raise KeyError(f"unknown node {name!r}; nodes are {list(self.node_names)}") from None

    def _order(self, order: float) -> int:
        for k, o in enumerate(self.orders):
            if abs(o - order) < 1e-9:
                return k
        raise KeyError(f"order {order:g} not in the sweep; orders are {[order_key(o) for o in self.orders]}")

    @cached_property
    def _cycle_index(self) -> np.ndarray:
        return np.rint(np.asarray(self.orders) * self.cycle_angle / (2 * math.pi)).astype(int)

    @cached_property
    def _n_samples(self) -> int:
        jmax = int(self._cycle_index.max()) if len(self.orders) else 1
        return int(max(8192, 2 ** math.ceil(math.log2(64 * jmax))))

    def _total(self, spectrum: np.ndarray) -> np.ndarray:
        """spectrum (..., n_orders) -> half peak-to-peak (...)"""
        return _half_peak_to_peak(spectrum, self._cycle_index, self._n_samples)

    # ----- quantities
    def amplitude_deg(self, node: str, order: float | None = None) -> np.ndarray:
        """Amplitude [deg] of ``node``: (n_rpm, n_orders), or (n_rpm,) for one order."""
        a = np.abs(self.response[:, :, self._node(node)]) * RAD2DEG
        return a if order is None else a[:, self._order(order)]

    @cached_property
    def total_deg(self) -> dict[str, np.ndarray]:
        """Synthesised half peak-to-peak angle [deg] per node, per speed."""
        tot = self._total(np.moveaxis(self.response, 1, -1)) * RAD2DEG  # (n_rpm, n_nodes)
        return {n: tot[:, i] for i, n in enumerate(self.node_names)}

    @cached_property
    def twist(self) -> np.ndarray:
        """Crank twist phasors θa − θb (n_rpm, n_orders) [rad] for ``twist_nodes``."""
        a, b = self.twist_nodes
        return self.response[:, :, self._node(a)] - self.response[:, :, self._node(b)]

    def twist_deg(self, order: float | None = None) -> np.ndarray:
        a = np.abs(self.twist) * RAD2DEG
        return a if order is None else a[:, self._order(order)]

    @cached_property
    def twist_total_deg(self) -> np.ndarray:
        return self._total(self.twist) * RAD2DEG

    @cached_property
    def _speed_phasor(self) -> np.ndarray:
        """Flywheel speed variation phasors (n_rpm, n_orders) [rad/s]."""
        w = rpm_to_rad_s(self.rpm)[:, None] * np.asarray(self.orders)[None, :]
        return 1j * w * self.response[:, :, self._node(self.flywheel)]

    def flywheel_speed_rpm(self, order: float | None = None) -> np.ndarray:
        """Flywheel speed variation amplitude [rev/min] per order."""
        a = np.abs(self._speed_phasor) * RPM_PER_RAD_S
        return a if order is None else a[:, self._order(order)]

    @cached_property
    def flywheel_speed_total_rpm(self) -> np.ndarray:
        return self._total(self._speed_phasor) * RPM_PER_RAD_S

    def shaft_torque_nm(self, shaft: str, order: float | None = None) -> np.ndarray:
        """Vibratory torque amplitude [N m] in ``shaft``."""
        a = np.abs(self.shaft_torque[:, :, self.shaft_names.index(shaft)])
        return a if order is None else a[:, self._order(order)]

    @cached_property
    def shaft_torque_total_nm(self) -> dict[str, np.ndarray]:
        tot = self._total(np.moveaxis(self.shaft_torque, 1, -1))
        return {s: tot[:, i] for i, s in enumerate(self.shaft_names)}

    def nose_exceedances(self) -> list[dict]:
        """Orders whose nose amplitude exceeds the limit anywhere in the sweep."""
        a = self.amplitude_deg(self.nose)
        lim = self.nose_limit * RAD2DEG
        out = []
        for k, o in enumerate(self.orders):
            i = int(np.argmax(a[:, k]))
            if a[i, k] > lim:
                over = self.rpm[a[:, k] > lim]
                out.append({"order": order_key(o), "max_deg": float(a[i, k]), "at_rpm": float(self.rpm[i]),
                            "rpm_range": [float(over.min()), float(over.max())]})
        return out

    # ----- export
    def to_dict(self) -> dict:
        """The JSON contract of ``vproto sweep --json``."""
        amp = np.abs(self.response) * RAD2DEG
        tq = np.abs(self.shaft_torque)
        return {
            "rpm": [float(r) for r in self.rpm],
            "orders": [order_key(o) for o in self.orders],
            "amplitude_deg": {n: {order_key(o): amp[:, k, i].tolist() for k, o in enumerate(self.orders)}
                              for i, n in enumerate(self.node_names)},
            "total_deg": {n: v.tolist() for n, v in self.total_deg.items()},
            "shaft_torque_nm": {s: {order_key(o): tq[:, k, i].tolist() for k, o in enumerate(self.orders)}
                                for i, s in enumerate(self.shaft_names)},
            "shaft_torque_total_nm": {s: v.tolist() for s, v in self.shaft_torque_total_nm.items()},
            "twist_deg": {order_key(o): self.twist_deg()[:, k].tolist() for k, o in enumerate(self.orders)},
            "twist_total_deg": self.twist_total_deg.tolist(),
            "flywheel_speed_rpm": {order_key(o): self.flywheel_speed_rpm()[:, k].tolist()
                                   for k, o in enumerate(self.orders)},
            "flywheel_speed_total_rpm": self.flywheel_speed_total_rpm.tolist(),
        }

    def to_json(self, path=None) -> str:
        from vproto.io import json_text, write_text_atomic

        text = json_text(self.to_dict())
        if path is not None:
            write_text_atomic(path, text + "\n")
        return text

    def to_csv(self, path=None) -> str:
        """Long-format CSV: rpm, order, quantity, element, value (amplitudes in deg, torques in N m)."""
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["rpm", "order", "quantity", "element", "value", "unit"])
        amp = np.abs(self.response) * RAD2DEG
        tq = np.abs(self.shaft_torque)
        for i, r in enumerate(self.rpm):
            for k, o in enumerate(self.orders):
                for j, n in enumerate(self.node_names):
                    w.writerow([f"{r:g}", order_key(o), "amplitude", n, f"{amp[i, k, j]:.9g}", "deg"])
                for j, s in enumerate(self.shaft_names):
                    w.writerow([f"{r:g}", order_key(o), "shaft_torque", s, f"{tq[i, k, j]:.9g}", "N*m"])
            for n, v in self.total_deg.items():
                w.writerow([f"{r:g}", "total", "amplitude", n, f"{v[i]:.9g}", "deg"])
            for s, v in self.shaft_torque_total_nm.items():
                w.writerow([f"{r:g}", "total", "shaft_torque", s, f"{v[i]:.9g}", "N*m"])
        text = buf.getvalue()
        if path is not None:
            from vproto.io import write_text_atomic

            write_text_atomic(path, text)
        return text

    def plot(self) -> "Figure":
        """Nose motion, crank twist and flywheel speed variation against speed."""
        from vproto.output.plots import plot_sweep

        return plot_sweep(self)


def sweep(machine: Machine, rpm: Sequence[float] | np.ndarray, *, orders: Sequence[float] | None = None,
          twin: LumpedTwin | None = None) -> SweepResult:
    """Order-response sweep of ``machine`` over speeds ``rpm`` [rev/min].

    ``orders`` default to every excited order (:func:`vproto.lumped.excitation.excited_orders`).
    """
    rpm = np.atleast_1d(np.asarray(rpm, dtype=float))
    if rpm.size == 0 or np.any(~np.isfinite(rpm)) or np.any(rpm < MIN_RPM) or np.any(rpm > MAX_RPM):
        raise ModelError(file=machine.source, element="sweep", field="rpm",
                         allowed=f"speeds from {MIN_RPM:g} to {MAX_RPM:g} rev/min", given=rpm.tolist()[:8])
    orders = check_orders(orders, machine) if orders is not None else excited_orders(machine)
    if not orders:
        raise ModelError(file=machine.source, element="machine", field="excitation",
                         allowed="at least one [[excitation]] or [[cylinder]] to drive the sweep",
                         given="none")
    size = rpm.size * len(orders) * len(machine.node_names) * 16 * 4  # loads, responses, torques, temporaries
    if size > MAX_SWEEP_BYTES:
        raise ModelError(file=machine.source, element="sweep", field="rpm",
                         allowed=f"a sweep whose results fit in {MAX_SWEEP_BYTES / 2**30:.0f} GiB (here "
                                 f"{rpm.size} speeds x {len(orders)} orders x {len(machine.node_names)} nodes: "
                                 f"{size / 2**30:.3g} GiB); fewer speeds or orders", given=f"<{rpm.size} speeds>")
    twin = twin or LumpedTwin.cached(machine)
    o = np.asarray(orders)
    w_all = rpm_to_rad_s(rpm)[:, None] * o[None, :]  # (n_rpm, n_orders)
    F = excitation_vectors(machine, rpm, orders)
    T = twin.transform
    geared = bool(machine.gears)
    if geared:
        F = F @ T  # reduced loads (n_rpm, n_orders, m)
    X = twin.harmonic_solver.solve(F.reshape(-1, F.shape[-1]), w_all.ravel()).reshape(F.shape)
    if geared:
        X = X @ T.T
    S, ks, cs = twin.shaft_operator
    torque = (X @ S.T) * (ks[None, None, :] + 1j * w_all[..., None] * cs[None, None, :])
    fn = tuple(float(f) for f in twin.natural_frequencies_hz)
    return SweepResult(
        machine_name=machine.name, rpm=rpm, orders=tuple(float(x) for x in orders),
        node_names=twin.node_names, shaft_names=tuple(s.name for s in machine.shafts),
        response=X, shaft_torque=torque, cycle_angle=machine.cycle_angle, nose=machine.nose,
        flywheel=machine.flywheel, twist_nodes=machine.twist_nodes, nose_limit=machine.analysis.nose_limit,
        natural_frequencies_hz=fn,
    )
