"""A torque pulsation under a smooth envelope: the air-gap torque of an induction motor at switch-on.

Simmons (1982, Appendix I, eq. 2 and Appendix III) models the motor's switch-on torque as an
oscillation at supply frequency whose amplitude rises from zero and dies away within a second:

    F0 = ½ F [1 + sin π(2√t − ½)] sin(ωt) = ½ F (1 − cos 2π√t) sin(ωt),   t in seconds

(the transcription's "2V/t", "2 Vt" and "2q/t" are 2√t, and its "2"/"z" before F is the ½ of the
paper's geometry equations). With the envelope's length ``T`` (the paper's 1 s):

    F(τ) = A · ½ (1 − cos 2π√(τ/T)) · sin(ω τ)    for 0 ≤ τ ≤ T, else 0

peak ``A`` at ``τ = T/4``, zero at both ends (rising linearly from ``τ = 0``, the paper's reason for
the form: no impulsive kick at switch-on; ending with zero slope at ``T``).
"""

from __future__ import annotations

import math

from vproto.controllers._jit import njit

__all__ = ["enveloped_sine", "envelope"]


@njit
def envelope(tau, duration):
    """Simmons' envelope ``½ (1 − cos 2π√(τ/T))`` on ``0 ≤ τ ≤ T``, else 0 (peak 1 at T/4)."""
    if tau <= 0.0 or tau >= duration:
        return 0.0
    return 0.5 * (1.0 - math.cos(2.0 * math.pi * math.sqrt(tau / duration)))


@njit
def enveloped_sine(tau, amplitude, omega, duration):
    """``A · envelope(τ) · sin(ω τ)`` [the unit of A], ``τ`` [s] from the switch-on, ``ω`` [rad/s]."""
    return amplitude * envelope(tau, duration) * math.sin(omega * tau)
