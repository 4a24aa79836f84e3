"""The roller's oscillation as a forced response (issue 14): the frozen-ratio twin driven by the engine's firing
harmonics (``vproto.studies.cvt.harmonic_response``) against MuJoCo on generated variator trains whose ratio
changes during the run, the detrending's gain in closed form, the slip criterion of the runs' linear windows on
generated clutch trains against the stuck twin's torque, and the study's measured against predicted
oscillation on the shipped powertrain (see also ``tests/test_cvt_timedomain.py::test_cvt_runs_short``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import cumulative_trapezoid

from vproto import Inertia, LumpedTwin, Machine, Shaft
from vproto.lumped.parametric import at_ratio
from vproto.model.driveline import Clutch, EngineHarmonic, EngineMap, EngineMapRow, RatioPoint, Variator
from vproto.model.kinds.damper import Damper
from vproto.sim.elements.clutch import ClutchFriction, stick_damping, stick_stiffness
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
                variators=(v,), elements=(Damper(at="load", damping=abs(torque) / (s0 ** 2 * w0)),), engine_map=em)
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



def stuck_harmonic(m: Machine, speed: float) -> tuple[complex, complex]:
    """The clutch of ``m`` stuck (its stick spring and damper as a shaft), the engine's firing harmonic at
    ``speed`` [rad/s]: the complex amplitudes of the slip angle ``θ_eng − θ_hub`` [rad] and of the stick torque."""
    c, h = m.clutches[0], m.engine_map.harmonics[0]
    k, cd = stick_stiffness(m, c), stick_damping(m, c)
    twin = LumpedTwin.from_machine(replace(m, clutches=(), shafts=m.shafts + (
        Shaft(name="stick", between=c.between, stiffness=k, damping=cd),)))
    T, wk = twin.transform, h.order * abs(speed)
    e, b = (twin.node_names.index(n) for n in c.between)
    x = np.linalg.solve(twin.dynamic_stiffness(wk), T[e] * h.amplitude * m.engine_map.torque(abs(speed)))
    slip = (T[e] - T[b]) @ x
    return slip, (k + 1j * wk * cd) * slip


def clutch_train(seed: int, margin: float) -> tuple[Machine, dict]:
    """engine - clutch - hub - shaft - load with an absolute damper balancing the engine's flat map at the start
    speed; the firing harmonic (order 1 or 2, 50 to 150 Hz, amplitude 0.2 to 0.8 of the mean) on the engine.
    The clutch's static limit ``friction_ratio T_c`` is ``margin`` times the peak torque it passes when stuck
    (the mean plus the stuck twin's harmonic of the stick torque).  Both directions of rotation.  Returns the
    machine and its start speeds."""
    rng = np.random.default_rng(100 + seed)
    sign = float(rng.choice([-1.0, 1.0]))
    order = float(rng.choice([1.0, 2.0]))
    w0 = 2 * np.pi * rng.uniform(50.0, 150.0) / order
    tm = 50.0 * rng.uniform(0.5, 2.0)
    flat = (sign * tm, sign * tm)
    em = EngineMap(at="eng", speeds=(0.0, 1000.0), rows=(EngineMapRow(throttle=0.0, torque=flat),
                                                         EngineMapRow(throttle=1.0, torque=flat)),
                   throttle=0.8, harmonics=(EngineHarmonic(order=order, amplitude=rng.uniform(0.2, 0.8)),))
    ratio = rng.uniform(1.0, 1.15)  # at margin 1.3 the kinetic torque is above the mean: it sticks again
    m = Machine(name=f"clutch{seed}", inertias=(Inertia(name="eng", inertia=rng.uniform(0.1, 0.3)),
                                                Inertia(name="hub", inertia=rng.uniform(0.01, 0.05)),
                                                Inertia(name="load", inertia=rng.uniform(0.5, 2.0))),
                shafts=(Shaft(name="s", between=("hub", "load"), stiffness=rng.uniform(5e3, 2e4),
                              damping=rng.uniform(5.0, 20.0)),),
                clutches=(Clutch(name="cl", between=("eng", "hub"), capacity=1.0, friction_ratio=ratio),),
                elements=(Damper(at="load", damping=tm / w0),), engine_map=em)
    peak = tm + abs(stuck_harmonic(m, w0)[1])
    m = replace(m, clutches=(replace(m.clutches[0], capacity=margin * peak / ratio),))
    return m, {n: sign * w0 for n in m.node_names}


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("margin", [1.3, 0.7])
def test_a_clutch_slips_where_the_stuck_twin_asks_more_than_its_static_limit(seed, margin):
    """The criterion of the runs' linear windows (clutches_slipping, slipped) on generated trains: with the
    static limit 1.3 times the peak torque the stuck twin asks of the clutch, it sticks after the start's
    transient (its sides turn together to within the stick spring's elastic range: at most 0.13 of it over 16
    seeds; the slip speed's harmonic is the stuck twin's to 0.2 %, measured 0.05 %: the transient's remainder
    and the lock-in fit's leakage); at 0.7 times it slips on (they turn apart by 1200 ranges or more; at 0.9
    all 16 seeds slip, at 1.1 some: the start's transient breaks the clutch loose)."""
    from vproto.studies.cvt import slipped

    m, start = clutch_train(seed, margin)
    c, h = m.clutches[0], m.engine_map.harmonics[0]
    t, w = _run_from(m, start, 2.0, [ClutchFriction(), EngineDrive(harmonics=((h.order, h.amplitude),))])
    sel = t >= 1.5
    turned = float(np.trapezoid(w["eng"][sel] - w["hub"][sel], t[sel]))
    assert slipped(m, c, turned) == (margin < 1.0), turned
    if margin > 1.0:
        theta = cumulative_trapezoid(w["eng"], t, initial=0.0)
        predicted = h.order * abs(start["eng"]) * abs(stuck_harmonic(m, start["eng"])[0]) / np.sqrt(2.0)
        assert_allclose(harmonic_amplitude(t, w["eng"] - w["hub"], theta, h.order, 1.75), predicted, rtol=2e-3)
