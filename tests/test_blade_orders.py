"""Orders that are not orders of the working cycle (issue 26, item 6): a 4-bladed propeller behind a
4.5:1 gear excites order 8/9 of the engine. The synthesised totals repeat over the orders' common period
(9 cycles for 8/9 with the engine's half orders), not over one cycle; with no common period (an irrational
ratio) the total is the sum of the amplitudes, the supremum the phases come arbitrarily close to.

The reference synthesises the waves by brute force over the common period (2^18 samples). The totals are
the extremes of ``n_samples`` samples of the period (as for orders of the cycle), low by at most
``h² M₂ / 8`` with ``h = 2π / n_samples`` and ``M₂ = Σ |X_j| j²`` the wave's largest curvature
(:func:`vproto.results.sweep._half_peak_to_peak`): the tolerance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import vproto
from vproto import Excitation, Inertia, Machine, Shaft


def _train(orders: list[float], rng: np.random.Generator) -> Machine:
    return Machine(name="blades", inertias=(Inertia(name="engine", inertia=rng.uniform(20.0, 50.0)),
                                           Inertia(name="gear", inertia=rng.uniform(5.0, 20.0)),
                                           Inertia(name="propeller", inertia=rng.uniform(100.0, 400.0))),
                   shafts=(Shaft(name="coupling", between=("engine", "gear"), stiffness=rng.uniform(2e5, 1e6),
                                 damping=rng.uniform(50.0, 200.0)),
                           Shaft(name="line", between=("gear", "propeller"), stiffness=rng.uniform(1e6, 5e6),
                                 damping=rng.uniform(50.0, 200.0))),
                   elements=tuple(Excitation(at="propeller" if o % 0.5 else "engine", order=o,
                                             amplitude=rng.uniform(1e3, 5e3), phase=rng.uniform(0, 2 * math.pi))
                                  for o in orders))


def sampling_bound(r, X: np.ndarray) -> float:
    """The most the sampled total can be low by: ``h² M₂ / 8`` (see the module)."""
    h = 2 * math.pi / r._n_samples
    return h * h * float(np.abs(X) @ (r._cycle_index.astype(float) ** 2)) / 8.0


def brute_total(X: np.ndarray, orders: list[float], revolutions: float, n: int = 2**18) -> float:
    phi = np.linspace(0.0, 2 * math.pi * revolutions, n, endpoint=False)
    wave = sum((x * np.exp(1j * o * phi)).real for x, o in zip(X, orders))
    return 0.5 * float(wave.max() - wave.min())


@pytest.mark.parametrize("seed", range(3))
def test_a_blade_order_is_synthesised_over_the_common_period(seed):
    orders = [4 / 4.5, 0.5, 1.0, 1.5]
    m = _train(orders, np.random.default_rng(seed))
    r = vproto.sweep(m, np.linspace(200.0, 900.0, 8))
    assert r.synthesis_cycles == 9  # 8/9 of a revolution and 720 deg cycles: 9 cycles, 18 revolutions
    assert "common period of 9 cycles" in " ".join(r.to_dict()["warnings"])
    k = r.node_names.index("propeller")
    for i in range(len(r.rpm)):
        X = r.response[i, :, k]
        want = brute_total(X, list(r.orders), revolutions=18.0)
        assert_allclose(r.total_deg["propeller"][i], math.degrees(want), rtol=0,
                        atol=math.degrees(sampling_bound(r, X) + 1e-9 * want))
        assert r.total_deg["propeller"][i] >= r.amplitude_deg("propeller").max(axis=1)[i]  # never below an order


def test_the_issues_case_no_longer_falls_below_its_own_order():
    """Orders 8/9 and 1 only: the total was synthesised over one cycle, 8/9 as order 1 (0.2003 below 0.2004)."""
    m = _train([0.8888888888888888, 1.0], np.random.default_rng(5))
    r = vproto.sweep(m, [300.0, 600.0], orders=[0.8888888888888888, 1.0])
    a = r.amplitude_deg("propeller")
    assert np.all(r.total_deg["propeller"] >= a.max(axis=1))
    for i in range(2):
        X = r.response[i, :, 2]
        want = brute_total(X, list(r.orders), revolutions=18.0)
        assert_allclose(r.total_deg["propeller"][i], math.degrees(want), rtol=0,
                        atol=math.degrees(sampling_bound(r, X) + 1e-9 * want))


def test_orders_without_a_common_period_sum_their_amplitudes():
    m = _train([1 / math.sqrt(2), 1.0], np.random.default_rng(9))
    r = vproto.sweep(m, [500.0])
    assert r.synthesis_cycles == 0
    assert_allclose(r.total_deg["propeller"], r.amplitude_deg("propeller").sum(axis=1), rtol=1e-14)
    assert "no common period" in " ".join(r.to_dict()["warnings"])


def test_orders_of_the_cycle_keep_one_cycle():
    m = _train([0.5, 1.0, 3.0], np.random.default_rng(2))
    r = vproto.sweep(m, [500.0])
    assert r.synthesis_cycles == 1 and r.synthesis_note is None


@pytest.mark.mujoco
def test_the_time_domain_analyses_a_blade_order_over_whole_common_periods():
    """MuJoCo at constant speed, the blade order 8/9 with half orders: the analysis takes whole common periods
    (27 of the 27 cycles after settling: 3 periods of 9) and gives the sweep's phasors to the 1 % the settling
    leaves (settling_cycles: the slowest transient decayed to 1 %); a window of 20 cycles, not whole periods,
    is warned about (the fit leaks between 8/9 and the half orders)."""
    from vproto.lumped.excitation import excited_orders
    from vproto.lumped.order_analysis import order_analysis, settling_cycles
    from vproto.sim.runtime import SimConfig, simulate

    m = _train([8 / 9, 0.5, 1.0], np.random.default_rng(1))
    rpm = 600.0
    run = simulate(m, SimConfig(rpm=rpm, cycles=settling_cycles(m, rpm) + 30))
    o = order_analysis(run, m, orders=excited_orders(m))
    assert o.cycles == 27 and not o.warnings  # 30 cycles left after settling: the 27 of 3 whole periods
    sw = vproto.sweep(m, [rpm], orders=list(o.orders))
    assert_allclose(np.abs(o.response), np.abs(sw.response[0]), rtol=1e-2)
    short = order_analysis(run, m, orders=excited_orders(m), cycles=20)
    assert any("whole number of periods" in w for w in short.warnings)
