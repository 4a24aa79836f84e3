"""Parallel efficiency of `vproto study`: a 200-case Latin hypercube of the compressor coupling.

    python benchmarks/study.py [--cases 200] [--workers 2] [--rpm 30:450:1]

Runs the same plan (coupling stiffness x relative damping of examples/compressor_startup.toml,
objectives the lumped twin's first_mode_hz, the largest synthesised crankshaft twist and the
coupling's largest order-1 and order-2 torques over the run-up speeds) serially in this process
and on N local worker processes (:func:`vproto.studies.doe.run_cases`, spawn context, process
start-up included), each into a fresh folder, and prints JSON::

    {"parallel_efficiency": t_serial / (N * t_local), "serial_s", "local_s", "workers",
     "cases", "case_mean_s", "identical": true, ...}

``identical``: every objective of every case equal between the two runs (to 1e-12, relative).
A case is one model load (the compressor's p-V tables are built) plus a modal analysis and a
frequency sweep of every excited order at 421 speeds: about 0.1 s, heavy enough that the start-up
of the worker processes (about 1.5 s each: Python, numpy, scipy, pint's registry, the first model)
and the per-case records (one small JSON file each) do not dominate. Every case runs with one BLAS
thread (:mod:`vproto.studies.study`), serial or not.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rpm", default="30:450:1", help="sweep speeds of the torque objectives [rev/min]")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    from vproto.studies.study import plan_study, run_plan

    plan = plan_study(ROOT / "examples" / "compressor_startup.toml",
                      ["coupling.coupling.stiffness=2e5:2e6:2", "coupling.coupling.relative_damping=0.3:1.2:2"],
                      design="lhs", cases=args.cases, seed=args.seed, rpm=args.rpm,
                      objectives=["first_mode_hz", "max_twist_total_deg", "max_torque_nm.coupling.1",
                                  "max_torque_nm.coupling.2"])
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        serial = run_plan(plan, Path(tmp) / "serial", executor="serial", progress=False, plots=False)
        t_serial = time.perf_counter() - t0
        t0 = time.perf_counter()
        local = run_plan(plan, Path(tmp) / "local", executor="local", workers=args.workers, progress=False,
                         plots=False)
        t_local = time.perf_counter() - t0
    identical = all(
        a["status"] == b["status"] == "ok"
        and all(abs(a["results"][k] - b["results"][k]) <= 1e-12 * max(1.0, abs(a["results"][k]))
                for k in a["results"])
        for a, b in zip(serial.cases, local.cases))
    out = {
        "parallel_efficiency": t_serial / (args.workers * t_local),
        "serial_s": t_serial, "local_s": t_local, "workers": args.workers, "cases": len(plan.cases),
        "case_mean_s": t_serial / len(plan.cases), "identical": identical,
        "usable_cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "first_mode_hz_range": [min(c["results"]["first_mode_hz"] for c in serial.cases),
                                max(c["results"]["first_mode_hz"] for c in serial.cases)],
        "python": sys.version.split()[0],
    }
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
