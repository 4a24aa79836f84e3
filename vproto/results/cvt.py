"""Results of a CVT powertrain's runs (:mod:`vproto.studies.cvt`): the runs, the roller growth, the damping of
the global modes along each run and the summary."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

from vproto.results.base import Result, json_ready

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["CvtResult"]


@dataclass(frozen=True, eq=False)
class CvtResult(Result):
    """Everything ``vproto run`` computes for a ``[cvt_runs]`` model (``summary``: the ``summary.json`` block)."""

    KIND: ClassVar[str] = "cvt"
    PLOT: ClassVar[str] = "vproto.output.cvt_plots:plot_run"

    machine_name: str
    summary: dict
    runs: dict  # case -> SimResult (and "throttle_map", "paper_form" when run)
    growth: dict  # case -> roller_growth dict
    damping: dict  # case -> damping_along_run dict
    engine_torque: dict  # case -> the engine's torque over the run [N m] (numpy array)
    forced: dict = field(default_factory=dict)  # case -> forced_response_study dict (measured and predicted)
    stability: dict = field(default_factory=dict)  # case -> stability_map dict (damping scale -> min ratios)
    meta: dict = field(default_factory=dict)

    def decimated(self, every: int = 10) -> "CvtResult":
        """A copy with every ``every``-th sample of each run and no ``qpos`` (the archive of a report: the
        full runs of 19 s at 2 kHz are tens of MB)."""
        from dataclasses import replace

        from vproto.results.sim import SimResult

        runs = {k: SimResult(r.time[::every], r.data[::every], r.labels, r.units,
                             {**r.meta, "decimated_by": every}, None) for k, r in self.runs.items()}
        torque = {k: v[::every] for k, v in self.engine_torque.items()}
        return replace(self, runs=runs, engine_torque=torque, meta={**self.meta, "decimated_by": every})

    def to_dict(self) -> dict:
        return json_ready({**self.summary, "growth": self.growth,
                           "forced_response": {k: {kk: vv for kk, vv in v.items() if kk != "modes_hz"}
                                               for k, v in self.forced.items()},
                           "damping": {k: {kk: vv for kk, vv in v.items() if kk != "frequencies_hz"}
                                       for k, v in self.damping.items()},
                           **({"stability": self.stability} if self.stability else {})})

    def plot(self, *args: Any, **kwargs: Any) -> "Figure":
        """The nominal run's torques, speeds and ratio (:func:`vproto.output.cvt_plots.plot_run`)."""
        return Result.plot(self, *args, **kwargs)
