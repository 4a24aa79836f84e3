"""The I4 crank train in the time domain: real slider-cranks against the linear sweep.

    python examples/i4_time_domain.py [OUTDIR]

Runs the MuJoCo model (RK4, compiled controllers: gas pressure from the
tables, cylinder damping to the mean-speed reference, governor) at three
speeds and compares the steady-state order amplitudes with the frequency-domain
sweep of the lumped twin; then repeats with a tenth of the reciprocating mass,
where the slider-crank's variable inertia matters little and the two agree
closely.  Writes the comparison plots into OUTDIR (default ./i4_time_domain_out).
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import vproto
from vproto.studies import crank as studies
out = Path(sys.argv[1] if len(sys.argv) > 1 else "i4_time_domain_out")
out.mkdir(parents=True, exist_ok=True)
machine = vproto.load_machine(vproto.example_model("i4_crank"))
light = replace(machine, name="i4_crank_light_pistons",
                cylinders=tuple(replace(c, reciprocating_mass=c.reciprocating_mass / 10) for c in machine.cylinders))
for m in (machine, light):
    cmp = studies.compare_with_sweep(m, [3750, 5000, 6000], cycles=6)
    print(f"\n{m.name}: Mrec = {m.cylinders[0].reciprocating_mass:g} kg per cylinder")
    print(cmp.markdown())
    cmp.plot().savefig(out / f"{m.name}_time_vs_frequency.png", dpi=100)
print(f"\nplots in {out.resolve()}  (Hz: first mode {vproto.modes(machine).frequencies_hz[0]:.1f})")
