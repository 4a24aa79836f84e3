"""Geared compressor set benchmark: the MuJoCo model with its tooth law, at resonance under pitch error.

Prints one JSON line on stdout::

    {"wall_s_per_sim_s": w, "overhead_ratio": r, "timestep": h, "integrator": "RK4", ...}

Run from the repository root::

    python benchmarks/geared.py [--duration 2.0] [--repeats 5]

(a) ``wall_s_per_sim_s``: wall time of ``simulate()`` per simulated second at the example's
    ``[gear_set]`` step (RK4, 50 µs), full gear load, pitch-error frequency at the resonance (its
    ``meta["real_time_factor"]`` inverted: the stepping loop with sampling and health checks), median
    of the repeats, one core.  Simmons (1982) needed 15 min of computer time per simulated second.
(b) ``overhead_ratio``: wall time of ``mj_step(model, data, nstep=N)`` with the compiled kernel
    installed (the tooth law, the prescribed torques, the reference damping) over the same call on the
    same compiled model from the same state with no callback (alternating in every repeat; medians).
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

from vproto.model.files import load_machine
from vproto.assets import example_model
from vproto.mujoco.build import build_spec
from vproto.sim.elements.mesh import GearMeshes
from vproto.sim.elements.reference_damping import ReferenceDamping
from vproto.sim.runtime import SimConfig, initial_state, kernel_plan, pitch_error_start, simulate
from vproto.studies import geared as study
from vproto.units import RPM_PER_RAD_S


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per repeat")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    m = load_machine(example_model("geared_compressor"))
    gs = m.gear_set
    f = study.resonance_of_twin(m, gs, 2.0 * study.motor_speed_rpm(m, gs) / 60.0)
    rpm = study.rpm_for_frequency(m, f)
    ctrl = [ReferenceDamping(), GearMeshes(), *study.load_sharing(m, gs, 1.0)]
    cfg = SimConfig(rpm=rpm, duration=args.duration, timestep=gs.timestep, integrator="RK4", start="periodic")
    simulate(m, cfg, controllers=ctrl)  # compile the kernel outside the timing
    rtf = [simulate(m, cfg, controllers=ctrl).meta["real_time_factor"] for _ in range(args.repeats)]

    build = build_spec(m, timestep=gs.timestep, integrator="RK4", driver=True)
    model = build.compile()
    data = mujoco.MjData(model)
    plan = kernel_plan(m, build, model, ctrl)
    angles, speeds = initial_state(m, rpm, None, "static", extra_mean=_steady(m, ctrl))
    da, ds = pitch_error_start(m, rpm)
    q0, v0 = build.qpos(model, angles + da), build.qvel(model, angles + da, speeds + ds)
    drv = int(model.jnt_dofadr[model.joint(build.driver_joint).id])
    q0[drv], v0[drv] = 0.0, rpm / RPM_PER_RAD_S
    steps = int(round(args.duration / gs.timestep))

    w, b = kernel_overhead(model, data, plan, q0, v0, steps, args.repeats)
    print(json.dumps({
        "wall_s_per_sim_s": 1.0 / statistics.median(rtf), "overhead_ratio": w / b,
        "kernel_step_wall_s_per_sim_s": w / args.duration, "bare_step_wall_s_per_sim_s": b / args.duration,
        "timestep": gs.timestep, "integrator": "RK4", "rpm": rpm, "pitch_error_hz": f, "nv": model.nv,
        "repeats": args.repeats, "duration": args.duration,
        "paper_wall_s_per_sim_s": 900.0,
    }))


def _steady(m, ctrl):
    import numpy as np

    out = np.zeros(len(m.node_names))
    for c in ctrl:
        if getattr(c, "steady", 0.0):
            out[m.node_names.index(c.at)] += c.steady
    return out


if __name__ == "__main__":
    main()
