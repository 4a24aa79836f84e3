"""Parallel efficiency of the air-engine DOE runner and wall time per simulated engine cycle.

Runs the same cases of the valve-timing study (first rows of the orthogonal array of
``examples/air_engine.toml``, shortened runs) with 1 and with 2 local worker processes through
:func:`vproto.studies.doe.run_cases` (fresh output folders, no resume), and prints JSON::

    {"parallel_efficiency": T1 / (2 T2), "wall_s_per_cycle": ..., ...}

Both timings include starting the worker processes and compiling the kernel in each of them, as
a user pays them.  ``wall_s_per_cycle`` is the case's own simulation wall time divided by its
completed cycles (the mean over the cases of the 1-worker run).

    python benchmarks/doe.py [--cases 8] [--duration 1.5]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path


def main() -> None:
    from vproto.model.load import load_air_engine
    from vproto.studies.air_engine import run_study, timing_cases
    from vproto.assets import example_model

    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--duration", type=float, default=1.5, help="simulated seconds per case")
    args = ap.parse_args()
    engine = load_air_engine(example_model("air_engine"))
    cases = timing_cases(engine)[: args.cases]
    for c in cases:
        c["duration"] = args.duration
        c["until_steady"] = False
    walls = {}
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            t0 = time.perf_counter()
            results[workers] = run_study(cases, Path(tmp) / f"w{workers}", executor="local", workers=workers,
                                         progress=False)
            walls[workers] = time.perf_counter() - t0
    per_cycle = [r["wall_s"] / max(1, r["cycles"]) for r in results[1]]
    sim_s = sum(r["simulated_s"] for r in results[1])
    print(json.dumps({
        "parallel_efficiency": walls[1] / (2 * walls[2]),
        "wall_s_per_cycle": sum(per_cycle) / len(per_cycle),
        "cases": len(cases), "simulated_s_per_case": args.duration,
        "wall_1_worker_s": walls[1], "wall_2_workers_s": walls[2],
        "real_time_factor_per_worker": sim_s / sum(r["wall_s"] for r in results[1]),
    }))


if __name__ == "__main__":
    main()
