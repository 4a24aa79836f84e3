"""Figures of a parameter study (``vproto study``): main effects and a response surface.

- :func:`main_effects_figure`: one row of panels per objective, one panel per factor, the panels
  of a row on one y-scale (so the factors' effects on that objective compare at a glance): the
  mean objective at each level of the factor over the other factors' levels (for Latin-hypercube
  and random designs, over five equal-count bins of the factor), every case in grey behind, the
  overall mean dotted, the best case starred.
- :func:`response_surface_figure`: for two numeric factors, one panel per objective: filled
  contours over the two factors (a grid for a full factorial, a triangulation of scattered
  cases otherwise), the cases as dots, the best starred; the Den Hartog optimum of a tuned
  damper dashed when a factor is its ``tuning_ratio``.

Units: factors in SI (``N*m/rad`` shown ``N m/rad``) but angles in degrees, objectives in their own unit.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vproto.errors import UsageError
from vproto.output.style import engineering_ticks
from vproto.output.figures import new_figure, save_figure

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from vproto.results.param_study import ParamStudyResult

__all__ = ["study_figure", "main_effects_figure", "response_surface_figure", "grey_relational_figure",
           "write_study_plots"]

BINS = 5  # bins of a continuous factor's main effect (Latin hypercube, random)


def _unit(u: str) -> str:
    u = (u or "").replace("*", " ").replace("^2", "²").replace("^3", "³")
    return "" if u in ("", "1") else u


def _label(name: str, unit: str) -> str:
    u = _unit(unit)
    return f"{name} [{u}]" if u else name


def _shown(f: dict) -> tuple[float, str]:
    """(factor from SI, unit) a factor is drawn in: angles in degrees, everything else in its SI unit."""
    return (180.0 / np.pi, "deg") if f.get("unit") == "rad" else (1.0, f.get("unit") or "")


def _factor_label(f: dict) -> str:
    """The factor as the study names it (``tuned_damper.damper_ring.tuning_ratio``: table, element, field)."""
    return _label(f["field"], _shown(f)[1])


def study_figure(result: "ParamStudyResult", kind: str = "main_effects") -> "Figure":
    """The figure ``kind`` of a study: ``"main_effects"`` or ``"response_surface"``."""
    if kind == "main_effects":
        return main_effects_figure(result)
    if kind == "response_surface":
        return response_surface_figure(result)
    if kind == "grey_relational":
        return grey_relational_figure(result)
    raise UsageError(f"study plot kind: expected 'main_effects', 'response_surface' or 'grey_relational', got "
                     f"{kind!r}")


def _numeric(f: dict) -> bool:
    return f["kind"] not in ("str", "bool", "prefix") and all(v is not None for v in f["levels"])


def _effect(result: "ParamStudyResult", f: dict, obj: str) -> tuple[list, list, bool]:
    """(x, mean objective, is-binned) of one factor's main effect on ``obj`` over the ok cases."""
    ok = [c for c in result.ok_cases if obj in c["results"]]
    x = [c["values"][f["field"]] for c in ok]
    y = np.array([c["results"][obj] for c in ok], dtype=float)
    levels = list(dict.fromkeys(f["levels"]))
    if result.design in ("full", "taguchi") or not _numeric(f):
        xs, ms = [], []
        for lv in levels:
            sel = [i for i, v in enumerate(x) if v == lv]
            if sel:
                xs.append(lv)
                ms.append(float(np.mean(y[sel])))
        return xs, ms, False
    xv = np.asarray(x, dtype=float)
    if xv.size == 0:
        return [], [], True
    edges = np.quantile(xv, np.linspace(0, 1, BINS + 1))
    idx = np.clip(np.searchsorted(edges, xv, side="right") - 1, 0, BINS - 1)
    xs = [float(np.mean(xv[idx == b])) for b in range(BINS) if np.any(idx == b)]
    ms = [float(np.mean(y[idx == b])) for b in range(BINS) if np.any(idx == b)]
    return xs, ms, True


def main_effects_figure(result: "ParamStudyResult") -> "Figure":
    """Main effects: a row per objective, a panel per factor, one y-scale per row (see the module)."""
    factors, objs = list(result.factors), list(result.objectives)
    nf, no = len(factors), len(objs)
    fig = new_figure((max(6.4, 3.6 * nf), 0.8 + 2.8 * no))
    axs = np.atleast_2d(fig.subplots(no, nf, squeeze=False, sharey="row"))
    best = result.best
    for i, o in enumerate(objs):
        name = o["name"]
        ok = [c for c in result.ok_cases if name in c["results"]]
        y_all = np.array([c["results"][name] for c in ok], dtype=float)
        grand = float(np.mean(y_all)) if y_all.size else None
        for j, f in enumerate(factors):
            a = axs[i, j]
            num = _numeric(f)
            levels = list(dict.fromkeys(f["levels"]))
            k = _shown(f)[0]
            pos = (lambda v, k=k: v * k) if num else (lambda v: levels.index(v))
            if ok:
                a.plot([pos(c["values"][f["field"]]) for c in ok], y_all, ".", color="0.75", ms=4, zorder=1,
                       label="cases")
            xs, ms, binned = _effect(result, f, name)
            if xs:
                a.plot([pos(v) for v in xs], ms, "o-", color="C0", lw=1.6, zorder=3,
                       label="mean per bin" if binned else "mean per level")
            if grand is not None and nf > 1:  # with one factor its level means are the whole story
                a.axhline(grand, color="k", ls=":", lw=0.8, label="overall mean")
            if best is not None and name in best["results"] and result.objective_names[0] == name:
                a.plot(pos(best["values"][f["field"]]), best["results"][name], "*", color="C3", ms=13, zorder=4,
                       label="best case")
            if not num:
                a.set_xticks(range(len(levels)), [str(v) for v in levels])
            else:
                engineering_ticks(a, "x")  # 200 k, 2 M: no 1e6 multiplier
            engineering_ticks(a, "y")
            if i == no - 1:
                a.set_xlabel(_factor_label(f))
            if j == 0:
                a.set_ylabel(_label(name, o["unit"]))
            a.grid(True, alpha=0.35)
            if i == 0 and j == nf - 1:
                a.legend(fontsize=7, loc="best")
    sense = "maximised" if result.maximize else "minimised"
    shared = "; the panels of a row share the y-scale" if nf > 1 else ""
    by = (f"the largest grey relational grade of {', '.join(result.analysis['objectives'])}" if result.analysis
          else f"{result.objective_names[0]} {sense}")
    fig.suptitle(f"{result.model}: main effects, {result.design} design, {len(result.cases)} cases\n"
                 f"best case: {by}{shared}", fontsize=10)
    return fig


def _den_hartog_lines(result: "ParamStudyResult", f: dict) -> float | None:
    parts = f["field"].split(".")
    if parts[0] != "tuned_damper" or parts[-1] != "tuning_ratio":
        return None
    for td in result.reference.get("tuned_dampers", []):
        if td["damper"] == ".".join(parts[1:-1]) or len(result.reference["tuned_dampers"]) == 1:
            return float(td["den_hartog_tuning_ratio"])
    return None


def response_surface_figure(result: "ParamStudyResult") -> "Figure":
    """Contours of each objective over two numeric factors (see the module)."""
    factors = [f for f in result.factors if _numeric(f)]
    if len(result.factors) != 2 or len(factors) != 2:
        raise UsageError("a response surface needs a study of exactly two numeric factors, "
                         f"this one has {[f['field'] for f in result.factors]}")
    fx, fy = factors
    objs = list(result.objectives)
    n = len(objs)
    cols = min(n, 2)
    rows = (n + cols - 1) // cols
    fig = new_figure((5.6 * cols, 4.6 * rows))
    axs = np.atleast_2d(fig.subplots(rows, cols, squeeze=False))
    best = result.best
    for k, o in enumerate(objs):
        a = axs[k // cols, k % cols]
        name = o["name"]
        ok = [c for c in result.ok_cases if name in c["results"]]
        kx, ky = _shown(fx)[0], _shown(fy)[0]
        x = np.array([c["values"][fx["field"]] for c in ok], dtype=float) * kx
        y = np.array([c["values"][fy["field"]] for c in ok], dtype=float) * ky
        z = np.array([c["results"][name] for c in ok], dtype=float)
        xl, yl = sorted(set(x.tolist())), sorted(set(y.tolist()))
        if len(ok) >= 3 and len(xl) >= 2 and len(yl) >= 2:
            if len(xl) * len(yl) == len(ok):  # a full grid
                Z = np.full((len(yl), len(xl)), np.nan)
                for xi, yi, zi in zip(x, y, z):
                    Z[yl.index(yi), xl.index(xi)] = zi
                cs = a.contourf(xl, yl, Z, levels=12, cmap="viridis")
            else:
                cs = a.tricontourf(x, y, z, levels=12, cmap="viridis")
            fig.colorbar(cs, ax=a, label=_label(name, o["unit"]))
        a.plot(x, y, "o", color="w", mec="k", ms=4, label="cases")
        fails = result.failed_cases
        if fails:
            a.plot([kx * c["values"][fx["field"]] for c in fails], [ky * c["values"][fy["field"]] for c in fails], "x",
                   color="C3", ms=6, label="failed cases")
        if best is not None and name == result.objective_names[0]:
            a.plot(kx * best["values"][fx["field"]], ky * best["values"][fy["field"]], "*", color="C3", mec="k", ms=16,
                   label="best case", clip_on=False, zorder=5)
        xlim, ylim = a.get_xlim(), a.get_ylim()
        for f, line, lim in ((fx, a.axvline, xlim), (fy, a.axhline, ylim)):
            dh = _den_hartog_lines(result, f)
            if dh is not None:
                inside = min(lim) <= dh <= max(lim)
                where = "" if inside else (" (below the range)" if dh < min(lim) else " (above the range)")
                line(dh, color="C1", ls="--", lw=1.6, label=f"Den Hartog optimum {dh:.3f}{where}")
        a.set_xlim(xlim)
        a.set_ylim(ylim)
        a.set_xlabel(_factor_label(fx))
        a.set_ylabel(_factor_label(fy))
        a.set_title(_label(name, o["unit"]), fontsize=10)
        a.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, framealpha=0.85)
    for k in range(n, rows * cols):
        axs[k // cols, k % cols].set_visible(False)
    fig.suptitle(f"{result.model}: response surface ({result.design} design, {len(result.cases)} cases)",
                 fontsize=10)
    return fig


def grey_relational_figure(result: "ParamStudyResult", *, display: dict | None = None,
                           title: str | None = None) -> "Figure":
    """Main effects of the grey relational grade: a panel per factor, all on one y-scale (so the
    factors' effects compare at a glance), the mean grade dotted, the best-graded case's level starred.

    ``display``: ``{field: (label, unit, factor from SI)}`` to show a factor in other units (deg, MPa)."""
    a_ = result.analysis
    if a_.get("name") != "grey_relational":
        raise UsageError("grey_relational figure: the study has no grey relational analysis "
                         "(vproto study --analysis grey_relational)")
    factors = list(result.factors)
    n = len(factors)
    fig = new_figure((max(7.6, 3.0 * n), 4.2))
    axs = np.atleast_2d(fig.subplots(1, n, squeeze=False, sharey="row"))
    grades = [g for g in a_["grades"] if g is not None]
    grand = float(np.mean(grades)) if grades else None
    best = None if a_.get("best") is None else result.cases[a_["best"]]
    for j, f in enumerate(factors):
        a = axs[0, j]
        name, unit, k = (display or {}).get(f["field"], (None, _shown(f)[1], _shown(f)[0]))
        pairs = a_["main_effects"].get(f["field"], [])
        num = _numeric(f)
        levels = [lv for lv, _ in pairs]
        pos = (lambda v: v * k) if num else (lambda v: levels.index(v))
        order = sorted(range(len(pairs)), key=lambda i: pos(levels[i])) if num else range(len(pairs))
        a.plot([pos(levels[i]) for i in order], [pairs[i][1] for i in order], "o-", color="C0", lw=1.6,
               label="mean grade per level")
        if grand is not None:
            a.axhline(grand, color="0.4", ls=":", lw=1.0, label="mean grade of the cases")
        if best is not None:
            v = best["values"][f["field"]]
            m = dict((repr(lv), mean) for lv, mean in pairs).get(repr(v))
            if m is not None:
                a.plot(pos(v), m, "*", color="C3", ms=12, zorder=4, label="level of the best-graded case")
        if not num:
            a.set_xticks(range(len(levels)), [str(v) for v in levels])
        else:
            engineering_ticks(a, "x")  # 600 k, 1 M: no 1e6 multiplier over the label
        a.set_xlabel(_label(name, unit) if name else _factor_label({**f, "unit": unit}))
        if j == 0:
            a.set_ylabel("mean grey relational grade")
            a.legend(fontsize=8, loc="best")
        a.grid(True, alpha=0.35)
    fig.suptitle(title or f"{result.model}: main effects on the grey relational grade (one scale for all "
                 f"factors)\ngraded: {', '.join(a_['objectives'])}; {result.design} design, {len(result.cases)} cases",
                 fontsize=10)
    return fig


def write_study_plots(result: "ParamStudyResult", folder: str | Path) -> list[Path]:
    """``main_effects.png``, for two numeric factors ``response_surface.png``, and with a grey
    relational analysis ``grey_relational.png`` in ``folder``."""
    folder = Path(folder)
    out: list[Path] = []
    if not result.ok_cases:
        return out
    out.append(save_figure(main_effects_figure(result), folder / "main_effects.png"))
    if result.analysis.get("name") == "grey_relational" and result.analysis.get("main_effects"):
        out.append(save_figure(grey_relational_figure(result), folder / "grey_relational.png"))
    if len(result.factors) == 2 and all(_numeric(f) for f in result.factors):
        out.append(save_figure(response_surface_figure(result), folder / "response_surface.png"))
    return out
