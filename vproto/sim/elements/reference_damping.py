"""Damping relative to the mean-speed reference: ``[[damper]]``s and cylinder damping.

The MuJoCo model damps the absolute speed (``−c ω``, integrated with the passive forces); this
adds ``c f Ω_ref`` so the net torque is ``−c (ω − f Ω_ref)``, ``f`` the node's gear factor.

Record (one per damper and per damped cylinder):

=======  =======  ==========================================================
node     int64    damped node
damping  float64  ``c f`` [N m s/rad]: the damping times the node's gear factor
=======  =======  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.sim.elements.state import NO_DATA, add_torque, table

NAME = "reference_damping"
DTYPE = np.dtype([("node", np.int64), ("damping", np.float64)])


@dataclass(frozen=True)
class ReferenceDamping:
    """Cylinder damping and ``[[damper]]``s relative to a reference turning at the mean speed.

    The MuJoCo model damps the absolute speed (``−cω``, integrated with the
    passive forces); this adds ``c Ω_ref`` so the net torque is ``−c (ω − Ω_ref)``.
    """


CONTROLLER = ReferenceDamping


def records(d):
    rows = []
    for _ in d.of(ReferenceDamping):
        pairs = [pair for e in d.machine.elements for pair in e.reference_damping()]  # [[damper]]s
        pairs += [(c.at, c.damping) for c in d.machine.cylinders if c.damping]
        rows += [(d.node(n), c * d.factors[d.node(n)]) for n, c in pairs]
    return table(DTYPE, rows), NO_DATA


@njit
def apply(recs, data, s):
    for r in recs:
        add_torque(s, r.node, r.damping * s.w_ref)
