"""``[[starter]]``: a starting torque on a node, ``torque`` from t = 0 while ``t < duration``, then off.

Applied by the compiled kernel (``vproto.sim.elements.air_engine_starter``) as a function of the
simulation time, so that every stage of the integrator sees the same law.  Its health check stops a run
whose node turns backwards a whole revolution (the torque cannot overcome what holds the train at its start
angle).  The air engine's model file gives it in its ``[start]`` table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vproto.errors import SimulationError
from vproto.model.element import Element
from vproto.model.fields import spec

__all__ = ["Starter"]


@dataclass(frozen=True, kw_only=True)
class Starter(Element):
    """A starting torque [N m] on node ``at`` for the first ``duration`` seconds of a run."""

    table = "starter"
    family = "air-engine"
    summary = "a starting torque on a node for the first seconds of a run (time domain)"

    at: str = spec("str", doc="the node it turns")
    torque: float = spec("torque", 3.0, lo=0.0, doc="from t = 0 while t < duration")
    duration: float = spec("time", 0.3, lo=0.0)
    name: str = spec("str", "starter", required=False)

    def nodes(self):
        return (("at", self.at),)

    def mjspec(self, build) -> None:
        from vproto.model.kinds.air_cylinder import own_hinge

        own_hinge(self, build, self.at, "node")

    def controllers(self):
        if not (self.torque > 0 and self.duration > 0):
            return ()
        return (("starter", {"at": f"{self.at}/hinge", "torque": self.torque, "until": self.duration}),)

    def state_checks(self, model):
        joint = model.joint(f"{self.at}/hinge")
        adr = int(model.jnt_qposadr[joint.id])
        ahead = [-math.inf]  # the farthest angle the checks saw

        def backwards(d, where: str) -> None:
            ahead[0] = max(ahead[0], float(d.qpos[adr]))
            if d.qpos[adr] < ahead[0] - 2 * math.pi:
                raise SimulationError(f"{where}: the crank turned backwards a whole revolution; cause: the starting "
                                      "torque cannot overcome the gas and load torque at the start angle; remedy: a "
                                      "larger [start] torque or another start angle")

        return (backwards,)

    def probes(self, run) -> None:
        run.add(self.table, self.name, "torque", "N*m", run.kernel_probe("start_torque"))


KIND = Starter
