"""Air engine: the cylinder's gas (mass and temperature as activations) and its force on the piston.

Core: :func:`vproto.controllers.air_engine.cylinder_derivatives` (eq. 14: nozzle flows through the
valves, wall heat, ``p dV``), with the volume and its rate from the *simulated* piston travel and
the valves' effective areas that the valve train (:mod:`vproto.sim.elements.air_engine_valve_train`,
before this kind) left in the probes.  The gas force ``(p − p_atm) A`` acts on the piston.  The six
activation derivatives (gas mass, temperature, intake mass, exhaust mass, ``p dV/dt``, ``T ω``) go to
``dact`` from ``act`` on (``mjcb_act_dyn`` returns them).

Record (one per cylinder):

===========  =======  ===========================================================
piston       int64    piston slide dof (travel from TDC, m)
crank        int64    crank hinge dof (the speed of ``T ω``)
act          int64    first of the six gas activations in ``act``/``dact``
area         float64  piston area [m²]
clearance    float64  clearance volume [m³]
p_atm        float64  atmosphere [Pa] (the gas force's reference)
k            float64  ratio of specific heats
R            float64  gas constant [J/(kg K)]
T_wall       float64  wall temperature [K]
h_wall       float64  wall heat-transfer coefficient [W/(m² K)]
bore         float64  bore [m] (the heat-transfer area)
p_supply     float64  supply pressure [Pa]
T_supply     float64  supply temperature [K]
p_exhaust    float64  exhaust pressure [Pa]
T_exhaust    float64  exhaust temperature [K]
r_lin        float64  pressure ratio above which the valve flows are linearised (1: exact law)
===========  =======  ===========================================================
"""

from __future__ import annotations

import numpy as np

from vproto.controllers._jit import njit
from vproto.controllers.air_engine import cylinder_derivatives, wall_area
from vproto.sim.elements.state import NO_DATA, table

NAME = "cylinder"
DTYPE = np.dtype([("piston", np.int64), ("crank", np.int64), ("act", np.int64)] + [(n, np.float64) for n in (
    "area", "clearance", "p_atm", "k", "R", "T_wall", "h_wall", "bore", "p_supply", "T_supply", "p_exhaust",
    "T_exhaust", "r_lin")])


def records(b):
    """The record of an :class:`~vproto.mujoco.air_engine.AirEngineBuild` (its gas activations from 0)."""
    e = b.engine
    g = e.geometry
    return table(DTYPE, [(b.dadr("piston"), b.dadr("crank"), 0, g.piston_area, g.clearance_volume, e.atmosphere,
                          e.gas.k, e.gas.R, e.gas.wall_temperature, e.gas.heat_transfer_coefficient, g.bore,
                          e.supply.pressure, e.supply.temperature, e.exhaust.pressure, e.exhaust.temperature,
                          e.settings.linear_ratio)]), NO_DATA


@njit
def apply(recs, data, s):
    o = s.out[0]
    for r in recs:
        area = r.area
        V = r.clearance + area * s.qpos[r.piston]
        dV = area * s.qvel[r.piston]
        m = s.act[r.act]
        T = s.act[r.act + 1]
        dm, dT, p, gin, gout = cylinder_derivatives(
            m, T, V, dV, o.area_in, o.area_out, (r.p_supply, r.T_supply), (r.p_exhaust, r.T_exhaust),
            (r.T_wall, r.h_wall, wall_area(V, r.bore)), (r.k, r.R), r.r_lin)
        fg = (p - r.p_atm) * area
        s.qfrc[r.piston] += fg
        d = s.dact
        d[r.act] = dm
        d[r.act + 1] = dT
        d[r.act + 2] = gin
        d[r.act + 3] = gout
        d[r.act + 4] = p * dV
        d[r.act + 5] = T * s.qvel[r.crank]
        o.pressure = p
        o.volume = V
        o.dvdt = dV
        o.flow_in = gin
        o.flow_out = gout
        o.gas_force = fg
