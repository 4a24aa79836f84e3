"""Mean-speed hold: a torque on a node, constant over each working cycle (set by the runtime).

The runtime (:mod:`vproto.sim.runtime`) updates the torque at the end of every cycle from the crank's
cycle-mean speed and angle errors, through :meth:`vproto.sim.kernel.KernelPlan.set_hold_torque`.

Record (one per :class:`MeanSpeedHold`):

=======  =======  ==========================================================
node     int64    node the torque acts on
torque   float64  the torque [N m]; written in place during the run
=======  =======  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.sim.elements.state import NO_DATA, add_torque, table

NAME = "hold"
DTYPE = np.dtype([("node", np.int64), ("torque", np.float64)])


@dataclass(frozen=True)
class MeanSpeedHold:
    """The default mean-speed control of constant-speed runs: a torque on node ``at``, constant over
    each working cycle and updated at its end from the crank's cycle-mean speed and angle errors
    (:func:`vproto.lumped.governor.hold_gains`), starting from the train's mean torque at the requested speed.

    A torque that is constant over whole cycles has no content at any order of
    the cycle, so at the steady state the order response is the free train's
    (the lumped twin's forced response), unlike a spring-and-damper governor,
    which adds stiffness and damping to the rigid-body motion at every order.
    """

    at: str


CONTROLLER = MeanSpeedHold


def records(d):
    return table(DTYPE, [(d.node(c.at), 0.0) for c in d.of(MeanSpeedHold)]), NO_DATA


@njit
def apply(recs, data, s):
    for r in recs:
        add_torque(s, r.node, r.torque)
