"""MuJoCo modes (null-space linearisation of the compiled model) against the lumped twin.

Tolerance policy:

* null-space linearisation: every passive element is linear and the
  constraints are eliminated exactly, so M, K, C and the modes agree with the
  lumped twin to rounding.  The only modelled difference is the connecting
  rod's own inertia (1e-9·m_rod·l², kept positive for MuJoCo), which shifts
  the engine's frequencies by ~1e-12; we assert rtol 1e-10 on frequencies and
  1e-10 absolute on damping ratios and shapes.
* raw ``mjd_transitionFD`` (Euler copy, eulerdamp off) keeps the constraints
  soft: a constraint row passes a fraction (1 − d) of the unconstrained
  acceleration a0 and pulls back with stiffness k ≈ 1/tc² (solref[0] = tc =
  2·dt, solimp d = 0.9999), so it deflects by r ≈ (1 − d)·tc²·a0.  The shaft
  springs drive a0 at up to the highest natural frequency ω_max, so the
  modes move by O((ω_max·tc)²·(1 − d)) relative (5e-6 for the geared train,
  9e-5 for the I4 at dt = 2e-5); we assert within 2× that estimate
  (measured up to 0.8× of it, geared mode 2).
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from vproto.lumped.twin import LumpedTwin
from vproto.model.kinds.damper import Damper
from vproto.model.machine import Inertia, Machine, Shaft
from vproto.mujoco.build import SOLIMP, build_spec, constraint_solref
from vproto.mujoco.linearise import linearize, linearize_build, mujoco_modes

from test_mujoco_build import eccentric, geared_machine, loop_machine

pytestmark = [pytest.mark.mujoco, pytest.mark.analytic]

RTOL_F = 1e-10


def chain_machine() -> Machine:
    """The notes' 6-inertia chain, with relative and absolute damping."""
    J = (0.0012, 0.004, 0.004, 0.004, 0.004, 0.1)
    k = (5e5, 1e6, 1e6, 1e6, 5e5)
    names = [f"n{i}" for i in range(len(J))]
    return Machine(
        name="chain",
        inertias=tuple(Inertia(name=n, inertia=j) for n, j in zip(names, J)),
        shafts=tuple(Shaft(name=f"k{i}", between=(names[i], names[i + 1]), stiffness=ki, damping=2e-6 * ki)
                     for i, ki in enumerate(k)),
        elements=(Damper(at="n0", damping=0.3), Damper(at="n3", damping=0.8)),
    )


def compare(mj, lumped) -> None:
    assert mj.engine == "mujoco" and mj.node_names == lumped.node_names
    assert mj.rigid_body_modes == lumped.rigid_body_modes
    np.testing.assert_allclose(mj.frequencies_hz, lumped.frequencies_hz, rtol=RTOL_F)
    np.testing.assert_allclose(mj.damping_ratios, lumped.damping_ratios, rtol=0, atol=1e-10)
    np.testing.assert_allclose(mj.shapes(), lumped.shapes(), rtol=0, atol=1e-9)


@pytest.mark.parametrize("factory", [chain_machine, geared_machine, loop_machine], ids=["chain", "geared", "loop"])
def test_modes_match_lumped_twin(factory):
    mc = factory()
    compare(mujoco_modes(mc), LumpedTwin.from_machine(mc).modes())


def test_branched_geared_reduced_matrices_equal_lumped():
    mc = geared_machine()
    lt = LumpedTwin.from_machine(mc)
    M, K, C = linearize(mc)
    np.testing.assert_allclose(M, lt.Jr, rtol=0, atol=1e-14 * np.max(lt.Jr))
    np.testing.assert_allclose(K, lt.Kr, rtol=0, atol=1e-12 * np.max(lt.Kr))
    np.testing.assert_allclose(C, lt.Cr, rtol=0, atol=1e-12 * np.max(lt.Cr))


def test_tuned_damper_train_matches_lumped(i4_damper):
    """Ring hinge with k from TR·f1 and c = k/(M ω_d): the 496 Hz mode splits into ≈ 363 / 597 Hz."""
    mj = mujoco_modes(i4_damper)
    compare(mj, LumpedTwin.from_machine(i4_damper, cylinder_inertia="cycle_mean").modes())
    assert mj.frequencies_hz[0] == pytest.approx(363, abs=1) and mj.frequencies_hz[1] == pytest.approx(597, abs=1)


@pytest.mark.parametrize("offset", [False, True], ids=["e=0", "offsets"])
@pytest.mark.parametrize("theta", [0.0, 0.7, 2.0, 4.4])
def test_i4_frozen_at_crank_angle_matches_lumped(i4, offset, theta):
    mc = eccentric(i4) if offset else i4
    compare(mujoco_modes(mc, crank_angle=theta),
            LumpedTwin.from_machine(mc, cylinder_inertia=theta).modes())


@pytest.mark.parametrize("offset", [False, True], ids=["e=0", "offsets"])
def test_i4_cycle_mean_matches_lumped(i4, offset):
    mc = eccentric(i4) if offset else i4
    mj = mujoco_modes(mc)
    compare(mj, LumpedTwin.from_machine(mc, cylinder_inertia="cycle_mean").modes())
    assert mj.frequencies_hz[0] == pytest.approx(496, abs=1)  # DESIGN §3.1


def test_i4_reduced_inertia_is_lumped_variable_inertia(i4):
    """Nᵀ M N at θ is J + Mrec (dx/dθ)² on each throw, entry by entry; K and C are angle independent."""
    b = build_spec(eccentric(i4))
    model = b.compile()
    for theta in (0.3, 2.9):
        lin = linearize_build(b, model, crank_angle=theta)
        lt = LumpedTwin.from_machine(b.machine, cylinder_inertia=theta)
        assert lin.coordinates == lt.coordinates
        assert lin.constraint_violation < 1e-15
        np.testing.assert_allclose(lin.M, lt.Jr, rtol=0, atol=1e-13 * np.max(lt.Jr))
        np.testing.assert_allclose(lin.K, lt.Kr, rtol=0, atol=1e-12 * np.max(lt.Kr))
        np.testing.assert_allclose(lin.C, lt.Cr, rtol=0, atol=1e-12 * np.max(lt.Cr))


# ---------------------------------------------------------------- soft constraints (raw transitionFD)

def _undamped(mc: Machine) -> Machine:
    return replace(mc, shafts=tuple(replace(s, damping=0.0) for s in mc.shafts), elements=(),
                   cylinders=tuple(replace(c, damping=0.0) for c in mc.cylinders))


def _transition_frequencies(mc: Machine, theta: float, dt: float) -> np.ndarray:
    """Undamped frequencies [Hz] from mjd_transitionFD on an Euler copy (eulerdamp off), soft constraints kept."""
    b = build_spec(mc, timestep=dt, integrator="Euler")
    m = b.compile()
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
    d = mujoco.MjData(m)
    d.qpos[:] = b.qpos(m, b.rigid_node_angles(theta))
    mujoco.mj_forward(m, d)
    nv = m.nv
    A = np.zeros((2 * nv + m.na, 2 * nv + m.na))
    mujoco.mjd_transitionFD(m, d, 1e-7, 1, A, None, None, None)
    Aq, Av = A[nv:2 * nv, :nv] / dt, (A[nv:2 * nv, nv:2 * nv] - np.eye(nv)) / dt
    lam = np.linalg.eigvals(np.block([[np.zeros((nv, nv)), np.eye(nv)], [Aq, Av]]))
    return np.sort(np.abs(lam[lam.imag > 1.0])) / (2 * np.pi)


@pytest.mark.parametrize("which", ["geared", "i4"])
def test_soft_constraints_shift_modes_as_solref_solimp_predict(i4, which):
    mc = _undamped(geared_machine() if which == "geared" else i4)
    theta, dt = 0.7, 2e-5
    ref = LumpedTwin.from_machine(mc, cylinder_inertia=theta).modes().frequencies_hz
    fd = _transition_frequencies(mc, theta, dt)
    tc, d = constraint_solref(dt, "Euler")[0], SOLIMP[1]
    bound = 2.0 * (2 * np.pi * ref[-1] * tc) ** 2 * (1.0 - d)
    for f in ref:
        err = np.min(np.abs(fd / f - 1.0))  # the extra eigenvalues are constraint pseudo-modes near 1/tc
        assert err < bound, (f, err, bound)
