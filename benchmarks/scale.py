"""Cost against the number of nodes: lumped modes, sweep, MuJoCo modes, one MuJoCo step.

    python benchmarks/scale.py [--nodes 25 50 100 200 400] [--repeats 3] [--png benchmarks/scale.png]

Cases: geared shaft lines of n nodes (0.1 kg m² each, 1e6 N m/rad and 1 N m s/rad shafts, a 2:1 rigid
gear between the middle two nodes, four ``[[excitation]]`` orders 1–4 at the first nodes), written as
model files to a temporary folder.  Times are whole ``vproto`` processes (``subprocess``, median of
``--repeats``): ``vproto modes``, ``vproto sweep --rpm 750:6500:250`` and ``vproto modes --engine mujoco``,
output to a pipe.  ``us_per_step``: one MuJoCo RK4 step of the built model (driver on,
``build_spec(..., formulation="absolute")`` when the build has it), in this process.
Prints one JSON line with the times, the log-log slopes over 100–400 nodes (or the largest three
sizes) and the ratios of the largest to the smallest size; writes a PNG of cost against nodes.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

try:
    import vproto  # noqa: F401
except ImportError:  # a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

import vproto


def line_toml(n: int) -> str:
    """The model file of a geared shaft line of n nodes."""
    out = [f'name = "line{n}"', "", "[analysis]", "max_order = 12", 'nose = "n0"', f'flywheel = "n{n - 1}"', ""]
    for i in range(n):
        out += ["[[inertia]]", f'name = "n{i}"', "inertia = 0.1", ""]
    mid = n // 2
    for i in range(n - 1):
        if i != mid - 1:
            out += ["[[shaft]]", f'name = "s{i}"', f'between = ["n{i}", "n{i + 1}"]', "stiffness = 1e6",
                    "damping = 1.0", ""]
    out += ["[[gear]]", f'between = ["n{mid - 1}", "n{mid}"]', "ratio = 2.0", ""]
    for k in range(4):
        out += ["[[excitation]]", f'at = "n{k}"', f"order = {k + 1}", "amplitude = 100.0", f'phase = "{30 * k} deg"', ""]
    return "\n".join(out)


def process_s(args: list[str], repeats: int) -> float:
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "vproto", *args], check=True, stdout=subprocess.PIPE,
                       stderr=subprocess.PIPE)
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs)


def step_us(path: Path) -> float:
    import mujoco

    from vproto.mujoco.build import build_spec

    machine = vproto.load(str(path))
    kw = dict(timestep=1e-5, integrator="RK4", driver=True)
    if "formulation" in inspect.signature(build_spec).parameters:
        kw["formulation"] = "absolute"
    model = build_spec(machine, **kw).compile()
    data = mujoco.MjData(model)
    data.qvel[:] = np.random.default_rng(0).normal(size=model.nv) * 1e-3
    mujoco.mj_step(model, data, 20)
    n = len(machine.node_names)
    steps = max(50, int(200000 / n ** 1.5))
    t0 = time.perf_counter()
    mujoco.mj_step(model, data, steps)
    return (time.perf_counter() - t0) / steps * 1e6


def slope(nodes, values, lo=100, hi=400) -> float:
    x = [(n, v) for n, v in zip(nodes, values) if lo <= n <= hi] or list(zip(nodes, values))[-3:]
    a = np.log([n for n, _ in x])
    b = np.log([v for _, v in x])
    return float(np.polyfit(a, b, 1)[0]) if len(x) > 1 else math.nan


def plot(result: dict, path: Path) -> None:
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    n = result["nodes"]
    for key, label in (("lumped_modes_s", "vproto modes (lumped)"), ("sweep_s", "vproto sweep (24 speeds)"),
                       ("mujoco_modes_s", "vproto modes --engine mujoco")):
        ax[0].semilogx(n, result[key], "o-", label=label)  # y linear from 0: flat means the cost does not grow
    ax[0].set_xlabel("nodes")
    ax[0].set_ylabel("whole process [s]")
    ax[0].set_ylim(0, 1.15 * max(max(result[k]) for k in ("lumped_modes_s", "sweep_s", "mujoco_modes_s")))
    ax[0].grid(True, which="both", alpha=0.3)
    ax[0].legend(loc="lower right")
    ax[1].loglog(n, result["us_per_step"], "o-", color="C3", label="MuJoCo RK4 step")
    ax[1].loglog(n, result["us_per_step"][0] * np.asarray(n) / n[0], "--", color="0.5", label="linear")
    ax[1].set_xlabel("nodes")
    ax[1].set_ylabel("one step [µs]")
    ax[1].set_title("time-domain step cost")
    ax[1].grid(True, which="both", alpha=0.3)
    ax[1].legend()
    for a in ax:
        a.xaxis.set_major_locator(matplotlib.ticker.FixedLocator(n))
        a.xaxis.set_major_formatter(matplotlib.ticker.FixedFormatter([str(x) for x in n]))
        a.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        # plain numbers on the log y axes (a range within one decade has no major tick label otherwise)
        a.yaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        a.yaxis.set_minor_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax[0].set_title("command cost (400 / 25 nodes: modes %.2fx, sweep %.2fx, mujoco modes %.2fx)"
                    % tuple(result[k][-1] / result[k][0] for k in ("lumped_modes_s", "sweep_s", "mujoco_modes_s")),
                    fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, nargs="+", default=[25, 50, 100, 200, 400])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--png", default=str(Path(__file__).with_name("scale.png")))
    ap.add_argument("--no-mujoco", action="store_true", help="skip the MuJoCo modes and step")
    args = ap.parse_args(argv)
    res = {"nodes": args.nodes, "lumped_modes_s": [], "sweep_s": [], "mujoco_modes_s": [], "us_per_step": []}
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.nodes:
            path = Path(tmp) / f"line{n}.toml"
            path.write_text(line_toml(n))
            res["lumped_modes_s"].append(round(process_s(["modes", str(path)], args.repeats), 3))
            res["sweep_s"].append(round(process_s(["sweep", str(path), "--rpm", "750:6500:250"], args.repeats), 3))
            if args.no_mujoco:
                res["mujoco_modes_s"].append(math.nan)
                res["us_per_step"].append(math.nan)
                continue
            res["mujoco_modes_s"].append(round(process_s(["modes", str(path), "--engine", "mujoco"], 1), 3))
            res["us_per_step"].append(round(statistics.median(step_us(path) for _ in range(args.repeats)), 2))
            print(f"{n} nodes done", file=sys.stderr)
    keys = {"lumped_modes": "lumped_modes_s", "sweep": "sweep_s", "mujoco_modes": "mujoco_modes_s",
            "step": "us_per_step"}
    res["slopes"] = {k: round(slope(args.nodes, res[v]), 3) for k, v in keys.items()}
    res["ratios"] = {k: round(res[v][-1] / res[v][0], 3) for k, v in keys.items()}
    print(json.dumps(res))
    if args.png:
        plot(res, Path(args.png))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
