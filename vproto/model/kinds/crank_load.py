"""``[[crank_load]]``: a load law and friction on a node with smoothed Coulomb parts (an air engine's).

``M_load = −(M0 tanh(ω/ω_s) + c1 ω + c2 ω|ω|)`` and ``M_fric = −(Mf tanh(ω/ω_s) + c_f ω)`` at the node's
absolute speed ω (``ω_s`` the smoothing speed of the Coulomb parts: a start from rest sees a finite slope),
applied by the compiled kernel (``vproto.sim.elements.air_engine_crank``, which keeps the two apart in its
probes).  The lumped twin takes the law's slope at the mean speed Ω as a damper to ground,
``c1 + c_f + 2 c2 |Ω| + (M0 + Mf) / (ω_s cosh²(Ω/ω_s))``.  The air engine's model file gives it in its
``[load]`` and ``[friction]`` tables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vproto.model.air_engine import Friction, LoadLaw
from vproto.model.element import Element
from vproto.model.fields import spec

__all__ = ["CrankLoad"]


@dataclass(frozen=True, kw_only=True)
class CrankLoad(Element):
    """The load law (``load_*``, :class:`~vproto.model.air_engine.LoadLaw`) and the friction (``friction_*``,
    :class:`~vproto.model.air_engine.Friction`) on node ``at``."""

    table = "crank_load"
    family = "air-engine"
    summary = "a load law and friction on a node, Coulomb parts smoothed (time domain; its slope in the twin)"
    speed_dependent = True

    at: str = spec("str", doc="the node loaded (an air engine's crank)")
    load_constant: float = spec("torque", 0.0, lo=0.0, doc="M0 of M_load = -(M0 tanh(w/w_s) + c1 w + c2 w|w|)")
    load_linear: float = spec("damping", 0.0, lo=0.0, doc="c1")
    load_quadratic: float = spec("quadratic_damping", 0.0, lo=0.0, doc="c2")
    friction_constant: float = spec("torque", 0.05, lo=0.0, doc="Mf of M_fric = -(Mf tanh(w/w_s) + c_f w)")
    friction_viscous: float = spec("damping", 2.0e-4, lo=0.0, doc="c_f")
    smoothing_speed: float = spec("speed", 1.0, positive=True, doc="w_s of the Coulomb parts")
    name: str = spec("str", "crank_load", required=False)

    @property
    def load(self) -> LoadLaw:
        return LoadLaw(constant=self.load_constant, linear=self.load_linear, quadratic=self.load_quadratic)

    @property
    def friction(self) -> Friction:
        return Friction(constant=self.friction_constant, viscous=self.friction_viscous,
                        smoothing_speed=self.smoothing_speed)

    def torque(self, omega: float) -> float:
        """Load and friction [N m] at crank speed ``omega`` [rad/s]."""
        ld, f = self.load, self.friction
        th = math.tanh(omega / f.smoothing_speed)
        return -(ld.constant * th + ld.linear * omega + ld.quadratic * omega * abs(omega)) \
            - (f.constant * th + f.viscous * omega)

    def slope(self, omega: float) -> float:
        """``−dM/dω`` [N m s/rad] at ``omega``: the damping the law puts on the crank about that speed."""
        ld, f = self.load, self.friction
        ws = f.smoothing_speed
        x = math.exp(-2.0 * abs(omega) / ws)
        sech2 = 4.0 * x / (1.0 + x) ** 2  # 1/cosh²(ω/ω_s), without overflow
        return ld.linear + f.viscous + 2.0 * ld.quadratic * abs(omega) + (ld.constant + f.constant) * sech2 / ws

    # the element protocol (vproto.model.element)
    def nodes(self):
        return (("at", self.at),)

    def lumped(self, twin) -> None:
        twin.damper(self.at, None, self.slope(twin.mean_speed(self.at)))

    def mean_torques(self, speed):
        return ((self.at, self.torque(speed(self.at))),)

    def mjspec(self, build) -> None:
        from vproto.model.kinds.air_cylinder import own_hinge

        own_hinge(self, build, self.at, "node")

    def controllers(self):
        return (("air_crank", {"load": self.load, "friction": self.friction, "at": f"{self.at}/hinge"}),)

    def probes(self, run) -> None:
        for what in ("load_torque", "friction_torque"):
            run.add(self.table, self.name, what, "N*m", run.kernel_probe(what))


KIND = CrankLoad
