"""Friction and speed-dependent load on a node, ``−tanh(ω/ω_ε)(c0 + c1|ω| + c2 ω²)``.

Core: :func:`vproto.controllers.load.load_torque`.

Record (one per :class:`LoadTorque`):

=========  =======  ==========================================================
node       int64    loaded node
constant   float64  c0 [N m]
linear     float64  c1 [N m s/rad]
quadratic  float64  c2 [N m s²/rad²]
=========  =======  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.controllers.load import load_torque
from vproto.sim.elements.state import NO_DATA, add_torque, node_speed, table

NAME = "load"
DTYPE = np.dtype([("node", np.int64), ("constant", np.float64), ("linear", np.float64), ("quadratic", np.float64)])


@dataclass(frozen=True)
class LoadTorque:
    """Friction and speed-dependent load ``−sign(ω)(c0 + c1|ω| + c2 ω²)`` on a node."""

    at: str
    constant: float = 0.0  # [N m]
    linear: float = 0.0  # [N m s/rad]
    quadratic: float = 0.0  # [N m s²/rad²]


CONTROLLER = LoadTorque


def records(d):
    return table(DTYPE, [(d.node(c.at), c.constant, c.linear, c.quadratic) for c in d.of(LoadTorque)]), NO_DATA


@njit
def apply(recs, data, s):
    for r in recs:
        add_torque(s, r.node, load_torque(r.constant, r.linear, r.quadratic, node_speed(s, r.node)))
