"""Gas pressure on a piston from the cylinder's pressure tables.

Pure core shared by the order-response sweep and the time-domain adapter:
the force on the piston at the cylinder's local crank angle and engine speed,
interpolated as the tables prescribe (linear in speed between the nearest
tables, pointwise in angle; nearest table outside).
"""

from __future__ import annotations

import numpy as np

from vproto.model import slider_crank
from vproto.model.machine import Cylinder

from vproto.controllers._jit import njit

__all__ = ["pressure_angle", "piston_gas_force"]


def pressure_angle(cyl: Cylinder, theta) -> np.ndarray:
    """Pressure-table angle ψ [rad] (0 = geometric firing TDC) at crank angle θ [rad]."""
    tc = np.asarray(theta, dtype=float) - cyl.tdc_angle
    return tc - slider_crank.tdc_angle_offset(cyl.throw, cyl.rod_length, cyl.eccentricity)


def piston_gas_force(cyl: Cylinder, theta, rpm: float) -> np.ndarray:
    """Gas force [N] pushing the piston towards the crank: ``p(ψ, rpm) · A``."""
    if cyl.pressure is None:
        return np.zeros_like(np.asarray(theta, dtype=float))
    return cyl.pressure.at(rpm, pressure_angle(cyl, theta)) * cyl.piston_area


def resample_tables(tables, n_angles: int) -> tuple[np.ndarray, np.ndarray]:
    """Tables on a uniform angle grid (n_angles over 720 deg): (speeds [rev/min], p [Pa] (n_speeds, n_angles)).

    Linear interpolation of linear interpolants on a grid that contains the
    table's own 1-deg points (``n_angles`` a multiple of 720) is exact.
    """
    grid = np.arange(n_angles) * (4 * np.pi / n_angles)
    return np.array(tables.speeds_rpm, float), np.stack([t.at(grid) for t in tables.tables])


@njit
def table_pressure(tables, tset, n_spd, n_ang, speeds, rpm, psi):
    """Pressure [Pa] at table angle ψ [rad] and speed [rev/min] from uniform-grid tables.

    ``tables`` holds ``n_sets × n_spd × n_ang`` values (set ``tset``); linear in
    angle (periodic over 4π) and in speed between the nearest tables, nearest
    table outside — the same rule as :meth:`vproto.model.pressure.PressureTables.at`.
    """
    cycle = 4.0 * np.pi
    x = psi % cycle
    if x < 0.0:
        x += cycle
    u = x * n_ang / cycle
    i0 = int(u)
    f = u - i0
    if i0 >= n_ang:
        i0 -= n_ang
    i1 = i0 + 1
    if i1 >= n_ang:
        i1 = 0
    base = tset * n_spd * n_ang
    if rpm <= speeds[0]:
        lo = 0
        hi = 0
        w = 0.0
    elif rpm >= speeds[n_spd - 1]:
        lo = n_spd - 1
        hi = n_spd - 1
        w = 0.0
    else:
        hi = 1
        while speeds[hi] < rpm:
            hi += 1
        lo = hi - 1
        w = (rpm - speeds[lo]) / (speeds[hi] - speeds[lo])
    a = base + lo * n_ang
    b = base + hi * n_ang
    p_lo = tables[a + i0] * (1.0 - f) + tables[a + i1] * f
    p_hi = tables[b + i0] * (1.0 - f) + tables[b + i1] * f
    return p_lo * (1.0 - w) + p_hi * w
