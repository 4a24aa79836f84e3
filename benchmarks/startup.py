"""Loaded direct-on-line start of the compressor train: cost of the controllers.

Prints one JSON line::

    {"overhead_ratio": o, "wall_s_per_sim_s": w, ...}

``wall_s_per_sim_s``: wall time of the stepping loop of ``simulate()`` per
simulated second (motor dq fluxes as activations, compressor gas forces,
friction loads; RK4).  ``overhead_ratio``: that loop's wall time divided by
bare ``mj_step`` of the same compiled model (no callbacks) for the same number
of steps from a state turning at the operating speed, in the same process,
alternated, median of repeats.  Target: overhead <= 1.5.

    python benchmarks/startup.py [--repeats N] [--duration S]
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

import vproto
from vproto.mujoco.build import build_spec
from vproto.studies.scenarios import Scenario, scenario_controllers, prepared_machine
from vproto.sim.runtime import SimConfig, simulate


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--duration", type=float, default=1.5, help="simulated seconds of the start-up")
    args = ap.parse_args(argv)
    machine = vproto.load_machine(vproto.example_model("compressor_startup"))
    sc = Scenario(name="bench", kind="start", loaded=True, duration=args.duration)
    m = prepared_machine(machine, sc)
    cfg = SimConfig(rpm=0.0, duration=sc.duration, start="rest", timestep=sc.timestep)
    ctrl = scenario_controllers(m, sc, None)
    simulate(m, cfg, controllers=ctrl)  # warm-up: numba compile, caches

    build = build_spec(m, timestep=sc.timestep, integrator="RK4", driver=True)
    model = build.compile()
    data = mujoco.MjData(model)
    w = machine.motor.params.synchronous_speed
    names = m.node_names
    q0 = build.qpos(model, {n: 0.0 for n in names})
    v0 = build.qvel(model, {n: 0.0 for n in names}, {n: w for n in names})

    sim_wall, bare_wall, steps = [], [], 0
    for _ in range(args.repeats):
        r = simulate(m, cfg, controllers=ctrl)
        sim_wall.append(r.meta["wall_time_s"])
        steps = r.meta["steps"]
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:] = q0, v0
        t0 = time.perf_counter()
        mujoco.mj_step(model, data, nstep=steps)
        bare_wall.append(time.perf_counter() - t0)
    ws, wb = statistics.median(sim_wall), statistics.median(bare_wall)
    print(json.dumps({"overhead_ratio": ws / wb, "wall_s_per_sim_s": ws / args.duration,
                      "bare_wall_s_per_sim_s": wb / args.duration, "steps": steps, "dt": sc.timestep,
                      "integrator": "RK4", "simulated_s": args.duration}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
