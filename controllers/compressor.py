"""Reciprocating-compressor cylinder pressure: the ideal indicator diagram with check valves.

One working chamber of swept volume ``Vs = A·stroke`` and clearance volume
``Vc = clearance·Vs``, suction pressure ``ps``, discharge pressure
``pd = ratio·ps`` and polytropic exponent ``n``.  With ideal (instantaneous,
lossless) suction and discharge check valves the pressure is a function of
the chamber volume and of the stroke direction only:

- compression stroke (volume falling): ``p = min(pd, ps (V_max / V)^n)`` —
  polytropic compression from the bottom dead centre until the discharge
  valve opens at ``pd``, then discharge at ``pd``;
- expansion / suction stroke (volume rising): ``p = max(ps, pd (V_min / V)^n)``
  — re-expansion of the clearance gas until the suction valve opens at ``ps``,
  then suction at ``ps``.

Both branches meet at the dead centres (``ps`` at V_max, ``pd`` at V_min), so
the pressure is continuous along the cycle.  Unloaded (suction-valve
unloaders holding the valve open) the chamber stays at ``ps``.
"""

from __future__ import annotations

import numpy as np

from vproto.controllers._jit import njit

__all__ = ["chamber_pressure", "indicated_work"]


@njit
def chamber_pressure(volume, volume_rate, v_min, v_max, ps, pd, n, unloaded):
    """Pressure [Pa] of one chamber at ``volume`` [m³] moving at ``volume_rate`` [m³/s]."""
    if unloaded:
        return ps
    if volume_rate < 0.0:  # compression / discharge
        p = ps * (v_max / volume) ** n
        return pd if p > pd else p
    p = pd * (v_min / volume) ** n  # re-expansion / suction
    return ps if p < ps else p


def indicated_work(v_min: float, v_max: float, ps: float, pd: float, n: float) -> float:
    """Work per cycle [J] of the ideal diagram (closed form), for tests and summaries.

    ``W = n/(n−1) · ps · (V_max − V_e) · ((pd/ps)^((n−1)/n) − 1)`` with the
    volume at the end of re-expansion ``V_e = V_min (pd/ps)^(1/n)``.
    """
    ve = v_min * (pd / ps) ** (1.0 / n)
    return n / (n - 1.0) * ps * (v_max - ve) * ((pd / ps) ** ((n - 1.0) / n) - 1.0)


def cycle_pressure(volume: np.ndarray, ps: float, pd: float, n: float, *, unloaded: bool = False) -> np.ndarray:
    """Pressure over a sampled cycle (volume over crank angle), direction from the samples."""
    v = np.asarray(volume, float)
    rate = np.gradient(v)
    vmin, vmax = float(v.min()), float(v.max())
    return np.array([chamber_pressure(x, r, vmin, vmax, ps, pd, n, unloaded) for x, r in zip(v, rate)])
