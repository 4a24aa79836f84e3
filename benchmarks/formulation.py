"""Step cost of the two MuJoCo formulations of a drive train, in the same process.

    python benchmarks/formulation.py [--repeats 5]

``relative``: every non-root node is hinged to its parent (nested bodies; the hinge coordinate
is the shaft twist).  ``absolute``: every node is hinged to the world and every shaft is a
fixed tendon between absolute angles (the joint-space inertia stays diagonal in the nodes).
Both are built by ``vproto.mujoco.build.build_spec(..., formulation=...)`` with the driver and
RK4, from the same perturbed state; the kernel is not installed (this measures MuJoCo's step).
Cases: the shipped I4 examples and shaft lines of n nodes with one rigid gear in the middle.
Prints one JSON line: per case the nodes, microseconds per step of each formulation (median of
``--repeats`` alternating runs) and ``absolute_over_relative``, and the seconds of one
linearisation of each (``linearize_relative_s``, ``linearize_absolute_s``: build without
meshes, compile, ``vproto.mujoco.linearise.linearize_build``; the eigen-solution not included).

The default formulation (``build_spec(..., formulation="auto")``) follows from these numbers:
absolute with RK4, relative with the Euler-type integrators, whose damping the tendons change
(``vproto.mujoco.build.resolve_formulation``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

try:
    import vproto  # noqa: F401
except ImportError:  # a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mujoco
import numpy as np

import vproto
from vproto.mujoco.build import build_spec
from vproto.mujoco.linearise import linearize_build


def shaft_line(n: int) -> vproto.Machine:
    """n nodes in a line, 0.1 kg m² each, 1e6 N m/rad shafts, a 2:1 gear between the middle two."""
    names = [f"n{i}" for i in range(n)]
    mid = n // 2
    shafts = [vproto.Shaft(name=f"s{i}", between=(names[i], names[i + 1]), stiffness=1e6, damping=1.0)
              for i in range(n - 1) if i != mid - 1]
    return vproto.Machine(name=f"line{n}", inertias=tuple(vproto.Inertia(name=x, inertia=0.1) for x in names),
                          shafts=tuple(shafts), gears=(vproto.Gear(between=(names[mid - 1], names[mid]), ratio=2.0),))


def step_us(machine: vproto.Machine, formulation: str, steps: int) -> float:
    build = build_spec(machine, timestep=1e-5, integrator="RK4", driver=True, formulation=formulation)
    model = build.compile()
    data = mujoco.MjData(model)
    data.qvel[:] = np.random.default_rng(0).normal(size=model.nv) * 1e-3
    mujoco.mj_step(model, data, 20)
    t0 = time.perf_counter()
    mujoco.mj_step(model, data, steps)
    return (time.perf_counter() - t0) / steps * 1e6


def linearize_s(machine: vproto.Machine, formulation: str) -> float:
    t0 = time.perf_counter()
    build = build_spec(machine, formulation=formulation, visuals=False)
    linearize_build(build, build.compile())
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    cases = [vproto.load("i4_crank"), vproto.load("i4_crank_damper")] + [shaft_line(n) for n in (6, 12, 25, 100, 400)]
    out = []
    for m in cases:
        n = len(m.node_names)
        steps = max(50, int(200000 / n ** 1.5))
        runs = {"relative": [], "absolute": []}
        for _ in range(args.repeats):
            for f in runs:  # alternate, so that load on the machine affects both alike
                runs[f].append(step_us(m, f, steps))
        rel, ab = statistics.median(runs["relative"]), statistics.median(runs["absolute"])
        lin = {f: min(linearize_s(m, f) for _ in range(2)) for f in runs}
        out.append({"case": m.name, "nodes": n, "relative_us": round(rel, 2), "absolute_us": round(ab, 2),
                    "absolute_over_relative": round(ab / rel, 3),
                    "linearize_relative_s": round(lin["relative"], 4), "linearize_absolute_s": round(lin["absolute"], 4)})
    print(json.dumps({"cases": out}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
