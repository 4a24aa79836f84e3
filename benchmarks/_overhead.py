"""Shared measurements of the benchmarks: the kernel's stepping overhead (``mj_step(model, data, nstep)`` with
the compiled kernel installed against the same call with no callback, on the same model from the same state,
alternating in every repeat), and the CPU and wall time of one fresh child process."""

from __future__ import annotations

import resource
import statistics
import subprocess
import time

import mujoco


def kernel_overhead(model, data, plan, q0, v0, steps: int, repeats: int) -> tuple[float, float]:
    """(median wall with the kernel, median wall bare) [s] of ``steps`` steps from ``(q0, v0)``."""
    from vproto.sim import kernel as native

    def timed(controlled: bool) -> float:
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:] = q0, v0
        mujoco.mj_forward(model, data)
        if controlled:
            native.install(model, data, plan)
        try:
            t0 = time.perf_counter()
            mujoco.mj_step(model, data, steps)
            return time.perf_counter() - t0
        finally:
            if controlled:
                native.uninstall()

    walls, bares = [], []
    for _ in range(repeats):
        walls.append(timed(True))
        bares.append(timed(False))
    return statistics.median(walls), statistics.median(bares)


def child_process(cmd: list[str], env: dict, cwd) -> tuple[float, float, str]:
    """(CPU [s] of the child, user and system, wall [s], stdout) of one fresh process running ``cmd``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    run = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if run.returncode != 0:
        raise SystemExit(f"benchmark: {' '.join(map(str, cmd))} failed:\n{run.stderr}")
    return after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime, wall, run.stdout
