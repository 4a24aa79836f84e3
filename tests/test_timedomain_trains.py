"""The MuJoCo time domain on trains other than the I4: gears of either sign, light damping, resonance.

Every order amplitude at every node of a steady-state run must equal the
lumped twin's forced response (``vproto.lumped.sweep``): the trains here are linear
(no slider-cranks), so the only differences are the integrator's and the gear
constraints' errors.  Their laws, at the default step (h ≤ 8e-5 s, RK4):

* RK4 phase error of a mode ``(ωh)⁴/120`` (1e-7 at 60 Hz);
* gear-equality compliance ``(2π f tc)²/6`` with ``tc = h``
  (:func:`vproto.sim.runtime.expected_gear_error`, 1.3e-4 at 60 Hz);
* near a resonance the response amplifies a frequency error ε by
  ``|d ln H / d ln ω_n| ≈ 2r²(1 − r²)/((1 − r²)² + (2ζr)²)``: 17 at r = 0.95,
  ζ = 1.5 %, and ``1/(2ζ²)``-like at the peak.

The acceptance tolerance is 0.5 % (the bound above, 17 × 1.3e-4 ≈ 2e-3 at
r = 0.95, is below it); the errors measured when these tests were written are
2e-8 … 5e-5 and are in each docstring (before: 20–800x off with shafts beyond
a gear, 1–15 % from the default governor, 0.27 % from the gears' solref).  The
mean-speed hold (:class:`vproto.sim.runtime.MeanSpeedHold`) adds nothing at any
order: that is what these tests prove, with gears on both sides of which
shafts carry inertias.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

import vproto
from vproto.lumped.excitation import excited_orders
from vproto import Excitation, Gear, Inertia, Machine, Shaft
from vproto.errors import ModelError
from vproto.lumped.governor import HOLD_RADIUS, hold_gains, hold_loop_radius, hold_settling_cycles
from vproto.lumped.twin import LumpedTwin
from vproto.model.kinds.mount import Mount
from vproto.model.machine import AnalysisSettings
from vproto.model.rigid_motion import rigid_motion

from _trains import compare, geared_train, resonance_rpm

ACCEPT = 5e-3  # the acceptance: every order amplitude at every node within 0.5 %


# ---------------------------------------------------------------- rigid-body motion

def _motor_gear_compressor(ratio: float = -3.73, **kw) -> Machine:
    """Motor – bull gear = pinion – compressor – turbine: two shafts beyond the pinion."""
    return Machine(
        name="geared_compressor",
        inertias=(Inertia(name="motor", inertia=130.8), Inertia(name="bull", inertia=5.0),
                  Inertia(name="pinion", inertia=0.2), Inertia(name="comp", inertia=2.078),
                  Inertia(name="turb", inertia=3.2)),
        shafts=(Shaft(name="s1", between=("motor", "bull"), stiffness=25.5e6, damping=2000.0),
                Shaft(name="s2", between=("pinion", "comp"), stiffness=2.92e6, damping=300.0),
                Shaft(name="s3", between=("comp", "turb"), stiffness=4.48e6, damping=400.0)),
        gears=(Gear(between=("bull", "pinion"), ratio=ratio),),
        elements=(Excitation(at="motor", order=1.0, amplitude=5000.0),
                     Excitation(at="comp", order=2.0, amplitude=200.0, phase=0.3)),
        analysis=AnalysisSettings(strokes=2), **kw)


@pytest.mark.analytic
@pytest.mark.parametrize("ratio", [-3.73, 3.73, 0.25])
def test_rigid_motion_carries_the_ratio_through_shafts_beyond_the_gear(ratio):
    m = _motor_gear_compressor(ratio)
    u = rigid_motion(m)
    assert_allclose(u, [1.0, 1.0, ratio, ratio, ratio], rtol=1e-15)
    twin = LumpedTwin.from_machine(m)
    # the rigid-body mode of the lumped twin: the null vector of the reduced stiffness, with its sign
    w, V = np.linalg.eigh(twin.Kr)
    null = twin.transform @ V[:, 0]
    assert_allclose(null / null[0], u, rtol=1e-9)
    assert np.linalg.norm(twin.K @ u) <= 1e-9 * np.linalg.norm(twin.K) * np.linalg.norm(u)


@pytest.mark.analytic
@pytest.mark.parametrize("seed", range(6))
def test_rigid_motion_is_the_null_space_of_random_geared_trains(seed):
    m = geared_train(seed, gears=2)
    u = rigid_motion(m)
    twin = LumpedTwin.from_machine(m)
    _, V = np.linalg.eigh(twin.Kr / np.abs(twin.Kr).max())
    null = twin.transform @ V[:, 0]
    assert_allclose(null / null[0], u, rtol=1e-8)
    for g in m.gears:
        a, b = (m.node_names.index(n) for n in g.between)
        assert u[b] == pytest.approx(g.ratio * u[a], rel=1e-15)


@pytest.mark.analytic
def test_a_mounted_frame_does_not_turn():
    m = replace(_motor_gear_compressor(),
                inertias=_motor_gear_compressor().inertias + (Inertia(name="frame", inertia=50.0),),
                elements=(Mount(at="frame", stiffness=1e8, damping=0.0),))
    assert_allclose(rigid_motion(m), [1.0, 1.0, -3.73, -3.73, -3.73, 0.0])


@pytest.mark.validation
def test_a_gear_across_a_chain_of_shafts_is_refused_the_train_cannot_turn():
    with pytest.raises(ModelError) as info:
        Machine(name="locked", inertias=(Inertia(name="a", inertia=1.0), Inertia(name="b", inertia=1.0),
                                         Inertia(name="c", inertia=1.0)),
                shafts=(Shaft(name="ab", between=("a", "b"), stiffness=1e5),
                        Shaft(name="bc", between=("b", "c"), stiffness=1e5)),
                gears=(Gear(between=("a", "c"), ratio=2.0),))
    msg = str(info.value)
    assert "[[gear]] 'gear a-c'" in msg and "field 'ratio'" in msg and "cannot turn" in msg and "got 2" in msg


# ---------------------------------------------------------------- the cycle-mean hold

@pytest.mark.analytic
def test_hold_loop_is_stable_and_fast_for_any_self_damping():
    """Spectral radius per cycle of the hold on the rigid train J ẍ = F − c ẋ (exact discrete map)
    below HOLD_RADIUS from a free train (c = 0) to one held by its own dampers (c T / J = 1e4)."""
    for J in (1e-3, 1.0, 1e3):
        for T in (1e-3, 0.04, 2.0):
            for gamma in (0.0, 1e-3, 0.1, 1.0, 10.0, 1e4):
                c = gamma * J / T
                r = hold_loop_radius(*hold_gains(J, c, T), J, c, T)
                assert r <= HOLD_RADIUS, (J, T, gamma, r)
    assert HOLD_RADIUS ** hold_settling_cycles(0.01) <= 0.01 < HOLD_RADIUS ** (hold_settling_cycles(0.01) - 1)


@pytest.mark.mujoco
def test_hold_torque_is_constant_over_each_cycle_and_holds_the_mean_speed():
    """The I4 without its [governor]: the hold's torque is one value per working cycle, starts at the
    train's mean torque and ends where the crank's cycle-mean speed equals the request (1e-4)."""
    from vproto.assets import example_model
    from vproto.lumped.order_analysis import order_analysis
    from vproto.sim.runtime import SimConfig, mean_torques, simulate

    i4 = replace(vproto.load_machine(example_model("i4_crank")), governor=None)
    r = simulate(i4, SimConfig(rpm=3000.0, cycles=16))
    S = r.meta["samples_per_cycle"]
    tq = r[f"governor/{i4.flywheel}/torque"]
    for k in range(16):
        seg = tq[k * S + 1:(k + 1) * S + 1]
        assert np.ptp(seg) == 0.0
    assert tq[0] == pytest.approx(-float(np.sum(mean_torques(i4, 3000.0))), rel=1e-12)
    o = order_analysis(r, i4, orders=excited_orders(i4), discard=12)
    assert o.rpm == pytest.approx(3000.0, rel=1e-4)
    assert o.warnings == ()


# ---------------------------------------------------------------- order amplitudes vs the sweep

CASES = [(seed, gears, signs) for seed, gears, signs in
         [(0, 1, (-1,)), (1, 1, (1,)), (2, 1, (-1,)), (3, 1, (1,)),
          (4, 2, (-1, 1)), (5, 2, (1, -1)), (6, 2, (-1, -1)), (7, 2, (1, 1))]]


@pytest.mark.analytic
@pytest.mark.mujoco
@pytest.mark.parametrize("fraction", [0.95, 0.4])
@pytest.mark.parametrize("seed,gears,signs", CASES)
def test_random_geared_trains_match_the_lumped_forced_response(seed, gears, signs, fraction):
    """Random chains (1–2 gears of either sign, shafts on both sides of each, ζ1 = 1.5 %), orders 1 and
    2 on both sides of every gear, at ``fraction`` of the order-2 resonance speed, default step.
    Measured: ≤ 2e-5 at 0.95, ≤ 1.1e-6 at 0.4."""
    m = geared_train(seed, gears=gears, signs=signs)
    td, fd = compare(m, fraction * resonance_rpm(m, 2.0))
    assert_allclose(td, fd, rtol=ACCEPT)


@pytest.mark.analytic
@pytest.mark.mujoco
@pytest.mark.parametrize("ratio", [-3.73, 3.73])
def test_motor_gear_compressor_turbine_matches_the_sweep(ratio):
    """The train of the issue: ratio ±3.73, shafts beyond the pinion; orders 1 and 2 at 0.4 and 0.95
    of the first resonance of order 2 (was 20–800x off).  Measured ≤ 4.7e-5."""
    m = _motor_gear_compressor(ratio)
    for fraction in (0.4, 0.95):
        td, fd = compare(m, fraction * resonance_rpm(m, 2.0), cycles=60)
        assert_allclose(td, fd, rtol=ACCEPT)


def _three_inertias(zeta: float, ratio: float | None = None) -> Machine:
    """J = 0.5, 0.1, 0.8 kg m²; k = 2e5, 1e5 N m/rad, c = β k with ζ1 = zeta; order 1 at the first
    node; with ``ratio`` the last shaft lies beyond a gear (a pinion of 0.02 kg m² added)."""
    inertias = [Inertia(name="a", inertia=0.5), Inertia(name="b", inertia=0.1), Inertia(name="c", inertia=0.8)]
    shafts = [["ab", "a", "b", 2e5], ["bc", "b", "c", 1e5]]
    gears = ()
    if ratio is not None:
        inertias.insert(2, Inertia(name="p", inertia=0.02))
        shafts[1] = ["pc", "p", "c", 1e5]
        gears = (Gear(between=("b", "p"), ratio=ratio),)
    probe = Machine(name="probe", inertias=tuple(inertias), gears=gears,
                    shafts=tuple(Shaft(name=s[0], between=(s[1], s[2]), stiffness=s[3]) for s in shafts))
    w1 = 2 * math.pi * float(LumpedTwin.from_machine(probe).natural_frequencies_hz[0])
    beta = 2 * zeta / w1
    return Machine(name="three", inertias=tuple(inertias), gears=gears,
                   shafts=tuple(Shaft(name=s[0], between=(s[1], s[2]), stiffness=s[3], damping=beta * s[3])
                                for s in shafts),
                   elements=(Excitation(at="a", order=1.0, amplitude=100.0),),
                   analysis=AnalysisSettings(strokes=2))


def _peak_rpm(m: Machine, node: str) -> float:
    """Speed of the largest order-1 response of ``node`` (golden search on the sweep)."""
    from scipy.optimize import minimize_scalar

    f1 = float(LumpedTwin.from_machine(m).natural_frequencies_hz[0])
    i = m.node_names.index(node)
    res = minimize_scalar(lambda r: -abs(vproto.sweep(m, [r], orders=[1.0]).response[0][0, i]),
                          bounds=(0.9 * 60 * f1, 1.1 * 60 * f1), method="bounded", options={"xatol": 1e-6})
    return float(res.x)


@pytest.mark.analytic
@pytest.mark.mujoco
@pytest.mark.parametrize("zeta,ratio", [(0.015, None), (0.01, None), (0.01, -3.0), (0.01, 8.0)])
def test_three_inertia_chain_at_its_resonance_peak(zeta, ratio):
    """At the resonance peak the response is 1/(2ζ) times the static one and most sensitive to any
    added stiffness or damping (a default governor was 15 % low here).  Measured ≤ 5e-6."""
    m = _three_inertias(zeta, ratio)
    td, fd = compare(m, _peak_rpm(m, "a"))
    assert_allclose(td, fd, rtol=ACCEPT)


# ---------------------------------------------------------------- the CLI: JSON, warnings, health

GEARED_TOML = """
name = "geared_cli"
[analysis]
strokes = 2
[[inertia]]
name = "motor"
inertia = 130.8
[[inertia]]
name = "bull"
inertia = 5.0
[[inertia]]
name = "pinion"
inertia = 0.2
[[inertia]]
name = "comp"
inertia = 2.078
[[inertia]]
name = "turb"
inertia = 3.2
[[shaft]]
name = "s1"
between = ["motor", "bull"]
stiffness = 25.5e6
damping = 2000
[[shaft]]
name = "s2"
between = ["pinion", "comp"]
stiffness = 2.92e6
damping = 300
[[shaft]]
name = "s3"
between = ["comp", "turb"]
stiffness = 4.48e6
damping = 400
[[gear]]
between = ["bull", "pinion"]
ratio = -3.73
[[excitation]]
at = "motor"
order = 1
amplitude = "5000 N*m"
[[excitation]]
at = "comp"
order = 2
amplitude = "200 N*m"
"""


def _cli(*args: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vproto", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


@pytest.mark.cli
def test_cli_simulate_json_on_a_geared_train_matches_an_independent_solve(tmp_path):
    """``vproto simulate MODEL --rpm N --cycles 120 --json`` against a frequency-domain solve written out
    here (dynamic stiffness of the gear-reduced matrices), at 1 %; measured mean speed, health block."""
    (tmp_path / "g.toml").write_text(GEARED_TOML)
    m = vproto.load_machine(tmp_path / "g.toml")
    rpm = round(0.95 * resonance_rpm(m, 2.0))
    p = _cli("simulate", "g.toml", "--rpm", str(rpm), "--cycles", "120", "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    twin = LumpedTwin.from_machine(m)
    T = twin.transform
    omega = rpm * math.pi / 30
    for order in (1.0, 2.0):
        w = order * omega
        Z = T.T @ (twin.K - w**2 * np.diag(twin.J) + 1j * w * twin.C) @ T
        F = np.zeros(len(m.node_names), complex)
        for x in m.of_kind("excitation"):
            if x.order == order:
                F[m.node_names.index(x.at)] += x.amplitude * np.exp(1j * x.phase)
        X = T @ np.linalg.solve(Z, T.T @ F)
        for i, n in enumerate(m.node_names):
            assert out["amplitude_deg"][n][f"{order:g}"] == pytest.approx(abs(X[i]) * 180 / math.pi, rel=0.01)
    assert out["mean_rpm"] == pytest.approx(rpm, rel=1e-6)
    assert out["warnings"] == []
    assert 0 <= out["health"]["gear_residual_rad"] < 1e-6


@pytest.mark.cli
def test_cli_warns_on_stderr_and_in_json_when_too_few_cycles_settle(tmp_path):
    (tmp_path / "g.toml").write_text(GEARED_TOML)
    p = _cli("simulate", "g.toml", "--rpm", "1000", "--cycles", "5", "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert len(out["warnings"]) == 1 and "fewer than the" in out["warnings"][0]
    assert "vproto: warning: only 5 cycles simulated" in p.stderr


@pytest.mark.mujoco
def test_a_mean_speed_off_the_request_is_reported():
    """A weak [governor] against a large load: the crank's measured mean speed falls short of the
    request and the order analysis says so (the driver's angle would have read the request)."""
    from vproto.model.kinds.load import Load
    from vproto.model.machine import Governor
    from vproto.lumped.order_analysis import order_analysis
    from vproto.sim.runtime import SimConfig, simulate

    m = replace(_motor_gear_compressor(), governor=Governor(at="motor", stiffness=0.0, damping=2e4),
                elements=(Load(at="turb", constant=3e4),))
    r = simulate(m, SimConfig(rpm=1000.0, cycles=30))
    o = order_analysis(r, m, orders=excited_orders(m), discard=20)
    expected = -3.73 * 3e4 / 2e4  # the governor's damping takes the load: Δω = T_load·u / c
    assert o.rpm == pytest.approx(1000.0 + expected * 30 / math.pi, rel=2e-3)
    assert len(o.warnings) == 1 and "differs from the requested" in o.warnings[0]
