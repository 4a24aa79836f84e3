"""Named analysis steps of a study (``vproto study --analysis NAME``), run on its finished cases.

**grey_relational**: the grey relational analysis of :func:`vproto.studies.doe.grey_relational`
over the study's objectives (the responses), then the Taguchi main effects of the grade
(:func:`vproto.studies.doe.main_effects`): the grade of every ok case, the ranking, the best
case, each factor's mean grade per level with its range and rank, and the best level of each
factor. Options:

- ``objectives``: the objectives graded (default every objective of the study; the others are
  reported, not graded);
- ``weights``: one per graded objective (default equal); scaled to sum 1, or used as given with
  ``projection``;
- ``reference``: the expected value ``D*`` of each objective, or ``None`` for the best value over
  the cases (largest with the study's ``maximize``, else smallest). With a reference the
  deviations are ``|1 - D / D*|`` (the variant of Xu et al. 2014); without one, Deng's
  normalisation to [0, 1] in the study's sense;
- ``projection``: the grade as the projection on the weight vector ``Σ ξ w² / |w|`` (Xu et al.);
- ``zeta``: the distinguishing coefficient (0.5).

Failed cases take no part: their grade is ``None``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from vproto.errors import OptionError

__all__ = ["ANALYSES", "GreyRelational", "analysis_from_dict"]

ANALYSES = ("grey_relational",)


@dataclass(frozen=True)
class GreyRelational:
    """The grey relational ranking of a study's cases by its objectives (see the module)."""

    weights: tuple[float, ...] | None = None
    objectives: tuple[str, ...] | None = None
    reference: tuple[float | None, ...] | None = None
    projection: bool = False
    zeta: float = 0.5

    name = "grey_relational"

    def check(self, objectives: Sequence[str]) -> None:
        """Refuse options that do not fit the study's objectives, before any case runs."""
        if self.objectives is not None:
            unknown = [o for o in self.objectives if o not in objectives]
            if unknown or not self.objectives or len(set(self.objectives)) != len(self.objectives):
                raise OptionError("--grade", f"objectives of the study, each once ({', '.join(objectives)})",
                                  list(self.objectives))
            objectives = list(self.objectives)
        n = len(objectives)
        if self.weights is not None:
            w = list(self.weights)
            if len(w) != n or not all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0 for x in w) \
                    or sum(w) <= 0:
                raise OptionError("--weights", f"{n} non-negative weights, not all zero, one per objective "
                                  f"({', '.join(objectives)})", w)
        if self.reference is not None:
            r = list(self.reference)
            if len(r) != n or not all(x is None or (math.isfinite(x) and x != 0) for x in r):
                raise OptionError("--reference", f"{n} expected values (nonzero numbers, or 'best' for the best "
                                  f"case's), one per objective ({', '.join(objectives)})",
                                  ["best" if x is None else x for x in r])
        if not 0 < self.zeta <= 1:
            raise OptionError("--zeta", "a distinguishing coefficient 0 < zeta <= 1", self.zeta)

    def to_dict(self) -> dict:
        return {"name": self.name, "objectives": None if self.objectives is None else list(self.objectives),
                "weights": None if self.weights is None else list(self.weights),
                "reference": None if self.reference is None else list(self.reference),
                "projection": self.projection, "zeta": self.zeta}

    def run(self, factors: Sequence[str], cases: Sequence[dict], objectives: Sequence[str],
            maximize: bool, *, effects: bool = True) -> dict:
        """The analysis of the ok cases (``cases`` as in :class:`~vproto.results.param_study.ParamStudyResult`);
        ``effects``: the main effects of the grade too (a design of levels: full or Taguchi; a Latin
        hypercube's cases each have levels of their own, so it gets the grades and the ranking only)."""
        from vproto.studies.doe import grey_relational, main_effects

        objectives = list(self.objectives or objectives)
        ok = [i for i, c in enumerate(cases) if c["status"] == "ok" and all(o in c["results"] for o in objectives)]
        out = self.to_dict() | {"objectives": objectives, "cases": len(ok), "grades": [None] * len(cases), "ranking": [], "best": None,
                                "main_effects": {}, "delta": {}, "rank": {}, "best_levels": {}}
        if not ok:
            return out
        D = np.array([[cases[i]["results"][o] for o in objectives] for i in ok], dtype=float)
        best = D.max(axis=0) if maximize else D.min(axis=0)
        reference = None if self.reference is None else \
            [float(b) if r is None else float(r) for r, b in zip(self.reference, best)]
        gra = grey_relational(D, larger_is_better=[maximize] * len(objectives), weights=self.weights,
                              zeta=self.zeta, reference=reference, projection=self.projection)
        grades: list[Any] = [None] * len(cases)
        for i, g in zip(ok, gra.grades):
            grades[i] = float(g)
        out.update({"reference_used": reference, "grades": grades, "ranking": [ok[int(k)] for k in gra.ranking],
                    "best": ok[int(gra.ranking[0])]})
        if effects:
            rows = [{f: cases[i]["values"][f] for f in factors} for i in ok]
            eff = main_effects(rows, gra.grades)
            out.update({
                "main_effects": {f: [[level, mean] for level, mean in m.items()] for f, m in eff.means.items()},
                "delta": dict(eff.delta), "rank": dict(eff.rank), "best_levels": dict(eff.best)})
        return out


def analysis_from_dict(d: dict | None) -> GreyRelational | None:
    """The analysis step of a study's record (:meth:`GreyRelational.to_dict`)."""
    if not d:
        return None
    ref = d.get("reference")
    names = d.get("objectives")
    return GreyRelational(weights=None if d.get("weights") is None else tuple(d["weights"]),
                          objectives=None if names is None else tuple(names),
                          reference=None if ref is None else tuple(ref), projection=bool(d.get("projection")),
                          zeta=float(d.get("zeta", 0.5)))
