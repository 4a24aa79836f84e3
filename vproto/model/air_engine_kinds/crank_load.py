"""The air engine's load and friction on the crank.

``M_load = −(M0 tanh(ω/ω_s) + c1 ω + c2 ω|ω|)`` and ``M_fric = −(Mf tanh(ω/ω_s) + c_f ω)`` at the crank's
absolute speed ω (``ω_s`` the smoothing speed of the Coulomb parts), applied by the compiled kernel
(``vproto.sim.elements.air_engine_crank``).  The lumped twin takes the law's slope at the mean speed Ω as a
damper to ground, ``c1 + c_f + 2 c2 |Ω| + (M0 + Mf) / (ω_s cosh²(Ω/ω_s))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from vproto.model.air_engine import Friction, LoadLaw
from vproto.model.element import Element
from vproto.model.fields import spec

__all__ = ["CrankLoad"]


@dataclass(frozen=True, kw_only=True)
class CrankLoad(Element):
    """The ``load`` law (:class:`~vproto.model.air_engine.LoadLaw`) and the ``friction``
    (:class:`~vproto.model.air_engine.Friction`) on crank node ``at``."""

    table = "crank_load"
    summary = "an air engine's load law and friction on the crank (kernel; its slope in the twin)"
    speed_dependent = True

    at: str = spec("str", "crank", doc="the crank node")
    name: str = spec("str", "crank_load", required=False)
    load: LoadLaw = field(default_factory=LoadLaw)
    friction: Friction = field(default_factory=Friction)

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

    def controllers(self):
        return (("air_crank", {"load": self.load, "friction": self.friction, "at": f"{self.at}/hinge"}),)

    def probes(self, run) -> None:
        for what in ("load_torque", "friction_torque"):
            run.add(self.table, self.name, what, "N*m", run.kernel_probe(what))


KIND = CrankLoad
