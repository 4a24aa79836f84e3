"""Slider-crank kinematics and crank torque against the exact/textbook formulas."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vproto.model import slider_crank as sc
pytestmark = pytest.mark.analytic

R, L = 0.04, 0.13
THETA = np.linspace(0.0, 4 * np.pi, 721)


@pytest.mark.parametrize("e", [0.0, 0.006, -0.004])
def test_loop_closes(e):
    """The pin at x(θ) is exactly one rod length from the crank pin (machine precision)."""
    x = sc.piston_position(THETA, R, L, e)
    crank_pin = np.stack([R * np.sin(THETA), R * np.cos(THETA)])
    pin = np.stack([np.full_like(THETA, e), x])
    assert_allclose(np.linalg.norm(pin - crank_pin, axis=0), L, rtol=1e-14)


@pytest.mark.parametrize("e", [0.0, 0.006])
def test_derivatives_match_finite_differences(e):
    # central differences with h = 1e-5: truncation ~ h² x''' ≈ 1e-12 m, rounding ~ eps·x/h ≈ 1e-12
    h = 1e-5
    d1 = (sc.piston_position(THETA + h, R, L, e) - sc.piston_position(THETA - h, R, L, e)) / (2 * h)
    d2 = (sc.dx_dtheta(THETA + h, R, L, e) - sc.dx_dtheta(THETA - h, R, L, e)) / (2 * h)
    assert_allclose(sc.dx_dtheta(THETA, R, L, e), d1, atol=1e-9)
    assert_allclose(sc.d2x_dtheta2(THETA, R, L, e), d2, atol=1e-9)


def test_gas_torque_equals_textbook_force_balance():
    """Virtual work equals the rod-force formula T = F r sin(θ+β)/cos β (no offset)."""
    F = 25_132.7  # 50 bar on an 80 mm bore
    beta = np.arcsin(R / L * np.sin(THETA))
    textbook = F * R * np.sin(THETA + beta) / np.cos(beta)
    assert_allclose(sc.gas_torque(THETA, F, R, L), textbook, atol=1e-9 * F * R)


def test_tdc_and_bdc_stroke():
    assert_allclose(sc.piston_position(0.0, R, L), R + L, rtol=1e-15)
    assert_allclose(sc.piston_position(np.pi, R, L), L - R, rtol=1e-15)
    e = 0.01
    t0 = sc.tdc_angle_offset(R, L, e)
    assert_allclose(sc.dx_dtheta(t0, R, L, e), 0.0, atol=1e-15)


def test_inertia_torque_matches_kinetic_energy_derivative():
    """−M ω² x' x'' = −d/dθ(½ M ω² x'²): the reciprocating inertia torque at constant speed."""
    M, w, h = 0.4, 600.0, 1e-5
    ke = lambda t: 0.5 * M * (w * sc.dx_dtheta(t, R, L)) ** 2  # noqa: E731
    assert_allclose(sc.inertia_torque(THETA, M, w, R, L), -(ke(THETA + h) - ke(THETA - h)) / (2 * h),
                    atol=1e-6 * M * w**2 * R**2)


def test_mean_inertia_series():
    """Cycle mean of M x'² = M r²/2 (1 + λ²/4 + O(λ⁴)) for the centred crank, λ = r/l."""
    lam = R / L
    mean = sc.cycle_mean_inertia(1.0, R, L)
    assert_allclose(mean, R**2 / 2 * (1 + lam**2 / 4), rtol=lam**4)
