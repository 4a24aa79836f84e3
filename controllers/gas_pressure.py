"""Gas pressure on a piston from the cylinder's pressure tables.

Pure core of the time-domain kernel: the pressure at a table angle and
engine speed from tables resampled on a uniform angle grid, interpolated as
the tables prescribe (linear in speed between the nearest tables, pointwise in
angle; nearest table outside).  The description side (a cylinder's table angle,
its gas force, the resampling) is in :mod:`vproto.model.pressure`.
"""

from __future__ import annotations

import numpy as np

from vproto.controllers._jit import njit

__all__ = ["table_pressure"]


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
