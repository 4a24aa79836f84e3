"""The ideal compressor indicator diagram: continuity, valve events, work in closed form."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vproto.controllers.compressor import cycle_pressure, indicated_work
from vproto.model import slider_crank
pytestmark = pytest.mark.analytic

PS, PD, N = 1.0e5, 3.5e5, 1.3


def chamber(theta):
    """Head-end chamber of a cylinder, bore 0.3 m, r = 0.1 m, l = 0.4 m, 8 % clearance."""
    r, l, A = 0.1, 0.4, np.pi * 0.3**2 / 4
    x = slider_crank.piston_position(theta, r, l)
    vs = 2 * r * A
    return 0.08 * vs + A * (r + l - x)


def test_pressure_is_continuous_and_bounded_over_a_cycle():
    theta = np.linspace(0, 2 * np.pi, 20001)
    p = cycle_pressure(chamber(theta), PS, PD, N)
    assert p.min() >= PS - 1e-6 and p.max() <= PD + 1e-6
    # no jumps: the largest step between neighbouring samples is the polytropic slope, not a valve jump
    assert np.max(np.abs(np.diff(p))) < 0.01 * (PD - PS)


def test_loop_work_equals_closed_form():
    """∮ p dV of the diagram (trapezoid on 200 001 points: error ~1e-9) equals the closed form."""
    theta = np.linspace(0, 2 * np.pi, 200001)
    v = chamber(theta)
    p = cycle_pressure(v, PS, PD, N)
    work = -np.trapezoid(p, v)  # work done on the gas over a cycle (compression positive)
    vmin, vmax = v.min(), v.max()
    assert_allclose(work, indicated_work(vmin, vmax, PS, PD, N), rtol=1e-5)


def test_unloaded_chamber_stays_at_suction():
    theta = np.linspace(0, 2 * np.pi, 101)
    assert np.all(cycle_pressure(chamber(theta), PS, PD, N, unloaded=True) == PS)
