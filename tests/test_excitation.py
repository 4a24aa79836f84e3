"""Cylinder excitation: pressure interpolation, Fourier series, phases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vproto.lumped.excitation import cylinder_harmonics, cylinder_torque, excitation_vectors, excited_orders

pytestmark = pytest.mark.analytic


def test_pressure_interpolates_linearly_between_speeds_and_clamps_outside(i4):
    tables = i4.cylinders[0].pressure
    s = tables.speeds_rpm
    ang = np.radians(np.arange(0, 720, 7.0))
    lo, hi = tables.tables[3], tables.tables[4]
    mid = 0.25 * lo.rpm + 0.75 * hi.rpm
    assert_allclose(tables.at(mid, ang), 0.25 * lo.at(ang) + 0.75 * hi.at(ang), rtol=1e-14)
    assert_allclose(tables.at(s[0] / 2, ang), tables.tables[0].at(ang), rtol=0)
    assert_allclose(tables.at(s[-1] * 2, ang), tables.tables[-1].at(ang), rtol=0)


def test_fourier_series_reconstructs_the_cylinder_torque(i4):
    cyl = i4.cylinders[1]
    theta = np.arange(720) * (4 * math.pi / 720)
    h = cylinder_harmonics(cyl, 3000.0, points=720)
    direct = cylinder_torque(cyl, 3000.0, theta)
    # all 360 harmonics: the DFT is exact at the samples (rounding ~ 1e-12 of the peak)
    assert_allclose(h.synthesize(theta), direct, atol=1e-10 * np.abs(direct).max())
    # up to order 24 between the samples too: trigonometric truncation error small vs peak
    fine = np.linspace(0, 4 * math.pi, 5001)
    err = h.synthesize(fine, max_order=24.0) - cylinder_torque(cyl, 3000.0, fine)
    assert np.sqrt(np.mean(err**2)) < 0.02 * np.abs(direct).max()


def test_phase_shift_from_tdc_angle(i4):
    """c_n of a cylinder fired at φ equals c_n(φ=0)·e^{−inφ} when φ is on the sample grid."""
    from dataclasses import replace

    c0 = replace(i4.cylinders[0], tdc_angle=0.0)
    c1 = i4.cylinders[1]  # 540 deg
    h0 = cylinder_harmonics(c0, 2000.0)
    h1 = cylinder_harmonics(c1, 2000.0)
    for n in (0.5, 1.0, 2.0, 4.5, 6.0):
        assert_allclose(h1.at_order(n), h0.at_order(n) * np.exp(-1j * n * c1.tdc_angle),
                        rtol=1e-9, atol=1e-9 * abs(h0.at_order(0.5)))


def test_inline4_mean_torque_and_firing_orders(i4):
    """Four cylinders 180 deg apart: odd half-orders cancel in the sum, order 2 adds up."""
    F = excitation_vectors(i4, 2500.0, [0.5, 1.0, 1.5, 2.0])
    total = F.sum(axis=1)
    single = np.abs(F[:, 1])
    assert np.all(np.abs(total[:3]) < 1e-9 * np.abs(F).max())
    assert_allclose(abs(total[3]), 4 * single[3], rtol=1e-9)


def test_excited_orders_default(i4):
    o = excited_orders(i4)
    assert o[0] == 0.5 and o[-1] == 12.0 and len(o) == 24
