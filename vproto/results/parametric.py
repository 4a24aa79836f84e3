"""Modes of a variable-ratio train across its ratio range (:func:`vproto.lumped.parametric.parametric_modes`).

The paper's Table 1 (Zhang & Dutta-Roy 2004): the damping ratios of the global modes at the ratios of the
range; here every sampled point, each mode tracked continuously by its shape (MAC), and the points where a
damping ratio is negative or below ``margin`` flagged unstable.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from vproto.results.base import Result

__all__ = ["ParametricModesResult"]


@dataclass(frozen=True)
class ParametricModesResult(Result):
    """Tracked modes of the lumped twin at each sampled point of a variator's range.

    Arrays (``p`` points, ``m`` tracked modes, ``n`` nodes): ``ratios`` (p,) the variator's speed ratio
    ``s = ω_out / ω_in``; ``axis`` values ``x`` (p,) (the ratio itself, or the schedule's times [s] or vehicle
    speeds [m/s]); ``frequencies_hz``, ``damping_ratios`` (p, m): mode ``j`` is the same mode at every
    point (matched by shape, not by frequency); ``shapes`` (p, m, n) on ``node_names``, largest |entry| 1 and
    its sign kept continuous; ``mac`` (p, m) the match of each mode's shape with its shape at the point
    before (1 at the first point); ``clutch_states`` (p,) of ``"name=locked,..."``.
    """

    KIND: ClassVar[str] = "parametric_modes"
    PLOT: ClassVar[str] = ""  # the figure (damping ratio over ratio) is the plotting layer's to add

    machine_name: str
    variator: str
    axis: str  # "ratio", "time" or "speed"
    x: np.ndarray
    ratios: np.ndarray
    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    shapes: np.ndarray
    mac: np.ndarray
    node_names: tuple[str, ...]
    clutch_states: tuple[str, ...]
    margin: float
    meta: dict = field(default_factory=dict, compare=False, hash=False)

    @property
    def unstable(self) -> np.ndarray:
        """(p, m) booleans: damping ratio negative or below ``margin``."""
        return np.asarray(self.damping_ratios) < self.margin

    @property
    def min_damping_ratio(self) -> float:
        """The least damping ratio of the tracked modes over the range."""
        return float(np.min(self.damping_ratios))

    @property
    def stable(self) -> bool:
        """No mode at any point below ``margin``."""
        return not bool(np.any(self.unstable))

    def least_damped(self) -> dict:
        """Where the least damping ratio is: ``{"mode", "ratio", "x", "frequency_hz", "damping_ratio"}``."""
        i, j = np.unravel_index(int(np.argmin(self.damping_ratios)), np.shape(self.damping_ratios))
        return {"mode": int(j) + 1, "ratio": float(self.ratios[i]), "x": float(self.x[i]),
                "frequency_hz": float(self.frequencies_hz[i, j]), "damping_ratio": float(self.damping_ratios[i, j])}

    def table(self, rows: int | None = None) -> str:
        """The paper's Table 1 style: speed ratio, then frequency and damping ratio [%] of each mode
        (``rows``: that many points evenly picked, both ends included; default all); ``*`` marks
        a damping ratio below the margin."""
        p = len(self.ratios)
        pick = range(p) if rows is None or rows >= p else sorted({round(k * (p - 1) / (rows - 1))
                                                                  for k in range(rows)})
        m = np.shape(self.damping_ratios)[1]
        head = f"{'ratio':>7}" + ("" if self.axis == "ratio" else f" {self.axis:>7}") + "".join(
            f" {'f' + str(j + 1) + ' [Hz]':>10} {'z' + str(j + 1) + ' [%]':>8}" for j in range(m))
        lines = [head]
        for i in pick:
            cells = "".join(f" {self.frequencies_hz[i, j]:>10.2f} {100 * self.damping_ratios[i, j]:>7.3f}"
                            f"{'*' if self.unstable[i, j] else ' '}" for j in range(m))
            lines.append(f"{self.ratios[i]:>7.3f}" + ("" if self.axis == "ratio" else f" {self.x[i]:>7.3g}") + cells)
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {
            "machine": self.machine_name, "variator": self.variator, "axis": self.axis,
            "x": [float(v) for v in self.x], "ratios": [float(v) for v in self.ratios],
            "frequencies_hz": np.asarray(self.frequencies_hz, float).tolist(),
            "damping_ratios": np.asarray(self.damping_ratios, float).tolist(),
            "clutch_states": list(self.clutch_states), "margin": float(self.margin),
            "min_damping_ratio": self.min_damping_ratio, "least_damped": self.least_damped(),
            "stable": self.stable, "unstable": np.asarray(self.unstable).tolist(),
            "node_names": list(self.node_names),
        }
