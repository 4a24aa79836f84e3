"""CVT powertrain benchmark: the nominal standstill run of the shipped example.

Prints one JSON line on stdout::

    {"wall_s_per_sim_s": w, "overhead_ratio": r, "timestep": h, "integrator": "RK4", ...}

Run from the repository root::

    python benchmarks/cvt.py [--duration 4.0] [--repeats 5]

(a) ``wall_s_per_sim_s``: wall time of ``simulate()`` per simulated second of the nominal run from
    standstill (RK4 at the ``[cvt_runs]`` step, the variator's contact states, clutches, road load, engine
    map with its firing harmonic), its ``meta["real_time_factor"]`` inverted, median of the repeats.
(b) ``overhead_ratio``: ``mj_step(model, data, nstep=N)`` with the compiled kernel installed over the
    same call with no callback, on the same compiled model from the same state (at rest, then the engine
    at 2000 rev/min), alternating in every repeat, medians.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

try:
    import vproto  # noqa: F401  (installed)
except ImportError:  # a source checkout: the repository root is the parent of benchmarks/
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mujoco

from _overhead import kernel_overhead  # noqa: E402  (benchmarks/ is the script's folder)
import numpy as np

from vproto.assets import example_model
from vproto.model.files import load_machine
from vproto.mujoco.build import build_spec
from vproto.sim.runtime import SimConfig, kernel_plan, simulate
from vproto.studies import cvt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=4.0, help="simulated seconds per repeat")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    m = load_machine(example_model("cvt_powertrain"))
    h = m.cvt_runs.timestep
    ctrl = cvt.run_controllers(m, "nominal")
    cfg = SimConfig(rpm=0.0, duration=args.duration, start="rest", timestep=h, integrator="RK4",
                    sample_rate=cvt.SAMPLE_RATE)
    simulate(m, cfg, controllers=ctrl)  # compile the kernel outside the timing
    rtf = [simulate(m, cfg, controllers=ctrl).meta["real_time_factor"] for _ in range(args.repeats)]

    build = build_spec(m, timestep=h, integrator="RK4", driver=True)
    model = build.compile()
    data = mujoco.MjData(model)
    plan = kernel_plan(m, build, model, ctrl)
    u = np.zeros(len(m.node_names))
    u[m.node_names.index(m.engine_map.at)] = 2000.0 * np.pi / 30.0
    v0 = build.qvel(model, np.zeros(len(u)), u)
    steps = int(round(args.duration / h))

    w, b = kernel_overhead(model, data, plan, build.qpos(model, np.zeros(len(u))), v0, steps, args.repeats)
    print(json.dumps({
        "wall_s_per_sim_s": 1.0 / statistics.median(rtf), "overhead_ratio": w / b,
        "kernel_step_wall_s_per_sim_s": w / args.duration, "bare_step_wall_s_per_sim_s": b / args.duration,
        "timestep": h, "integrator": "RK4", "nv": model.nv, "na": model.na, "repeats": args.repeats,
        "duration": args.duration,
    }))


if __name__ == "__main__":
    main()
