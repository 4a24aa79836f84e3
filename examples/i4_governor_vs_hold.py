"""The I4's time-vs-frequency comparison with its [governor] and with the default cycle-mean hold.

    python examples/i4_governor_vs_hold.py        # about 1 minute

Prints the crank twist per order, time domain (MuJoCo, real slider-cranks)
against the sweep (lumped twin, mean inertia), at the speeds of `vproto run`,
once with the model's 1 Hz governor and once without it (the default
mean-speed control of constant-speed runs, which has no content at any order).
The differences that remain are the slider-crank's variable inertia.
"""

from __future__ import annotations

from dataclasses import replace

import vproto
from vproto.studies import crank as studies
from vproto.output.report import TD_SPEEDS

i4 = vproto.load_machine(vproto.example_model("i4_crank"))
runs = {"governor": studies.compare_with_sweep(i4, TD_SPEEDS),
        "hold": studies.compare_with_sweep(replace(i4, governor=None), TD_SPEEDS)}
print("| rev/min | order | twist diff, [governor] | twist diff, hold |")
print("|---:|---:|---:|---:|")
for a, b in zip(runs["governor"].table(), runs["hold"].table()):
    print(f"| {a['rpm']:.0f} | {a['order']} | {100 * a['twist_diff']:+.1f} % | {100 * b['twist_diff']:+.1f} % |")
