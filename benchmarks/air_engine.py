"""The air engine's start-up on the common runtime against bare MuJoCo stepping of the same model.

    python benchmarks/air_engine.py [--duration 2] [--repeats 3]

``run``: :func:`vproto.sim.air_engine.simulate` of the shipped engine from rest, the whole call (its machine
of element kinds built and compiled, the step loop with its samples every 0.2 ms and health checks, the
kernel's probes at every sample, the result).  ``bare``: the same compiled model and kernel plan
(:class:`vproto.sim.air_engine.Mechanism`), the kernel installed, one ``mj_step(model, data, n)`` call over
the same number of steps from the same state: what the engine costs with nothing of vproto's runtime
around it.  Medians of ``--repeats``, the two taking turns; CPU time (``thread_time``) beside wall time.
Prints one JSON line: ``overhead_ratio`` = run CPU / bare CPU (the runtime's cost over the bare
engine's), ``real_time_factor`` = simulated time / run wall time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    import mujoco

    import vproto
    from vproto.model.air_engine_machine import air_engine_of
    from vproto.sim import kernel as native
    from vproto.sim.air_engine import Mechanism, simulate

    engine = air_engine_of(vproto.load("air_engine"))
    simulate(engine, duration=0.05, progress=False)  # the kernel compiled or loaded from its cache
    mech = Mechanism.of(engine)
    model, plan = mech.model, mech.plan
    data = mujoco.MjData(model)
    q0, act0 = mech.qpos(engine.start.angle), mech.act(engine.start.angle)
    runs, bares = [], []
    steps = 0
    for _ in range(args.repeats):
        w0, c0 = time.perf_counter(), time.thread_time()
        r = simulate(engine, duration=args.duration, progress=False)
        runs.append((time.perf_counter() - w0, time.thread_time() - c0))
        steps = r.steps
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.act[:] = q0, act0
        mujoco.mj_forward(model, data)
        native.install(model, data, plan)
        try:
            w0, c0 = time.perf_counter(), time.thread_time()
            mujoco.mj_step(model, data, steps)
            bares.append((time.perf_counter() - w0, time.thread_time() - c0))
        finally:
            native.uninstall()
    run_wall, run_cpu = (statistics.median(x) for x in zip(*runs))
    bare_wall, bare_cpu = (statistics.median(x) for x in zip(*bares))
    print(json.dumps({"duration_s": args.duration, "steps": steps, "run_wall_s": round(run_wall, 4),
                      "run_cpu_s": round(run_cpu, 4), "bare_wall_s": round(bare_wall, 4),
                      "bare_cpu_s": round(bare_cpu, 4), "overhead_ratio": round(run_cpu / bare_cpu, 4),
                      "overhead_ratio_wall": round(run_wall / bare_wall, 4),
                      "real_time_factor": round(args.duration / run_wall, 4),
                      "bare_real_time_factor": round(args.duration / bare_wall, 4)}))


if __name__ == "__main__":
    main()
