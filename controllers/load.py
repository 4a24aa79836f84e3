"""Speed-dependent load and friction torque on a node.

``T = −tanh(ω/ω_ε) (c0 + c1 |ω| + c2 ω²)``: friction and a fan/quadratic
load opposing rotation.  The ``tanh`` with ``ω_ε = 0.01 rad/s`` replaces the
sign so that a train at rest is not kicked back and forth by the step.
"""

from __future__ import annotations

import math

from vproto.controllers._jit import njit

__all__ = ["load_torque", "OMEGA_EPS"]

OMEGA_EPS = 0.01  # [rad/s]


@njit
def load_torque(constant, linear, quadratic, omega):
    """Torque [N m] on the node (opposing rotation)."""
    a = abs(omega)
    return -math.tanh(omega / 0.01) * (constant + linear * a + quadratic * a * a)
