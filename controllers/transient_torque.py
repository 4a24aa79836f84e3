"""A torque pulsation under a smooth envelope: the air-gap torque of an induction motor at switch-on.

Simmons (1982, Appendix I, eq. 2) models the motor's switch-on torque as an oscillation at supply
frequency whose amplitude rises smoothly from zero and dies away within the envelope's duration ``T``:

    F(τ) = A · ½ (1 − cos(2π τ / T)) · sin(ω τ)    for 0 ≤ τ ≤ T, else 0

(the paper's ``2F [1 + sin(π (2τ/T − ½))]`` with ``A = 4F``): peak ``A`` at ``τ = T/2``, zero with
zero slope at both ends, so the pulsation starts and stops without a step.
"""

from __future__ import annotations

import math

from vproto.controllers._jit import njit

__all__ = ["enveloped_sine", "envelope"]


@njit
def envelope(tau, duration):
    """The raised-cosine envelope ``½ (1 − cos(2π τ / T))`` on ``0 ≤ τ ≤ T``, else 0 (peak 1 at T/2)."""
    if tau <= 0.0 or tau >= duration:
        return 0.0
    return 0.5 * (1.0 - math.cos(2.0 * math.pi * tau / duration))


@njit
def enveloped_sine(tau, amplitude, omega, duration):
    """``A · envelope(τ) · sin(ω τ)`` [the unit of A], ``τ`` [s] from the switch-on, ``ω`` [rad/s]."""
    return amplitude * envelope(tau, duration) * math.sin(omega * tau)
