"""The kernel's stepping overhead: ``mj_step(model, data, nstep)`` with the compiled kernel installed against
the same call with no callback, on the same model from the same state, alternating in every repeat."""

from __future__ import annotations

import statistics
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
