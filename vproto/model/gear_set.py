"""The runs of a geared set (``[gear_set]`` in the model file): the description only.

A motor drives a compressor through an elastic ``[[mesh]]``; a second driver (a steam turbine) drives
the compressor's other end.  ``vproto run`` on a model with a ``[gear_set]`` runs Simmons' (1982)
three studies (:mod:`vproto.studies.geared`): the pitch-error excitation swept around the resonance,
the gear load shifted to the turbine at resonance (tooth separation), and the motor switch-on at
resonance (a smooth envelope, beside the dq induction-motor model of ``[motor]``).

Load sharing at a gear load fraction ``λ``: the motor gives ``λ T_FL``, the turbine ``(1 − λ)`` of
the compressor's full-load torque, the compressor absorbs its full-load torque (``T_FL`` referred
to its speed); the mesh carries ``λ T_FL / r_a``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from vproto.errors import ModelError
from vproto.model.fields import check, spec

__all__ = ["GearSet", "DEFAULT_GEAR_LOADS"]

DEFAULT_GEAR_LOADS = (1.0, 0.5, 0.3, 0.2, 0.15, 0.1, 0.08, 0.06, 0.05, 0.04, 0.03, 0.02, 0.01, 0.0)


@dataclass(frozen=True, kw_only=True)
class GearSet:
    """The roles and settings of the geared set's runs (``[gear_set]``)."""

    motor: str = spec("str", doc="node of the motor torque")
    compressor: str = spec("str", doc="node of the compressor's load torque")
    turbine: str = spec("str", doc="node of the second driver's torque (the load shifted to it)")
    coupling: str = spec("str", doc="the shaft whose oscillating torque is judged")
    full_load_torque: Optional[float] = spec("torque", None, positive=True,
                                             doc="the motor's full-load torque (default: [motor] rated power / speed)")
    speed: Optional[float] = spec("speed", None, positive=True,
                                  doc="the motor's running speed (default: [motor] rated speed)")
    sweep_span: float = spec("frequency", 4.0, positive=True, hi=100.0,
                             doc="pitch-error sweep: ± this around the twin's resonance")
    sweep_points: int = spec("int", 17, lo=3, hi=201, doc="pitch-error sweep: runs (odd: one at the resonance)")
    gear_loads: tuple[float, ...] = spec("list", DEFAULT_GEAR_LOADS, of="ratio",
                                         doc="gear load fractions of the load shift, from 1 (full) to 0")
    switch_on_peak: float = spec("ratio", 4.0, positive=True, hi=20.0,
                                 doc="peak of the switch-on torque pulsation / full-load torque")
    switch_on_duration: float = spec("time", 1.0, positive=True, hi=10.0,
                                     doc="length of the switch-on envelope")
    timestep: float = spec("time", 5e-5, lo=1e-7, hi=1e-3, doc="RK4 step of the runs")
    settle_time: float = spec("time", 8.0, positive=True, hi=120.0,
                              doc="longest run to reach a steady response")
    settle_tolerance: float = spec("ratio", 0.01, positive=True, hi=0.2,
                                   doc="steady: the amplitude changes by less than this over the last windows")

    def __post_init__(self) -> None:
        el = "[gear_set]"
        if isinstance(self.gear_loads, list):
            object.__setattr__(self, "gear_loads", tuple(self.gear_loads))
        check(self, el)
        loads = self.gear_loads
        ok = (isinstance(loads, tuple) and len(loads) >= 2
              and all(isinstance(x, (int, float)) and not isinstance(x, bool) and 0.0 <= x <= 1.0 for x in loads)
              and all(a > b for a, b in zip(loads, loads[1:])))
        if not ok:
            raise ModelError(file=None, element=el, field="gear_loads",
                             allowed="at least two fractions from 1 down to 0, decreasing", given=list(loads)
                             if isinstance(loads, tuple) else loads)
        roles = (self.motor, self.compressor, self.turbine)
        if len(set(roles)) != 3:
            raise ModelError(file=None, element=el, field="turbine",
                             allowed="motor, compressor and turbine on three different nodes", given=list(roles))
