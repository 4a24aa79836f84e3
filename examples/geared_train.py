"""A geared train built in Python: engine, flywheel, a 2.5:1 step-up gear, a pump.

    python examples/geared_train.py

Computes its modes with the lumped twin and with the MuJoCo model (real bodies,
joint springs, a gear equality constraint) and its order response to a 2nd
order engine torque; prints both sets of frequencies and the peak shaft torques.
"""

from __future__ import annotations

import numpy as np

import vproto
from vproto import Excitation, Gear, Inertia, Machine, Shaft

machine = Machine(
    name="geared_pump",
    inertias=(
        Inertia(name="engine", inertia=0.35),
        Inertia(name="flywheel", inertia=1.2),
        Inertia(name="gear", inertia=0.05),
        Inertia(name="pinion", inertia=0.004),
        Inertia(name="pump", inertia=0.08),
    ),
    shafts=(
        Shaft(name="crank", between=("engine", "flywheel"), stiffness=8.0e5, damping=20.0),
        Shaft(name="coupling", between=("flywheel", "gear"), stiffness=4.0e4, damping=15.0),
        Shaft(name="pump_shaft", between=("pinion", "pump"), stiffness=2.5e4, damping=5.0),
    ),
    gears=(Gear(between=("gear", "pinion"), ratio=-2.5),),  # external mesh: pinion turns the other way
    elements=(Excitation(at="engine", order=2.0, amplitude=400.0),
                 Excitation(at="engine", order=4.0, amplitude=120.0)),
)

lumped = vproto.modes(machine)
mj = vproto.modes(machine, engine="mujoco")
print("lumped twin [Hz]:", np.round(lumped.frequencies_hz, 3))
print("MuJoCo      [Hz]:", np.round(mj.frequencies_hz, 3))
result = vproto.sweep(machine, np.arange(600.0, 3001.0, 100.0))
for shaft in result.shaft_names:
    peak = result.shaft_torque_total_nm[shaft]
    i = int(np.argmax(peak))
    print(f"{shaft:>10}: peak vibratory torque {peak[i]:8.1f} N m at {result.rpm[i]:.0f} rev/min")
