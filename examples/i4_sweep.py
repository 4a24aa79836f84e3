"""The I4 crank train with and without its tuned rubber damper: modes, sweep, plots.

    python examples/i4_sweep.py [OUTDIR]

Writes PNG plots and CSV/JSON results into OUTDIR (default ./i4_sweep_out) and
prints the first modes and the order-6/8 crank twist with and without damper.
"""

from __future__ import annotations

import sys
from pathlib import Path

import vproto
from vproto.output import plots
out = Path(sys.argv[1] if len(sys.argv) > 1 else "i4_sweep_out")
out.mkdir(parents=True, exist_ok=True)
rpm = vproto.parse_rpm_range("750:6500:250")

sweeps = {}
for name in ("i4_crank", "i4_crank_damper"):
    machine = vproto.load_machine(vproto.example_model(name))
    modes = vproto.modes(machine)
    print(f"{name}: flexible modes {', '.join(f'{f:.1f}' for f in modes.frequencies_hz[:3])} Hz")
    result = vproto.sweep(machine, rpm)
    result.to_csv(out / f"{name}_sweep.csv")
    result.plot().savefig(out / f"{name}_sweep.png", dpi=100)
    modes.plot().savefig(out / f"{name}_modes.png", dpi=100)
    sweeps[name] = result

for order in (6, 8):
    base = sweeps["i4_crank"].twist_deg(order).max()
    damped = sweeps["i4_crank_damper"].twist_deg(order).max()
    print(f"order {order}: max crank twist {base:.4f} deg -> {damped:.4f} deg with damper "
          f"({100 * (1 - damped / base):.0f} % lower)")
plots.plot_comparison(sweeps, quantity="twist", orders=(6, 8)).savefig(out / "comparison_twist.png", dpi=100)
print(f"plots and tables in {out.resolve()}")
