"""Order-response sweep: vproto ``sweep()`` against openTorsion on the same train.

Prints one JSON line on stdout (see ``benchmarks/README.md``)::

    {"speeds": 24, "orders": 24, "vproto_s": ..., "opentorsion_s": ...,
     "speedup": ..., "max_abs_diff_deg": ..., "cold_process_ratio": ...}

``cold_process_ratio``: the CPU time of a fresh ``vproto sweep i4_crank --rpm
750:6500:250 --json`` process (model file, pressure tables, excitation, sweep,
JSON) over that of a fresh process doing the same sweep with openTorsion (import,
the Assembly from the twin's matrices, ``ss_response`` per speed on the same
excitation, which the parent computes and hands over in a file); medians of
``--process-repeats`` (wall times beside).

Run from the repository root::

    python benchmarks/sweep.py [--model PATH] [--repeats N] [--breakdown]

openTorsion is a benchmark-only dependency (``pip install .[bench]``); it is
imported inside this script only.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

try:
    import vproto  # noqa: F401  (installed)
except ImportError:  # a source checkout: the repository root is the parent of benchmarks/
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from vproto.errors import ModelError
from vproto.lumped.excitation import excitation_vectors, excited_orders
from vproto.lumped.twin import LumpedTwin
from vproto.model.machine import Machine
from vproto.model.files import load_machine
from vproto.lumped.sweep import parse_rpm_range, sweep
from vproto.units import RAD2DEG, rpm_to_rad_s

RPM = "750:6500:250"
# used only while the shipped example still lacks its pressure tables
FALLBACK_MODEL = Path("/tmp/t4/i4_crank.toml")


def load_example(path: str | None) -> Machine:
    if path is not None:
        return load_machine(path)
    from vproto.assets import example_model

    try:
        return load_machine(example_model("i4_crank"))
    except (ModelError, FileNotFoundError) as exc:
        if FALLBACK_MODEL.is_file():
            print(f"benchmark: shipped i4_crank not loadable ({exc}); using {FALLBACK_MODEL}", file=sys.stderr)
            return load_machine(FALLBACK_MODEL)
        raise


def absolute_damping(machine: Machine, twin: LumpedTwin) -> np.ndarray:
    """Each node's damping to ground [N m s/rad]: its cylinders' and [[damper]]s'."""
    idx = {n: i for i, n in enumerate(twin.node_names)}
    absolute = np.zeros(len(idx))
    for c in machine.cylinders:
        absolute[idx[c.at]] += c.damping
    for d in machine.of_kind("damper"):
        absolute[idx[d.at]] += d.damping
    return absolute


def opentorsion_assembly(machine: Machine, twin: LumpedTwin):
    """The lumped twin as an openTorsion Assembly: a Disk per node (J incl. the mean
    reciprocating inertia Mrec r²/2 at the throws, absolute damping of cylinders and
    [[damper]]s as the Disk's c to ground) and a Shaft(k, c) per vproto shaft."""
    import opentorsion as ot

    if machine.gears or machine.tuned_dampers:
        raise SystemExit("benchmark: the openTorsion comparison supports trains without gears "
                         "and tuned dampers only")
    idx = {n: i for i, n in enumerate(twin.node_names)}
    absolute = absolute_damping(machine, twin)
    disks = [ot.Disk(i, I=float(twin.J[i]), c=float(absolute[i])) for i in range(len(idx))]
    shafts = [ot.Shaft(idx[s.between[0]], idx[s.between[1]], None, None, k=s.stiffness, c=s.damping)
              for s in machine.shafts]
    return ot.Assembly(shafts, disk_elements=disks)


def run_opentorsion(machine: Machine, twin: LumpedTwin, rpm: np.ndarray, orders: tuple[float, ...],
                    loads: list[np.ndarray]) -> np.ndarray:
    """What an openTorsion user does with given complex excitation: build the Assembly,
    then per speed a PeriodicExcitation over all order frequencies (amplitude and phase
    per node) and ``ss_response``.  Returns node phasors (n_rpm, n_orders, n_nodes)."""
    import opentorsion as ot

    asm = opentorsion_assembly(machine, twin)
    n = asm.M.shape[0]
    o = np.asarray(orders)
    out = np.empty((rpm.size, o.size, n), dtype=complex)
    for i, r in enumerate(rpm):
        w = rpm_to_rad_s(r) * o
        exc = ot.PeriodicExcitation(n, w)
        F = loads[i]  # (n_orders, n_nodes)
        for j in range(n):
            if np.any(F[:, j]):
                exc.add_sines(j, w, np.abs(F[:, j]), np.angle(F[:, j]))
        q, _ = asm.ss_response(exc.excitation_matrix(), w)
        out[i] = q.T
    return out


def median_times(fns: dict, repeats: int) -> tuple[dict, dict]:
    """Median wall time of each callable; the callables take turns in every repeat so
    that load drift on the machine affects them alike.  Returns (times, last results)."""
    results = {name: fn() for name, fn in fns.items()}  # warm-up (imports, caches)
    times: dict = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            results[name] = fn()
            times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(t) for name, t in times.items()}, results


OT_PROCESS = """
import sys
import numpy as np
import opentorsion as ot
z = np.load(sys.argv[1])
J, K, C, absolute, rpm, orders, loads = (z[k] for k in ("J", "K", "C", "absolute", "rpm", "orders", "loads"))
n = J.size
disks = [ot.Disk(i, I=float(J[i]), c=float(absolute[i])) for i in range(n)]
shafts = [ot.Shaft(int(a), int(b), None, None, k=float(k), c=float(c)) for a, b, k, c in z["shafts"]]
asm = ot.Assembly(shafts, disk_elements=disks)
for i, r in enumerate(rpm):
    w = r * np.pi / 30.0 * orders
    exc = ot.PeriodicExcitation(n, w)
    F = loads[i]
    for j in range(n):
        if np.any(F[:, j]):
            exc.add_sines(j, w, np.abs(F[:, j]), np.angle(F[:, j]))
    q, _ = asm.ss_response(exc.excitation_matrix(), w)
print(float(np.abs(q).max()))
"""


def cold_processes(machine: Machine, twin: LumpedTwin, rpm: np.ndarray, orders, loads, repeats: int) -> dict:
    """CPU and wall time of fresh processes: ``vproto sweep`` against openTorsion on the same sweep."""
    import os
    import tempfile

    from _overhead import child_process

    root = Path(__file__).resolve().parents[1]
    idx = {n: i for i, n in enumerate(twin.node_names)}
    absolute = absolute_damping(machine, twin)
    work = Path(tempfile.mkdtemp(prefix="vproto-sweep-"))
    np.savez(work / "sweep.npz", J=twin.J, K=twin.K, C=twin.C_no_rubber, absolute=absolute, rpm=rpm,
             orders=np.asarray(orders, float), loads=np.array(loads),
             shafts=np.array([(idx[s.between[0]], idx[s.between[1]], s.stiffness, s.damping) for s in machine.shafts]))
    env = {**os.environ, "PYTHONPATH": str(root)}

    vp_cmd = [sys.executable, "-m", "vproto", "sweep", "i4_crank", "--rpm", RPM, "--json"]
    ot_cmd = [sys.executable, "-c", OT_PROCESS, str(work / "sweep.npz")]
    vp, ot_ = [], []
    for _ in range(repeats):
        vp.append(child_process(vp_cmd, env, work)[:2])
        ot_.append(child_process(ot_cmd, env, work)[:2])
    med = lambda rows, k: statistics.median(r[k] for r in rows)  # noqa: E731
    return {"cold_process_ratio": round(med(vp, 0) / med(ot_, 0), 3),
            "cold_process_ratio_wall": round(med(vp, 1) / med(ot_, 1), 3),
            "vproto_process_cpu_s": round(med(vp, 0), 3), "opentorsion_process_cpu_s": round(med(ot_, 0), 3)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="model file (default: the shipped i4_crank example)")
    ap.add_argument("--repeats", type=int, default=15, help="timed repeats per tool (median reported)")
    ap.add_argument("--process-repeats", type=int, default=3, help="fresh processes of each tool (median)")
    ap.add_argument("--breakdown", action="store_true",
                    help="also print the cost of the excitation alone and of openTorsion with it, on stderr")
    args = ap.parse_args(argv)

    machine = load_example(args.model)
    rpm = parse_rpm_range(RPM)
    orders = excited_orders(machine)
    twin = LumpedTwin.from_machine(machine)

    # sanity: the openTorsion matrices are the twin's
    asm = opentorsion_assembly(machine, twin)
    np.testing.assert_allclose(asm.M, np.diag(twin.J), rtol=1e-15)
    np.testing.assert_allclose(asm.K, twin.K, rtol=1e-15)
    np.testing.assert_allclose(asm.C, twin.C_no_rubber, rtol=1e-15)

    # the same excitation for openTorsion, computed once outside its timing
    loads = [excitation_vectors(machine, r, orders) for r in rpm]

    from vproto.lumped.sweep import clear_caches

    def cold():  # first sweep of a machine: twin, eigenbasis and spectra built from scratch
        clear_caches()
        return sweep(machine, rpm)

    fns = {
        "vproto": lambda: sweep(machine, rpm),
        "vproto_cold": cold,
        "opentorsion": lambda: run_opentorsion(machine, twin, rpm, orders, loads),
    }
    if args.breakdown:
        fns["excitation"] = lambda: [excitation_vectors(machine, r, orders) for r in rpm]
        fns["opentorsion_exc"] = lambda: run_opentorsion(
            machine, twin, rpm, orders, [excitation_vectors(machine, r, orders) for r in rpm])
    t, out = median_times(fns, args.repeats)
    res, q_ot = out["vproto"], out["opentorsion"]

    assert res.orders == tuple(float(x) for x in orders)
    diff = float(np.max(np.abs(np.abs(res.response) * RAD2DEG - np.abs(q_ot) * RAD2DEG)))
    print(json.dumps({"speeds": int(rpm.size), "orders": len(orders), "vproto_s": t["vproto"],
                      "opentorsion_s": t["opentorsion"], "speedup": t["opentorsion"] / t["vproto"],
                      "max_abs_diff_deg": diff, "vproto_cold_s": t["vproto_cold"],
                      "speedup_cold": t["opentorsion"] / t["vproto_cold"],
                      **(cold_processes(machine, twin, rpm, orders, loads, args.process_repeats)
                         if args.model is None else {})}))
    if args.breakdown:
        print(json.dumps({"excitation_only_s": t["excitation"],
                          "vproto_solve_share": 1.0 - t["excitation"] / t["vproto"],
                          "opentorsion_incl_excitation_s": t["opentorsion_exc"],
                          "speedup_incl_excitation": t["opentorsion_exc"] / t["vproto"]}), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
