"""A cam-driven valve: the lobe's lift law and the cam-follower contact.

Lift of one lobe over the cam angle ψ from its peak, a "1 − cos" (simple
harmonic) law of lift ``L`` over the event's cam angle ``D`` (ψ wrapped to [−π, π))::

    h(ψ) = L/2 (1 + cos(2π ψ / D))   for |ψ| < D/2, else 0
    h'(ψ) = −(π L / D) sin(2π ψ / D),   h''(ψ) = −(2 π² L / D²) cos(2π ψ / D)

(velocity continuous, the acceleration stepping at the ramps' ends).  The follower is pressed on the
cam by the contact law ``F = k_c δ + c_c δ̇`` while the cam is ahead of it (``δ = h − x > 0``, and
never pulling: ``F ≥ 0``), so it lifts off where the spring cannot hold it on (valve float).  The cam
takes the reaction ``−F h'(ψ)`` as a torque.
"""

from __future__ import annotations

import math

from vproto.controllers._jit import njit

__all__ = ["wrap", "lift", "lift_rate", "lift_acceleration", "contact_force", "lift_profile"]


@njit
def wrap(angle):
    """An angle [rad] wrapped to [−π, π)."""
    return angle - 2.0 * math.pi * math.floor((angle + math.pi) / (2.0 * math.pi))


@njit
def lift(psi, peak, duration):
    """h [m] at cam angle ``psi`` [rad] from the lobe's peak (wrapped), lift ``peak`` [m] over ``duration``."""
    if abs(psi) >= 0.5 * duration:
        return 0.0
    return 0.5 * peak * (1.0 + math.cos(2.0 * math.pi * psi / duration))


@njit
def lift_rate(psi, peak, duration):
    """dh/dψ [m/rad]."""
    if abs(psi) >= 0.5 * duration:
        return 0.0
    return -math.pi * peak / duration * math.sin(2.0 * math.pi * psi / duration)


@njit
def lift_acceleration(psi, peak, duration):
    """d²h/dψ² [m/rad²]."""
    if abs(psi) >= 0.5 * duration:
        return 0.0
    return -2.0 * math.pi * math.pi * peak / (duration * duration) * math.cos(2.0 * math.pi * psi / duration)


@njit
def contact_force(h, h_rate, x, x_rate, stiffness, damping):
    """Cam on follower [N]: ``k δ + c δ̇`` while ``δ = h − x > 0``, never negative (no adhesion)."""
    delta = h - x
    if delta <= 0.0:
        return 0.0
    f = stiffness * delta + damping * (h_rate - x_rate)
    return f if f > 0.0 else 0.0


def lift_profile(psi, peak, duration):
    """``(h, h', h'')`` of :func:`lift`, :func:`lift_rate` and :func:`lift_acceleration` over an array of
    wrapped cam angles ``psi`` (numpy, for the lumped twin's harmonics and a run's probes)."""
    import numpy as np

    psi = np.asarray(psi, float)
    inside = np.abs(psi) < 0.5 * duration
    a = 2.0 * math.pi * psi / duration
    h = np.where(inside, 0.5 * peak * (1.0 + np.cos(a)), 0.0)
    h1 = np.where(inside, -math.pi * peak / duration * np.sin(a), 0.0)
    h2 = np.where(inside, -2.0 * math.pi * math.pi * peak / (duration * duration) * np.cos(a), 0.0)
    return h, h1, h2
