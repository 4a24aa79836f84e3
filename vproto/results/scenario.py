"""Results of a motor-driven train scenario (start, shut-down, short circuit): torque histories and peaks."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Optional

import numpy as np

from vproto.results.base import Result
from vproto.results.sim import SimResult

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["ScenarioResult"]


@dataclass(frozen=True, eq=False)
class ScenarioResult(Result):
    """One scenario run: its time-first signals (``result``, a :class:`SimResult`; also
    reachable here: ``time``, ``labels``, ``units``, ``res["shaft/coupling/torque"]``),
    the peak shaft torques against the allowables, start-up and coast-down times."""

    KIND: ClassVar[str] = "scenario"
    PLOT: ClassVar[str] = "vproto.output.time_plots:plot_scenario"

    scenario: Any  # the vproto.studies.scenarios.Scenario that was run
    machine_name: str
    result: SimResult
    peaks: dict  # shaft -> {"peak_nm", "at_s", "allowable_nm", "pass"}
    start_up_time_s: Optional[float]
    coast_down_time_s: Optional[float]  # supply cut or fault to 5 % of synchronous speed
    line_frequency: float
    natural_frequency_hz: float
    motor: str
    meta: dict = field(default_factory=dict)

    # ----- time-first signals (those of the run)
    @property
    def time(self) -> np.ndarray:
        return self.result.time

    @property
    def data(self) -> np.ndarray:
        return self.result.data

    @property
    def labels(self) -> tuple[str, ...]:
        return self.result.labels

    @property
    def units(self) -> tuple[str, ...]:
        return self.result.units

    def __getitem__(self, name: str) -> np.ndarray:
        return self.result[name]

    def __contains__(self, name: str) -> bool:
        return name in self.result

    def unit(self, name: str) -> str:
        return self.result.unit(name)

    # ----- summaries
    def summary(self) -> dict:
        return {"scenario": self.scenario.name, "kind": self.scenario.kind, "loaded": self.scenario.loaded,
                "coupling_stiffness": self.scenario.coupling_stiffness, "peaks": self.peaks,
                "start_up_time_s": self.start_up_time_s, "coast_down_time_s": self.coast_down_time_s,
                "first_mode_hz": self.natural_frequency_hz, "simulated_s": float(self.result.time[-1])}

    def to_dict(self) -> dict:
        """The scenario's block of the report (:meth:`summary`)."""
        return self.summary()

    def band_energy(self, shaft: str, t0: float = 0.0) -> dict:
        """Share of the torque's variance near line frequency and near the first natural frequency (±15 %)."""
        r = self.result
        sel = r.time >= t0
        x = r[f"shaft/{shaft}/torque"][sel]
        x = x - np.mean(x)
        fs = 1.0 / float(np.median(np.diff(r.time)))
        X = np.abs(np.fft.rfft(x * np.hanning(x.size))) ** 2
        f = np.fft.rfftfreq(x.size, 1 / fs)
        tot = X[f > 0.5].sum()

        def band(fc):
            return float(X[(f > 0.85 * fc) & (f < 1.15 * fc)].sum() / tot)

        return {"line_frequency": band(self.line_frequency), "natural_frequency": band(self.natural_frequency_hz)}

    # ----- figures
    def plot(self, kind: str = "torques", shaft: str | None = None) -> "Figure":
        """Shaft torques and motor speed against time (``kind="torques"``) or the spectrogram of ``shaft``
        (``kind="spectrogram"``): :func:`vproto.output.time_plots.plot_scenario`."""
        return Result.plot(self, kind, shaft)

    def spectrogram(self, shaft: str) -> "Figure":
        """Spectrogram of a shaft torque, with line frequency and the first natural frequency marked."""
        return self.plot("spectrogram", shaft)
