"""Steady state by shooting (vproto.sim.steady): a short run started on the periodic orbit.

* the I4 at 3000 rev/min: 10 cycles from the shooting's state give the order amplitudes (nodes and
  shafts, every order above 1 % of the largest) of the 150-cycle run after its 143 cycles of
  start-up within 1e-3 (measured 1e-4: the long run's own transient left at 1 %, for it 150 and 300
  cycles differ by 9e-5), and the run is periodic: its last cycle repeats its first to 1e-5 of the
  motion (the shooting stops at 1e-6 of the motion per cycle, so 10 cycles drift by 1e-5 at most);
* generated linear geared trains (one or two gears of either sign) with a governor: the shooting
  converges in a few iterations (the twin's monodromy is the exact Jacobian there, to RK4's error)
  and the 10 analysed cycles equal the twin's forced response with the governor's spring and
  damper, within RK4's error law (the modal frequency errors (ω_k h)⁴/120 times their dynamic
  amplification, three times over) plus 1e-6 of the largest phasor;
* runs shooting cannot serve are refused naming why: no governor (the cycle-mean hold keeps its own
  state), a ramp.
"""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from _trains import geared_train, resonance_rpm
from vproto.lumped.excitation import excited_orders
from vproto.errors import ModelError
from vproto.lumped.order_analysis import order_analysis
from vproto.model.machine import Governor
from vproto.sim.runtime import SimConfig, simulate
from vproto.sim.steady import periodic_start

pytestmark = pytest.mark.mujoco
ROOT = Path(__file__).resolve().parents[1]


def _big(x: np.ndarray) -> np.ndarray:
    return x > 0.01 * x.max()


def test_the_i4_in_ten_cycles_equals_the_long_run(i4):
    cfg = SimConfig(rpm=3000.0, cycles=10)
    shot = periodic_start(i4, cfg)
    assert shot.converged and shot.cycles_simulated <= 20, shot.describe()
    short = simulate(i4, cfg, initial=shot.state)
    o10 = order_analysis(short, i4, orders=excited_orders(i4), discard=0)
    long = order_analysis(simulate(i4, SimConfig(rpm=3000.0, cycles=150)), i4, orders=excited_orders(i4))
    assert o10.cycles == 10 and long.discarded_cycles == 143
    for a, b in ((o10.response, long.response), (o10.shaft_torque, long.shaft_torque)):
        A, B = np.abs(a), np.abs(b)
        big = _big(B)
        assert_allclose(A[big], B[big], rtol=1e-3)
    spc = int(short.meta["samples_per_cycle"])
    ref = short["driver/driver/angle"]
    for n in i4.node_names:
        x = short[f"node/{n}/angle"] - ref
        assert np.max(np.abs(x[:spc + 1] - x[-spc - 1:])) <= 1e-5 * max(np.ptp(x), 1e-12)  # 10 cycles x 1e-6


def _governed(seed: int, gears: int, signs) -> object:
    from vproto.lumped.governor import tuned_governor

    m = geared_train(seed, gears=gears, signs=signs)
    at = m.node_names[-1]
    k, c = tuned_governor(m, 1.0, 0.5, at=at)
    return replace(m, governor=Governor(at=at, stiffness=k, damping=c))


def _governed_solution(m, rpm: float, orders) -> np.ndarray:
    """The twin's order phasors with the governor's spring and damper, on the reduced coordinates."""
    from vproto.lumped.twin import LumpedTwin

    twin = LumpedTwin.from_machine(m)
    T = twin.transform
    W = rpm * math.pi / 30.0
    g = m.node_names.index(m.governor.at)
    out = []
    for n in orders:
        w = n * W
        F = np.zeros(len(m.node_names), complex)
        for x in m.of_kind("excitation"):
            if abs(x.order - n) < 1e-12:
                F[m.node_names.index(x.at)] += x.amplitude * np.exp(1j * x.phase)
        Z = twin.K - w * w * np.diag(twin.J) + 1j * w * twin.C
        Z[g, g] += m.governor.stiffness + 1j * w * m.governor.damping
        out.append(T @ np.linalg.solve(T.T @ Z @ T, T.T @ F))
    return np.array(out)


def _rk4_tolerance(m, rpm: float, h: float, orders) -> np.ndarray:
    from vproto.lumped.twin import LumpedTwin

    modes = LumpedTwin.from_machine(m).modes().modes
    W = rpm * math.pi / 30.0
    return np.array([sum(2 * (2 * math.pi * md.frequency_hz * h) ** 4 / 120 * (2 * math.pi * md.frequency_hz) ** 2
                         / abs((2 * math.pi * md.frequency_hz) ** 2 - (n * W) ** 2
                               + 2j * md.damping_ratio * 2 * math.pi * md.frequency_hz * n * W) for md in modes)
                     for n in orders])


@pytest.mark.parametrize("seed, gears, signs", [(3, 1, (1,)), (4, 1, (-1,)), (5, 2, (1, -1)), (6, 2, (-1, -1))])
def test_generated_linear_trains_in_ten_cycles_equal_the_forced_response(seed, gears, signs):
    m = _governed(seed, gears, signs)
    rpm = 0.7 * resonance_rpm(m, 1.0)
    cfg = SimConfig(rpm=rpm, cycles=10)
    shot = periodic_start(m, cfg)
    assert shot.converged and shot.iterations <= 6, shot.describe()
    run = simulate(m, cfg, initial=shot.state)
    o = order_analysis(run, m, orders=excited_orders(m), discard=0)
    X = _governed_solution(m, rpm, o.orders)
    tol = 3 * _rk4_tolerance(m, rpm, run.meta["timestep"], o.orders) + 1e-6
    scale = np.abs(X).max(axis=1)
    assert np.all(np.abs(o.response - X).max(axis=1) <= tol * scale), (np.abs(o.response - X).max(axis=1) / scale, tol)


def test_runs_shooting_cannot_serve_are_refused(i4):
    with pytest.raises(ModelError, match="governor"):
        periodic_start(replace(i4, governor=None), SimConfig(rpm=3000.0, cycles=10))
    with pytest.raises(ModelError, match="constant-speed"):
        periodic_start(i4, SimConfig(rpm=3000.0, duration=0.1, rpm_end=4000.0, ramp_time=0.1))


@pytest.mark.cli
def test_cli_simulate_steady_says_how_it_converged():
    run = subprocess.run([sys.executable, "-m", "vproto", "simulate", "i4_crank", "--rpm", "3000", "--cycles", "10",
                          "--steady", "--json", "--quiet"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    import json

    out = json.loads(run.stdout)
    assert out["steady"]["method"] == "shooting" and out["steady"]["residual"] <= out["steady"]["tolerance"]
    assert out["cycles_used"] == 10 and out["cycles_discarded"] == 0 and out["warnings"] == []
