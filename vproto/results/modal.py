"""Modal results: natural frequencies, damping ratios and shapes of a train (``vproto modes``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from vproto.results.base import Result

if TYPE_CHECKING:  # pragma: no cover
    from pathlib import Path

    import pandas as pd
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = ["Mode", "ModalResult"]


@dataclass(frozen=True)
class Mode:
    """One flexible mode."""

    frequency_hz: float  # undamped natural frequency
    damping_ratio: float  # from the damped (state-space) eigenvalue paired with this mode
    damped_frequency_hz: float  # imaginary part of that eigenvalue / 2π
    shape: dict[str, float]  # undamped shape on the nodes, largest |value| = 1

    def to_dict(self) -> dict:
        return {"frequency_hz": self.frequency_hz, "damping_ratio": self.damping_ratio,
                "damped_frequency_hz": self.damped_frequency_hz, "shape": dict(self.shape)}


@dataclass(frozen=True)
class ModalResult(Result):
    """Natural frequencies, damping ratios and shapes of a train.

    ``engine`` is the model the modes come from: ``"lumped"`` (the lumped twin)
    or ``"mujoco"`` (the linearised MuJoCo model).
    """

    KIND: ClassVar[str] = "modal"
    PLOT: ClassVar[str] = "vproto.output.plots:plot_mode_shapes"

    engine: str  # "lumped" or "mujoco"
    node_names: tuple[str, ...]
    modes: tuple[Mode, ...]
    rigid_body_modes: int
    machine_name: str = ""
    meta: dict = field(default_factory=dict, compare=False, hash=False)

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Flexible undamped natural frequencies [Hz], ascending."""
        return np.array([m.frequency_hz for m in self.modes])

    @property
    def damping_ratios(self) -> np.ndarray:
        return np.array([m.damping_ratio for m in self.modes])

    def shapes(self) -> np.ndarray:
        """(n_modes, n_nodes) array of the shapes in node order."""
        return np.array([[m.shape[n] for n in self.node_names] for m in self.modes])

    def to_dict(self) -> dict:
        """The JSON contract of ``vproto modes --json``."""
        return {
            "engine": self.engine,
            "frequencies_hz": [float(f) for f in self.frequencies_hz],
            "modes": [m.to_dict() for m in self.modes],
            "rigid_body_modes": int(self.rigid_body_modes),
            **({"real_roots": [float(r) for r in self.meta["real_roots"]]} if "real_roots" in self.meta else {}),
        }

    # ----- labelled views (optional extra: pip install "vproto[data]")
    def to_xarray(self) -> "xr.Dataset":
        """An ``xarray.Dataset`` on dimensions ``mode`` (1, 2, ..., ascending) and ``node``:
        ``frequency_hz``, ``damping_ratio``, ``damped_frequency_hz``, ``shape`` (:mod:`vproto.results.labelled`)."""
        from vproto.results.labelled import modal_dataset

        return modal_dataset(self)

    def to_dataframe(self) -> "pd.DataFrame":
        """Long form, one row per (mode, node): ``mode, node, shape, frequency_hz, damping_ratio,
        damped_frequency_hz``."""
        from vproto.results.labelled import modal_dataframe

        return modal_dataframe(self)

    def to_netcdf(self, path) -> "Path":
        """:meth:`to_xarray` written to a netCDF file, atomically."""
        from vproto.results.labelled import write_netcdf

        return write_netcdf(self.to_xarray(), path)

    def plot(self, *, n: int = 4, **kw) -> "Figure":
        """Mode shapes of the first ``n`` flexible modes along the train
        (:func:`vproto.output.plots.plot_mode_shapes`)."""
        return Result.plot(self, n=n, **kw)
