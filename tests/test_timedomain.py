"""The time domain against theory: free vibration, energy, slider-crank, forced response, governor, errors.

Every tolerance below is derived, not tuned; the comment at each assertion
says from what.  The numbers measured when these tests were written are in
the docstrings (MuJoCo 4.0.1, 2-core machine).

Integrator error laws used (``y = ω h``, ζ the mode's damping ratio; notes
§1, re-derived here from the amplification factors):

* RK4: per step ``z = R(λh)``, ``R(x) = 1 + x + x²/2 + x³/6 + x⁴/24``, so
  ``ln R(x) = x − x⁵/120 + x⁶/144 − x⁷/336 + …``; on an undamped mode
  ``arg R(iy) / y − 1 = −y⁴/120 + y⁶/336 + O(y⁸)`` and
  ``|R(iy)|² = 1 − y⁶/72 + y⁸/576`` (exact).  With damping (x = y e^{i(π/2 + asin ζ)})
  there is no first-order ζ term: ``δf_d/f_d = −y⁴/120`` + terms bounded by
  ``y⁶/336 + ζy⁵/24 + ζ²y⁴/10``.
* implicitfast (semi-implicit Euler, joint damping implicit): per mode
  ``v' = (v − hω²q)/(1 + 2ζy)``, ``q' = q + hv'``; ``δf_d/f_d = y²/24 − ζy/2``
  + terms bounded by ``3y⁴/640 + ζy³/16 + 7ζ²y²/12 + ζ³y/2`` (series of
  ``cos θ = (1 + α − y²α)/(2√α)``, ``α = 1/(1 + 2ζy)``).

(The bounds on the neglected terms were checked against the exact discrete
eigenvalues on a grid y ≤ 0.75, ζ ≤ 0.08: worst remainder/bound 1.09, so the
tests use 1.5 × bound.)
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from vproto.lumped.excitation import excited_orders
from vproto.model import slider_crank
from vproto.assets import example_model
from vproto.errors import ModelError, SimulationError
from vproto.lumped.twin import LumpedTwin
from vproto.model.kinds.damper import Damper
from vproto.model.kinds.excitation import Excitation
from vproto.model.machine import Governor, Inertia, Machine, Shaft
from vproto.model.files import load_machine
from vproto.mujoco.build import build_spec
from vproto.sim.runtime import SimConfig, simulate

pytestmark = pytest.mark.mujoco


# ---------------------------------------------------------------- shared models and runs

@pytest.fixture(scope="module")
def i4():
    return load_machine(example_model("i4_crank"))


@pytest.fixture(scope="module")
def i4_runs(i4):
    """The I4 with all its controllers (model governor, gas pressure, cylinder damping) at the
    default accuracy setting (RK4, h ≤ 8e-5 s), 6 working cycles from the periodic start."""
    return {rpm: simulate(i4, SimConfig(rpm=rpm, cycles=6)) for rpm in (1500.0, 3000.0, 6000.0)}


def _chain(i4: Machine, beta: float = 0.0) -> Machine:
    """The I4's lumped stations without cylinders or governor (rigid-body mode kept); shaft damping
    ``c = β k`` (stiffness-proportional, so the undamped mode shapes decouple the damped chain exactly)."""
    return Machine(name=f"i4_chain_beta{beta:g}", inertias=i4.inertias,
                   shafts=tuple(replace(s, damping=beta * s.stiffness) for s in i4.shafts))


def _free_run(machine: Machine, integrator: str, h: float, angles, speeds, n: int, every: int = 1,
              energy: bool = False):
    """Step the bare MuJoCo model (no driver, no callback) from node angles/speeds; sample node
    angles, speeds (and MuJoCo's total mechanical energy) every ``every`` steps."""
    b = build_spec(machine, timestep=h, integrator=integrator, driver=False)
    model = b.compile()
    if energy:
        model.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    data = mujoco.MjData(model)
    data.qpos[:] = b.qpos(model, angles)
    data.qvel[:] = b.qvel(model, angles, speeds)
    A = b.node_map(model)
    k = n // every + 1
    th, om, en = np.empty((k, A.shape[0])), np.empty((k, A.shape[0])), np.empty(k)
    for i in range(k):
        if i:
            mujoco.mj_step(model, data, nstep=every)
        th[i], om[i] = A @ data.qpos, A @ data.qvel
        if energy:
            mujoco.mj_forward(model, data)
            en[i] = data.energy[0] + data.energy[1]
    return th, om, en


def _lp2(x: np.ndarray) -> tuple[complex, float]:
    """One damped mode from its samples: ``x[k+1] = a x[k] + b x[k−1]`` by least squares, the
    discrete eigenvalue ``z`` (root of ``z² − a z − b``, Im z > 0) and the measurement's own
    1-sigma error on ``arg z`` (from the fit residual: σ_θ ≈ ρ / (2 √N sin²θ), ρ = rms residual /
    rms signal).  Exact for a single damped sinusoid (checked in the test)."""
    x0, x1, x2 = x[:-2], x[1:-1], x[2:]
    M = np.stack([x1, x0], axis=1)
    (a, b), *_ = np.linalg.lstsq(M, x2, rcond=None)
    rho = float(np.sqrt(np.mean((x2 - M @ [a, b]) ** 2) / np.mean(x1**2)))
    roots = np.roots([1.0, -a, -b])
    z = complex(roots[np.argmax(roots.imag)])
    theta = abs(np.angle(z))
    return z, rho / (2.0 * math.sqrt(x1.size) * math.sin(theta) ** 2) / theta


def _law(integrator: str, y: float, zeta: float) -> tuple[float, float]:
    """(leading error law δf_d/f_d, bound of the neglected terms) — see the module docstring."""
    if integrator == "RK4":
        return -y**4 / 120.0, y**6 / 336.0 + zeta * y**5 / 24.0 + zeta**2 * y**4 / 10.0
    return (y**2 / 24.0 - zeta * y / 2.0,
            3 * y**4 / 640.0 + zeta * y**3 / 16.0 + 7.0 * zeta**2 * y**2 / 12.0 + zeta**3 * y / 2.0)


def _exact_z(integrator: str, omega: float, zeta: float, h: float) -> complex:
    """The discrete eigenvalue the integrator gives a mode (ω, ζ) — exact for a linear chain."""
    if integrator == "RK4":
        x = h * omega * complex(-zeta, math.sqrt(1 - zeta**2))
        return 1 + x + x**2 / 2 + x**3 / 6 + x**4 / 24
    a = 1.0 / (1.0 + 2.0 * zeta * omega * h)
    r = np.roots([1.0, -(1.0 + a - (omega * h) ** 2 * a), a])
    return complex(r[np.argmax(r.imag)])


# ---------------------------------------------------------------- 1. free vibration vs lumped modes

def test_lp2_estimator_is_exact_on_a_damped_sinusoid():
    z = 0.9995 * np.exp(1j * 0.2345)
    x = (2.0 * z ** np.arange(2000) * np.exp(0.3j)).real
    got, err = _lp2(x)
    assert abs(got - z) < 1e-13 and err < 1e-12


@pytest.mark.parametrize("integrator,h,beta", [
    ("RK4", 8e-5, 0.0),            # the default accuracy setting of simulate()
    ("RK4", 8e-5, 6.2e-6),         # ζ1 = 1 %, ζ5 = 7 %
    ("implicitfast", 2e-5, 0.0),
    ("implicitfast", 2e-5, 6.2e-6),
])
def test_free_vibration_frequencies_follow_the_integrator_error_law(i4, integrator, h, beta):
    """Free vibration of the MuJoCo chain (I4 stations, 5 flexible modes 511…3733 Hz, rigid-body mode
    turning at 3000 rev/min) from a twist in all mode shapes; each mode's discrete eigenvalue is
    measured on its modal coordinate (J-orthogonal projection) by a 2-term linear prediction.

    Measured (relative damped-frequency error vs the lumped twin):
    RK4 8e-5 undamped: −3.54e-5 (mode 1, law −3.63e-5), −1.73e-3 (mode 2, law −2.09e-3);
    implicitfast 2e-5: +1.719e-4 (mode 1, law +1.718e-4) … +9.4e-3 (mode 5).  Every mode, also
    the ones beyond the law's range, equals the exact amplification factor to ≤ 1e-12.
    """
    m = _chain(i4, beta)
    twin = LumpedTwin.from_machine(m)
    modes = twin.modes()
    shapes = modes.shapes()
    J = twin.J
    omega_rigid = 3000.0 * math.pi / 30.0
    angles = 1e-3 * shapes.sum(axis=0)
    speeds = np.full(len(J), omega_rigid)
    n = int(round(0.1 / h))
    theta, _, _ = _free_run(m, integrator, h, angles, speeds, n)
    for k, mode in enumerate(modes.modes):
        phi = shapes[k]
        eta = theta @ (J * phi) / (phi @ (J * phi))  # removes the rigid rotation exactly (J-orthogonal)
        z, sigma = _lp2(eta)
        meas_err = 10.0 * sigma + 1e-12  # 10 σ of the estimator plus rounding of the accumulated angle
        w = 2 * math.pi * mode.frequency_hz
        zeta = mode.damping_ratio
        f_d = mode.damped_frequency_hz if zeta else mode.frequency_hz
        rel = np.angle(z) / h / (2 * math.pi * f_d) - 1.0
        y = w * h
        # (a) the MuJoCo step is exactly the integrator's map of the linear mode (all modes)
        z_exact = _exact_z(integrator, w, zeta, h)
        assert abs(z - z_exact) <= 1e-11 + meas_err * abs(np.angle(z)), (k, z, z_exact)
        # (b) where the leading law holds (y ≤ 0.75): measured error = law ± neglected terms ± measurement
        if y <= 0.75:
            law, rest = _law(integrator, y, zeta)
            assert abs(rel - law) <= 1.5 * rest + meas_err, (k, rel, law, rest)
    # (c) the target (first mode within 0.1 %) at the default setting, with the law's margin: < 1e-4
    if integrator == "RK4" and h == 8e-5:
        z1, _ = _lp2(theta @ (J * shapes[0]) / (shapes[0] @ (J * shapes[0])))
        f1 = modes.modes[0].damped_frequency_hz if beta else modes.modes[0].frequency_hz
        assert abs(np.angle(z1) / h / (2 * math.pi * f1) - 1.0) < 1e-4


# ---------------------------------------------------------------- 2. energy

@pytest.mark.parametrize("h", [8e-5, 4e-5])
def test_energy_conserved_without_damping_and_forcing(i4, h):
    """Undamped, unforced chain turning at 3000 rev/min with a 1e-3 rad twist in the first mode,
    0.5 s = 256 periods of the 511 Hz mode.

    * MuJoCo's energy (mj_energyPos + mj_energyVel) equals the lumped twin's ½ωᵀJω + ½θᵀKθ to rounding;
    * the angular momentum (the rigid mode, z = 1 exactly) is conserved to rounding;
    * the total energy drifts as RK4's amplification factor says: per step the mode's energy is
      multiplied by ``|R(iy)|² = 1 − y⁶/72 + y⁸/576``, so after n steps
      ``ΔE = −E_vib (1 − (1 − y⁶/72)^n)`` with the y⁸ term as the tolerance.

    Measured at h = 8e-5: ΔE = −2.44 % of the vibration energy = −1.9e-7 of the total energy
    (law: −2.46 %); at h = 4e-5: −0.078 % (law −0.078 %; it scales as h⁵: 32× less per second).
    MuJoCo vs twin energy: 1e-11 J of 6771 J; angular momentum drift 1e-14.  The numerical damping
    is Δζ = y⁵/144 = 8e-6 on the first mode, against its physical 4.3 % in the I4.
    """
    m = _chain(i4)
    twin = LumpedTwin.from_machine(m)
    mode = twin.modes().modes[0]
    phi = twin.modes().shapes()[0]
    J = twin.J
    S, k_shaft, _ = twin.shaft_operator  # potential from the twists: θᵀKθ of absolute angles would cancel
    omega = 3000.0 * math.pi / 30.0
    n = int(round(0.5 / h))
    th, om, e_mj = _free_run(m, "RK4", h, 1e-3 * phi, np.full(len(J), omega), n, every=50, energy=True)
    e_twin = 0.5 * np.einsum("ij,j,ij->i", om, J, om) + 0.5 * ((th @ S.T) ** 2) @ k_shaft
    e_total = e_twin[0]
    e_vib = e_total - 0.5 * (J @ om[0]) ** 2 / J.sum()  # minus the energy of the rigid rotation
    assert np.max(np.abs(e_mj - e_twin)) <= 1e-12 * e_total  # same energy, both ways
    L = om @ J
    assert np.max(np.abs(L - L[0])) <= 1e-13 * abs(L[0])
    y = 2 * math.pi * mode.frequency_hz * h
    steps = np.arange(len(e_twin)) * 50
    law = -e_vib * (1.0 - (1.0 - y**6 / 72.0) ** steps)
    rest = e_vib * steps * y**8 / 576.0  # the exact factor's next term, summed over the steps
    rounding = 1e-13 * e_total * np.sqrt(steps + 1)
    drift = e_twin - e_total
    assert np.all(np.abs(drift - law) <= 1.5 * rest + rounding)
    assert drift[-1] < 0  # RK4 only ever removes energy from an undamped mode


# ---------------------------------------------------------------- 3. slider-crank

def _connect_R(i4: Machine, h: float) -> tuple[float, float]:
    """(efc_R of the connect rows, solref time constant) of the compiled I4 model at step h."""
    b = build_spec(i4, timestep=h, integrator="RK4", driver=True)
    model = b.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    eq = model.equality(b.cylinder_equality[i4.cylinders[0].name]).id
    rows = [i for i in range(data.nefc) if data.efc_type[i] == mujoco.mjtConstraint.mjCNSTR_EQUALITY
            and data.efc_id[i] == eq]
    return float(np.max(data.efc_R[rows])), float(model.eq_solref[eq][0])


@pytest.mark.parametrize("rpm", [1500.0, 3000.0, 6000.0])
def test_piston_position_follows_exact_slider_crank(i4, i4_runs, rpm):
    """Piston slide vs ``x(θ) = r cos θc + sqrt(l² − (r sin θc − e)²)`` at the simulated throw angle.

    The soft ``connect`` behaves like an axial rod spring: in constraint space
    ``r̈ + (2/tc) ṙ + r/tc² = −R f`` (R = MuJoCo's regulariser efc_R = (1−d)/d · diagApprox,
    tc = solref[0] = 5 h), a critically damped filter whose impulse response is ≥ 0 and integrates
    to tc², so ``|r| ≤ R tc² max|f|``: a spring of stiffness ``k_c = 1/(R tc²)``.  f is the rod force
    ``f_z = F_gas + m_p ẍ`` along the cylinder over cos β, and the residual along the axis picks up
    ``|r_z| + tan β |r_y| ≤ |r| / cos β``: bound ``= R tc² max|F_gas + m_p ẍ| / cos²β_max``.

    Measured: R = 8.59e-3 (its diagApprox is dominated by the 4 g rod small-end mass, so
    R ≈ 34× (1−d)/m_p), k_c = 7.3e8 N/m — about a real steel rod's EA/l; residual 37 µm at
    1500 rev/min (86 % of the bound, rod force 28 kN), 33 µm at 3000, 20 µm at 6000.
    """
    r = i4_runs[rpm]
    h = r.meta["timestep"]
    R, tc = _connect_R(i4, h)
    k_c = 1.0 / (R * tc * tc)
    assert 1e8 < k_c < 1e10  # the same order as a real rod's axial stiffness (EA/l ≈ 5e8 N/m)
    worst = 0.0
    for c in i4.cylinders:
        th = r[f"node/{c.at}/angle"] - c.tdc_angle
        w = r[f"node/{c.at}/speed"]
        alpha = np.gradient(w, r.time)
        x = r[f"cylinder/{c.name}/piston_position"]
        x_exact = slider_crank.piston_position(th, c.throw, c.rod_length, c.eccentricity)
        x_acc = slider_crank.d2x_dtheta2(th, c.throw, c.rod_length, c.eccentricity) * w**2 + \
            slider_crank.dx_dtheta(th, c.throw, c.rod_length, c.eccentricity) * alpha
        f_rod = r[f"cylinder/{c.name}/piston_force"] + 0.99 * c.reciprocating_mass * x_acc
        cos2 = 1.0 - ((c.throw + abs(c.eccentricity)) / c.rod_length) ** 2
        bound = np.max(np.abs(f_rod)) / k_c / cos2
        err = np.max(np.abs(x - x_exact))
        assert err <= bound, (c.name, err, bound)
        worst = max(worst, err)
    assert worst == pytest.approx(np.max(r["constraint/loop/residual"]), rel=1e-12)
    assert worst < r.meta.get("max_residual", 5e-4)


def test_gas_torque_on_the_crank_from_the_simulated_piston_force(i4, i4_runs):
    """Virtual work through the MuJoCo mechanism at the simulated states (3000 rev/min, one cycle):
    a unit rotation of the throw (other nodes held), with rod and piston moving as MuJoCo's
    connect Jacobian (site Jacobians, ``J_c v = 0``) allows, turns the kernel's generalised gas force
    (−F on the slide) into the crank torque ``−F v_piston``.  It equals
    ``slider_crank.gas_torque(θc, F)`` up to the loop's open geometry: the rod angle is off by at most
    ``residual / (l cos β)``, changing dx/dθ by ``r · δβ / cos²β`` (bound 3.0e-4 of F·r with the 33 µm
    residual; measured 2.3e-5).  The force F itself is what the kernel applied (kernel_torques at the
    same state: 4e-15 relative).
    """
    from vproto.sim.kernel import kernel_torques
    from vproto.sim.runtime import default_controllers, kernel_plan

    r = i4_runs[3000.0]
    h = r.meta["timestep"]
    b = build_spec(i4, timestep=h, integrator="RK4", driver=True)
    model = b.compile()
    data = mujoco.MjData(model)
    cfg = SimConfig(rpm=3000.0, cycles=1)
    kplan = kernel_plan(i4, b, model, default_controllers(i4, cfg))
    drv = int(model.jnt_dofadr[model.joint(b.driver_joint).id])
    hinge = {n: int(model.jnt_dofadr[model.joint(b.node_joint[n]).id]) for n in i4.node_names}
    children = {n: [c for c in i4.node_names if b.node_parent[c] == n] for n in i4.node_names}
    S = r.meta["samples_per_cycle"]
    worst_t, worst_f = 0.0, 0.0
    residual = float(np.max(r["constraint/loop/residual"]))
    for i in range(len(r.time) - S, len(r.time), 5):
        q = r.qpos[i]
        angles = [r[f"node/{n}/angle"][i] for n in i4.node_names]
        speeds = [r[f"node/{n}/speed"][i] for n in i4.node_names]
        v = b.qvel(model, angles, speeds)
        v[drv] = r["driver/driver/speed"][i]
        gen = kernel_torques(kplan, q, v)
        data.qpos[:] = q
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        for c in i4.cylinders:
            F = r[f"cylinder/{c.name}/piston_force"][i]
            pj = int(model.jnt_dofadr[model.joint(b.cylinder_piston_joint[c.name]).id])
            rj = int(model.jnt_dofadr[model.joint(b.cylinder_rod_joint[c.name]).id])
            worst_f = max(worst_f, abs(-gen[pj] - F) / max(abs(F), 1.0))
            jac = []
            for site in (f"{c.name}/small_end", f"{c.name}/piston_pin"):
                jp = np.zeros((3, model.nv))
                mujoco.mj_jacSite(model, data, jp, None, model.site(site).id)
                jac.append(jp)
            Jc = jac[0] - jac[1]
            u = np.zeros(model.nv)
            u[hinge[c.at]] = 1.0  # the throw's absolute angle +1, every other node's held
            for ch in children[c.at]:
                u[hinge[ch]] -= 1.0
            sol, *_ = np.linalg.lstsq(Jc[:, [rj, pj]], -Jc @ u, rcond=None)
            u[rj], u[pj] = sol
            torque = float(gen[pj] * u[pj])  # virtual work of the kernel's slide force along the loop motion
            th = r[f"node/{c.at}/angle"][i] - c.tdc_angle
            want = float(slider_crank.gas_torque(th, F, c.throw, c.rod_length, c.eccentricity))
            cosb2 = 1.0 - ((c.throw + abs(c.eccentricity)) / c.rod_length) ** 2
            tol = abs(F) * c.throw * (residual / (c.rod_length * math.sqrt(cosb2))) / cosb2 + 1e-9 * abs(F) * c.throw
            assert abs(torque - want) <= tol, (c.name, i, torque, want, tol)
            worst_t = max(worst_t, abs(torque - want) / (abs(F) * c.throw + 1e-300))
    assert worst_f <= 1e-9


# ---------------------------------------------------------------- 4. forced response vs the sweep

def _linear_train(governor: Governor | None) -> Machine:
    """4 inertias, shaft damping and an absolute [[damper]], orders 2, 4, 6 at three nodes
    (modes 230 / 549 / 722 Hz, ζ 4.6 / 7.3 / 4.8 %)."""
    return Machine(
        name="linear_train",
        inertias=(Inertia(name="a", inertia=0.02), Inertia(name="b", inertia=0.05),
                  Inertia(name="c", inertia=0.04), Inertia(name="d", inertia=0.3)),
        shafts=(Shaft(name="s1", between=("a", "b"), stiffness=2e5, damping=6.0),
                Shaft(name="s2", between=("b", "c"), stiffness=3e5, damping=4.0),
                Shaft(name="s3", between=("c", "d"), stiffness=2.5e5, damping=3.0)),
        elements=(Damper(at="a", damping=8.0),
                  Excitation(at="b", order=2.0, amplitude=80.0),
                     Excitation(at="c", order=4.0, amplitude=40.0, phase=0.7),
                     Excitation(at="a", order=6.0, amplitude=15.0, phase=-1.2)),
        governor=governor,
    )


def _linear_solution(m: Machine, rpm: float, gov: dict | None) -> np.ndarray:
    """Order phasors of the lumped twin with the governor's spring and damper added at its node."""
    twin = LumpedTwin.from_machine(m)
    W = rpm * math.pi / 30.0
    out = []
    for n in (2.0, 4.0, 6.0):
        w = n * W
        F = np.zeros(len(m.node_names), complex)
        for x in m.of_kind("excitation"):
            if x.order == n:
                F[m.node_names.index(x.at)] += x.amplitude * np.exp(1j * x.phase)
        Z = twin.K - w * w * np.diag(twin.J) + 1j * w * twin.C
        if gov is not None:
            g = m.node_names.index(gov["at"])
            Z[g, g] += gov["stiffness"] + 1j * w * gov["damping"]
        out.append(np.linalg.solve(Z, F))
    return np.array(out)


def _integrator_tolerance(m: Machine, rpm: float, h: float) -> np.ndarray:
    """Per order: Σ_k 2 δ_k D_k — the response change when each mode's frequency is off by RK4's
    δ_k = (ω_k h)⁴/120 (ω_k² moves by 2δ_k ω_k², amplified by D_k = ω_k² / |ω_k² − ω² + 2iζω_kω|)."""
    modes = LumpedTwin.from_machine(m).modes().modes
    W = rpm * math.pi / 30.0
    out = []
    for n in (2.0, 4.0, 6.0):
        w = n * W
        s = 0.0
        for md in modes:
            wk = 2 * math.pi * md.frequency_hz
            s += 2 * (wk * h) ** 4 / 120 * wk**2 / abs(wk**2 - w**2 + 2j * md.damping_ratio * wk * w)
        out.append(s)
    return np.array(out)


@pytest.mark.parametrize("rpm", [2700.0, 3000.0, 4000.0])
def test_steady_state_orders_match_the_sweep(rpm):
    """Damped linear train, harmonic [[excitation]]s (orders 2, 4, 6, one near each resonance at some
    speed), a soft model governor (1 Hz, ζ 0.5); start from rest twist-free ("rigid"), 10 cycles
    discarded, 10 analysed.

    * time domain = linear theory including the governor, per order within
      ``3 Σ_k 2δ_k D_k + 1e-5`` of the largest phasor (RK4 modal frequency errors times their
      dynamic amplification; 1e-5 for what the quadratic drift terms of the fit leave of the slow
      governor mode).  Measured 2e-6 … 1.2e-4 (the bound is 1.2e-3 … 1.9e-3);
    * against the sweep (which has no governor) the amplitudes differ by exactly the governor's
      influence (its spring and damper in the linear solution) ± the above: measured max 0.97 %
      at 3000 rev/min, 0.11 % at 2700, 0.33 % at 4000 — within the issue's 3 %.
    """
    from vproto.lumped.governor import tuned_governor
    from vproto.lumped.order_analysis import order_analysis
    from vproto.lumped.sweep import sweep

    base = _linear_train(None)
    k, c = tuned_governor(base, 1.0, 0.5, at="d")
    m = _linear_train(Governor(at="d", stiffness=k, damping=c))
    r = simulate(m, SimConfig(rpm=rpm, cycles=20, start="rigid"))
    o = order_analysis(r, m, orders=excited_orders(m), discard=10)
    assert o.orders == (2.0, 4.0, 6.0) and o.cycles == 10
    X_sweep = sweep(m, [rpm]).response[0]
    X_gov = _linear_solution(m, rpm, r.meta["governor"])
    tol = 3 * _integrator_tolerance(m, rpm, r.meta["timestep"]) + 1e-5
    scale = np.abs(X_gov).max(axis=1)
    assert np.all(np.abs(o.response - X_gov).max(axis=1) <= tol * scale)
    gov_influence = np.abs(np.abs(X_gov) / np.abs(X_sweep) - 1)
    rel = np.abs(np.abs(o.response) / np.abs(X_sweep) - 1)
    assert np.all(rel <= gov_influence + (tol * scale)[:, None] / np.abs(X_sweep))
    assert np.all(rel <= 0.03)  # the acceptance tolerance
    # shaft torques: the same phasors through the shafts' k and c
    S, ks, cs = LumpedTwin.from_machine(m).shaft_operator
    W = rpm * math.pi / 30.0
    T_gov = np.array([(S @ X_gov[j]) * (ks + 1j * n * W * cs) for j, n in enumerate(o.orders)])
    assert np.all(np.abs(o.shaft_torque - T_gov).max(axis=1) <= tol * np.abs(T_gov).max(axis=1))


def test_without_a_governor_the_hold_leaves_every_order_phasor_as_the_sweep_has_it():
    """The same train without a model governor gets the cycle-mean hold (a torque constant over
    each cycle): the order phasors (amplitude and phase) equal the sweep's within the integrator
    bound.  With the former default governor (a spring and damper at 1 % of the lowest excited
    frequency) node 'a' at order 2 was 12 % off, where its rigid-body and elastic parts nearly
    cancel (|X| = 6.7e-5 rad).  Measured ≤ 3e-5 of the largest phasor."""
    from vproto.lumped.order_analysis import order_analysis
    from vproto.lumped.sweep import sweep

    rpm = 3000.0
    m = _linear_train(None)
    r = simulate(m, SimConfig(rpm=rpm, cycles=20, start="rigid"))
    assert r.meta["governor"] is None and r.meta["mean_speed_hold"]["at"] == "d"
    o = order_analysis(r, m, orders=excited_orders(m), discard=12)
    X_sweep = sweep(m, [rpm]).response[0]
    tol = 3 * _integrator_tolerance(m, rpm, r.meta["timestep"]) + 1e-5
    scale = np.abs(X_sweep).max(axis=1)
    assert np.all(np.abs(o.response - X_sweep).max(axis=1) <= tol * scale)


# ---------------------------------------------------------------- 5. governor

def _cycle_means(r, label: str) -> np.ndarray:
    S = r.meta["samples_per_cycle"]
    th, t = r[label], r.time
    n = (len(t) - 1) // S
    return np.array([(th[(k + 1) * S] - th[k * S]) / (t[(k + 1) * S] - t[k * S]) for k in range(n)])


@pytest.mark.parametrize("rpm", [1500.0, 3000.0, 6000.0])
def test_governor_holds_the_mean_speed(i4_runs, rpm):
    """I4 with the model's governor: after the first (start-up) cycle every working cycle's mean
    speed of every node is within 0.5 % of the set speed.  Measured: ≤ 6.0e-4 (1500), 5.7e-4
    (3000; 1.1e-4 from the third cycle on), 1.3e-4 (6000); the first cycle −1.8 % / −0.46 % /
    +0.05 % (the periodic start is the linear steady state; the slider-crank's variable inertia
    makes the real one differ)."""
    r = i4_runs[rpm]
    W = rpm * math.pi / 30.0
    assert np.all(r["driver/driver/speed"] == W)  # the driver turns at exactly the set speed
    for node in ("nose", "throw1", "throw4", "flywheel"):
        means = _cycle_means(r, f"node/{node}/angle")
        assert np.all(np.abs(means[1:] / W - 1) <= 5e-3), (node, means / W - 1)


def test_speed_ramp_follows_the_driver(i4):
    """Run-up 2000 → 3000 rev/min in 0.2 s, held to 0.6 s.

    * the driver follows the commanded profile to one step's acceleration (the kernel switches the
      ramp off at the stage where Ω_ref reaches the end speed): ``|Ω_ref − Ω(t)| ≤ a h``;
    * the flywheel's cycle-mean speed follows the rigid train's response to the driver: inertia
      ``ΣJ`` (mean reciprocating inertia included), the governor's spring and damper plus the
      cylinder reference damping (all relative to the driver) and the cycle-mean gas torque at the
      current speed.  Tolerance 0.2 % of the speed after the first cycle (what the rigid model
      leaves out: the start-up transient of the periodic start, the variable inertia).  Measured:
      ≤ 3.5e-4 (2e-3 in the first cycle); the flywheel lags the driver by up to 4 % during the ramp
      and overshoots by 0.65 % after it, recovering with the slow pole k_g / Σc = 0.7 /s (the
      cylinders' reference damping, 6 N m s/rad, dominates the governor's 0.75).
    """
    from scipy.integrate import solve_ivp

    from vproto.lumped.excitation import cylinder_torque

    r0, r1, T = 2000.0, 3000.0, 0.2
    r = simulate(i4, SimConfig(rpm=r0, rpm_end=r1, ramp_time=T, duration=0.6))
    h = r.meta["timestep"]
    W0, W1 = r0 * math.pi / 30, r1 * math.pi / 30
    a = (W1 - W0) / T
    t = r.time
    w_drv = r["driver/driver/speed"]
    ideal = np.where(t < T, W0 + a * t, W1)
    assert np.max(np.abs(w_drv - ideal)) <= a * h * (1 + 1e-9)
    th_drv = r["driver/driver/angle"]
    th_fly = r["node/flywheel/angle"]
    g = i4.governor
    J = float(LumpedTwin.cached(i4).J.sum())
    c_tot = g.damping + sum(c.damping for c in i4.cylinders) + sum(d.damping for d in i4.of_kind("damper"))
    grid = np.arange(720) * (4 * math.pi / 720)
    speeds = np.linspace(1500.0, 3500.0, 41)
    t_mean = np.array([sum(cylinder_torque(c, s, grid, inertia=False).mean() for c in i4.cylinders) for s in speeds])

    def rhs(tt, y):  # y = (θ_drv − θ, ω)
        wd = W0 + a * tt if tt < T else W1
        return [wd - y[1], (np.interp(y[1] * 30 / math.pi, speeds, t_mean) + g.stiffness * y[0]
                            + c_tot * (wd - y[1])) / J]

    sol = solve_ivp(rhs, (0.0, t[-1]), [-np.interp(r0, speeds, t_mean) / g.stiffness, W0], dense_output=True,
                    rtol=1e-10, atol=1e-12, max_step=1e-3)
    edges = [0]
    for i in range(1, len(t)):
        if th_drv[i] - th_drv[edges[-1]] >= 4 * math.pi:
            edges.append(i)
    assert len(edges) > 10
    for i0, i1 in zip(edges[1:-1], edges[2:]):  # after the first cycle
        dt = t[i1] - t[i0]
        w_sim = (th_fly[i1] - th_fly[i0]) / dt
        w_mod = ((th_drv[i1] - sol.sol(t[i1])[0]) - (th_drv[i0] - sol.sol(t[i0])[0])) / dt
        assert abs(w_sim / w_mod - 1) <= 2e-3, (t[i0], w_sim, w_mod)


# ---------------------------------------------------------------- 6. bad configuration

def test_too_large_timestep_is_refused_naming_the_stiffest_mode(i4):
    with pytest.raises(SimulationError) as exc:
        simulate(i4, SimConfig(rpm=3000.0, cycles=1, timestep=3e-4))
    msg = str(exc.value)
    f_max = LumpedTwin.cached(i4).modes().frequencies_hz[-1]
    assert f"{f_max:.0f} Hz" in msg and "stiffest mode" in msg
    assert "--dt" in msg and "at most" in msg  # the remedy, with a step
    # the step it proposes is accepted
    h_ok = float(msg.split("at most ")[1].split(" s")[0])
    simulate(i4, SimConfig(rpm=3000.0, cycles=0.05, timestep=h_ok))


def test_accuracy_warning_names_the_expected_first_mode_error(i4):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        simulate(i4, SimConfig(rpm=3000.0, cycles=0.05, timestep=6e-5, integrator="implicitfast"))
    msgs = [str(x.message) for x in w if "first mode" in str(x.message)]
    assert msgs and "0.1 %" in msgs[0] and "RK4" in msgs[0]


def test_misfire_of_an_unknown_cylinder(i4):
    with pytest.raises(ModelError) as exc:
        simulate(i4, SimConfig(rpm=3000.0, cycles=1, misfire=("cyl9",)))
    assert "misfire" in str(exc.value) and "cyl9" in str(exc.value) and "cyl1" in str(exc.value)


def test_misfire_needs_motored_tables(i4):
    c = replace(i4.cylinders[0], motored_pressure=None)
    m = replace(i4, cylinders=(c,) + i4.cylinders[1:])
    with pytest.raises(ModelError, match="motored_pressure"):
        simulate(m, SimConfig(rpm=3000.0, cycles=1, misfire=("cyl1",)))


@pytest.mark.parametrize("kwargs,field", [
    (dict(cycles=2, duration=0.1), "cycles"),
    (dict(), "cycles"),
    (dict(cycles=-1), "cycles"),
    (dict(duration=float("nan")), "duration"),
    (dict(cycles=1, integrator="discrete"), "integrator"),
    (dict(cycles=1, rpm_end=3000.0), "rpm_end"),
    (dict(cycles=1, timestep=0.0), "timestep"),
    (dict(cycles=1, start="cold"), "start"),
])
def test_bad_config_is_a_model_error(kwargs, field):
    with pytest.raises(ModelError) as exc:
        SimConfig(rpm=3000.0, **kwargs)
    assert f"field '{field}'" in str(exc.value) and "expected" in str(exc.value)
    with pytest.raises(ModelError):
        SimConfig(rpm=-5.0, cycles=1)


# ---------------------------------------------------------------- 7. divergence

@pytest.mark.parametrize("fraction,check", [(0.97 * 0.9, True), (0.97, False)])
def test_step_just_under_the_limit_runs(i4, fraction, check):
    """The check refuses ω_max h > 0.9 × 2.78 (RK4's limit on the imaginary axis); just under it, and
    with the check off just under RK4's own limit, the run is stable: finite, the loops closed
    (residual 53 / 64 µm measured, the connect's stiffness scales as 1/h²)."""
    f_max = LumpedTwin.cached(i4).modes().frequencies_hz[-1]
    h = fraction * 2.78 / (2 * math.pi * f_max)
    r = simulate(i4, SimConfig(rpm=3000.0, cycles=2, timestep=h, check_timestep=check))
    assert r.meta["timestep"] <= h and np.all(np.isfinite(r.data))
    assert np.max(r["constraint/loop/residual"]) < 1e-4
    assert np.max(np.abs(_cycle_means(r, "node/flywheel/angle")[1:] / (100 * math.pi) - 1)) < 5e-3


@pytest.mark.parametrize("h", [1.3e-4, 2e-4, 4e-4])
def test_divergence_is_reported_with_cause_and_remedy(i4, h):
    """Above RK4's limit (ω_max h = 3.0, 4.6, 9.3 > 2.78) with the step check off: the run stops with
    a SimulationError (no NaN result) naming what broke — the slider-crank loop opening, MuJoCo's
    bad-acceleration warning, or a node at 20× the driver speed — and the remedy (halve --dt).
    The process-global control callback is released: the next run works."""
    with pytest.raises(SimulationError) as exc:
        simulate(i4, SimConfig(rpm=3000.0, cycles=2, timestep=h, check_timestep=False))
    msg = str(exc.value)
    assert "halve --dt" in msg
    assert any(s in msg for s in ("diverged", "loop opened", "MuJoCo warned"))
    assert "t = " in msg  # when
    r = simulate(i4, SimConfig(rpm=3000.0, cycles=0.05))
    assert np.all(np.isfinite(r.data))


def test_loop_break_up_is_reported(i4):
    """A residual limit below what the soft connect gives (33 µm at 3000 rev/min) stops the run."""
    with pytest.raises(SimulationError, match=r"loop opened by .* mm .*limit 0\.001 mm.*halve --dt"):
        simulate(i4, SimConfig(rpm=3000.0, cycles=1, max_residual=1e-6))
