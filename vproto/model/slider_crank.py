"""Exact slider-crank kinematics and the crank torque it transmits.

Cylinder coordinates: crank angle ``θ`` measured from the cylinder axis,
piston pin position ``x`` along the axis from the crank centre, kinematic
offset ``e`` (crank axis to the line of the pin):

    x(θ) = r cos θ + sqrt(l² − (r sin θ − e)²)

A force ``F`` pushing the piston towards the crank (gas force ``p·A``) gives
the crank torque ``T = −F dx/dθ`` by virtual work; the reciprocating mass
at constant speed ω adds ``T = −M ω² x'' x'``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "piston_position",
    "dx_dtheta",
    "d2x_dtheta2",
    "tdc_angle_offset",
    "gas_torque",
    "inertia_torque",
    "equivalent_inertia",
    "cycle_mean_inertia",
]


def _root(theta, r, l, e):
    u = r * np.sin(theta) - e
    return u, np.sqrt(l * l - u * u)


def piston_position(theta, r: float, l: float, e: float = 0.0):
    """Pin position x(θ) [m] from the crank axis."""
    theta = np.asarray(theta, dtype=float)
    _, s = _root(theta, r, l, e)
    return r * np.cos(theta) + s


def dx_dtheta(theta, r: float, l: float, e: float = 0.0):
    """dx/dθ [m/rad]."""
    theta = np.asarray(theta, dtype=float)
    u, s = _root(theta, r, l, e)
    return -r * np.sin(theta) - u * r * np.cos(theta) / s


def d2x_dtheta2(theta, r: float, l: float, e: float = 0.0):
    """d²x/dθ² [m/rad²]."""
    theta = np.asarray(theta, dtype=float)
    u, s = _root(theta, r, l, e)
    du = r * np.cos(theta)
    # d/dθ [ -u du / s ] = -(du² + u·(-r sinθ))/s - u² du² / s³
    return -r * np.cos(theta) - (du * du - u * r * np.sin(theta)) / s - (u * du) ** 2 / s**3


def tdc_angle_offset(r: float, l: float, e: float = 0.0) -> float:
    """Crank angle of the geometric TDC (x maximal): ``asin(e / (l + r))`` [rad]."""
    return float(np.arcsin(e / (l + r)))


def gas_torque(theta, force, r: float, l: float, e: float = 0.0):
    """Crank torque [N m] from a force [N] pushing the piston towards the crank."""
    return -np.asarray(force) * dx_dtheta(theta, r, l, e)


def inertia_torque(theta, mass: float, omega: float, r: float, l: float, e: float = 0.0):
    """Crank torque [N m] of the reciprocating mass at constant speed ``omega`` [rad/s]."""
    return -mass * omega**2 * d2x_dtheta2(theta, r, l, e) * dx_dtheta(theta, r, l, e)


def equivalent_inertia(theta, mass: float, r: float, l: float, e: float = 0.0):
    """Instantaneous reciprocating inertia ``M (dx/dθ)²`` [kg m²] at crank angle θ."""
    return mass * dx_dtheta(theta, r, l, e) ** 2


def cycle_mean_inertia(mass: float, r: float, l: float, e: float = 0.0, n: int = 4096) -> float:
    """Mean over one revolution of ``M (dx/dθ)²`` [kg m²] (spectrally exact quadrature)."""
    theta = np.arange(n) * (2.0 * np.pi / n)
    return float(np.mean(equivalent_inertia(theta, mass, r, l, e)))
