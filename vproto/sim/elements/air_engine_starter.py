"""A starting torque on a hinge: ``torque`` while the simulation time ``t < until``, then off.

The law is a function of the time, so every stage of the integrator sees it (the step that straddles
``until`` has it on in its stages before ``until`` and off from it on).

Controller: :class:`Starter` (the kind :mod:`vproto.model.kinds.starter` names it).

Record (one per starter):

=======  =======  ================================================================
crank    int64    the hinge's dof
torque   float64  the torque [N m]
until    float64  the time it goes off [s]
=======  =======  ================================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.sim.elements.state import NO_DATA, table


@dataclass(frozen=True)
class Starter:
    """A starting torque [N m] on the hinge ``at`` while ``t < until`` [s]."""

    at: str = "crank"
    torque: float = 0.0
    until: float = 0.0


NAME = "starter"
CONTROLLER = Starter
PROBES = ("start_torque",)
DTYPE = np.dtype([("crank", np.int64), ("torque", np.float64), ("until", np.float64)])


def records(d):
    return table(DTYPE, [(d.dof(c.at), c.torque, c.until) for c in d.of(Starter)]), NO_DATA


@njit
def apply(recs, data, s):
    o = s.out[0]
    o.start_torque = 0.0
    for r in recs:
        if s.t < r.until:
            s.qfrc[r.crank] += r.torque
            o.start_torque += r.torque
