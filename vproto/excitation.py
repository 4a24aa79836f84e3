"""Order excitation: harmonic analysis of the cylinder torque over the cycle.

The torque of one cylinder on its throw at crank angle θ and constant speed
Ω is the gas torque ``−p(ψ)·A·dx/dθc`` plus the reciprocating-inertia torque
``−M Ω² x'' x'`` (exact slider-crank, :mod:`vproto.slider_crank`), with the
cylinder's local angle ``θc = θ − tdc_angle`` and the pressure-table angle
``ψ = θc − asin(e/(l+r))`` (0 at the geometric firing TDC).  Its Fourier series
over the cycle (720 deg for a 4-stroke) gives per order ``n`` the complex
amplitude ``c_n`` with ``T(θ) = T0 + Σ Re(c_n e^{i n θ})``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from vproto import slider_crank
from vproto.errors import ModelError
from vproto.machine import Cylinder, Machine
from vproto.units import rpm_to_rad_s

__all__ = ["cylinder_torque", "TorqueHarmonics", "cylinder_harmonics", "excited_orders",
           "excitation_vectors"]


def cylinder_torque(cyl: Cylinder, rpm: float, theta: np.ndarray, *, gas: bool = True,
                    inertia: bool = True) -> np.ndarray:
    """Torque [N m] of one cylinder on its throw at crank angles ``theta`` [rad]."""
    from vproto.controllers.gas_pressure import piston_gas_force

    r, l, e = cyl.throw, cyl.rod_length, cyl.eccentricity
    tc = np.asarray(theta, dtype=float) - cyl.tdc_angle
    out = np.zeros_like(tc)
    if gas and cyl.pressure is not None:
        out += slider_crank.gas_torque(tc, piston_gas_force(cyl, theta, rpm), r, l, e)
    if inertia and cyl.reciprocating_mass > 0:
        out += slider_crank.inertia_torque(tc, cyl.reciprocating_mass, rpm_to_rad_s(rpm), r, l, e)
    return out


@dataclass(frozen=True)
class TorqueHarmonics:
    """Fourier coefficients of a periodic torque over the cycle."""

    cycle: float  # [rad]
    mean: float  # [N m]
    coefficients: np.ndarray  # complex c_j for j = 1..N/2 (order n = j · 2π / cycle)

    def order_index(self, order: float) -> int | None:
        j = order * self.cycle / (2 * math.pi)
        k = int(round(j))
        return k if abs(j - k) < 1e-9 and 1 <= k <= len(self.coefficients) else None

    def at_order(self, order: float) -> complex:
        k = self.order_index(order)
        return complex(self.coefficients[k - 1]) if k is not None else 0j

    def synthesize(self, theta: np.ndarray, max_order: float | None = None) -> np.ndarray:
        """``T0 + Σ Re(c_n e^{i n θ})`` up to ``max_order``."""
        theta = np.asarray(theta, dtype=float)
        out = np.full_like(theta, self.mean)
        for j, c in enumerate(self.coefficients, start=1):
            n = j * 2 * math.pi / self.cycle
            if max_order is not None and n > max_order + 1e-12:
                break
            out += (c * np.exp(1j * n * theta)).real
        return out


def _harmonics(samples: np.ndarray, cycle: float) -> TorqueHarmonics:
    N = samples.shape[-1]
    F = np.fft.rfft(samples) / N
    coeffs = 2.0 * F[1:]
    if N % 2 == 0:
        coeffs[-1] /= 2.0  # Nyquist term is real and not doubled
    return TorqueHarmonics(cycle=cycle, mean=float(F[0].real), coefficients=coeffs)


def cylinder_harmonics(cyl: Cylinder, rpm: float, *, cycle: float = 4 * math.pi,
                       points: int = 720, gas: bool = True, inertia: bool = True) -> TorqueHarmonics:
    """Harmonic analysis of one cylinder's torque (with its phase) at ``rpm``."""
    theta = np.arange(points) * (cycle / points)
    return _harmonics(cylinder_torque(cyl, rpm, theta, gas=gas, inertia=inertia), cycle)


def excited_orders(machine: Machine) -> tuple[float, ...]:
    """Every order the machine's excitations produce: ``[[excitation]]`` orders plus,
    with cylinders, all orders of the cycle up to ``[analysis] max_order``."""
    orders = {float(x.order) for x in machine.excitations}
    if machine.cylinders:
        step = 2 * math.pi / machine.cycle_angle
        k = 1
        while k * step <= machine.analysis.max_order + 1e-12:
            orders.add(round(k * step, 12))
            k += 1
    return tuple(sorted(orders))


def excitation_vectors(machine: Machine, rpm: float, orders: Sequence[float]) -> np.ndarray:
    """Complex torque amplitudes (n_orders, n_nodes) [N m] at ``rpm``."""
    names = machine.node_names
    idx = {n: i for i, n in enumerate(names)}
    F = np.zeros((len(orders), len(names)), dtype=complex)
    pos = {round(float(o), 12): k for k, o in enumerate(orders)}
    for x in machine.excitations:
        k = pos.get(round(float(x.order), 12))
        if k is not None:
            F[k, idx[x.at]] += x.amplitude * np.exp(1j * x.phase)
    if machine.cylinders:
        points = machine.analysis.harmonics_points
        theta = np.arange(points) * (machine.cycle_angle / points)
        samples = np.stack([cylinder_torque(c, rpm, theta) for c in machine.cylinders])
        N = points
        spec = np.fft.rfft(samples, axis=1) / N
        coeffs = 2.0 * spec
        if N % 2 == 0:
            coeffs[:, -1] /= 2.0
        for k, o in enumerate(orders):
            j = o * machine.cycle_angle / (2 * math.pi)
            jj = int(round(j))
            if abs(j - jj) > 1e-9 or jj < 1 or jj > N // 2:
                continue
            for ci, c in enumerate(machine.cylinders):
                F[k, idx[c.at]] += coeffs[ci, jj]
    return F


def check_orders(orders: Sequence[float]) -> tuple[float, ...]:
    """Validate user-given orders (positive, finite)."""
    out = []
    for o in orders:
        if not (isinstance(o, (int, float)) and math.isfinite(o) and o > 0):
            raise ModelError(file=None, element="sweep", field="orders", allowed="positive orders", given=o)
        out.append(float(o))
    return tuple(out)
