"""Accuracy of the time domain on generated trains: largest order-amplitude error against the sweep.

Prints one JSON line (see ``benchmarks/README.md``)::

    python benchmarks/timedomain_accuracy.py      # from the repository root; about 30 s

The cases are those of ``tests/test_timedomain_trains.py`` (random chains with
gears of either sign at 0.95 and 0.4 of the order-2 resonance, the
motor–gear–compressor–turbine train at ratios ±3.73, three-inertia chains at
their resonance peak), all at the default step.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import test_timedomain_trains as t  # noqa: E402
from _trains import compare, geared_train, resonance_rpm  # noqa: E402


def _err(td: np.ndarray, fd: np.ndarray) -> float:
    return float(np.max(np.abs(td / fd - 1.0)))


def main() -> int:
    out: dict = {}
    for frac in (0.95, 0.4):
        out[f"random_trains_at_{frac:g}"] = max(
            _err(*compare(geared_train(seed, gears=gears, signs=signs), frac * resonance_rpm(
                geared_train(seed, gears=gears, signs=signs), 2.0)))
            for seed, gears, signs in t.CASES)
    out["motor_gear_compressor"] = max(
        _err(*compare(t._motor_gear_compressor(r), f * resonance_rpm(t._motor_gear_compressor(r), 2.0), cycles=60))
        for r in (-3.73, 3.73) for f in (0.4, 0.95))
    out["three_inertias_at_peak"] = {
        f"zeta={z:g},ratio={r}": _err(*compare(m, t._peak_rpm(m, "a")))
        for z, r in [(0.015, None), (0.01, None), (0.01, -3.0), (0.01, 8.0)] for m in [t._three_inertias(z, r)]}
    print(json.dumps({k: (float(f"{v:.2e}") if isinstance(v, float) else {a: float(f"{b:.2e}") for a, b in v.items()})
                      for k, v in out.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
