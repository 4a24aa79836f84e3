"""The eigenbasis receptance equals direct solves of the dynamic stiffness."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vproto.lumped.harmonic import HarmonicSolver

pytestmark = pytest.mark.analytic


def chain(n, rng, absolute=False, loss=0.0):
    k = rng.uniform(1e4, 1e6, n - 1)
    J = np.diag(rng.uniform(1e-3, 1e-1, n))
    K = np.zeros((n, n))
    C = np.zeros((n, n))
    for i, kk in enumerate(k):
        e = np.array([[1.0, -1.0], [-1.0, 1.0]])
        K[i:i + 2, i:i + 2] += kk * e
        C[i:i + 2, i:i + 2] += 2e-5 * kk * e
    if absolute:
        C += np.diag(rng.uniform(0.1, 2.0, n))
    return K * (1 + 1j * loss), C, J


def direct(Kc, C, J, F, w):
    Z = Kc[None] - (w**2)[:, None, None] * J[None] + 1j * w[:, None, None] * C[None]
    return np.linalg.solve(Z, F[..., None])[..., 0]


@pytest.mark.parametrize("absolute, loss", [(False, 0.0), (True, 0.0), (False, 0.3), (True, 0.1)])
def test_matches_direct_solve(absolute, loss):
    """Agreement to ~cond(V)·eps: rtol 1e-9 of the largest response component."""
    rng = np.random.default_rng(7)
    Kc, C, J = chain(7, rng, absolute, loss)
    w = np.linspace(5.0, 4e4, 400)
    F = rng.normal(size=(400, 7)) + 1j * rng.normal(size=(400, 7))
    x = HarmonicSolver.build(Kc, C, J).solve(F, w)
    ref = direct(Kc, C, J, F, w)
    assert_allclose(x, ref, rtol=0, atol=1e-9 * np.abs(ref).max(axis=1, keepdims=True).max())


def test_free_rigid_mode_is_split_off():
    rng = np.random.default_rng(3)
    Kc, C, J = chain(5, rng)
    s = HarmonicSolver.build(Kc, C, J)
    assert s.rigid is not None and s.Q.shape == (5, 4)
    # a torque pair with zero net torque moves no rigid body; a net torque does: a = −ΣF/(ω² ΣJ)
    F = np.zeros((1, 5), complex)
    F[0, 0] = 1.0
    x = s.solve(F, np.array([1e-3]))
    assert_allclose(x[0], -1.0 / (1e-6 * np.trace(J)), rtol=1e-6)


def test_ill_conditioned_basis_falls_back_to_direct():
    # critically damped 2-mass: a defective pair of eigenvalues in the flexible part
    J = np.diag([1.0, 1.0])
    k = 100.0
    c = 2 * np.sqrt(k * 0.5)  # ζ = 1 for the relative coordinate
    K = np.array([[k, -k], [-k, k]], complex)
    C = np.array([[c, -c], [-c, c]]) + np.diag([1e-12, 0.0])
    s = HarmonicSolver.build(K, C, J)
    w = np.array([1.0, 7.0, 30.0])
    F = np.array([[1.0, 0.0], [0.3, -1.0], [0.0, 2.0]], complex)
    assert_allclose(s.solve(F, w), direct(K, C, J, F, w), rtol=1e-6)
