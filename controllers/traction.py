"""Traction curve of an EHL (traction-fluid) contact: the traction coefficient ``μ(σ)`` against the slip
``σ`` (slip speed over rolling speed), odd in ``σ``.

Plain numbers and arrays in and out; nothing of vproto is imported.

* ``law = PEAK``: ``μ(σ) = μ_p s e^{1 − s}``, ``s = |σ| / σ_p``: linear in creep (slope ``e μ_p / σ_p`` at
  ``σ = 0``), the peak ``μ_p`` at ``σ_p``, a falling branch beyond (the film's shear heating), as measured
  traction curves are.
* ``law = POINTS``: piecewise linear through ``(0, 0)`` and the points ``(xs[k], ys[k])`` (slips strictly
  increasing, from above 0), constant beyond the last.

:func:`traction` gives ``(μ, dμ/dσ)``; the slope is what the linearisation takes: a contact carrying
``T = μ(σ) F_n r`` at rolling speed ``U`` is, for small motions about ``σ₀``, a damper on the slip speed of
``c = F_n r² μ′(σ₀) / U``, large in creep, zero at the peak, negative on the falling branch.
"""

from __future__ import annotations

import math

from vproto.controllers._jit import njit

__all__ = ["PEAK", "POINTS", "traction"]

PEAK, POINTS = 0, 1


@njit
def traction(sigma, law, mu_peak, slip_peak, xs, ys, n):
    """``(μ(σ), dμ/dσ(σ))`` of the curve (module docstring); ``xs, ys`` its ``n`` points (``law = POINTS``)."""
    a = abs(sigma)
    sign = 1.0 if sigma >= 0.0 else -1.0
    if law == PEAK:
        s = a / slip_peak
        e = math.exp(1.0 - s)
        return sign * mu_peak * s * e, mu_peak / slip_peak * e * (1.0 - s)
    x0, y0 = 0.0, 0.0
    for k in range(n):
        if a < xs[k]:
            slope = (ys[k] - y0) / (xs[k] - x0)
            return sign * (y0 + slope * (a - x0)), slope
        x0, y0 = xs[k], ys[k]
    return sign * y0, 0.0
