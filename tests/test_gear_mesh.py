"""The elastic gear-mesh law (controllers/gear_mesh.py): its characteristic and the energy of a free
backlash impact."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from vproto.controllers.gear_mesh import mesh_force, mesh_potential

K, C, B = 1.0e8, 2.0e3, 1.0e-4  # N/m, N s/m, m


def force(d, v, k=K, c=C, b=B):
    return np.array([mesh_force(float(x), float(y), k, c, b) for x, y in zip(np.ravel(d), np.ravel(v))])


def test_zero_inside_the_dead_band():
    rng = np.random.default_rng(1)
    d = rng.uniform(-B / 2, B / 2, 2000)
    v = rng.normal(0, 10.0, 2000)
    assert np.all(force(d, v) == 0.0)
    assert mesh_force(B / 2, 5.0, K, C, B) == 0.0 and mesh_force(-B / 2, -5.0, K, C, B) == 0.0


def test_spring_outside_without_damping():
    d = np.linspace(-3 * B, 3 * B, 601)
    want = np.where(d > B / 2, K * (d - B / 2), np.where(d < -B / 2, K * (d + B / 2), 0.0))
    assert_allclose(force(d, np.full_like(d, 7.0), c=0.0), want, rtol=1e-14, atol=0)


def test_never_pulls_the_teeth_together_and_damping_adds_where_it_may():
    rng = np.random.default_rng(2)
    d = rng.uniform(-3 * B, 3 * B, 5000)
    v = rng.normal(0, 1.0, 5000) * 10 ** rng.uniform(-3, 3, 5000)
    f = force(d, v)
    fc = np.where(d > B / 2, K * (d - B / 2), np.where(d < -B / 2, K * (d + B / 2), 0.0))
    assert np.all(f * fc >= 0.0)  # the force never changes sign against the spring force
    assert np.all(np.abs(f) <= 2 * np.abs(fc) * (1 + 1e-15))  # the damping part at most the spring part
    small = np.abs(C * v) <= np.abs(fc)  # where c δ̇ is below the spring force it is added in full
    assert_allclose(f[small], fc[small] + C * v[small], rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("v", [-50.0, -1e-3, 0.0, 1e-3, 50.0])
def test_continuous_at_the_edges(v):
    for edge in (B / 2, -B / 2):
        for eps in (1e-9, 1e-12, 1e-15):
            for x in (edge + eps * B, edge - eps * B):
                # |F| <= 2 k (|δ| − b/2): it goes to 0 at the edge (the distance as the doubles have it)
                assert abs(mesh_force(x, v, K, C, B)) <= 2 * K * max(abs(x) - B / 2, 0.0) * (1 + 1e-9)
    # Lipschitz in δ with 2k everywhere (one sample grid through both edges)
    d = np.linspace(-2 * B, 2 * B, 40001)
    f = force(d, np.full_like(d, v))
    assert np.max(np.abs(np.diff(f))) <= 2 * K * (d[1] - d[0]) * (1 + 1e-9)


def test_odd_symmetry():
    rng = np.random.default_rng(3)
    d = rng.uniform(-3 * B, 3 * B, 3000)
    v = rng.normal(0, 3.0, 3000)
    assert_allclose(force(-d, -v), -force(d, v), rtol=0, atol=1e-9)


def test_no_backlash_is_a_spring_damper_in_compression_and_tension():
    assert mesh_force(1e-5, 0.0, K, 0.0, 0.0) == pytest.approx(K * 1e-5, rel=1e-15)
    assert mesh_force(-1e-5, 0.0, K, 0.0, 0.0) == pytest.approx(-K * 1e-5, rel=1e-15)


def test_free_backlash_impact_conserves_energy_without_damping():
    """Two wheels on one undamped mesh with backlash, nothing else: they cross the gap, strike,
    rebound and strike the other flank.  Energy ½J₁ω₁² + ½J₂ω₂² + k(|δ| − b/2)²/2 and the impulse balance
    J₁ω₁/r₁ − J₂ω₂/r₂ (the mesh force acts as −F r on each) hold to the integrator's tolerance."""
    J1, J2, r1, r2, k, b = 0.5, 0.02, 0.3, 0.06, 1.0e8, 1.0e-4

    def rhs(t, s):
        th1, th2, w1, w2 = s
        F = mesh_force(r1 * th1 + r2 * th2, r1 * w1 + r2 * w2, k, 0.0, b)
        return [w1, w2, -F * r1 / J1, -F * r2 / J2]

    def energy(s):
        th1, th2, w1, w2 = s
        return 0.5 * J1 * w1**2 + 0.5 * J2 * w2**2 + mesh_potential(r1 * th1 + r2 * th2, k, b)

    s0 = [0.0, 0.0, 0.2, 1.0]  # δ̇ = 0.06 + 0.06 m/s: the gap in 0.8 ms, a contact lasts about 0.5 ms
    m_eff = 1.0 / (r1**2 / J1 + r2**2 / J2)
    contact = np.pi * np.sqrt(m_eff / k)
    sol = solve_ivp(rhs, (0.0, 0.01), s0, method="DOP853", rtol=1e-12, atol=1e-15, max_step=contact / 50,
                    dense_output=False)
    assert sol.success
    th1, th2, w1, w2 = sol.y
    delta = r1 * th1 + r2 * th2
    assert delta.max() > b / 2 and delta.min() < -b / 2  # both flanks were struck
    crossings = np.count_nonzero(np.diff(np.sign(np.abs(delta) - b / 2)) > 0)
    assert crossings >= 4  # several impacts
    E = np.array([energy(s) for s in sol.y.T])
    # relative error: DOP853 at rtol 1e-12 keeps the energy to ~1e-10 over the kinks at the edges
    assert_allclose(E, E[0], rtol=1e-8)
    P = J1 * w1 / r1 - J2 * w2 / r2
    assert_allclose(P, P[0], rtol=0, atol=1e-8 * abs(J2 * w2[0] / r2))
    # inside the gap the relative speed has its initial magnitude again (an elastic impact gives it all back)
    free = np.abs(delta) < b / 2
    assert_allclose(np.abs(r1 * w1[free] + r2 * w2[free]), abs(r1 * s0[2] + r2 * s0[3]), rtol=1e-7)
