"""Top-level case functions for tests/test_doe.py: spawned workers (local pool, Dask) import them by name."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import numpy as np


def _mark(marker_dir: str | None, tag: str) -> None:
    """Leave one empty file per call, so a test can count calls made in other processes."""
    if marker_dir:
        Path(marker_dir, f"{tag}.{uuid.uuid4().hex}.call").touch()


def poly(a: float, b: int, marker_dir: str | None = None) -> dict:
    """A cheap deterministic response; numpy types in the result exercise the JSON conversion."""
    _mark(marker_dir, f"poly-{a}-{b}")
    return {"y": float(a * a + 3 * b), "vec": np.arange(b) * a, "n": np.int64(b)}


def fails_on(x: int, bad: int = 3, marker_dir: str | None = None) -> dict:
    """Raise for ``x == bad``, square otherwise."""
    _mark(marker_dir, f"fails_on-{x}")
    if x == bad:
        raise ValueError(f"case x={x} is the bad one")
    return {"y": x * x}


def files_seen(i: int, out_dir: str) -> dict:
    """How many finished records are in ``out_dir`` when case ``i`` starts (serial runs: ``i``)."""
    names = [p.name for p in Path(out_dir).iterdir() if p.suffix == ".json" and not p.name.startswith(".")]
    return {"seen": len(names), "pid": os.getpid()}


def not_a_dict(x: int) -> list:
    return [x]


def interrupt_on(x: int, stop: int, marker_dir: str | None = None) -> dict:
    """Raise KeyboardInterrupt at ``x == stop`` (an interrupted serial sweep)."""
    if x == stop:
        raise KeyboardInterrupt
    _mark(marker_dir, f"interrupt_on-{x}")
    return {"y": x}


def crash_on(x: int, bad: int) -> dict:
    """Kill the worker process at ``x == bad`` (a segfault or an out-of-memory kill)."""
    if x == bad:
        os._exit(3)
    return {"y": x}
