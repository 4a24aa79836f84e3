"""Start-up costs: a fresh ``vproto simulate`` process against bare MuJoCo, and the compressor train's start.

Prints one JSON line::

    {"warm_cache_first_run_overhead": r, "cold_compile_s": c, "overhead_ratio": o, "wall_s_per_sim_s": w, ...}

``warm_cache_first_run_overhead``: CPU time of a fresh process running
``vproto simulate i4_crank --rpm 3000 --duration 2`` with the kernel cache warm,
over the CPU time of a fresh process that imports mujoco, compiles the same
MuJoCo model (the run's own, written as MJCF: same step, integrator and
formulation) and steps it bare for the same number of steps (imports included
in both; medians of ``--process-repeats``; wall times beside; Python's bytecode cache on in both,
whatever the host's ``PYTHONDONTWRITEBYTECODE``: the first, cold process writes it).
``cold_compile_s``: the same ``vproto simulate`` process on an empty kernel
cache less the warm one (CPU), i.e. what compiling the I4's kernel costs once
per machine.  Target: overhead <= 1.5.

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
import os
import statistics
import sys
import tempfile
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
from vproto.studies.scenarios import Scenario, scenario_controllers, prepared_machine
from vproto.sim.runtime import SimConfig, simulate

from _overhead import child_process  # noqa: E402  (benchmarks/ is the script's folder)


ROOT = Path(__file__).resolve().parents[1]

BARE = """
import sys
import mujoco
import numpy as np
model = mujoco.MjModel.from_xml_path(sys.argv[1])
data = mujoco.MjData(model)
data.qvel[:] = np.load(sys.argv[2])
mujoco.mj_step(model, data, nstep=int(sys.argv[3]))
"""


def fresh_processes(repeats: int, rpm: float = 3000.0, duration: float = 2.0) -> dict:
    """A fresh ``vproto simulate`` process (cold cache once, then warm) against a bare MuJoCo process."""
    from vproto.model.files import load_machine
    from vproto.assets import example_model
    from vproto.sim.runtime import SimConfig, initial_state, default_controllers, SpeedGovernor
    from vproto.units import RPM_PER_RAD_S

    work = Path(tempfile.mkdtemp(prefix="vproto-startup-"))
    env = {**os.environ, "VPROTO_CACHE_DIR": str(work / "cache"), "PYTHONPATH": str(ROOT)}
    env.pop("NUMBA_CACHE_DIR", None)
    # Python's bytecode cache as a user's Python keeps it: a host that sets PYTHONDONTWRITEBYTECODE
    # compiles every module edited since its .pyc was written again in every process
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    cmd = [sys.executable, "-m", "vproto", "simulate", "i4_crank", "--rpm", f"{rpm:g}", "--duration", f"{duration:g}",
           "--quiet", "--json"]
    cold_cpu, cold_wall, out = child_process(cmd, env, ROOT)
    sim = json.loads(out)["simulation"]
    warm = [child_process(cmd, env, ROOT)[:2] for _ in range(repeats)]

    machine = load_machine(example_model("i4_crank"))
    build = build_spec(machine, timestep=sim["timestep"], integrator=sim["integrator"], driver=True,
                       formulation=sim["formulation"], visuals=False)
    xml = work / "i4_crank.xml"
    xml.write_text(build.spec.to_xml())
    model = build.compile()
    config = SimConfig(rpm=rpm, duration=duration)
    gov = next((c.governor for c in default_controllers(machine, config) if isinstance(c, SpeedGovernor)), None)
    angles, speeds = initial_state(machine, rpm, gov, "periodic")
    v0 = build.qvel(model, angles, speeds)
    v0[int(model.jnt_dofadr[model.joint(build.driver_joint).id])] = rpm / RPM_PER_RAD_S
    np.save(work / "qvel.npy", v0)
    bare_cmd = [sys.executable, "-c", BARE, str(xml), str(work / "qvel.npy"), str(sim["steps"])]
    bare = [child_process(bare_cmd, env, ROOT)[:2] for _ in range(repeats)]
    warm_cpu, warm_wall = statistics.median(c for c, _ in warm), statistics.median(w for _, w in warm)
    bare_cpu, bare_wall = statistics.median(c for c, _ in bare), statistics.median(w for _, w in bare)
    return {"warm_cache_first_run_overhead": round(warm_cpu / bare_cpu, 3),
            "warm_cache_first_run_overhead_wall": round(warm_wall / bare_wall, 3),
            "cold_compile_s": round(cold_cpu - warm_cpu, 2),
            "vproto_process_cpu_s": {"cold_cache": round(cold_cpu, 2), "warm_cache": round(warm_cpu, 2)},
            "vproto_process_wall_s": {"cold_cache": round(cold_wall, 2), "warm_cache": round(warm_wall, 2)},
            "bare_mujoco_process_cpu_s": round(bare_cpu, 2), "bare_mujoco_process_wall_s": round(bare_wall, 2),
            "process_steps": sim["steps"], "process_dt": sim["timestep"], "process_simulated_s": duration}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--process-repeats", type=int, default=3, help="fresh processes of each kind (medians)")
    ap.add_argument("--duration", type=float, default=1.5, help="simulated seconds of the start-up")
    args = ap.parse_args(argv)
    processes = fresh_processes(args.process_repeats)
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
    print(json.dumps({**processes, "overhead_ratio": ws / wb, "wall_s_per_sim_s": ws / args.duration,
                      "bare_wall_s_per_sim_s": wb / args.duration, "steps": steps, "dt": sc.timestep,
                      "integrator": "RK4", "simulated_s": args.duration}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
