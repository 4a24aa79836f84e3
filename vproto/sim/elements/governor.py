"""Mean-speed governor: spring and damper from a node to the constant-speed driver (= PI on speed).

Core: :func:`vproto.controllers.governor.governor_torque`, ``T = k (f θ_ref − θ) + c (f Ω_ref − ω)``.

Record (one per :class:`SpeedGovernor`):

=========  =======  ==========================================================
node       int64    governed node
stiffness  float64  k [N m/rad]
damping    float64  c [N m s/rad]
factor     float64  f, the node's rigid-body speed over the driver's (gear ratio)
=========  =======  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.controllers.governor import governor_torque
from vproto.sim.elements.state import NO_DATA, add_torque, node_angle, node_speed, table

NAME = "governor"
DTYPE = np.dtype([("node", np.int64), ("stiffness", np.float64), ("damping", np.float64), ("factor", np.float64)])


@dataclass(frozen=True)
class SpeedGovernor:
    """Holds the mean speed: spring and damper from a node to the driver (= PI on speed)."""

    governor: object  # vproto.model.machine.Governor


CONTROLLER = SpeedGovernor


def records(d):
    rows = []
    for c in d.of(SpeedGovernor):
        g = c.governor
        rows.append((d.node(g.at), g.stiffness, g.damping, d.factors[d.node(g.at)]))
    return table(DTYPE, rows), NO_DATA


@njit
def apply(recs, data, s):
    for r in recs:
        t = governor_torque(r.stiffness, r.damping, r.factor * s.th_ref, r.factor * s.w_ref,
                            node_angle(s, r.node), node_speed(s, r.node))
        add_torque(s, r.node, t)
