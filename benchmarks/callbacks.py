"""Cost of user torque callbacks: the I4 at 3000 rev/min with the alternator ripple of
``examples/callbacks.py`` as a plain-Python and as a numba callback, against the same run with the
ripple declared as an ``[[excitation]]`` (the built-in kernel alone).

Prints one JSON line on stdout::

    {"python_overhead_ratio": r1, "numba_overhead_ratio": r2, "cycles": c, "repeats": n, ...}

``*_overhead_ratio`` is the median wall time of ``simulate()``'s stepping loop
(``meta["wall_time_s"]``) with the callback over the median without it; the three runs take turns
in every repeat so that load on the machine affects them alike.  Run from the repository root::

    python benchmarks/callbacks.py [--cycles 20] [--repeats 7]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()

    from vproto.assets import example_model
    from vproto.sim.callbacks import load_callback
    from vproto.model.kinds.excitation import Excitation
    from vproto.model.files import load_machine
    from vproto.sim.runtime import SimConfig, simulate

    i4 = load_machine(example_model("i4_crank"))
    declared = replace(i4, elements=i4.elements + (Excitation(at="nose", order=2.0, amplitude=15.0,
                                                   phase=math.radians(30.0)),))
    cbs = ROOT / "examples" / "callbacks.py"
    py = load_callback(f"{cbs}:alternator_ripple")
    nb = load_callback(f"{cbs}:alternator_ripple_numba")
    config = SimConfig(rpm=3000.0, cycles=args.cycles)
    runs = {"baseline": (declared, []), "python": (i4, [py]), "numba": (i4, [nb])}
    for machine, callbacks in runs.values():  # warm up: kernel and callback compilation
        simulate(machine, SimConfig(rpm=3000.0, cycles=1), callbacks=callbacks)
    wall: dict[str, list[float]] = {k: [] for k in runs}
    for _ in range(args.repeats):
        for key, (machine, callbacks) in runs.items():
            wall[key].append(simulate(machine, config, callbacks=callbacks).meta["wall_time_s"])
    med = {k: statistics.median(v) for k, v in wall.items()}
    print(json.dumps({
        "python_overhead_ratio": med["python"] / med["baseline"],
        "numba_overhead_ratio": med["numba"] / med["baseline"],
        "baseline_wall_s": med["baseline"], "python_wall_s": med["python"], "numba_wall_s": med["numba"],
        "cycles": args.cycles, "repeats": args.repeats,
    }))


if __name__ == "__main__":
    main()
