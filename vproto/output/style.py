"""The rules every figure of vproto follows, in one place.

- **Colours**: :data:`PALETTE`, twelve colours with no black (the synthesised total) and no red (limits,
  natural frequencies); :func:`distinct_colors` gives ``n`` colours no two alike, the palette first, then
  evenly spaced hues.  No colour repeats within a figure's set of lines.
- **Units**: SI inside; an axis in engineering units (:func:`engineering`: ``kN m`` for tens of thousands
  of newton metres, ``MPa`` for millions of pascals), never matplotlib's offset or ``1e6`` notation
  (:func:`plain_numbers`).
- **Log axes** only with plain tick labels (``0.1``, ``300``, not ``10^-1``, ``3×10^2``: :func:`plain_log`).
- **Legends** outside the data, on the right of the axes (:func:`legend_outside`), notes last.
- **Labels that avoid each other**: :func:`spread` moves text positions apart along one axis.
"""

from __future__ import annotations

import colorsys
import math
from functools import lru_cache
from typing import TYPE_CHECKING, Sequence

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

__all__ = ["PALETTE", "distinct_colors", "engineering", "hz", "plain_log", "plain_numbers", "engineering_ticks",
           "legend_outside", "spread"]

PALETTE = ("tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:cyan", "tab:pink", "tab:olive",
           "#1a237e", "#00695c", "#e6ab02", "#555555")

_PREFIX = ((1e9, "G"), (1e6, "M"), (1e3, "k"), (1.0, ""))


def distinct_colors(n: int) -> list[str]:
    """``n`` colours, no two alike (:func:`_distinct`, computed once per ``n``)."""
    return list(_distinct(int(n)))


@lru_cache(maxsize=64)
def _distinct(n: int) -> tuple[str, ...]:
    """``n`` colours, no two alike: :data:`PALETTE`, then each next colour the one of a wheel of candidate
    hues and lightnesses (no near-reds, no near-greys) farthest from every colour taken so far (a greedy
    farthest-point choice in RGB, deterministic)."""
    if n <= len(PALETTE):
        return tuple(PALETTE[:n])
    from matplotlib.colors import to_hex, to_rgb

    chosen = [to_rgb(c) for c in PALETTE]
    candidates = []
    for k in range(96):
        hue = 0.06 + 0.88 * k / 95  # no pure red at either end of the wheel
        for light, sat in ((0.30, 0.8), (0.45, 0.85), (0.62, 0.75)):
            candidates.append(colorsys.hls_to_rgb(hue, light, sat))
    out = list(PALETTE)
    for _ in range(n - len(PALETTE)):
        best = max(candidates, key=lambda c: min(sum((a - b) ** 2 for a, b in zip(c, d)) for d in chosen))
        chosen.append(best)
        candidates.remove(best)
        out.append(to_hex(best))
    return tuple(out)


def hz(f: float) -> str:
    """A natural frequency to three significant digits without an exponent (6.22, 10.5, 176, 1359)."""
    return f"{f:.0f}" if f >= 100 else f"{f:.1f}" if f >= 10 else f"{f:.3g}"


def engineering(peak: float, unit: str) -> tuple[float, str]:
    """``(divisor, unit)`` to draw values up to ``peak`` [``unit``] in: ``(1e3, "kN m")`` for 4e4 N m,
    ``(1e6, "MPa")`` for 3e7 Pa; ``(1, unit)`` below ten thousand."""
    peak = abs(float(peak))
    if not math.isfinite(peak) or peak < 1e4:
        return 1.0, unit
    for scale, prefix in _PREFIX:
        if peak >= 10.0 * scale:
            return scale, prefix + unit
    return 1.0, unit


def plain_numbers(ax: "Axes", axis: str = "y") -> None:
    """No offset and no scientific multiplier on a linear axis: its ticks read as they are."""
    ax.ticklabel_format(axis=axis, style="plain", useOffset=False)


#: the magnitudes an axis shows as plain numbers (``0.75``, ``250``): below and above, an SI prefix
PLAIN_RANGE = (0.01, 1e4)


def engineering_ticks(ax: "Axes", axis: str = "y") -> None:
    """A linear axis' ticks with an SI prefix where their values are large or small (``200 k``, ``2.5 M``,
    ``5 m`` for 0.005), plain numbers where the axis' largest magnitude is in :data:`PLAIN_RANGE` (an
    efficiency of ``0.75``, not ``750 m``): no offset, no ``1e6`` multiplier."""
    from matplotlib.ticker import EngFormatter, Formatter

    class _Engineering(Formatter):
        def __init__(self) -> None:
            self.eng = EngFormatter(sep="\u2009")

        def set_axis(self, axis_) -> None:
            super().set_axis(axis_)
            self.eng.set_axis(axis_)

        def set_locs(self, locs) -> None:
            super().set_locs(locs)
            self.eng.set_locs(locs)

        def __call__(self, x, pos=None) -> str:
            lo, hi = self.axis.get_view_interval() if self.axis is not None else (x, x)
            top = max(abs(lo), abs(hi))
            if PLAIN_RANGE[0] <= top < PLAIN_RANGE[1]:
                return f"{x:.10g}" if abs(x) > 1e-12 * top else "0"
            return self.eng(x, pos)

    (ax.yaxis if axis == "y" else ax.xaxis).set_major_formatter(_Engineering())


def plain_log(ax: "Axes", axis: str = "y") -> None:
    """A log axis whose tick labels are plain numbers (``0.05``, ``30``), minor ones at 2 and 5 of each decade."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    which = ax.yaxis if axis == "y" else ax.xaxis
    which.set_major_locator(LogLocator(base=10.0, subs=(1.0,)))
    which.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    which.set_minor_locator(LogLocator(base=10.0, subs=(2.0, 5.0)))
    which.set_minor_formatter(FuncFormatter(lambda v, _pos: f"{v:g}") if _decades(ax, axis) <= 2
                              else NullFormatter())


def _decades(ax: "Axes", axis: str) -> float:
    lo, hi = ax.get_ylim() if axis == "y" else ax.get_xlim()
    return math.log10(hi / lo) if lo > 0 and hi > 0 else 0.0


def legend_outside(ax: "Axes", **kw):
    """The legend on the right of the axes, clear of the data; entries whose handle's gid starts with
    ``note`` (a line without a symbol: what a chart leaves out) go last."""
    handles, labels = ax.get_legend_handles_labels()
    order = sorted(range(len(handles)), key=lambda i: (handles[i].get_gid() or "").startswith("note "))
    kw.setdefault("fontsize", 9)
    return ax.legend([handles[i] for i in order], [labels[i] for i in order], loc="upper left",
                     bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False, **kw)


def spread(positions: Sequence[float], gap: float) -> list[float]:
    """Positions moved apart so that neighbours are at least ``gap`` apart, each as near its own as the
    others allow (labels along an axis that would overlap)."""
    order = sorted(range(len(positions)), key=lambda i: positions[i])
    placed = [float(positions[i]) for i in order]
    for _ in range(len(placed) + 1):  # push forward, then centre each cluster on its own positions
        for k in range(1, len(placed)):
            placed[k] = max(placed[k], placed[k - 1] + gap)
        shift = sum(p - float(positions[i]) for p, i in zip(placed, order)) / max(1, len(placed))
        placed = [p - shift for p in placed]
        if all(b - a >= gap - 1e-12 for a, b in zip(placed, placed[1:])):
            break
    out = [0.0] * len(positions)
    for p, i in zip(placed, order):
        out[i] = p
    return out
