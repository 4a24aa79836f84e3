"""Time-domain results: time-first, labelled, with units and metadata.

``SimResult.data[i, j]`` is signal ``labels[j]`` (unit ``units[j]``) at
``time[i]``.  Labels follow one pattern, ``<kind>/<element>/<quantity>``:

- ``node/<node>/angle`` [rad] (absolute), ``node/<node>/speed`` [rad/s]
- ``shaft/<shaft>/twist`` [rad], ``shaft/<shaft>/torque`` [N*m]
- ``cylinder/<cyl>/pressure`` [Pa], ``cylinder/<cyl>/piston_force`` [N],
  ``cylinder/<cyl>/piston_position`` [m]
- ``constraint/loop/residual`` [m] (largest loop-closure violation),
  ``constraint/gear/residual`` [rad] (largest violation of a gear's ``θb = ratio·θa``)
- ``driver/driver/angle|speed`` (the mean-speed reference), ``governor/<node>/torque`` [N*m]
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar, Iterable, Sequence

import numpy as np

from vproto.io import write_atomic
from vproto.errors import UnknownNameError, UsageError
from vproto.results.base import Result, json_ready

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = ["SimResult", "label"]


def label(kind: str, element: str, quantity: str) -> str:
    """The one way signal names are formed: ``kind/element/quantity``."""
    return f"{kind}/{element}/{quantity}"


@dataclass(frozen=True, eq=False)
class SimResult(Result):
    """Sampled signals of one simulation run (the result protocol: :class:`vproto.results.base.Result`)."""

    KIND: ClassVar[str] = "sim"
    PLOT: ClassVar[str] = "vproto.output.time_plots:plot_time_history"

    time: np.ndarray  # (n,) [s]
    data: np.ndarray  # (n, m), time first
    labels: tuple[str, ...]
    units: tuple[str, ...]
    meta: dict = field(default_factory=dict)
    qpos: np.ndarray | None = None  # (n, nq) MuJoCo positions at the samples, for 3-D replay
    qvel: np.ndarray | None = None  # (n, nv) MuJoCo speeds at the samples
    act: np.ndarray | None = None  # (n, na) the kernel states (MuJoCo activations) at the samples

    def __post_init__(self) -> None:
        if self.data.shape != (self.time.size, len(self.labels)) or len(self.units) != len(self.labels):
            raise UsageError(f"SimResult: data {self.data.shape} does not match time ({self.time.size}) "
                             f"and labels ({len(self.labels)}) / units ({len(self.units)})")
        self._stamp()

    def health(self) -> dict:
        """Largest constraint residuals of the run: ``loop_residual_m`` (slider-crank loops) and
        ``gear_residual_rad`` (rigid gears), for the elements the machine has."""
        return dict(self.meta.get("health", {}))

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.labels.index(name)]
        except ValueError:
            raise UnknownNameError(f"no signal {name!r}; signals are {list(self.labels)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.labels

    def unit(self, name: str) -> str:
        return self.units[self.labels.index(name)]

    def select(self, pattern: str) -> list[str]:
        """Labels matching a glob pattern, e.g. ``"node/*/speed"``."""
        from fnmatch import fnmatchcase

        return [x for x in self.labels if fnmatchcase(x, pattern)]

    def window(self, t0: float, t1: float | None = None) -> "SimResult":
        """The samples with ``t0 <= time <= t1``."""
        t1 = self.time[-1] if t1 is None else t1
        keep = (self.time >= t0 - 1e-15) & (self.time <= t1 + 1e-15)
        cut = lambda a: None if a is None else a[keep]  # noqa: E731
        return SimResult(self.time[keep], self.data[keep], self.labels, self.units, dict(self.meta),
                         cut(self.qpos), cut(self.qvel), cut(self.act))

    # ----- persistence (Result.save / Result.load: arrays time, data, qpos, qvel, act; labels, units, meta in the header)
    @classmethod
    def _load_legacy(cls, path, z) -> "SimResult":
        """A file of vproto before the result protocol (entries time, data, labels, units, meta, qpos)."""
        return cls(time=z["time"], data=z["data"], labels=tuple(str(x) for x in z["labels"]),
                   units=tuple(str(x) for x in z["units"]), meta=json.loads(str(z["meta"])),
                   qpos=z["qpos"] if "qpos" in z.files else None)

    def to_dict(self) -> dict:
        """Time-first signals as JSON: ``time``, ``signals`` {label: values}, ``units`` {label: unit}, ``meta``."""
        return {"time": self.time.tolist(), "signals": {n: self.data[:, j].tolist() for j, n in enumerate(self.labels)},
                "units": dict(zip(self.labels, self.units)), "meta": json_ready(self.meta)}

    def to_csv(self, path: str | Path | None = None, signals: Sequence[str] | None = None) -> str:
        names = list(signals or self.labels)
        cols = [self[n] for n in names]
        head = "time [s]," + ",".join(f"{n} [{self.unit(n)}]" for n in names)
        rows = "\n".join(",".join(f"{v:.10g}" for v in (t, *vals)) for t, *vals in zip(self.time, *cols))
        text = head + "\n" + rows + "\n"
        if path is not None:
            write_atomic(path, lambda p: p.write_text(text))
        return text

    # ----- labelled views (optional extra: pip install "vproto[data]")
    def to_xarray(self, orders=None) -> "xr.Dataset":
        """An ``xarray.Dataset`` on ``time``: one variable per kind and quantity, ``node_angle (time, node)``,
        ``shaft_torque (time, shaft)``, ``cylinder_pressure (time, cylinder)``..., units in ``attrs``;
        ``orders`` (the run's :class:`~vproto.results.orders.OrderResult`) adds the steady-state order
        amplitudes on ``order``, ``node``, ``shaft`` (:func:`vproto.results.labelled.sim_dataset`)."""
        from vproto.results.labelled import sim_dataset

        return sim_dataset(self, orders)

    def to_dataframe(self, long: bool = False) -> "pd.DataFrame":
        """Wide: one row per time sample (index ``time``), a column per signal label; ``long=True``: one row
        per (time, signal), columns ``time, signal, value, unit``."""
        from vproto.results.labelled import sim_dataframe

        return sim_dataframe(self, long)

    def to_netcdf(self, path, orders=None) -> Path:
        """:meth:`to_xarray` written to a netCDF file, atomically."""
        from vproto.results.labelled import write_netcdf

        return write_netcdf(self.to_xarray(orders), path)

    def plot(self, signals: Iterable[str] | None = None) -> "Figure":
        """One axis per quantity type (shared time axis): :func:`vproto.output.time_plots.plot_time_history`."""
        return Result.plot(self, signals)

