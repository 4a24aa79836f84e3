"""``[[air_cylinder]]``: a compressed-air cylinder on a crank node: the slider crank as real bodies and the
cylinder gas as six kernel states, filled and emptied through the ``[[air_valve]]``s of the machine.

**Fields.**  The cylinder's geometry (:class:`~vproto.model.air_engine.CylinderGeometry`: bore, stroke, crank
ratio, clearance volume, the reciprocating and rod masses), the gas (:class:`~vproto.model.air_engine.Gas`:
``k``, ``R``, the wall's temperature and heat transfer), the reservoirs behind the intake and exhaust valves
(absolute pressures; the exhaust's is also the crankcase's, under the piston) and the valve flows'
linearisation ratio (``examples/air_engine.toml``); :func:`vproto.model.air_engine_machine.air_engine_machine`
makes the element of an engine's description.

**MuJoCo.**  On the crank node's body (its own hinge: the node must be a root of its shaft line, as every
node is with RK4) a rod hinged at the crank pin, radius ``r`` out along the throw, and a piston on a slide
along the cylinder axis (travel from TDC, positive down); a ``connect`` equality closes the loop at the
small end.  The rod's mass ``rod_mass`` sits at ``rod_com · l`` from the big end with the radius of gyration
:data:`~vproto.model.air_engine.ROD_GYRATION` · l; the piston body is the reciprocating mass less the rod's
share.  Six user-dynamics actuators of zero gain on the crank's hinge carry the gas state (mass,
temperature, and the running integrals of intake mass, exhaust mass, ``∫p dV`` and ``∫T dθ``), which the
kernel (``vproto.sim.elements.air_engine_cylinder``, the core :func:`vproto.controllers.air_engine.cylinder_derivatives`)
integrates with the mechanism from the valves' flow areas.

**Lumped twin.**  The cycle-mean inertia of the slider crank on the crank node (the rod's big-end share
rotating, the reciprocating mass by :func:`vproto.model.slider_crank.cycle_mean_inertia`); the gas adds no
stiffness about the mean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from vproto.errors import BuildError, ModelError, SimulationError
from vproto.model.air_engine import ROD_GYRATION, CylinderGeometry, Gas, Reservoir
from vproto.model.element import Element
from vproto.model.fields import spec

__all__ = ["AirCylinder", "GAS_STATES", "own_hinge"]

#: the six activations of the gas, in order (``<name>/gas/<state>``)
GAS_STATES = ("mass", "temperature", "intake_mass", "exhaust_mass", "work", "temperature_angle")
COLORS = {"rod": (0.75, 0.55, 0.25, 1.0), "piston": (0.8, 0.8, 0.85, 1.0), "head": (0.7, 0.7, 0.7, 0.25),
          "crank": (0.55, 0.57, 0.62, 1.0)}


@dataclass(frozen=True, kw_only=True)
class AirCylinder(CylinderGeometry, Gas, Element):
    """A compressed-air cylinder on crank node ``at``: its geometry and gas (the fields of
    :class:`~vproto.model.air_engine.CylinderGeometry` and :class:`~vproto.model.air_engine.Gas`), the reservoirs
    behind its valves and the valve flows' linearisation ratio."""

    table = "air_cylinder"
    family = "air-engine"
    summary = "a compressed-air cylinder on a crank node: slider crank as bodies, its gas as kernel states"
    not_at_rest = "drives the crank with its gas, states of the compiled kernel that the linearised model has not"

    at: str = spec("str", doc="the crank node")
    supply_pressure: float = spec("pressure", 0.24e6, positive=True, doc="absolute, of the reservoir behind the "
                                  "intake valve")
    supply_temperature: float = spec("temperature", 293.15, positive=True)
    exhaust_pressure: float = spec("pressure", 101325.0, positive=True, doc="absolute, behind the exhaust valve; "
                                   "also under the piston")
    exhaust_temperature: float = spec("temperature", 293.15, positive=True)
    linear_ratio: float = spec("ratio", 0.98, lo=0.5, hi=1.0, open_lo=True,
                               doc="nozzle law linearised above this pressure ratio")
    name: str = spec("str", "cylinder", required=False)

    __post_init__ = Element.__post_init__

    def validate(self) -> None:
        self.check_rod(self.label)
        if self.supply_pressure <= self.exhaust_pressure:
            raise ModelError(file=None, element=self.label, field="supply_pressure",
                             allowed=f"a pressure above exhaust_pressure ({self.exhaust_pressure:g} Pa): the engine "
                                     "runs on the difference [Pa]", given=self.supply_pressure)

    # the parts the kernel and the studies read
    @property
    def geometry(self) -> AirCylinder:
        """Its geometry (the fields of :class:`~vproto.model.air_engine.CylinderGeometry`: itself)."""
        return self

    @property
    def gas(self) -> AirCylinder:
        """Its gas (the fields of :class:`~vproto.model.air_engine.Gas`: itself)."""
        return self

    @property
    def supply(self) -> Reservoir:
        return Reservoir(pressure=self.supply_pressure, temperature=self.supply_temperature)

    @property
    def exhaust(self) -> Reservoir:
        return Reservoir(pressure=self.exhaust_pressure, temperature=self.exhaust_temperature)

    @property
    def atmosphere(self) -> float:
        """Under the piston [Pa]: the exhaust's pressure."""
        return self.exhaust_pressure

    # names in the MuJoCo model
    @property
    def piston_joint(self) -> str:
        return f"{self.name}/piston"

    @property
    def rod_joint(self) -> str:
        return f"{self.name}/rod"

    @property
    def loop(self) -> str:
        """The ``connect`` equality closing the slider crank."""
        return f"{self.name}/slider_crank"

    def state(self, which: str) -> str:
        """The actuator carrying gas state ``which`` (:data:`GAS_STATES`)."""
        return f"{self.name}/gas/{which}"

    # the physics
    def rod_and_piston(self, theta: float) -> tuple[float, float, float, float]:
        """Rod angle relative to the crank arm [rad], piston travel from TDC [m], and their rates per unit
        crank speed, at crank angle ``theta`` (exact slider crank)."""
        r, l = self.crank_radius, self.rod_length
        s, c = math.sin(theta), math.cos(theta)
        root = math.sqrt(l * l - (r * s) ** 2)
        rod = -math.asin(r * s / l) - theta
        piston = (r + l) - (r * c + root)
        return rod, piston, -r * c / root - 1.0, r * s + r * r * s * c / root

    def initial_gas(self, theta: float) -> dict[str, float]:
        """Ambient gas in the cylinder's volume at crank angle ``theta``, the integrals at 0."""
        V = self.clearance_volume + self.piston_area * self.rod_and_piston(theta)[1]
        return {self.state("mass"): self.atmosphere * V / (self.R * self.wall_temperature),
                self.state("temperature"): self.wall_temperature,
                **{self.state(k): 0.0 for k in GAS_STATES[2:]}}

    def filling_rates(self, valves) -> dict[str, float]:
        """The gas's fastest rate [1/s] through each of ``valves`` (:class:`AirValve`), filling or emptying near
        equal pressures at the valve's full lift: ``k R T / V_c · dG/dp``, the nozzle law's linearised slope."""
        from vproto.controllers.air_engine import nozzle_mass_flow, valve_area

        r = self.linear_ratio
        p_hi = max(self.supply_pressure, self.exhaust_pressure)
        out = {}
        for v in valves:
            T_reservoir = self.supply_temperature if v.side == "intake" else self.exhaust_temperature
            A = v.discharge_coefficient * valve_area(v.max_valve_lift, v.diameter, v.seat_angle, v.port_area)
            T = max(T_reservoir, self.wall_temperature)
            slope = nozzle_mass_flow(A, p_hi, T, r * p_hi, self.k, self.R) / ((1.0 - r) * p_hi)  # dG/dp at Δp = 0
            out[f"{v.side} gas flow"] = self.k * self.R * T / self.clearance_volume * slope
        return out

    # the element protocol (vproto.model.element)
    def nodes(self):
        return (("at", self.at),)

    def inertias(self):
        from vproto.model.slider_crank import cycle_mean_inertia

        g = self.geometry
        r = g.crank_radius
        return ((self.at, g.rod_mass * (1.0 - g.rod_com) * r * r
                 + cycle_mean_inertia(g.reciprocating_mass, r, g.rod_length)),)

    def controllers(self):
        return (("air_cylinder", {"geometry": self.geometry, "gas": self.gas, "supply": self.supply,
                                  "exhaust": self.exhaust, "atmosphere": self.atmosphere,
                                  "linear_ratio": self.linear_ratio, "piston": self.piston_joint,
                                  "crank": f"{self.at}/hinge", "first_state": self.state("mass")}),)

    def mjspec(self, build) -> None:
        mj = build.mj
        own_hinge(self, build, self.at, "crank node")
        g = self.geometry
        r, l, B = g.crank_radius, g.rod_length, g.bore
        crank = build.body(self.at)
        dx = 0.5 * build.size(self.at).thickness + 0.5 * B + 0.01  # the cylinder in front of the node's disc
        rod = crank.add_body(name=f"{self.name}/rod", pos=[dx, 0.0, r], info=f"{self.label}: connecting rod, "
                             f"length {l:.5g} m, {g.rod_mass:g} kg at {g.rod_com:g} l from the big end")
        k = ROD_GYRATION * l
        _inertial(rod, g.rod_mass, [g.rod_mass * k * k, g.rod_mass * k * k, 1e-6], (0.0, 0.0, g.rod_com * l))
        rod.add_joint(name=self.rod_joint, type=mj.mjtJoint.mjJNT_HINGE, axis=[1.0, 0.0, 0.0],
                      info=f"{self.label}: rod angle relative to the crank arm [rad]")
        rod.add_site(name=f"{self.name}/small_end", pos=[0.0, 0.0, l])
        top = [float(x) for x in crank.pos]
        piston = build.spec.worldbody.add_body(name=f"{self.name}/piston", pos=[top[0] + dx, top[1], top[2] + r + l],
                                               info=f"{self.label}: piston, {g.piston_mass:.4g} kg")
        _inertial(piston, g.piston_mass, [g.piston_mass * B * B / 16] * 3)
        piston.add_joint(name=self.piston_joint, type=mj.mjtJoint.mjJNT_SLIDE, axis=[0.0, 0.0, -1.0],
                         info=f"{self.label}: piston travel from TDC [m]")
        piston.add_site(name=f"{self.name}/pin", pos=[0.0, 0.0, 0.0])
        build.spec.add_equality(name=self.loop, type=mj.mjtEq.mjEQ_CONNECT, objtype=mj.mjtObj.mjOBJ_SITE,
                                name1=f"{self.name}/small_end", name2=f"{self.name}/pin",
                                solref=list(build.solref), solimp=list(build.solimp),
                                info=f"{self.label}: slider-crank loop closure")
        for which in GAS_STATES:
            act = build.spec.add_actuator(name=self.state(which), target=f"{self.at}/hinge",
                                          trntype=mj.mjtTrn.mjTRN_JOINT, dyntype=mj.mjtDyn.mjDYN_USER,
                                          info=f"{self.label}: gas state {which} (the kernel's activation)")
            act.gainprm[0] = 0.0
            act.actdim = 1
        if build.visual is not None:
            G = mj.mjtGeom
            _visual(rod, f"{self.name}/shank", G.mjGEOM_CAPSULE, (0.005, 0.5 * l), COLORS["rod"], pos=(0, 0, 0.5 * l))
            _visual(piston, f"{self.name}/piston_body", G.mjGEOM_CYLINDER, (0.49 * B, 0.018), COLORS["piston"],
                    pos=(0, 0, 0.006))
            _visual(build.spec.worldbody, f"{self.name}/liner", G.mjGEOM_CYLINDER,
                    (0.5 * B + 0.004, 0.5 * (g.stroke + 0.04)), COLORS["head"],
                    pos=(top[0] + dx, top[1], top[2] + r + l + 0.026 - 0.5 * (g.stroke + 0.04)))
            along_x = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)  # a cylinder geom's axis on x
            _visual(crank, f"{self.name}/journal", G.mjGEOM_CYLINDER, (0.010, 0.5 * dx), COLORS["crank"],
                    pos=(0.5 * dx, 0, 0), quat=along_x)
            _visual(crank, f"{self.name}/web", G.mjGEOM_BOX, (0.006, 0.014, 0.5 * r + 0.012), COLORS["crank"],
                    pos=(dx - 0.012, 0, 0.5 * r - 0.004))
            _visual(crank, f"{self.name}/pin", G.mjGEOM_CYLINDER, (0.008, 0.012), COLORS["crank"], pos=(dx, 0, r),
                    quat=along_x)

    def qpos(self, values):
        if self.at not in values:
            return {}
        rod, piston, _, _ = self.rod_and_piston(values[self.at])
        return {self.rod_joint: rod, self.piston_joint: piston}

    def qvel(self, values, speeds):
        if self.at not in values or self.at not in speeds:
            return {}
        _, _, drod, dpiston = self.rod_and_piston(values[self.at])
        w = speeds[self.at]
        return {self.rod_joint: drod * w, self.piston_joint: dpiston * w}

    def activations(self, values, speeds):
        return self.initial_gas(values.get(self.at, 0.0))

    def loops(self):
        return (self.loop,)

    def state_checks(self, model):
        mass = int(model.actuator(self.state("mass")).actadr[0])

        def gas(d, where: str) -> None:
            m, T = d.act[mass], d.act[mass + 1]
            if m <= 0.0 or not 20.0 < T < 3000.0:
                raise SimulationError(
                    f"{where}: non-physical cylinder gas (m = {m:.3g} kg, T = {T:.4g} K); cause: the gas filling or "
                    "emptying is faster than the step resolves; remedy: a smaller [air_engine_runs] timestep or "
                    "the air cylinder's linear_ratio further from 1")

        return (gas,)

    def probes(self, run) -> None:
        add = lambda what, unit, values: run.add(self.table, self.name, what, unit, values)  # noqa: E731
        add("piston_position", "m", run.joint(self.piston_joint))
        for what, unit in (("pressure", "Pa"), ("volume", "m^3"), ("dvdt", "m^3/s"), ("flow_in", "kg/s"),
                           ("flow_out", "kg/s"), ("gas_force", "N")):
            add(what, unit, run.kernel_probe(what))
        for which, unit in zip(GAS_STATES, ("kg", "K", "kg", "kg", "J", "K*rad")):
            add(which, unit, run.activation(self.state(which)))


def own_hinge(element: Element, build: Any, node: str, what: str) -> None:
    """Refuse a node that does not turn on its own hinge: the air engine's kernel kinds read a node's angle and
    speed on its hinge and put their torques there, which only a root of its shaft line's hinge is."""
    if len(build.absolute(node)) != 1:
        raise BuildError(f"{element.label}: its {what} {node!r} must turn on a hinge of its own (the kernel reads "
                         "its angle and speed there and applies its torque there), but it hangs on a shaft's twist "
                         "hinge in the relative formulation; remedy: the absolute formulation (integrator RK4, or "
                         "--formulation absolute), where every node turns on its own hinge")


def _inertial(body: Any, mass: float, inertia, ipos=(0.0, 0.0, 0.0)) -> None:
    body.explicitinertial = True
    body.mass = float(mass)
    body.ipos = list(ipos)
    body.iquat = [1.0, 0.0, 0.0, 0.0]
    body.inertia = [float(x) for x in inertia]


def _visual(body: Any, name: str, kind: Any, size, rgba, pos=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0),
            **kw) -> None:
    """A massless, contact-free geom of the visual group."""
    body.add_geom(name=name, type=kind, size=list(size) + [0.0] * (3 - len(size)), pos=list(pos), quat=list(quat),
                  rgba=list(rgba), contype=0, conaffinity=0, group=1, mass=0.0, **kw)


KIND = AirCylinder
