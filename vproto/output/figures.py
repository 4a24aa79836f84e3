"""The one figure factory and the one PNG writer of every plot and report.

Every figure of vproto is a :class:`matplotlib.figure.Figure` built with the
object API (no pyplot state, headless) by :func:`new_figure`, and every PNG
file is written by :func:`save_figure`: atomically, at the one resolution
:data:`DPI`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from vproto.io import write_atomic

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["DPI", "new_figure", "save_figure"]

DPI = 120  # dots per inch of every figure and every PNG file


def new_figure(figsize: tuple[float, float] = (9.0, 5.5)) -> "Figure":
    """An empty figure of ``figsize`` inches at :data:`DPI` with constrained layout."""
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, dpi=DPI, layout="constrained")


def save_figure(fig: "Figure", path: str | Path, *, clear: bool = True) -> Path:
    """Write ``fig`` to ``path`` as PNG at :data:`DPI`, atomically; ``clear``: free the figure afterwards."""
    out = write_atomic(path, lambda p: fig.savefig(p, format="png", dpi=DPI))
    if clear:
        fig.clear()
    return out
