"""Reciprocating-compressor cylinders: the equivalent piston pressure of the indicator diagram.

A ``[[cylinder]]`` with ``load = "compressor"`` (a :class:`~vproto.model.machine.CompressorLoad`
on the :class:`~vproto.model.machine.Cylinder`) gets its ``pressure`` table built here, in
memory, instead of read from files:

* **chambers.** The head-end chamber (full bore area ``A``) is smallest at the
  geometric TDC (piston pin position ``x`` largest); the crank-end chamber
  (area ``A_c = A − π d_rod²/4``, only when ``double_acting``) is smallest at
  the BDC.  With the exact slider-crank ``x(θc)``
  (:func:`vproto.model.slider_crank.piston_position`), stroke ``s = x_max − x_min``
  and clearance volumes ``clearance · A·s`` and ``clearance · A_c·s``::

      V_head  = clearance·A·s   + A   (x_max − x)
      V_crank = clearance·A_c·s + A_c (x − x_min)

* **pressures.** Each chamber follows the ideal check-valve diagram
  :func:`vproto.controllers.compressor.chamber_pressure` (polytropic
  compression to the discharge pressure, discharge, polytropic re-expansion to
  the suction pressure, suction); ``unloaded``: suction valves held open, both
  chambers at suction pressure.

* **equivalent pressure.** The cylinder's net piston force towards the crank
  is ``p_head·A − p_crank·A_c``; the table holds
  ``p_eq = (p_head·A − p_crank·A_c) / A``, so the usual gas force
  ``p_eq · A`` and gas torque ``−p_eq A dx/dθc`` apply unchanged.  ``p_eq`` may
  be negative (crank-end pressure above head-end pressure); the in-memory
  table accepts it (only table files must hold absolute pressures >= 0).
  Single-acting (``double_acting = false``): the crank end is open, ``p_eq = p_head``.

The table is sampled every 1 deg of the table angle ψ (0 = geometric TDC of
the head end, ``θc = ψ + asin(e/(l + r))``) over 0..719 deg: the compressor cycle
is one revolution, written twice so that the table has the 720 deg format of
:mod:`vproto.model.pressure`.  It does not depend on speed (one table, used at every
speed).  A machine with compressor cylinders therefore has ``[analysis]
strokes = 2`` (360 deg cycle, integer orders).

:func:`with_load` toggles loaded / unloaded on a whole machine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vproto.model import slider_crank
from vproto.controllers.compressor import chamber_pressure, indicated_work as _chamber_work
from vproto.errors import ModelError, UsageError
from vproto.model.pressure import PressureTable, PressureTables
from vproto.units import rpm_to_rad_s

__all__ = [
    "TABLE_STEP_DEG", "Chambers", "chambers", "equivalent_pressure", "compressor_tables",
    "indicated_work", "indicated_power", "is_compressor",
]

# "Cylinder", "CompressorLoad" and "Machine" in the annotations are vproto.model.machine's, named, not imported:
# machine imports this module to build a compressor cylinder's table

TABLE_STEP_DEG = 1.0  # angular resolution of the in-memory table [deg]


@dataclass(frozen=True)
class Chambers:
    """Geometry of one compressor cylinder's chambers (SI)."""

    head_area: float  # A [m^2]
    crank_area: float  # A_c [m^2]; 0 when single-acting
    stroke: float  # x_max − x_min [m]
    x_max: float  # pin position at the geometric TDC [m]
    x_min: float  # pin position at the geometric BDC [m]
    clearance: float  # fraction of each chamber's swept volume

    def head_volume(self, x):
        return self.clearance * self.head_area * self.stroke + self.head_area * (self.x_max - np.asarray(x))

    def crank_volume(self, x):
        return self.clearance * self.crank_area * self.stroke + self.crank_area * (np.asarray(x) - self.x_min)

    @property
    def head_limits(self) -> tuple[float, float]:
        vs = self.head_area * self.stroke
        return self.clearance * vs, (1.0 + self.clearance) * vs

    @property
    def crank_limits(self) -> tuple[float, float]:
        vs = self.crank_area * self.stroke
        return self.clearance * vs, (1.0 + self.clearance) * vs


def is_compressor(cyl: "Cylinder") -> bool:
    return cyl.compressor is not None


def _load(cyl: "Cylinder") -> "CompressorLoad":
    if cyl.compressor is None:
        raise UsageError(f"cylinder {cyl.name!r} is not a compressor cylinder (no load = 'compressor')")
    return cyl.compressor


def chambers(cyl: "Cylinder") -> Chambers:
    """Chamber areas, stroke and dead-centre positions of a compressor cylinder."""
    c = _load(cyl)
    r, l, e = cyl.throw, cyl.rod_length, cyl.eccentricity
    x_max = math.sqrt((l + r) ** 2 - e * e)
    x_min = math.sqrt((l - r) ** 2 - e * e)
    a = cyl.piston_area
    ac = a - math.pi * c.piston_rod_diameter ** 2 / 4.0 if c.double_acting else 0.0
    return Chambers(head_area=a, crank_area=ac, stroke=x_max - x_min, x_max=x_max, x_min=x_min,
                    clearance=c.clearance)


def chamber_pressures(cyl: "Cylinder", psi) -> tuple[np.ndarray, np.ndarray]:
    """Head-end and crank-end pressures [Pa] at table angles ψ [rad] (crank turning forward)."""
    c = _load(cyl)
    g = chambers(cyl)
    r, l, e = cyl.throw, cyl.rod_length, cyl.eccentricity
    tc = np.atleast_1d(np.asarray(psi, dtype=float)) + slider_crank.tdc_angle_offset(r, l, e)
    x = slider_crank.piston_position(tc, r, l, e)
    dx = slider_crank.dx_dtheta(tc, r, l, e)
    vh, vc = g.head_volume(x), g.crank_volume(x)
    (h0, h1), (c0, c1) = g.head_limits, g.crank_limits
    ps, pd, n = c.suction_pressure, c.discharge_pressure, c.polytropic_exponent
    ph = np.array([chamber_pressure(v, -g.head_area * d, h0, h1, ps, pd, n, c.unloaded)
                   for v, d in zip(vh, dx)], dtype=float)
    if g.crank_area > 0.0:
        pc = np.array([chamber_pressure(v, g.crank_area * d, c0, c1, ps, pd, n, c.unloaded)
                       for v, d in zip(vc, dx)], dtype=float)
    else:
        pc = np.zeros_like(ph)
    return ph, pc


def equivalent_pressure(cyl: "Cylinder", psi) -> np.ndarray:
    """``p_eq = (p_head·A − p_crank·A_c) / A`` [Pa] at table angles ψ [rad]."""
    g = chambers(cyl)
    ph, pc = chamber_pressures(cyl, psi)
    return (ph * g.head_area - pc * g.crank_area) / g.head_area


def compressor_tables(cyl: "Cylinder") -> PressureTables:
    """The cylinder's in-memory pressure table: ``p_eq`` every 1 deg over 0..719 deg (360 deg cycle, twice)."""
    c = _load(cyl)
    n = int(round(360.0 / TABLE_STEP_DEG))
    psi = np.arange(n) * math.radians(TABLE_STEP_DEG)
    p = equivalent_pressure(cyl, psi)
    angle = np.concatenate([psi, psi + 2.0 * math.pi])
    state = "unloaded" if c.unloaded else f"{c.suction_pressure / 1e5:g}->{c.discharge_pressure / 1e5:g} bar"
    prefix = f"<compressor {cyl.name}: {state}>"
    table = PressureTable(rpm=0.0, angle=angle, pressure=np.concatenate([p, p]), source=prefix)
    return PressureTables(prefix=prefix, tables=(table,))


def indicated_work(cyl: "Cylinder") -> float:
    """Ideal indicated work per revolution [J] (closed form, head + crank end; 0 when unloaded)."""
    c = _load(cyl)
    if c.unloaded:
        return 0.0
    g = chambers(cyl)
    ps, pd, n = c.suction_pressure, c.discharge_pressure, c.polytropic_exponent
    w = _chamber_work(*g.head_limits, ps, pd, n)
    if g.crank_area > 0.0:
        w += _chamber_work(*g.crank_limits, ps, pd, n)
    return float(w)


def indicated_power(machine: "Machine", rpm: float) -> float:
    """Ideal indicated power [W] of all compressor cylinders at ``rpm`` [rev/min]."""
    return sum(indicated_work(c) for c in machine.cylinders if c.compressor is not None) * rpm_to_rad_s(rpm) / (
        2.0 * math.pi)
