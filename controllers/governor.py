"""Mean-speed governor: spring and damper to the constant-speed driver (or PI on speed).

``T = k (θ_ref − θ) + c (Ω_ref − ω)``; with ``ki = k`` and ``kp = c`` this is
the PI governor ``T = kp (Ω_ref − ω) + ki ∫ (Ω_ref − ω) dt`` (the integral of the
speed error is the angle lag behind the driver).
"""

from __future__ import annotations

from vproto.controllers._jit import njit

__all__ = ["governor_torque"]


@njit
def governor_torque(k, c, theta_ref, omega_ref, theta, omega):
    """Torque [N m] on the governed node."""
    return k * (theta_ref - theta) + c * (omega_ref - omega)
