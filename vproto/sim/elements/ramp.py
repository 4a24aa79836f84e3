"""Ramp of the constant-speed driver: a run-up or run-down at constant angular acceleration.

Record (one when the run ramps, none at constant speed):

=======  =======  ==========================================================
dof      int64    the driver's hinge dof
accel    float64  angular acceleration [rad/s²] (negative: a run-down)
end      float64  end speed [rad/s], where the acceleration stops
=======  =======  ==========================================================
"""

from __future__ import annotations

import numpy as np

from vproto.controllers._jit import njit
from vproto.sim.elements.state import NO_DATA, table

NAME = "ramp"
CONTROLLER = None  # set by the run's SimConfig (rpm_end, ramp_time)
DTYPE = np.dtype([("dof", np.int64), ("accel", np.float64), ("end", np.float64)])


def records(d):
    rows = [(d.driver_dof, d.ramp_accel, d.ramp_end)] if d.ramp_accel != 0.0 else []
    return table(DTYPE, rows), NO_DATA


@njit
def apply(recs, data, s):
    for r in recs:
        w = s.qvel[r.dof]
        if r.accel > 0.0 and w < r.end:
            s.qfrc[r.dof] += r.accel
        elif r.accel < 0.0 and w > r.end:
            s.qfrc[r.dof] += r.accel
