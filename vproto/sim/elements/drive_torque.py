"""Prescribed torques on a node: a steady part and a pulsation under a smooth envelope.

Core: :func:`vproto.controllers.transient_torque.enveloped_sine` (Simmons' motor switch-on torque).
The torque is ``steady + A · ½ (1 − cos 2π√(τ/T)) · sin(ω τ)`` for ``0 ≤ τ = t − start ≤ T``.

Record (one per :class:`DriveTorque`):

=========  =======  ==========================================================
node       int64    node the torque acts on
steady     float64  constant torque [N m] (a load is negative)
amplitude  float64  peak A of the pulsation [N m]
omega      float64  its angular frequency ω [rad/s]
start      float64  switch-on time [s]
duration   float64  the envelope's length T [s]
=========  =======  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.controllers.transient_torque import enveloped_sine
from vproto.sim.elements.state import NO_DATA, add_torque, table

NAME = "drive_torque"
DTYPE = np.dtype([("node", np.int64), ("steady", np.float64), ("amplitude", np.float64), ("omega", np.float64),
                  ("start", np.float64), ("duration", np.float64)])


@dataclass(frozen=True)
class DriveTorque:
    """A torque on node ``at``: ``steady`` [N m] plus, from ``start`` [s], a pulsation of peak ``amplitude``
    [N m] at ``frequency`` [Hz] under Simmons' envelope ``duration`` [s] long (peak at a quarter of it)."""

    at: str
    steady: float = 0.0
    amplitude: float = 0.0
    frequency: float = 0.0
    start: float = 0.0
    duration: float = 1.0


CONTROLLER = DriveTorque


def records(d):
    return table(DTYPE, [(d.node(c.at), c.steady, c.amplitude, 2.0 * np.pi * c.frequency, c.start, c.duration)
                         for c in d.of(DriveTorque)]), NO_DATA


@njit
def apply(recs, data, s):
    for r in recs:
        add_torque(s, r.node, r.steady + enveloped_sine(s.t - r.start, r.amplitude, r.omega, r.duration))
