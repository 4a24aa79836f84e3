"""The runs of an air engine (``[air_engine_runs]`` in the model file): its start state, its run settings and
the levels of its studies, beside the machine's element kinds (:mod:`vproto.model.air_engine_machine`).

``vproto run`` on a model with ``[air_engine_runs]`` runs the start-up from ``start_angle`` and
``start_speed`` (the ``[[starter]]`` gives its torque and duration) for ``duration`` on the RK4 step
``timestep``, sampled every ``record_interval``; then the validation point, the flywheel, preload and rise
studies and the valve-timing study (``vproto doe``) at the levels below.  The flat fields are the
:class:`~vproto.model.air_engine.Settings` and :class:`~vproto.model.air_engine.Studies` of the engine's
description (:attr:`AirEngineRuns.settings`, :attr:`AirEngineRuns.studies`), checked the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from vproto.errors import ModelError
from vproto.model.air_engine import DEFAULT_TIMING_LEVELS, Settings, Start, Studies
from vproto.model.fields import check, spec

__all__ = ["AirEngineRuns", "TIMING_LEVEL_FIELDS"]

_S, _ST, _T = Start(), Settings(), Studies()
#: the runs' field of each valve-timing factor's levels (:data:`~vproto.model.air_engine.DEFAULT_TIMING_LEVELS`)
TIMING_LEVEL_FIELDS = {"supply_pressure": "timing_supply_pressures", "intake_advance": "timing_intake_advances",
                       "intake_duration": "timing_intake_durations", "exhaust_advance": "timing_exhaust_advances",
                       "exhaust_duration": "timing_exhaust_durations"}
_TIMING_DOC = "valve-timing study: levels of the {} (at least two, distinct)"


def _levels(kind: str, factor: str, what: str):
    return spec("list", DEFAULT_TIMING_LEVELS[factor], of=kind, doc=_TIMING_DOC.format(what))


@dataclass(frozen=True, kw_only=True)
class AirEngineRuns:
    """What an air engine's runs and studies take beside its machine's elements
    (:attr:`vproto.model.machine.Machine.air_engine`; the module docstring)."""

    description: str = spec("str", "", required=False, in_file=False, doc="the model file's description")
    start_angle: float = spec("angle", _S.angle, lo=-2 * math.pi, hi=2 * math.pi,
                              doc="crank angle at the start (after TDC)")
    start_speed: float = spec("speed", _S.speed, lo=-1e4, hi=1e4, doc="crank speed at the start")
    timestep: float = spec("time", _ST.timestep, positive=True, hi=1e-3, doc="RK4 step")
    duration: float = spec("time", _ST.duration, positive=True, hi=3600.0, doc="simulated time of the start-up")
    record_interval: float = spec("time", _ST.record_interval, positive=True, hi=1.0, doc=">= timestep")
    validation_pressure: float = spec("pressure", _T.validation_pressure, positive=True,
                                      doc="supply pressure of the validation run")
    validation_speed: float = spec("speed", _T.validation_speed, positive=True,
                                   doc="mean speed the validation run's load is adjusted to")
    flywheel_inertias: tuple[float, ...] = spec("list", _T.flywheel_inertias, of="inertia",
                                                doc="flywheel study: at least two, distinct")
    flywheel_duration: float = spec("time", _T.flywheel_duration, positive=True, hi=3600.0,
                                    doc="simulated time of each flywheel start-up")
    timing_supply_pressures: tuple[float, ...] = _levels("pressure", "supply_pressure", "supply pressure")
    timing_intake_advances: tuple[float, ...] = _levels("angle", "intake_advance", "intake valve's advance")
    timing_intake_durations: tuple[float, ...] = _levels("angle", "intake_duration", "intake valve's duration")
    timing_exhaust_advances: tuple[float, ...] = _levels("angle", "exhaust_advance", "exhaust valve's advance")
    timing_exhaust_durations: tuple[float, ...] = _levels("angle", "exhaust_duration", "exhaust valve's duration")
    timing_load: float = spec("damping", _T.timing_load, positive=True,
                              doc="load damping of the timing study (1 kW at ~1100 rev/min)")
    timing_duration: float = spec("time", _T.timing_duration, positive=True, hi=600.0,
                                  doc="simulated time of each valve-timing case")
    expected_power: float = spec("power", _T.expected_power, positive=True,
                                 doc="expected ideal power D*_1 of the grey relational analysis")
    weights: tuple[float, ...] = spec("list", _T.weights, of="ratio",
                                      doc="power, efficiency, mean gas temperature; three, sum 1")
    preloads: tuple[float, ...] = spec("list", _T.preloads, of="force", doc="valve-spring preloads of the preload study")
    rise_angles: tuple[float, ...] = spec("list", _T.rise_angles, of="angle",
                                          doc="rise (and return) angles of the rise study")

    def __post_init__(self) -> None:
        for f in fields(self):  # lists from the file or a user: tuples (frozen, hashable)
            if isinstance(getattr(self, f.name), list):
                object.__setattr__(self, f.name, tuple(getattr(self, f.name)))
        el = "[air_engine_runs]"
        check(self, el)
        try:  # the relations the engine's description checks, named by this table's fields
            self.settings(Settings().linear_ratio)
            self.studies  # noqa: B018 - built for its checks
        except ModelError as exc:
            field = TIMING_LEVEL_FIELDS.get(exc.field, exc.field)
            raise ModelError(file=None, element=el, field=field, allowed=exc.allowed, given=exc.given) from None

    def settings(self, linear_ratio: float) -> Settings:
        """The run settings of the engine's description (``linear_ratio``: the air cylinder's)."""
        return Settings(timestep=self.timestep, duration=self.duration, record_interval=self.record_interval,
                        linear_ratio=linear_ratio)

    @property
    def studies(self) -> Studies:
        """The study levels of the engine's description."""
        plain = {f.name for f in fields(Studies)} - {"timing_levels"}
        return Studies(**{k: getattr(self, k) for k in plain},
                       timing_levels=tuple((k, getattr(self, f)) for k, f in TIMING_LEVEL_FIELDS.items()))

    @classmethod
    def of(cls, description: str, start: Start, settings: Settings, studies: Studies) -> AirEngineRuns:
        """The runs of an engine's description (its start state, settings and study levels)."""
        plain = {f.name for f in fields(Studies)} - {"timing_levels"}
        levels = studies.levels
        return cls(description=description, start_angle=start.angle, start_speed=start.speed,
                   timestep=settings.timestep, duration=settings.duration, record_interval=settings.record_interval,
                   **{k: getattr(studies, k) for k in plain},
                   **{f: levels[k] for k, f in TIMING_LEVEL_FIELDS.items()})
