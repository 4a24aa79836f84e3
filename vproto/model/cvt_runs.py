"""The runs of a CVT powertrain (``[cvt_runs]`` in the model file): the description only.

``vproto run`` on a model with ``[cvt_runs]`` runs (:mod:`vproto.studies.cvt`): standstill to the end of
the ratio map at the engine map's constant throttle with the nominal damping, with the low tyre and
variator damping (and the listed other shafts' damping scaled down), and low damping with the lock-up
clutch engaged by its profile; and the varied throttle map with the nominal damping.  The nominal and low-damping runs keep the lock-up clutch open.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from vproto.errors import ModelError
from vproto.model.fields import check, spec

__all__ = ["CvtRuns", "ThrottlePoint"]


@dataclass(frozen=True, kw_only=True)
class ThrottlePoint:
    """One point of a throttle map over time (piecewise linear, constant beyond the ends)."""

    time: float = spec("time", lo=0.0, doc="from the start of the run")
    throttle: float = spec("ratio", lo=0.0, hi=1.0, doc="throttle opening (0 to 1)")

    def __post_init__(self) -> None:
        check(self, "throttle point")


@dataclass(frozen=True, kw_only=True)
class CvtRuns:
    """The roles and settings of a CVT powertrain's runs (``[cvt_runs]``)."""

    tyre: str = spec("str", doc="the shaft of the tyres (its damping is lowered in the low-damping runs)")
    lockup: str = spec("str", doc="the lock-up clutch (open but in the lock-up run)")
    low_tyre_damping: float = spec("damping", lo=0.0, doc="the tyres' damping of the low-damping runs")
    low_contact_damping: float = spec("damping", lo=0.0, doc="both variator contacts' damping, low-damping runs")
    low_damping_shafts: tuple[str, ...] = spec("names", (), doc="the other shafts whose damping the low-damping "
                                               "runs scale (the paper: 'the damping in the other shafts has also "
                                               "been varied')")
    low_shaft_damping_scale: float = spec("ratio", 0.1, lo=0.0, hi=1.0,
                                          doc="factor on those shafts' damping in the low-damping runs")
    duration: Optional[float] = spec("time", None, positive=True, hi=600.0,
                                     doc="length of each run (default: the end of the ratio map)")
    timestep: float = spec("time", 1e-4, lo=1e-7, hi=1e-3, doc="RK4 step")
    throttle_map: tuple[ThrottlePoint, ...] = spec("tables", (), record=ThrottlePoint,
                                                   doc="[{time, throttle}, ...]: the varied-throttle run (none: no run)")
    window: float = spec("time", 2.0, positive=True, hi=60.0,
                         doc="roller growth: the last window of the run against the one after the clutch change")
    settle: float = spec("time", 1.0, lo=0.0, hi=60.0, doc="after the clutch change ends, before its window")

    def __post_init__(self) -> None:
        el = "[cvt_runs]"
        if isinstance(self.throttle_map, list):
            object.__setattr__(self, "throttle_map", tuple(self.throttle_map))
        check(self, el)
        ts = [p.time for p in self.throttle_map]
        if any(b <= a for a, b in zip(ts, ts[1:])):
            raise ModelError(file=None, element=el, field="throttle_map", allowed="points in strictly increasing time",
                             given=ts)
