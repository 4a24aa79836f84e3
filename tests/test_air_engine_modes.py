"""The air engine's lumped twin at an operating point (``vproto modes air_engine``), checked against
closed forms from the model file's values, against vproto's own MuJoCo build with the compiled
kernel's forces (continuous-time matrices and the RK4 step as simulated), and through the CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

import vproto
from vproto.model.air_engine_machine import air_engine_of
from vproto.cli import main
from vproto.lumped.air_engine import (
    CONTACTS,
    VALVES,
    air_engine_modes,
    air_engine_twin,
    crank_train_inertia,
    seated_crank_angle,
)
from vproto.model.air_engine import ROCKER_SPRING_STIFFNESS, ROD_GYRATION, SPRING_DAMPING_RATIO

ENGINE = air_engine_of(vproto.load("air_engine"))
SEATED = math.radians(352.5)  # exhaust shut at 180 - 30 + 150 + 45 = 345 deg, intake opens at 360 deg
DWELL = math.radians(72.5)  # intake at full lift: rise 0-45 deg, dwell to 100 deg (duration), return to 145 deg
FLANK = math.radians(120.0)  # intake closing flank: S' != 0, the follower couples to the crank


def _pair(valve):
    """Follower and rocker (reduced to its pushrod end, u = a ψ) on the cam and pushrod contacts: the
    2x2 frequencies [Hz] from the quadratic formula, with ψ = 0."""
    kc, a = valve.contact_stiffness, valve.pushrod_arm
    m1, m2 = valve.follower_mass, valve.rocker_inertia / a**2
    k11, k12, k22 = 2 * kc + valve.follower_spring_stiffness, -kc, kc + ROCKER_SPRING_STIFFNESS / a**2
    tr = k11 / m1 + k22 / m2
    det = (k11 * k22 - k12**2) / (m1 * m2)
    disc = math.sqrt(tr**2 - 4 * det)
    return sorted(math.sqrt(0.5 * (tr + sgn * disc)) / (2 * math.pi) for sgn in (-1, 1))


def _seated_closed_form(engine):
    """Per valve: (valve on its seat, the follower-rocker pair) frequencies [Hz] and the seat mode's ζ."""
    out = {}
    for v in VALVES:
        valve = getattr(engine, f"{v}_valve")
        k = valve.contact_stiffness + valve.spring_stiffness
        c = valve.contact_damping()["seat"] + 2 * SPRING_DAMPING_RATIO * math.sqrt(valve.spring_stiffness
                                                                                  * valve.valve_mass)
        out[v] = (math.sqrt(k / valve.valve_mass) / (2 * math.pi), _pair(valve),
                  c / (2 * math.sqrt(k * valve.valve_mass)))
    return out


# ---------------------------------------------------------------------------------------------
# closed forms
# ---------------------------------------------------------------------------------------------


def test_default_operating_point_is_both_valves_seated():
    assert_allclose(seated_crank_angle(ENGINE), SEATED, rtol=0, atol=1e-12)
    twin = air_engine_twin(ENGINE)
    assert twin.crank_angle == pytest.approx(SEATED)
    assert twin.speed == pytest.approx(200 * math.pi / 30)  # [air_engine_runs] validation_speed
    for v in VALVES:
        valve = getattr(ENGINE, f"{v}_valve")
        f = twin.contact_forces
        assert f[f"{v}/valve"] == 0.0  # the lash is open
        # static balance of each body: seat carries the valve spring's preload (and its own small compression),
        # the pushrod the rocker spring's torque, the cam the follower spring plus the pushrod
        y_v, psi, y_f = twin.qpos[f"{v}/valve"], twin.qpos[f"{v}/rocker"], twin.qpos[f"{v}/follower"]
        assert_allclose(f[f"{v}/seat"], valve.spring_preload + valve.spring_stiffness * y_v, rtol=1e-9)
        assert_allclose(f[f"{v}/push"] * valve.pushrod_arm * math.cos(psi),
                        valve.rocker_preload + ROCKER_SPRING_STIFFNESS * psi, rtol=1e-9)
        assert_allclose(f[f"{v}/cam"], f[f"{v}/push"] + valve.follower_preload
                        + valve.follower_spring_stiffness * y_f, rtol=1e-9)


def test_seated_modes_match_the_closed_forms():
    """Valve on its seat: f = sqrt((k_c + k_s)/m_v)/2π; follower and rocker: the 2x2 chain on the cam and
    pushrod contacts.  rtol 1e-6: the twin keeps the equilibrium rocker angle ψ ≈ 2e-4 rad that the
    closed form sets to 0 (cos ψ − 1 ≈ 2e-8, the pushrod force's curvature term F a sin ψ ≈ 1e-8 of k_c)."""
    res = air_engine_modes(ENGINE)
    assert res.rigid_body_modes == 1  # the crank train turns freely on the base circle
    expected = []
    for v, (f_seat, pair, zeta_seat) in _seated_closed_form(ENGINE).items():
        expected += [f_seat, *pair]
        seat = [m for m in res.modes if m.shape[f"{v}/valve"] == 1.0]
        assert len(seat) == 1
        assert_allclose(seat[0].frequency_hz, f_seat, rtol=1e-9)  # one mass on two springs, no ψ involved
        assert_allclose(seat[0].damping_ratio, zeta_seat, rtol=1e-9)
        others = {n for n in res.node_names if not n.startswith(v)}
        assert all(abs(seat[0].shape[n]) == 0.0 for n in others)  # intake and exhaust do not mix
    assert_allclose(res.frequencies_hz, sorted(expected), rtol=1e-6)
    assert len(res.modes) == 6


def test_crank_train_inertia_at_tdc_closed_form():
    """At TDC the piston stands still (dx/dθ = 0), the rod turns at dα/dθ = −r/l and its centre of mass moves
    at r (1 − rod_com): J = J_crank + J_flywheel + J_cam + m_rod r² (1 − s)² + m_rod (0.3 l)² (r/l)²."""
    g = ENGINE.geometry
    r, l, s = g.crank_radius, g.rod_length, g.rod_com
    J = (g.crank_inertia + g.flywheel_inertia + g.camshaft_inertia + g.rod_mass * (r * (1 - s)) ** 2
         + g.rod_mass * (ROD_GYRATION * l) ** 2 * (r / l) ** 2)
    assert_allclose(crank_train_inertia(ENGINE, 0.0), J, rtol=1e-14)
    # at 90 deg the piston moves at the crank pin's speed r (the rod does not turn): J gains m_p r² and more
    assert crank_train_inertia(ENGINE, math.pi / 2) > J + g.piston_mass * r * r * 0.99


def test_open_valve_train_is_one_chain():
    """At full intake lift the rocker pushes the valve open across the lash: the seat is open, cam, pushrod
    and rocker-on-valve contacts carry the valve spring's force, and the intake modes involve all three
    bodies; the lowest one (follower, rocker and valve in phase) lies below every seated mode."""
    twin = air_engine_twin(ENGINE, crank_angle=DWELL)
    f = twin.contact_forces
    valve = ENGINE.intake_valve
    assert f["intake/seat"] == 0.0 and min(f[f"intake/{c}"] for c in ("cam", "push", "valve")) > 0.0
    y_v = twin.qpos["intake/valve"]
    assert 0.9 * valve.max_valve_lift < y_v < valve.max_valve_lift  # the contacts' compression takes a little
    assert_allclose(f["intake/valve"], valve.spring_preload + valve.spring_stiffness * y_v, rtol=1e-9)
    res = twin.modes()
    low = res.modes[0]
    assert all(low.shape[f"intake/{p}"] > 0.1 for p in ("follower", "rocker", "valve"))
    seated = air_engine_modes(ENGINE)
    assert low.frequency_hz < 0.75 * seated.frequencies_hz[0]
    # the exhaust train, still on its base circle, keeps its seated modes exactly
    ex = [m.frequency_hz for m in res.modes if max(abs(m.shape[n]) for n in res.node_names if "exhaust" in n) == 1]
    assert_allclose(sorted(ex), sorted([_seated_closed_form(ENGINE)["exhaust"][0], *_pair(ENGINE.exhaust_valve)]),
                    rtol=1e-6)


def test_flank_couples_the_follower_to_the_crank():
    twin = air_engine_twin(ENGINE, crank_angle=FLANK)
    i_crank, i_fol = 0, twin.coordinates.index("intake/follower")
    valve = ENGINE.intake_valve
    from vproto.controllers.air_engine import cam_lift

    _, ds, _ = cam_lift(FLANK, valve.timing(0.0))
    assert ds < 0.0  # closing flank
    assert_allclose(twin.K[i_crank, i_fol], -valve.contact_stiffness * ds, rtol=1e-12)  # k ∂δ/∂θ ∂δ/∂y_f
    res = twin.modes()
    assert res.rigid_body_modes == 1 and len(res.modes) == 6


@pytest.mark.parametrize("changes, node, sign", [
    ({"intake_valve.spring_stiffness": 4.0e5}, "intake/valve", +1),   # a stiffer spring: the seat mode rises
    ({"intake_valve.valve_mass": 0.05}, "intake/valve", -1),          # a heavier valve: it falls
    ({"exhaust_valve.contact_stiffness": 2.0e6}, "exhaust/valve", -1),  # softer contacts: every exhaust mode falls
    ({"exhaust_valve.follower_mass": 0.015}, "exhaust/follower", +1),
])
def test_generated_variants_follow_the_closed_forms(changes, node, sign):
    """Varied descriptions (not hard-coded numbers): the twin tracks the closed forms of the changed train,
    leaves the other train alone, and moves the changed mode the way physics says."""
    variant = ENGINE.replace(**changes)
    base, res = air_engine_modes(ENGINE), air_engine_modes(variant)
    cf = _seated_closed_form(variant)
    assert_allclose(res.frequencies_hz, sorted(f for v in VALVES for f in (cf[v][0], *cf[v][1])), rtol=1e-6)
    changed = node.split("/")[0]
    other = "exhaust" if changed == "intake" else "intake"
    for r, e in ((res, variant), (base, ENGINE)):
        assert_allclose(sorted(m.frequency_hz for m in r.modes if any(abs(m.shape[n]) == 1 for n in r.node_names
                                                                      if n.startswith(other))),
                        sorted([_seated_closed_form(e)[other][0], *_pair(getattr(e, f"{other}_valve"))]), rtol=1e-6)

    def top(r):  # the mode whose largest entry is on `node`
        return max(m.frequency_hz for m in r.modes if m.shape[node] == 1.0)
    assert np.sign(top(res) - top(base)) == sign


def test_speed_sets_only_the_crank_damping():
    """The tanh friction has slope M_f/ω_s at rest and none at speed; the valve-train modes do not move."""
    at_rest, at_speed = air_engine_twin(ENGINE, rpm=0.0), air_engine_twin(ENGINE, rpm=200.0)
    f, ld = ENGINE.friction, ENGINE.load
    assert_allclose(at_rest.C[0, 0], (f.constant + ld.constant) / f.smoothing_speed + ld.linear + f.viscous,
                    rtol=1e-12)
    assert_allclose(at_speed.C[0, 0], ld.linear + f.viscous, rtol=1e-12)
    assert_allclose(at_rest.modes().frequencies_hz, at_speed.modes().frequencies_hz, rtol=1e-14)
    with pytest.raises(vproto.UsageError):
        air_engine_twin(ENGINE, rpm=-1.0)


def test_vproto_modes_dispatches_on_the_air_engine():
    res = vproto.modes(ENGINE)
    assert isinstance(res, vproto.ModalResult)
    assert_allclose(res.frequencies_hz, air_engine_modes(ENGINE).frequencies_hz, rtol=0)
    with pytest.raises(vproto.UsageError):
        vproto.modes(ENGINE, engine="mujoco")
    with pytest.raises(vproto.UsageError):
        vproto.modes(vproto.load("i4_crank"), rpm=100.0)


def test_the_twin_imports_no_engine():
    code = ("import json, sys, vproto, vproto.lumped.air_engine as a\n"
            "from vproto.model.air_engine_machine import air_engine_of\n"
            "a.air_engine_modes(air_engine_of(vproto.load('air_engine')))\n"
            "print(json.dumps(sorted({k.split('.')[0] for k in sys.modules} & {'mujoco', 'numba', 'matplotlib', "
            "'rerun'})))\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout.strip().splitlines()[-1]) == []


# ---------------------------------------------------------------------------------------------
# the MuJoCo model: vproto's build with the compiled kernel's forces
# ---------------------------------------------------------------------------------------------


def _mujoco_state(engine, twin):
    """The mechanism as the runs build it, its kernel plan with the gas switched off (piston area 0: V stays
    the clearance, no gas force — the twin leaves the gas out), and the twin's operating point as joint
    positions."""
    from vproto.sim.air_engine import Mechanism

    b = Mechanism.of(engine)
    kd = b.plan
    kd.set("air_cylinder", area=0.0)
    q0 = b.qpos(twin.crank_angle)  # crank, rod, piston, camshaft with the loop closed exactly
    for name in twin.coordinates[1:]:
        q0[b.qadr(name)] = twin.qpos[name]
    act = np.zeros(b.model.na)
    T = engine.gas.wall_temperature
    act[0], act[1] = engine.atmosphere * engine.geometry.clearance_volume / (engine.gas.R * T), T
    return b, kd, q0, act


@pytest.mark.parametrize("theta", [SEATED, DWELL, FLANK], ids=["seated", "dwell", "flank"])
def test_matrices_equal_the_mujoco_model_linearised(theta):
    """M from mj_fullM, K and C by central differences of MuJoCo's passive forces plus the kernel's
    (kernel.probe, the compiled force law), reduced on the null space of the equality constraints'
    Jacobian (slider-crank loop, timing gears) onto the twin's coordinates.  The contact forces are
    piecewise linear and the step (1e-8 m or rad) stays inside every contact state, so the differences
    are exact but for rounding, ulp(200 N)/1e-8 ≈ 3e-6 (N/m or N s/m) against largest entries of 1e7 (K)
    and 4e2 (C): atol 1e-8 of each matrix's largest entry.  The crank's damping is compared at rest
    (rpm 0), the state MuJoCo is evaluated in."""
    import mujoco
    import scipy.linalg


    twin = air_engine_twin(ENGINE, crank_angle=theta, rpm=0.0)
    b, kd, q0, act = _mujoco_state(ENGINE, twin)
    m = b.model.__copy__()
    m.opt.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    d = mujoco.MjData(m)
    nv = m.nv

    def forces(q, v):
        d.qpos[:], d.qvel[:], d.act[:] = q, v, act
        mujoco.mj_forward(m, d)
        return d.qfrc_passive + b.probe(q, v, act)[0]

    h = 1e-8
    K, C = np.zeros((nv, nv)), np.zeros((nv, nv))
    for j in range(nv):
        e = np.zeros(nv)
        e[j] = h
        K[:, j] = -(forces(q0 + e, 0 * e) - forces(q0 - e, 0 * e)) / (2 * h)
        C[:, j] = -(forces(q0, e) - forces(q0, -e)) / (2 * h)
    zero = np.zeros(nv)
    residual = forces(q0, zero)
    d.qpos[:], d.qvel[:] = q0, 0.0
    mujoco.mj_forward(m, d)
    Mf = np.zeros((nv, nv))
    mujoco.mj_fullM(m, d, Mf)
    rows = np.flatnonzero(d.efc_type[: d.nefc] == int(mujoco.mjtConstraint.mjCNSTR_EQUALITY))
    assert float(np.max(np.abs(d.efc_pos[rows]))) < 1e-12  # the loop and the gears closed exactly
    keep = [j for j in range(nv) if j != b.plan.driver]  # the run's driver: a free body, nothing on it
    Mf, K, C = (X[np.ix_(keep, keep)] for X in (Mf, K, C))
    N = scipy.linalg.null_space(d.efc_J[: d.nefc * nv].reshape(d.nefc, nv)[rows][:, keep])
    basis = N @ np.linalg.inv(N[[keep.index(b.dadr(n)) for n in twin.coordinates]])  # the twin's 7 coordinates
    for X, Y in ((Mf, twin.M), (K, twin.K), (C, twin.C)):
        R = basis.T @ X @ basis
        assert_allclose(0.5 * (R + R.T), Y, rtol=0, atol=1e-8 * np.abs(Y).max())
    # the twin's equilibrium is MuJoCo's: no net force on any valve-train joint (1e-9 N against 60-180 N loads)
    assert_allclose([residual[b.dadr(n)] for n in twin.coordinates[1:]], 0.0, atol=1e-9)


def _rk4(z):
    return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24


@pytest.mark.parametrize("theta", [SEATED, DWELL, FLANK], ids=["seated", "dwell", "flank"])
def test_the_rk4_step_as_simulated_has_the_twins_eigenvalues(theta):
    """End to end: the kernel installed as in a run, the Jacobian of one mj_step (RK4, the file's 20 µs)
    by central differences of the whole state (qpos, qvel, gas activations), its eigenvalues μ.  For a
    linear system RK4 maps each continuous eigenvalue λ to R(λh) = 1 + z + z²/2 + z³/6 + z⁴/24; every
    oscillatory eigenvalue of the twin, mapped so, must be one of MuJoCo's to 2e-5 of |λ| (the step
    1e-7 m on the kernel's penalty forces: rounding ulp(F)/eps plus the soft gear constraint's
    coupling on the flank; measured at most 2e-6).  Read back as log(μ)/h, MuJoCo's modes differ from
    the twin's by RK4's own frequency error, about |λh|⁴/120 (6e-4 at 4 kHz): bounded at 2.5x that."""
    import mujoco

    from vproto.sim import kernel

    twin = air_engine_twin(ENGINE, crank_angle=theta, rpm=0.0)
    b, kd, q0, act = _mujoco_state(ENGINE, twin)
    m = b.model
    h = m.opt.timestep
    d = mujoco.MjData(m)
    nq, nv = m.nq, m.nv
    x0 = np.concatenate([q0, np.zeros(nv), act])
    kernel.install(m, d, kd)
    try:
        def step(x):
            d.qpos[:], d.qvel[:], d.act[:] = x[:nq], x[nq:nq + nv], x[nq + nv:]
            d.time = 0.0
            d.qacc_warmstart[:] = 0.0
            mujoco.mj_step(m, d)
            return np.concatenate([d.qpos, d.qvel, d.act])

        eps = 1e-7
        A = np.zeros((x0.size, x0.size))
        for j in range(x0.size):
            e = np.zeros(x0.size)
            e[j] = eps
            A[:, j] = (step(x0 + e) - step(x0 - e)) / (2 * eps)
    finally:
        kernel.uninstall()
    mu = np.linalg.eigvals(A)
    lam_mj = np.log(mu.astype(complex)) / h
    n = twin.M.shape[0]
    S = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(twin.M, twin.K), -np.linalg.solve(twin.M, twin.C)]])
    lam = np.linalg.eigvals(S)
    lam = lam[lam.imag > 1.0]  # the six oscillatory valve-train modes
    assert len(lam) == 6
    for lt in lam:
        mapped = np.log(_rk4(lt * h)) / h
        j = int(np.argmin(np.abs(lam_mj - mapped)))
        assert abs(lam_mj[j] - mapped) < 2e-5 * abs(lt)
        assert abs(lam_mj[j] - lt) < 2.5 * abs(lt * h) ** 4 / 120 * abs(lt) + 2e-5 * abs(lt)


# ---------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------


def test_cli_modes_air_engine_json(capsys):
    assert main(["modes", "air_engine", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"engine", "frequencies_hz", "modes", "rigid_body_modes"}  # the layout of every machine
    assert out["engine"] == "lumped" and out["rigid_body_modes"] == 1
    assert set(out["modes"][0]) == {"frequency_hz", "damping_ratio", "damped_frequency_hz", "shape"}
    nodes = {"crank", "camshaft"} | {f"{v}/{p}" for v in VALVES for p in ("follower", "rocker", "valve")}
    assert all(set(m["shape"]) == nodes for m in out["modes"])
    assert_allclose(out["frequencies_hz"], air_engine_modes(ENGINE).frequencies_hz, rtol=1e-12)
    assert all(0.0 < m["damping_ratio"] < 1.0 for m in out["modes"])


def test_cli_modes_air_engine_options(capsys):
    assert main(["modes", "air_engine", "--crank-angle", "72.5", "--rpm", "300"]) == 0
    text = capsys.readouterr().out
    assert "crank angle 72.5 deg, 300 rev/min" in text and "intake/valve" in text
    assert main(["modes", "air_engine", "--engine", "mujoco"]) == 2
    assert "--engine" in capsys.readouterr().err
    assert main(["modes", "air_engine", "--rpm", "-5"]) == 2
    assert main(["modes", "i4_crank", "--crank-angle", "10"]) == 2
    assert "air-engine model" in capsys.readouterr().err


def test_contact_names():
    assert set(air_engine_twin(ENGINE).contact_forces) == {f"{v}/{c}" for v in VALVES for c in CONTACTS}
