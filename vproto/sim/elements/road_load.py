"""The vehicle's road load (``[vehicle]``): rolling resistance and aerodynamic drag at its node.

Core: :func:`vproto.controllers.road_load.road_load_torque`, at the speed ``v = ω_vehicle · r_w``.

Record (one per run with a :class:`RoadLoad`):

========  =======  ==========================================================
node      int64    the vehicle node
rw        float64  wheel radius [m]
mass      float64  [kg]
f0, fs    float64  rolling coefficients
rho, cd,  float64  air density [kg/m³], drag coefficient, frontal area [m²]
area
========  =======  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.controllers.road_load import road_load_torque
from vproto.sim.elements.state import NO_DATA, add_torque, node_speed, table

NAME = "road_load"
DTYPE = np.dtype([("node", np.int64), ("rw", np.float64), ("mass", np.float64), ("f0", np.float64),
                  ("fs", np.float64), ("rho", np.float64), ("cd", np.float64), ("area", np.float64)])


@dataclass(frozen=True)
class RoadLoad:
    """The ``[vehicle]``'s road load, computed each evaluation from its speed."""


CONTROLLER = RoadLoad


def records(d):
    v = d.machine.vehicle
    rows = [(d.node(v.name), v.wheel_radius, v.mass, v.f0, v.fs, v.air_density, v.drag_coefficient, v.frontal_area)
            for _ in d.of(RoadLoad)] if v is not None else []
    return table(DTYPE, rows), NO_DATA


@njit
def apply(recs, data, s):
    for r in recs:
        v = node_speed(s, r.node) * r.rw
        add_torque(s, r.node, road_load_torque(v, r.rw, r.mass, r.f0, r.fs, r.rho, r.cd, r.area))
