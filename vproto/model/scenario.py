"""A run of a motor-driven train (``[[scenario]]`` in the model file): the description only.

:mod:`vproto.studies.scenarios` runs it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from vproto.errors import ModelError
from vproto.model.fields import check, spec

__all__ = ["Scenario", "KINDS", "MAX_DURATION", "MAX_SCENARIO_STEPS"]

KINDS = ("start", "shutdown", "short_circuit")
MAX_DURATION = 600.0  # [s] of one scenario run (at the default step: 6e6 steps)
MAX_SCENARIO_STEPS = 2e7  # about an hour of stepping


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """One run of a motor-driven train (``[[scenario]]`` in the model file)."""

    name: str = spec("str", doc="names the run's result files")
    kind: str = spec("str", "start", choices=KINDS,
                     doc="start: DOL from rest; shutdown: supply cut; short_circuit: terminal fault")
    loaded: bool = spec("bool", True, doc="compressor loaded")
    duration: float = spec("time", 6.0, positive=True, hi=MAX_DURATION)
    event_time: float = spec("time", 0.5, lo=0.0, doc="supply cut or fault, after steady running (< duration)")
    coupling_stiffness: Optional[float] = spec("stiffness", None, positive=True,
                                               doc="override of every coupling (e.g. a stiff one)")
    timestep: float = spec("time", 1e-4, lo=1e-7, hi=1e-3)

    def __post_init__(self) -> None:
        el = f"[[scenario]] '{self.name}'"
        if not (isinstance(self.name, str) and self.name.strip()):
            raise ModelError(file=None, element=el, field="name", allowed="a non-empty name", given=self.name)
        check(self, el)
        if not self.event_time < self.duration:
            raise ModelError(file=None, element=el, field="event_time", allowed="a time within the run [s]",
                             given=self.event_time)
        if self.duration / self.timestep > MAX_SCENARIO_STEPS:
            raise ModelError(file=None, element=el, field="duration",
                             allowed=f"a run of at most {MAX_SCENARIO_STEPS:.0e} steps (duration / timestep, here "
                                     f"{self.duration / self.timestep:.3g})", given=self.duration)
