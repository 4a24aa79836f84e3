"""Time-domain benchmark: the I4 with all its controllers at the default accuracy setting.

Prints one JSON line on stdout (see ``benchmarks/README.md``)::

    {"real_time_factor": r, "overhead_ratio": o, "dt": h, "integrator": "RK4",
     "first_mode_rel_error": e, ...}

Run from the repository root::

    python benchmarks/timedomain.py [--rpm 3000] [--duration 1.0] [--repeats 7]

(a) real-time factor: simulated time / CPU time of ``simulate()``'s stepping
    loop (its ``meta["real_time_factor_cpu"]``: the thread's CPU time, which a
    busy host inflates far less than the wall time), median of the repeats, one
    core; ``real_time_factor_wall`` beside it;
(b) overhead ratio: CPU time of ``mj_step(model, data, nstep=N)`` with the
    compiled control kernel installed, divided by the same call on the same
    compiled model from the same initial state with no callback (the two
    alternate in every repeat; medians), with ``cpu_us_per_step`` and
    ``bare_cpu_us_per_step`` (and their wall times) for both MuJoCo
    formulations (``relative``: nested twist hinges, ``absolute``: shafts as
    tendons; the run's own is ``formulation``).  ``overhead_ratio_simulate`` is
    ``simulate()``'s whole loop (sampling, health checks) over the bare step;
    ``bare_real_time_factor`` is the bare step's, from CPU time: on a host where
    bare MuJoCo misses a real-time target, the ratio is what vproto adds;
(c) first-mode error: free vibration of the same MuJoCo model (same step and
    integrator) from rest at crank angles 0..165 deg, each compared with the
    lumped twin frozen at that angle (``LumpedTwin.from_machine(m,
    cylinder_inertia=θ)``: at rest the slider-crank's inertia is exactly
    ``J_eq(θ)``); the damped first-mode eigenvalue is identified from the six
    node angles by ERA (block-Hankel SVD), the largest |relative error of the
    damped frequency| over the angles is reported, with the error law's
    prediction ``−(ωh)⁴/120`` alongside.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

try:
    import vproto  # noqa: F401  (installed)
except ImportError:  # a source checkout: the repository root is the parent of benchmarks/
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mujoco

from vproto.sim import kernel as native
from vproto.assets import example_model
from vproto.lumped.twin import LumpedTwin
from vproto.model.files import load_machine
from vproto.mujoco.build import build_spec
from vproto.sim.runtime import SimConfig, SpeedGovernor, default_controllers, initial_state, kernel_plan, simulate
from vproto.units import RPM_PER_RAD_S


def stepping_overhead(machine, config: SimConfig, h: float, steps: int, repeats: int,
                      formulation: str = "auto") -> dict:
    """Median CPU and wall times [s] of mj_step(nstep=steps) with the kernel and bare, alternated."""
    build = build_spec(machine, timestep=h, integrator=config.integrator, driver=True, formulation=formulation,
                       visuals=False)
    model = build.compile()
    data = mujoco.MjData(model)
    controllers = default_controllers(machine, config)
    kplan = kernel_plan(machine, build, model, controllers)
    gov = next((c.governor for c in controllers if isinstance(c, SpeedGovernor)), None)
    angles, speeds = initial_state(machine, config.rpm, gov, config.start)
    q0 = build.qpos(model, angles)
    v0 = build.qvel(model, angles, speeds)
    drv = int(model.jnt_dofadr[model.joint(build.driver_joint).id])
    q0[drv], v0[drv] = 0.0, config.rpm / RPM_PER_RAD_S

    def reset() -> None:
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:] = q0, v0
        mujoco.mj_forward(model, data)

    def timed(controlled: bool) -> tuple[float, float]:
        reset()
        if controlled:
            native.install(model, data, kplan)
        try:
            c0, t0 = time.thread_time(), time.perf_counter()
            mujoco.mj_step(model, data, nstep=steps)
            return time.thread_time() - c0, time.perf_counter() - t0
        finally:
            if controlled:
                native.uninstall()

    native.compile_kernel(kplan)
    timed(True), timed(False)  # warm up
    ctrl, bare = [], []
    for _ in range(repeats):
        ctrl.append(timed(True))
        bare.append(timed(False))
    med = lambda rows, k: statistics.median(r[k] for r in rows)  # noqa: E731
    return {"cpu": med(ctrl, 0), "wall": med(ctrl, 1), "bare_cpu": med(bare, 0), "bare_wall": med(bare, 1),
            "formulation": build.formulation}


def _era(y: np.ndarray, h: float, depth: int = 12, tol: float = 1e-8) -> np.ndarray:
    """Continuous eigenvalues of a free response (samples × channels) by the eigensystem realization
    algorithm: block Hankel of ``depth`` lags, order from the singular values above ``tol``."""
    n, p = y.shape
    k = n - depth
    H = np.stack([y[i:i + k] for i in range(depth)]).transpose(0, 2, 1).reshape(depth * p, k)
    U, s, Vt = np.linalg.svd(H[:, :-1], full_matrices=False)
    r = int(np.sum(s > tol * s[0]))
    Ar = (U[:, :r].T @ H[:, 1:] @ Vt[:r].T) / s[:r][None, :]
    return np.log(np.linalg.eigvals(Ar).astype(complex)) / h


def _twin_eigs(twin: LumpedTwin) -> np.ndarray:
    n = twin.Jr.shape[0]
    Ji = np.linalg.inv(twin.Jr)
    S = np.block([[np.zeros((n, n)), np.eye(n)], [-Ji @ twin.Kr, -Ji @ twin.Cr]])
    lam = np.linalg.eigvals(S)
    lam = lam[lam.imag > 1.0]
    return lam[np.argsort(lam.imag)]


def first_mode_error(machine, h: float, integrator: str, angle_deg: float, amplitude: float = 1e-4,
                     seconds: float = 0.12) -> tuple[float, float]:
    """(relative error of the damped first-mode frequency, twin's first-mode frequency [Hz]) at rest."""
    theta0 = math.radians(angle_deg)
    twin = LumpedTwin.from_machine(machine, cylinder_inertia=theta0)
    modes = twin.modes()
    lam_t = _twin_eigs(twin)[0]
    build = build_spec(machine, timestep=h, integrator=integrator, driver=True)
    model = build.compile()
    data = mujoco.MjData(model)
    shapes = modes.shapes()
    angles = theta0 + amplitude * shapes[0] + 0.3 * amplitude * shapes[1]
    data.qpos[:] = build.qpos(model, angles)
    data.qvel[:] = build.qvel(model, angles, np.zeros(len(angles)))
    A = build.node_map(model)
    n = int(round(seconds / h))
    y = np.empty((n + 1, A.shape[0]))
    y[0] = A @ data.qpos[:model.nv] - theta0
    for i in range(n):
        mujoco.mj_step(model, data)
        y[i + 1] = A @ data.qpos[:model.nv] - theta0
    lam = _era(y, h)
    lam1 = lam[np.argmin(np.abs(lam - lam_t))]
    return float(lam1.imag / lam_t.imag - 1.0), float(modes.frequencies_hz[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rpm", type=float, default=3000.0)
    ap.add_argument("--duration", type=float, default=1.0, help="simulated time per run [s]")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--model", default=None, help="model file (default: the shipped i4_crank)")
    args = ap.parse_args(argv)

    machine = load_machine(args.model or example_model("i4_crank"))
    config = SimConfig(rpm=args.rpm, duration=args.duration)  # default accuracy: RK4, h <= 8e-5 s

    # (a) real-time factor of simulate() (numba kernel compiled by a short warm-up run first)
    simulate(machine, SimConfig(rpm=args.rpm, cycles=1))
    runs = [simulate(machine, config) for _ in range(max(3, args.repeats // 2))]
    rtf = statistics.median(r.meta["real_time_factor_cpu"] for r in runs)
    rtf_wall = statistics.median(r.meta["real_time_factor"] for r in runs)
    cpu_sim = statistics.median(r.meta["cpu_time_s"] for r in runs)
    h = runs[0].meta["timestep"]
    steps = runs[0].meta["steps"]

    # (a') the same machine without its [governor]: the default cycle-mean hold (a Python update per cycle)
    from dataclasses import replace

    held = replace(machine, governor=None)
    hold_runs = [simulate(held, config) for _ in range(max(3, args.repeats // 2))]
    cpu_hold = statistics.median(r.meta["cpu_time_s"] for r in hold_runs)

    # (b) kernel overhead on the bare step, same compiled model and initial state, both formulations
    runs_formulation = runs[0].meta["formulation"]
    steps_of = {f: stepping_overhead(machine, config, h, steps, args.repeats, f) for f in ("relative", "absolute")}
    own = steps_of[runs_formulation]
    t_ctrl, t_bare = own["cpu"], own["bare_cpu"]
    rtf_bare = steps * h / t_bare

    # (c) first torsional mode of the MuJoCo model vs the lumped twin, by free vibration
    errs = {a: first_mode_error(machine, h, config.integrator, a) for a in range(0, 180, 15)}
    worst = max(errs, key=lambda a: abs(errs[a][0]))
    # measurement's own error: the worst angle again at a third of the amplitude and twice the length
    again, _ = first_mode_error(machine, h, config.integrator, worst, amplitude=3e-5, seconds=0.24)
    f1 = float(LumpedTwin.cached(machine).modes().frequencies_hz[0])
    formula = -(2 * math.pi * f1 * h) ** 4 / 120.0

    out = {
        "real_time_factor": round(rtf, 3),
        "overhead_ratio": round(t_ctrl / t_bare, 4),
        "dt": h,
        "integrator": config.integrator,
        "first_mode_rel_error": float(f"{errs[worst][0]:.3e}"),
        "first_mode_formula": float(f"{formula:.3e}"),
        "first_mode_formula_worst_angle": float(f"{-(2 * math.pi * errs[worst][1] * h) ** 4 / 120.0:.3e}"),
        "first_mode_measurement_error": float(f"{abs(again - errs[worst][0]):.1e}"),
        "first_mode_worst_angle_deg": worst,
        "first_mode_hz": round(f1, 3),
        "first_mode_hz_frozen_range": [round(min(v[1] for v in errs.values()), 3),
                                       round(max(v[1] for v in errs.values()), 3)],
        "real_time_factor_wall": round(rtf_wall, 3),
        "formulation": runs_formulation,
        "cpu_us_per_step": round(1e6 * t_ctrl / steps, 2),
        "bare_cpu_us_per_step": round(1e6 * t_bare / steps, 2),
        "us_per_step": round(1e6 * own["wall"] / steps, 2),
        "us_per_step_bare": round(1e6 * own["bare_wall"] / steps, 2),
        "formulations": {f: {"cpu_us_per_step": round(1e6 * v["cpu"] / steps, 2),
                             "bare_cpu_us_per_step": round(1e6 * v["bare_cpu"] / steps, 2),
                             "overhead_ratio": round(v["cpu"] / v["bare_cpu"], 4)} for f, v in steps_of.items()},
        "overhead_ratio_simulate": round(cpu_sim / t_bare, 4),
        "hold_over_governor": round(cpu_hold / cpu_sim, 4),
        "bare_real_time_factor": round(rtf_bare, 3),
        "rpm": args.rpm,
        "simulated_s": round(steps * h, 6),
    }
    print(json.dumps(out))
    targets = {"real_time_factor >= 2": rtf >= 2.0, "overhead_ratio <= 1.3": t_ctrl / t_bare <= 1.3,
               "|first_mode_rel_error| < 1e-3": abs(errs[worst][0]) < 1e-3}
    print("benchmark targets: " + ", ".join(f"{k}: {'met' if v else 'MISSED'}" for k, v in targets.items()),
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
