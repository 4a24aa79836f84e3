"""The roller's oscillation as a forced response (issue 14): the frozen-ratio twin driven by the engine's firing
harmonics (``vproto.studies.cvt.harmonic_response``) against MuJoCo on generated variator trains whose ratio
changes during the run, the detrending's gain in closed form, and the study's measured against predicted
oscillation on the shipped powertrain (see also ``tests/test_cvt_timedomain.py::test_cvt_runs_short``)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import cumulative_trapezoid

from vproto import Inertia, LumpedTwin, Machine, Shaft
from vproto.lumped.parametric import at_ratio
from vproto.model.driveline import EngineHarmonic, EngineMap, EngineMapRow, RatioPoint, Variator
from vproto.model.machine import Damper
from vproto.sim.elements.engine import EngineDrive
from vproto.sim.elements.variator import VariatorContacts
from vproto.studies.cvt import detrend_gain, harmonic_response, oscillation
from test_cvt_timedomain import _run_from

HOLD, RAMP_END, RUN = 1.0, 3.0, 3.0  # [s] ratio held, then ramped to the end of the run
HALF = 0.1  # [s] half of a measuring window (>= 10 periods of the harmonic, which is above 50 Hz)


def generated_train(seed: int) -> tuple[Machine, dict]:
    """engine - shaft - input toroid, variator, output toroid - shaft - load with an absolute damper to the
    ground: the engine's flat map balances the damper at the start speed.  Random inertias, stiffnesses and
    light contact damping; the ratio from 0.45 to 2.2 (held, then ramped by -25 % to +33 %); the harmonic of
    order 1 or 2 at 50 to 150 Hz; both directions of rotation.  Returns the machine and its start speeds."""
    rng = np.random.default_rng(seed)
    sign = float(rng.choice([-1.0, 1.0]))
    s0 = rng.uniform(0.45, 2.2)
    s1 = s0 * rng.uniform(0.75, 1.33)
    torque = 50.0 * sign
    J = dict(zip(["eng", "inp", "rol", "out", "load"],
                 [rng.uniform(0.1, 0.3), rng.uniform(0.02, 0.05), rng.uniform(0.001, 0.004),
                  rng.uniform(0.02, 0.05), rng.uniform(0.5, 2.0)]))
    order = float(rng.choice([1.0, 2.0]))
    w0 = 2 * np.pi * rng.uniform(50.0, 150.0) / order
    v = Variator(name="cvu", input="inp", roller="rol", output="out",
                 ratio_map=(RatioPoint(time=0.0, ratio=s0), RatioPoint(time=HOLD, ratio=s0),
                            RatioPoint(time=RAMP_END, ratio=s1)),
                 mean_radius=0.0625, roller_radius=0.04, input_stiffness=rng.uniform(1e4, 5e4),
                 output_stiffness=rng.uniform(1e4, 5e4), input_damping=rng.uniform(0.2, 2.0),
                 output_damping=rng.uniform(0.2, 2.0))
    flat = (torque, torque)
    em = EngineMap(at="eng", speeds=(0.0, 1000.0), rows=(EngineMapRow(throttle=0.0, torque=flat),
                                                         EngineMapRow(throttle=1.0, torque=flat)),
                   throttle=0.8, harmonics=(EngineHarmonic(order=order, amplitude=0.3),))
    m = Machine(name=f"generated{seed}", inertias=tuple(Inertia(name=n, inertia=j) for n, j in J.items()),
                shafts=(Shaft(name="s1", between=("eng", "inp"), stiffness=rng.uniform(5e3, 2e4),
                              damping=rng.uniform(5.0, 20.0)),
                        Shaft(name="s2", between=("out", "load"), stiffness=rng.uniform(5e3, 2e4),
                              damping=rng.uniform(5.0, 20.0))),
                variators=(v,), dampers=(Damper(at="load", damping=abs(torque) / (s0 ** 2 * w0)),), engine_map=em)
    r1, _ = v.stage_ratios(s0)
    start = {"eng": w0, "inp": w0, "rol": r1 * w0, "out": s0 * w0, "load": s0 * w0}
    return m, {n: sign * w for n, w in start.items()}


def harmonic_amplitude(t, w, theta, order, centre):
    """RMS [rad/s] of the component of ``w`` at ``order`` of the engine angle ``theta`` over the window around
    ``centre``: least squares on a cubic trend and ``cos, sin(order θ)``."""
    sel = (t >= centre - HALF) & (t < centre + HALF)
    x = t[sel] - centre
    A = np.column_stack([np.ones_like(x), x, x * x, x ** 3, np.cos(order * theta[sel]), np.sin(order * theta[sel])])
    coef = np.linalg.lstsq(A, w[sel], rcond=None)[0]
    return float(np.hypot(coef[4], coef[5]) / np.sqrt(2.0))


@pytest.mark.parametrize("seed", range(6))
def test_frozen_twin_forced_response_equals_mujoco_while_the_ratio_changes(seed):
    """The roller's response at the firing harmonic while the ratio ramps (and the engine speed with it): the
    twin held at the window's ratio and driven at the window's mean engine speed (harmonic_response, its
    detrending gain taken out) against MuJoCo (RK4 at 50 µs; VariatorContacts with ṡ; EngineDrive's
    ``a T cos(n θ)``).  rtol 3 %: the error is the quasi-static lag of the frozen response, largest (2 % over
    16 seeds) where the harmonic sweeps towards a mode; the integrator's is below 1e-4."""
    m, start = generated_train(seed)
    h = m.engine_map.harmonics[0]
    t, w = _run_from(m, start, RUN, [VariatorContacts(), EngineDrive(harmonics=((h.order, h.amplitude),))])
    theta = cumulative_trapezoid(w["eng"], t, initial=0.0)
    sch = m.variators[0].schedule
    measured, predicted = [], []
    for c in np.arange(HOLD + 0.5, RUN - HALF - 0.05, 0.2):  # after the kink at HOLD has decayed
        sel = (t >= c - HALF) & (t < c + HALF)
        speed = float(np.mean(w["eng"][sel]))
        twin = LumpedTwin.from_machine(at_ratio(m, sch(c)[0]))
        rms, f = harmonic_response(twin, "eng", "rol", speed, m.engine_map.torque(speed), [(h.order, h.amplitude)])
        assert f[0] > 45.0  # the windows hold >= 9 periods
        predicted.append(rms / detrend_gain(f[0]))
        measured.append(harmonic_amplitude(t, w["rol"], theta, h.order, c))
    assert_allclose(predicted, measured, rtol=0.03)


@pytest.mark.parametrize("f", [13.0, 37.0, 61.0, 100.0, 141.0])
def test_detrend_gain_is_the_running_mean_on_a_sine(f):
    """oscillation() of a sine on a ramp: amplitude/√2 × |1 − sinc(f T)|.  rtol 2e-3: a 2 s window over a
    non-integer number of periods (RMS error <= 1 / (8π f W) = 1.5e-3 at 13 Hz, less as f grows) and the
    discrete running mean of 100 samples against the continuous one ((π f Δ)² / 6 of sinc(f T): below 1e-4
    at these frequencies); the ramp is taken out exactly (the centred mean of a line is the line)."""
    t = np.arange(0.0, 3.0, 1.0 / 2000.0)
    x = 0.7 * np.sin(2 * np.pi * f * t + 0.3) + 5.0 * t
    assert_allclose(oscillation(t, x, 0.5, 2.5), 0.7 / np.sqrt(2.0) * detrend_gain(f), rtol=2e-3)
