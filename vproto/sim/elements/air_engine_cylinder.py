"""Air engine: the cylinder's gas (mass and temperature as activations) and its force on the piston.

Core: :func:`vproto.controllers.air_engine.cylinder_derivatives` (eq. 14: nozzle flows through the
valves, wall heat, ``p dV``), with the volume and its rate from the *simulated* piston travel and
the valves' effective areas that the valve train (:mod:`vproto.sim.elements.air_engine_valve_train`,
before this kind) left in the probes.  The gas force ``(p − p_atm) A`` acts on the piston.  The six
activation derivatives (gas mass, temperature, intake mass, exhaust mass, ``p dV/dt``, ``T ω``) go to
``dact`` from ``act`` on (``mjcb_act_dyn`` returns them).

Controller: :class:`PneumaticCylinder` (the gas of an ``[[air_cylinder]]``; its activations the actuators ``gas/*`` from ``gas/mass`` on).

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

from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.errors import ModelError
from vproto.controllers.air_engine import cylinder_derivatives, wall_area
from vproto.sim.elements.state import NO_DATA, table


@dataclass(frozen=True)
class PneumaticCylinder:
    """The cylinder gas on the slide ``piston`` (travel from TDC), ``T ω`` at the hinge ``crank``, the six gas
    states from the actuator ``first_state`` on; ``atmosphere`` [Pa] the gas force's reference and
    ``linear_ratio`` the valve flows' linearisation (:class:`~vproto.model.air_engine.Settings`)."""

    geometry: object
    gas: object
    supply: object
    exhaust: object
    atmosphere: float
    linear_ratio: float
    piston: str = "piston"
    crank: str = "crank"
    first_state: str = "gas/mass"


NAME = "air_cylinder"
CONTROLLER = PneumaticCylinder
PROBES = ("pressure", "volume", "dvdt", "flow_in", "flow_out", "gas_force")
DTYPE = np.dtype([("piston", np.int64), ("crank", np.int64), ("act", np.int64)] + [(n, np.float64) for n in (
    "area", "clearance", "p_atm", "k", "R", "T_wall", "h_wall", "bore", "p_supply", "T_supply", "p_exhaust",
    "T_exhaust", "r_lin")])


def records(d):
    cylinders = d.of(PneumaticCylinder)
    if len(cylinders) > 1:  # the valves leave their flow areas in the one probe record (area_in, area_out)
        raise ModelError(file=getattr(d.machine, "source", None), element="[[air_cylinder]]", field="count",
                         allowed="one air cylinder per machine (its valves' flow areas are one record of the kernel)",
                         given=len(cylinders))
    rows = []
    for c in cylinders:
        g, gas = c.geometry, c.gas
        rows.append((d.dof(c.piston), d.dof(c.crank), int(d.model.actuator(c.first_state).actadr[0]), g.piston_area,
                     g.clearance_volume, c.atmosphere, gas.k, gas.R, gas.wall_temperature,
                     gas.heat_transfer_coefficient, g.bore, c.supply.pressure, c.supply.temperature,
                     c.exhaust.pressure, c.exhaust.temperature, c.linear_ratio))
    return table(DTYPE, rows), NO_DATA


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
