"""Results of the air engine's fixed studies (flywheel, spring preload, rise angle).

The valve-timing study is a ``vproto study`` (:func:`vproto.studies.air_engine.timing_plan`) and gives
a :class:`~vproto.results.param_study.ParamStudyResult` like any study."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Iterator

from vproto.errors import UnknownNameError
from vproto.results.base import Result, json_ready

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = ["StudyResult", "STUDIES"]

STUDIES = ("flywheel", "preload", "rise")  # the valve-timing study is a `vproto study`: ParamStudyResult


@dataclass(frozen=True, eq=False)
class StudyResult(Result):
    """One study: a row per case (``rows``) and what the study derives from them (``data``: the
    flywheel's power-law ``fit``).

    Read as before the protocol: ``study["rows"]``, ``study["fit"]`` (a key of ``data``),
    ``study[0]`` (a row), ``for row in study``, ``len(study)``.
    """

    KIND: ClassVar[str] = "study"
    PLOT: ClassVar[str] = "vproto.output.air_engine_plots:study_figure"

    study: str  # one of STUDIES
    rows: list
    data: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    def __getitem__(self, key: Any) -> Any:
        if isinstance(key, str):
            if key == "rows":
                return self.rows
            try:
                return self.data[key]
            except KeyError:
                raise UnknownNameError(f"the {self.study} study has no {key!r}; it has "
                                       f"{['rows', *self.data]}") from None
        return self.rows[key]

    def __iter__(self) -> Iterator[dict]:
        return iter(self.rows)

    def __len__(self) -> int:
        return len(self.rows)

    def to_dict(self) -> dict:
        """``{"study", "rows", **data}`` (non-finite numbers as ``None``)."""
        return json_ready({"study": self.study, "rows": self.rows, **self.data})

    # ----- labelled views (optional extra: pip install "vproto[data]")
    def to_dataframe(self) -> "pd.DataFrame":
        """One row per case (index ``case``), a column per key of the rows (units in ``df.attrs["units"]``)."""
        from vproto.results.labelled import study_dataframe

        return study_dataframe(self)

    def to_xarray(self) -> "xr.Dataset":
        """The rows on dimension ``case`` (columns of numbers and text; others named in
        ``attrs["columns_left_out"]``)."""
        from vproto.results.labelled import study_dataset

        return study_dataset(self)

    def plot(self) -> "Figure":
        """The study's figure (:func:`vproto.output.air_engine_plots.study_figure`)."""
        return Result.plot(self)
