"""Air engine: the starting torque on the crank, switched off by the runtime at the end of ``[start]``.

Record (one per starter):

=======  =======  ================================================================
crank    int64    crank hinge dof
torque   float64  the torque [N m]; written in place during the run (0 once off)
=======  =======  ================================================================
"""

from __future__ import annotations

import numpy as np

from vproto.controllers._jit import njit
from vproto.sim.elements.state import NO_DATA, table

NAME = "starter"
DTYPE = np.dtype([("crank", np.int64), ("torque", np.float64)])


def records(b):
    return table(DTYPE, [(b.dadr("crank"), 0.0)]), NO_DATA


@njit
def apply(recs, data, s):
    o = s.out[0]
    o.start_torque = 0.0
    for r in recs:
        s.qfrc[r.crank] += r.torque
        o.start_torque += r.torque
