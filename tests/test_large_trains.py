"""Long trains (hundreds of nodes): the banded modes and sweep against dense reference solutions.

A 400-node random chain with a rigid gear, light non-proportional damping and a tuned-damper-like
branch (a ring on a soft, damped shaft): the banded undamped modes and the damped modes by
Rayleigh-quotient iteration on the quadratic eigenproblem agree with the dense generalized
eigenproblem and the dense state-space eigenvalues (paired by MAC as the dense path does) to 1e-6;
the banded sweep agrees with dense direct solves.  No timing here: ``benchmarks/scale.py`` measures.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose

import vproto
from vproto.lumped.excitation import excitation_vectors
from vproto.lumped.sweep import sweep
from vproto.lumped.twin import LumpedTwin


def random_chain(n: int, seed: int = 0, *, branch_damping: float = 2.0, damper_at: int | None = None,
                 damper: float = 0.0) -> vproto.Machine:
    """n nodes in a line (one rigid gear near the middle), random inertias and stiffnesses, shaft damping
    not proportional to stiffness, a ring on a soft damped shaft at node 0, excitations at the first nodes."""
    rng = np.random.default_rng(seed)
    names = [f"n{i}" for i in range(n)]
    mid = n // 2
    shafts = [vproto.Shaft(name=f"s{i}", between=(names[i], names[i + 1]), stiffness=float(rng.uniform(2e5, 2e6)),
                           damping=float(rng.uniform(0.0, 3.0)))
              for i in range(n - 1) if i != mid - 1]
    inertias = [vproto.Inertia(name=x, inertia=float(rng.uniform(0.02, 0.3))) for x in names]
    inertias.append(vproto.Inertia(name="ring", inertia=0.05))
    shafts.append(vproto.Shaft(name="rubber", between=("n0", "ring"), stiffness=2e4, damping=branch_damping))
    dampers = (vproto.Damper(at=names[damper_at], damping=damper),) if damper_at is not None else ()
    return vproto.Machine(
        name=f"chain{n}", inertias=tuple(inertias), shafts=tuple(shafts),
        gears=(vproto.Gear(between=(names[mid - 1], names[mid]), ratio=-1.7),),
        elements=dampers + tuple(vproto.Excitation(at=names[k], order=float(k + 1), amplitude=100.0, phase=0.3 * k)
                                 for k in range(4)))


def dense_reference(J, K, C):
    """The dense solution: eigh(K, J), the 2n state-space eigenvalues, the one-to-one MAC pairing of largest
    total MAC (a greedy pass in frequency order let an overdamped mode take its neighbour's partner)."""
    from scipy.optimize import linear_sum_assignment

    w2, vecs = scipy.linalg.eigh(K, J)
    flex = np.flatnonzero(w2 > 1e-9 * np.abs(w2).max())
    phis, omegas = vecs[:, flex], np.sqrt(w2[flex])
    m = J.shape[0]
    Jinv = np.linalg.inv(J)
    lam, lvec = np.linalg.eig(np.block([[np.zeros((m, m)), np.eye(m)], [-Jinv @ K, -Jinv @ C]]))
    osc = np.flatnonzero(lam.imag > 1e-9 * np.sqrt(np.abs(w2).max()))
    psis = lvec[:m, osc]
    mac = np.abs(psis.conj().T @ J @ phis) ** 2 / np.outer(
        np.einsum("ij,ij->j", psis.conj(), J @ psis).real, np.einsum("ij,ij->j", phis, J @ phis))
    rows, cols = linear_sum_assignment(-mac)
    partner = dict(zip(cols.tolist(), rows.tolist()))
    zeta = np.zeros(len(flex))
    for k in range(len(flex)):
        if k not in partner:  # overdamped: the modal-projection estimate
            phi = phis[:, k]
            zeta[k] = (phi @ C @ phi) / (2.0 * omegas[k] * (phi @ J @ phi))
            continue
        zeta[k] = -lam[osc[partner[k]]].real / abs(lam[osc[partner[k]]])
    return omegas / (2 * np.pi), zeta


@pytest.fixture(scope="module")
def chain400():
    return random_chain(400)


def test_400_node_modes_equal_the_dense_solution(chain400):
    twin = LumpedTwin.from_machine(chain400)
    res = twin.modes()
    f_ref, zeta_ref = dense_reference(twin.Jr, twin.Kr, twin.Cr)
    assert len(res.modes) == len(f_ref) == 399  # 401 nodes, one gear: 400 coordinates, one rigid-body mode
    assert_allclose(res.frequencies_hz, f_ref, rtol=1e-6)
    assert_allclose(res.damping_ratios, zeta_ref, rtol=1e-6)
    assert np.all(res.damping_ratios > 0)
    # shapes: J-orthogonal undamped modes on the nodes, largest |value| = 1
    S = res.shapes()
    assert_allclose(np.abs(S).max(axis=1), 1.0)


def test_strongly_damped_branch_falls_back_and_stays_right():
    """A heavily damped ring (overdamped) and an absolute damper: the iteration gives up, the dense
    state-space pairing with its modal-projection estimate for the overdamped mode is used, and the result
    equals the dense reference."""
    m = random_chain(120, seed=3, branch_damping=400.0, damper_at=60, damper=50.0)
    twin = LumpedTwin.from_machine(m)
    res = twin.modes()
    f_ref, zeta_ref = dense_reference(twin.Jr, twin.Kr, twin.Cr)
    assert_allclose(res.frequencies_hz, f_ref, rtol=1e-9)
    assert_allclose(res.damping_ratios, zeta_ref, rtol=1e-7, atol=1e-12)
    # the overdamped fallback of the dense pairing: the heavily damped ring's mode, and only it
    assert [m.damped_frequency_hz for m in res.modes].count(0.0) == 1
    assert res.damping_ratios[[m.damped_frequency_hz for m in res.modes].index(0.0)] > 1.0


def test_400_node_sweep_equals_dense_direct_solves(chain400):
    rpm = np.array([750.0, 2100.0, 4725.0, 6500.0])
    res = sweep(chain400, rpm)
    twin = LumpedTwin.from_machine(chain400)
    T = twin.transform
    F = excitation_vectors(chain400, rpm, res.orders)
    for i, r in enumerate(rpm):
        for k, o in enumerate(res.orders):
            w = r * np.pi / 30.0 * o
            Z = T.T @ (twin.K + 1j * twin.K_loss - w * w * np.diag(twin.J) + 1j * w * twin.C_no_rubber) @ T
            x = T @ np.linalg.solve(Z, T.T @ F[i, k])
            assert_allclose(res.response[i, k], x, rtol=0, atol=1e-9 * np.abs(x).max())
    fn = np.sort(np.sqrt(np.abs(scipy.linalg.eigvalsh(twin.Kr, twin.Jr))) / (2 * np.pi))[1:]
    assert_allclose(res.natural_frequencies_hz, fn, rtol=1e-6)


def test_totals_equal_the_synthesis_of_every_sample(chain400):
    """The totals (half peak-to-peak over the cycle) take the extremes of all 8192 samples exactly."""
    res = sweep(chain400, np.array([1000.0, 3000.0]))
    n = res.response.shape[-1]
    N = 8192
    phi = 2 * np.pi * np.arange(N) / N
    j = np.rint(np.asarray(res.orders) * res.cycle_angle / (2 * np.pi)).astype(int)
    E = np.exp(1j * np.outer(j, phi))  # (n_orders, N)
    for i in range(2):
        wave = (res.response[i].T @ E).real  # (n_nodes, N)
        ref = 0.5 * (wave.max(axis=1) - wave.min(axis=1)) * 180 / np.pi
        got = np.array([res.total_deg[name][i] for name in res.node_names])
        assert_allclose(got, ref, rtol=1e-12)
        assert got.shape == (n,)


def test_banded_modes_take_a_general_spd_mass_matrix():
    """A consistent (tridiagonal) mass matrix, non-proportional damping, shuffled coordinates: the banded
    path (reordered by Cuthill–McKee) equals the dense reference."""
    from vproto.lumped.modes import modal_analysis

    rng = np.random.default_rng(7)
    n = 300
    K = np.zeros((n, n))
    C = np.zeros((n, n))
    M = np.diag(rng.uniform(0.05, 0.2, n))
    for i in range(n - 1):
        k, c, m = rng.uniform(2e5, 2e6), rng.uniform(0.0, 3.0), rng.uniform(0.001, 0.02)
        for A, v in ((K, k), (C, c), (M, -m)):
            A[i, i] += v
            A[i + 1, i + 1] += v
            A[i, i + 1] -= v
            A[i + 1, i] -= v
        M[i, i] += 2 * m
        M[i + 1, i + 1] += 2 * m
    p = rng.permutation(n)
    J, K, C = (A[np.ix_(p, p)] for A in (M, K, C))
    res = modal_analysis(J, K, C, np.eye(n), [f"x{i}" for i in range(n)], engine="lumped", rigid_modes=1)
    f_ref, zeta_ref = dense_reference(J, K, C)
    assert_allclose(res.frequencies_hz, f_ref, rtol=1e-6)
    assert_allclose(res.damping_ratios, zeta_ref, rtol=1e-6)
