"""The air engine held at a mean speed, as on a dynamometer: ``vproto simulate air_engine --rpm N``.

A dynamometer holds the speed with an inertia and an absorber far larger than the engine's.  Here
its inertia ``DYNO_INERTIA_RATIO`` times the engine's crank train is added to the flywheel; the
engine starts spinning at the set speed with the gas at ambient state, the first cycle is discarded
(the cylinder fills and empties into its periodic state), and over the kept cycles:

- the **indicated torque** is ``∮ p dV / 2π`` (the gas's work on the piston);
- the **output torque** is what the dynamometer absorbs to hold the speed: the model's load torque
  plus ``J dω̄/dt`` (the torque that changes the mean speed of the whole inertia; a real dynamometer's
  controller would absorb it), i.e. the indicated torque less friction and valve-train losses;
- the speed stays within ``(T_ind − T_loss) t / J`` of the set speed: 5.6e-5 relative over ten
  revolutions of the shipped engine at 200 rev/min (``vproto simulate air_engine --rpm 200 --cycles 10
  --json``, ``speed_deviation``).

Indicated less output torque is the friction plus the valve train's mean torque on the crank
(``tests/test_air_engine_held.py`` closes that balance).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from vproto.model.air_engine import AirEngine
from vproto.errors import ModelError
from vproto.units import RPM_PER_RAD_S

__all__ = ["held_run", "DYNO_INERTIA_RATIO", "DISCARDED_CYCLES"]

DYNO_INERTIA_RATIO = 1e4
DISCARDED_CYCLES = 1
MAX_HELD_SECONDS = 3600.0  # as [air_engine_runs] duration


def held_run(engine: AirEngine, rpm: float, *, cycles: float | None = None, duration: float | None = None,
             progress: bool = False, callbacks: Sequence = ()) -> tuple[dict[str, Any], Any]:
    """Run ``engine`` held at ``rpm`` for ``cycles`` revolutions (or ``duration`` s); returns the
    JSON block (torques, powers, speeds of the kept cycles) and the :class:`AirEngineResult`.  ``callbacks``:
    user torques on the crank and camshaft nodes (:func:`vproto.sim.runtime.simulate`), beside the engine's."""
    from vproto.sim.air_engine import simulate

    if not (isinstance(rpm, (int, float)) and math.isfinite(rpm) and 1.0 <= rpm <= 6000.0):
        raise ModelError(file=None, element="simulation", field="rpm",
                         allowed="a held speed from 1 to 6000 rev/min for the air engine", given=rpm)
    w = rpm / RPM_PER_RAD_S
    period = 2 * math.pi / w
    if cycles is not None:
        length = cycles * period
    else:
        length = float(duration)
    if not (math.isfinite(length) and length <= MAX_HELD_SECONDS):
        raise ModelError(file=None, element="simulation", field="cycles" if cycles is not None else "duration",
                         allowed=f"a run of at most {MAX_HELD_SECONDS:g} s ({MAX_HELD_SECONDS / period:.0f} revolutions at "
                                 f"{rpm:g} rev/min)", given=cycles or duration)
    need = (DISCARDED_CYCLES + 2) * period
    if length < need:
        raise ModelError(file=None, element="simulation", field="cycles" if cycles is not None else "duration",
                         allowed=f"at least {DISCARDED_CYCLES + 2} revolutions ({need:.3g} s at {rpm:g} rev/min): "
                                 f"{DISCARDED_CYCLES} to settle, then at least two", given=cycles or duration)
    g = engine.geometry
    J_dyno = DYNO_INERTIA_RATIO * g.crank_train_inertia
    held = engine.replace(**{"geometry.flywheel_inertia": g.flywheel_inertia + J_dyno, "start.speed": w,
                             "start.torque": 0.0, "start.angle": 0.0})
    result = simulate(held, duration=length + 0.25 * period, progress=progress, callbacks=callbacks)
    cyc = result.cycles()[DISCARDED_CYCLES:]
    if len(cyc) < 2:
        from vproto.errors import SimulationError

        raise SimulationError(f"{engine.name}: only {len(cyc)} complete revolutions after the first at "
                              f"{rpm:g} rev/min; simulate more cycles")
    J = held.geometry.crank_train_inertia
    t_mid = np.array([c.start + 0.5 * c.period for c in cyc])
    w_mean = np.array([c.mean_speed for c in cyc])
    accel = float(np.polyfit(t_mid, w_mean, 1)[0])  # dω̄/dt of the whole inertia
    indicated = float(np.mean([c.mean_torque for c in cyc]))
    load = float(np.mean([c.load_torque for c in cyc]))
    output = load + J * accel
    speed = float(np.mean(w_mean))
    block = {
        "engine": engine.name, "rpm": float(rpm), "mean_rpm": speed * RPM_PER_RAD_S,
        "speed_deviation": float(np.max(np.abs(w_mean - w)) / w),
        "cycles": len(cyc), "discarded_cycles": DISCARDED_CYCLES,
        "indicated_torque_nm": indicated, "output_torque_nm": output, "loss_torque_nm": indicated - output,
        "indicated_power_w": indicated * speed, "output_power_w": output * speed,
        "efficiency": float(np.mean([c.efficiency for c in cyc])),
        "peak_pressure_mpa": max(c.peak_pressure for c in cyc) / 1e6,
        "mean_gas_temperature_k": float(np.mean([c.mean_gas_temperature for c in cyc])),
        "intake_mass_per_cycle_g": float(np.mean([c.intake_mass for c in cyc])) * 1e3,
        "dynamometer_inertia_kgm2": J_dyno,
        "simulation": {"timestep": held.settings.timestep, "integrator": "RK4", "duration_s": float(result.t[-1]),
                       "wall_time_s": float(result.wall_time)},
    }
    return block, result
