"""Results of a geared set's studies (:mod:`vproto.studies.geared`): steady runs, the load shift, the
switch-on runs, the modes of the full model and of its classic single-shaft equivalent."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Optional

import numpy as np

from vproto.results.base import Result, json_ready

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["SteadyRun", "GearedSetResult"]


@dataclass(frozen=True)
class SteadyRun:
    """One run to a steady response of the judged coupling's torque."""

    frequency_hz: float  # pitch-error frequency
    rpm: float  # driver (motor) speed
    gear_load: float  # fraction of full load through the gear
    amplitude_nm: float  # oscillating torque amplitude (half the peak-to-peak) over the last window
    mean_nm: float  # its mean there
    settled: bool  # the last windows' amplitudes agree to the settle tolerance
    settle_time_s: float  # when the window amplitude came within the tolerance of the final one
    separation_share: float  # share of the last window's samples with the teeth apart (tooth force 0)
    separated: bool  # the teeth were apart at some sample of the last window
    simulated_s: float
    result: Any = None  # the SimResult, when kept

    def row(self) -> dict:
        return {k: getattr(self, k) for k in ("frequency_hz", "rpm", "gear_load", "amplitude_nm", "mean_nm",
                                              "settled", "settle_time_s", "separation_share", "separated",
                                              "simulated_s")}


@dataclass(frozen=True, eq=False)
class GearedSetResult(Result):
    """Everything ``vproto run`` computes for a ``[gear_set]`` model (``summary``: the ``summary.json`` block)."""

    KIND: ClassVar[str] = "geared_set"
    PLOT: ClassVar[str] = "vproto.output.geared_plots:plot_response_curve"

    machine_name: str
    summary: dict
    sweep: list  # SteadyRun per frequency, full gear load
    linear_frequency_hz: np.ndarray  # the twin's response curve (teeth in contact)
    linear_amplitude_nm: np.ndarray
    load_shift: list  # SteadyRun per gear load, at the resonance
    resonance_run: Any  # SimResult at the resonance, full load
    separation_run: Optional[Any]  # SimResult of the first separating load of the grid
    switch_on_run: Any  # SimResult: the envelope switch-on at full load
    dq_run: Optional[Any]  # SimResult: the dq motor's switch-on from rest
    modes: Any  # ModalResult of the full model (lumped twin)
    classic_modes: Any  # ModalResult of the classic single-shaft equivalent
    coupling: str
    full_load_nm: float  # the full-load torque referred to the coupling's speed (the ratios' unit)
    meta: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The summary, the sweep and the load shift as rows."""
        return json_ready({**self.summary, "sweep": [r.row() for r in self.sweep],
                           "load_shift": [r.row() for r in self.load_shift]})

    def plot(self, *args: Any, **kwargs: Any) -> "Figure":
        """The response curve (:func:`vproto.output.geared_plots.plot_response_curve`)."""
        return Result.plot(self, *args, **kwargs)
