"""Elastic meshes and bearings in the lumped twin (issue 13, linear half): modes and sweeps against an
independent assembly, the rigid-bearing and rigid-tooth limits, the classic single-shaft equivalent,
the shipped example (the MuJoCo half: tests/test_geared_mujoco.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose

from vproto import Bearing, Excitation, Gear, Inertia, Machine, Mesh, Shaft, LumpedTwin
from vproto.errors import ModelError
from vproto.lumped.sweep import sweep
from vproto.model.rigid_motion import rigid_body_mode_count, rigid_motion

from _trains import meshed_train as random_train


def independent(machine: Machine):
    """M, K, C from the energies, written out here: q = node angles then one y per bearing (the bearings'
    order); K_ij = V(e_i + e_j) − V(e_i) − V(e_j) of the quadratic potential, C likewise from the
    dissipation function."""
    nodes = [i.name for i in machine.inertias]
    ys = [b.at for b in machine.bearings]
    n = len(nodes) + len(ys)
    M = np.diag([i.inertia for i in machine.inertias] + [b.mass for b in machine.bearings])

    def th(q, x):
        return q[nodes.index(x)]

    def y(q, x):
        return q[len(nodes) + ys.index(x)] if x in ys else 0.0

    def delta(q, me):
        (a, b), (ra, rb) = me.between, me.pitch_radius
        return ra * th(q, a) + rb * th(q, b) + y(q, a) + y(q, b)

    def V(q, which):  # which: "k" stiffness or "c" damping (the same quadratic forms)
        e = 0.0
        for s in machine.shafts:
            e += 0.5 * (s.stiffness if which == "k" else s.damping) * (th(q, s.between[0]) - th(q, s.between[1])) ** 2
        for b in machine.bearings:
            e += 0.5 * (b.stiffness if which == "k" else b.damping) * y(q, b.at) ** 2
        for me in machine.meshes:
            e += 0.5 * (me.stiffness if which == "k" else me.damping) * delta(q, me) ** 2
        if which == "c":
            for d in machine.of_kind("damper"):
                e += 0.5 * d.damping * th(q, d.at) ** 2
        return e

    def hessian(which):
        E = np.eye(n)
        H = np.empty((n, n))
        for i in range(n):
            for j in range(n):
                H[i, j] = V(E[i] + E[j], which) - V(E[i], which) - V(E[j], which)
        return H

    return M, hessian("k"), hessian("c"), nodes + [f"{b}/y" for b in ys]


def state_space_modes(M, K, C):
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 1e-6]
    lam = lam[np.argsort(np.abs(lam))]
    return np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam)


@pytest.mark.parametrize("seed", range(8))
def test_modes_equal_an_independent_assembly(seed):
    m = random_train(seed, meshes=1 + seed % 2)
    twin = LumpedTwin.from_machine(m)
    M, K, C, names = independent(m)
    assert twin.node_names == tuple(names)
    assert_allclose(twin.M, M, rtol=0, atol=0)
    assert_allclose(twin.K, K, rtol=1e-12, atol=1e-12 * np.abs(K).max())  # sums of the same products
    assert_allclose(twin.C, C, rtol=1e-12, atol=1e-12 * np.abs(C).max())
    w2, vecs = scipy.linalg.eigh(K, M)
    assert rigid_body_mode_count(m) == 1
    f_ref = np.sqrt(w2[1:]) / (2 * np.pi)
    res = twin.modes()
    assert res.rigid_body_modes == 1
    # eigh of the same pencil: agreement to ~1e-9 of the largest frequency (relative eps · ω²max/ω²)
    assert_allclose(res.frequencies_hz, f_ref, rtol=1e-8)
    for k, mode in enumerate(res.modes):  # shapes: the same vector up to scale (simple eigenvalues)
        v = vecs[:, k + 1]
        s = np.array([mode.shape[x] for x in names])
        assert abs(s @ M @ v) ** 2 / ((s @ M @ s) * (v @ M @ v)) == pytest.approx(1.0, abs=1e-8)
    # damped modes: frequencies and damping ratios of the state-space eigenvalues of (M, C, K)
    fd, zeta = state_space_modes(M, K, C)
    assert_allclose([x.frequency_hz for x in res.modes], f_ref, rtol=1e-8)
    assert_allclose(sorted(md.damping_ratio for md in res.modes), sorted(zeta), rtol=1e-5, atol=1e-9)
    # the rigid-body motion is the null vector of K (a mesh turns its nodes like a gear of ratio -r_a/r_b)
    u = twin.rigid_motion
    assert_allclose(K @ u, 0.0, atol=1e-9 * np.abs(K).max())
    assert_allclose(u[:len(m.node_names)], rigid_motion(m), rtol=0, atol=0)
    assert np.all(u[len(m.node_names):] == 0.0)


@pytest.mark.parametrize("seed", range(4))
def test_sweep_equals_a_direct_solve(seed):
    """A harmonic torque on the first node: the twin's sweep response equals the solve of
    (K − ω² M + iω C) x = F of the independent assembly (the free rigid mode split off)."""
    m0 = random_train(100 + seed, meshes=1)
    at = m0.inertias[0].name
    from dataclasses import replace

    m = replace(m0, elements=m0.elements + (Excitation(at=at, order=1.0, amplitude=100.0),))
    M, K, C, names = independent(m)
    rpm = np.array([600.0, 1500.0, 4000.0, 9000.0])
    res = sweep(m, rpm)
    assert res.node_names == tuple(names)
    for i, r in enumerate(rpm):
        w = r * math.pi / 30
        F = np.zeros(len(names), complex)
        F[0] = 100.0
        x = np.linalg.solve(K - w**2 * M + 1j * w * C, F)
        # double precision solves of the same system; relative to the largest response
        assert_allclose(res.response[i, 0], x, rtol=1e-7, atol=1e-9 * np.abs(x).max())


@pytest.mark.parametrize("seed", [3, 5])
def test_bearing_flexible_tends_to_rigid_bearings(seed):
    """As every bearing stiffens, the frequencies of the torsional modes tend to those of the same
    train without [[bearing]] (the shaft centres held); the error falls as 1/k_b."""
    from dataclasses import replace

    m = random_train(seed, meshes=2, zeta_scale=0.0)
    assert m.bearings
    f_rigid = LumpedTwin.from_machine(replace(m, bearings=())).modes().frequencies_hz
    errs = []
    for kb in (1e11, 1e12, 1e13):
        mk = replace(m, bearings=tuple(replace(b, stiffness=kb) for b in m.bearings))
        f = LumpedTwin.from_machine(mk).modes().frequencies_hz
        assert len(f) == len(f_rigid) + len(m.bearings)
        errs.append(float(np.max(np.abs(f[:len(f_rigid)] / f_rigid - 1))))
    assert errs[-1] < 1e-4
    assert errs[0] / errs[1] == pytest.approx(10.0, rel=0.2) and errs[1] / errs[2] == pytest.approx(10.0, rel=0.2)


def compressor_set(kt: float, bearings: bool) -> Machine:
    """The example's topology with round numbers: motor - gear ≈ pinion - compressor - turbine."""
    rg, rp = 0.5, 0.1
    br = (Bearing(at="gear", mass=2000.0, stiffness=2e8), Bearing(at="pinion", mass=120.0, stiffness=1e8))
    return Machine(
        name="set", inertias=(Inertia(name="motor", inertia=1300.0), Inertia(name="gear", inertia=270.0),
                              Inertia(name="pinion", inertia=0.7), Inertia(name="compressor", inertia=21.0),
                              Inertia(name="turbine", inertia=32.0)),
        shafts=(Shaft(name="ms", between=("motor", "gear"), stiffness=2.4e6),
                Shaft(name="pc", between=("pinion", "compressor"), stiffness=2.7e6),
                Shaft(name="ct", between=("compressor", "turbine"), stiffness=4.2e6)),
        meshes=(Mesh(between=("gear", "pinion"), pitch_radius=(rg, rp), stiffness=kt),),
        bearings=br if bearings else ())


def classic_equivalent() -> tuple[Machine, Machine]:
    """The rigid gear of ratio −r_g/r_p, and the single shaft at motor speed: pinion-side inertias and
    stiffnesses times n² (n = r_g / r_p), gear and pinion one inertia."""
    n = 0.5 / 0.1
    geared = Machine(
        name="rigid", inertias=(Inertia(name="motor", inertia=1300.0), Inertia(name="gear", inertia=270.0),
                                Inertia(name="pinion", inertia=0.7), Inertia(name="compressor", inertia=21.0),
                                Inertia(name="turbine", inertia=32.0)),
        shafts=(Shaft(name="ms", between=("motor", "gear"), stiffness=2.4e6),
                Shaft(name="pc", between=("pinion", "compressor"), stiffness=2.7e6),
                Shaft(name="ct", between=("compressor", "turbine"), stiffness=4.2e6)),
        gears=(Gear(between=("gear", "pinion"), ratio=-n),))
    single = Machine(
        name="classic", inertias=(Inertia(name="motor", inertia=1300.0),
                                  Inertia(name="gearbox", inertia=270.0 + 0.7 * n**2),
                                  Inertia(name="compressor", inertia=21.0 * n**2),
                                  Inertia(name="turbine", inertia=32.0 * n**2)),
        shafts=(Shaft(name="ms", between=("motor", "gearbox"), stiffness=2.4e6),
                Shaft(name="pc", between=("gearbox", "compressor"), stiffness=2.7e6 * n**2),
                Shaft(name="ct", between=("compressor", "turbine"), stiffness=4.2e6 * n**2)))
    return geared, single


def test_classic_single_shaft_equivalent_equals_the_full_model_for_rigid_bearings_and_stiff_teeth():
    geared, single = classic_equivalent()
    f_single = LumpedTwin.from_machine(single).modes().frequencies_hz
    # the rigid gear of ratio -r_g/r_p is the classic model exactly (the same eigenproblem, reduced)
    assert_allclose(LumpedTwin.from_machine(geared).modes().frequencies_hz, f_single, rtol=1e-12)
    errs = []
    for kt in (1e11, 1e12, 1e13):  # tooth stiffness [N/m]; r_p² k_t against the 2.7e6 N m/rad shafts
        f = LumpedTwin.from_machine(compressor_set(kt, bearings=False)).modes().frequencies_hz
        assert len(f) == 4  # the three classic modes and the gear-pinion mode on the teeth
        errs.append(float(np.max(np.abs(f[:3] / f_single - 1))))
    assert errs[-1] < 1e-5  # the classic frequencies to 1e-5 at 1e13 N/m
    assert errs[0] / errs[1] == pytest.approx(10.0, rel=0.2) and errs[1] / errs[2] == pytest.approx(10.0, rel=0.2)
    # the classic mode shapes on the shared nodes: the pinion side as its angle / (-n)
    full = LumpedTwin.from_machine(compressor_set(1e13, bearings=False)).modes()
    cls = LumpedTwin.from_machine(single).modes()
    for a, b in zip(full.modes[:3], cls.modes):
        v = np.array([a.shape["motor"], a.shape["gear"], a.shape["compressor"] / -5.0, a.shape["turbine"] / -5.0])
        w = np.array([b.shape[x] for x in ("motor", "gearbox", "compressor", "turbine")])
        assert abs(v @ w) / (np.linalg.norm(v) * np.linalg.norm(w)) == pytest.approx(1.0, abs=1e-6)


def test_mesh_and_bearing_checks():
    base = compressor_set(1e9, bearings=True)
    from dataclasses import replace

    with pytest.raises(ModelError, match="two different node names"):
        replace(base, meshes=(Mesh(between=("gear", "gear"), pitch_radius=(0.5, 0.1), stiffness=1e9),))
    with pytest.raises(ModelError, match="one of the nodes"):
        replace(base, meshes=(Mesh(between=("gear", "nope"), pitch_radius=(0.5, 0.1), stiffness=1e9),))
    with pytest.raises(ModelError, match="a node of a \\[\\[mesh\\]\\]"):
        replace(base, bearings=(Bearing(at="motor", mass=10.0, stiffness=1e8),))
    with pytest.raises(ModelError, match="no other \\[\\[bearing\\]\\]"):
        replace(base, bearings=base.bearings + (Bearing(at="gear", mass=10.0, stiffness=1e8),))
    with pytest.raises(ModelError, match="without a rigid \\[\\[gear\\]\\]"):
        replace(base, gears=(Gear(between=("pinion", "gear"), ratio=-0.2),))
    with pytest.raises(ModelError, match="pitch_radius"):
        Mesh(between=("a", "b"), pitch_radius=(0.5, -0.1), stiffness=1e9)
    with pytest.raises(ModelError, match="stiffness"):
        Mesh(between=("a", "b"), pitch_radius=(0.5, 0.1), stiffness="1e9 N*m/rad")
    # a loop of a mesh and a shaft cannot turn (-r_a/r_b against 1)
    with pytest.raises(ModelError, match="pitch_radius"):
        replace(base, shafts=base.shafts + (Shaft(name="loop", between=("gear", "pinion"), stiffness=1e6),))


def test_mesh_tables_in_a_model_file():
    from vproto.model.files import loads_machine

    text = """
name = "t"
[[inertia]]
name = "a"
inertia = 2.0
[[inertia]]
name = "b"
inertia = 0.1
[[mesh]]
between = ["a", "b"]
pitch_radius = ["370 mm", 0.078]
stiffness = "11.2e9 N/m"
damping = "14.6 N*s/m"
backlash = "0.1 mm"
[[bearing]]
at = "b"
mass = "50 kg"
stiffness = "1e8 N/m"
"""
    m = loads_machine(text, file="t.toml")
    assert m.meshes[0].pitch_radius == pytest.approx((0.37, 0.078))
    assert m.meshes[0].ratio == pytest.approx(-0.37 / 0.078)
    assert m.meshes[0].backlash == pytest.approx(1e-4)
    assert LumpedTwin.from_machine(m).node_names == ("a", "b", "b/y")
    with pytest.raises(ModelError, match="t.toml.*\\[\\[mesh\\]\\].*stiffness.*N/m"):
        loads_machine(text.replace('"11.2e9 N/m"', '"11.2e9 N*m/rad"'), file="t.toml")
    with pytest.raises(ModelError, match="t.toml.*bearing.*at"):
        loads_machine(text.replace('at = "b"', 'at = "x"'), file="t.toml")


# the shipped example ------------------------------------------------------------------------------
MOTOR_RPM = 1780.0  # 4-pole 60 Hz induction motor at full load


def test_the_example_reads_simmons_printed_values():
    """Appendix II as printed, the SI column's lost exponents restored (issue 25): the gear 7.73e3 kg
    ("7.73 kg"), the tooth damping 1.0e3 lb s/ft = 14.6e3 N s/m ("14.6 N sec/m"), the bearings' "x 10^6
    N sec/m" (mantissa lost: 1), full load from "about 7000 lb ft" = "1.4 times full load torque"."""
    import vproto

    m = vproto.load("geared_compressor")
    inertia = {i.name: i.inertia for i in m.inertias}
    assert_allclose(inertia["gear"], 7.73e3 * 0.37**2, rtol=1e-15)
    assert_allclose([b.mass for b in m.bearings], [7.73e3, 134.7], rtol=1e-15)
    assert_allclose(m.meshes[0].damping, 1.0e3 * 4.4482216152605 / 0.3048, rtol=1e-12)  # lbf s/ft exactly
    assert_allclose([b.damping for b in m.bearings], [1.0e6, 1.0e6], rtol=0)
    from vproto.studies.geared import full_load_torque

    lbf_ft = 4.4482216152605 * 0.3048
    at_compressor = full_load_torque(m, m.gear_set) * 130.0 / 523.0
    assert_allclose(at_compressor, 7000.0 / 1.4 * lbf_ft, rtol=2e-5)  # "5.0837 MW": the rating to 5 digits


def test_geared_compressor_example_resonance_near_twice_motor_speed():
    import vproto
    from vproto.lumped.geared import classic_equivalent

    m = vproto.load("geared_compressor")
    res = LumpedTwin.from_machine(m).modes()
    assert res.node_names == ("motor", "gear", "pinion", "compressor", "turbine", "gear/y", "pinion/y")
    assert res.rigid_body_modes == 1
    twice = 2 * MOTOR_RPM / 60.0  # 59.3 Hz; the paper's resonance about 3625 per min = 60.4 Hz
    mode = min(res.modes, key=lambda x: abs(x.frequency_hz - twice))
    assert_allclose(60.0 * mode.frequency_hz, 3625.0, rtol=0.01)  # "about 3625" (60.67 Hz: 3640)
    assert mode.shape["compressor"] * mode.shape["turbine"] < 0  # compressor and turbine in antiphase
    # the compressor moves most, "very little movement in the rest of the system" (Fig. 3, 4); the gear
    # "barely moving" once its mass is read as printed (2000 kg made it swing at -0.49 in the classic model)
    assert mode.shape["compressor"] == 1.0
    assert max(abs(mode.shape[n]) for n in ("motor", "gear")) < 0.05 and abs(mode.shape["pinion"]) < 0.2
    # the classic single-shaft equivalent (rigid gear of ratio -r_g/r_p, rigid bearings): its third mode is
    # the paper's "about 3625, almost exactly twice motor speed" with the 7.73e3 kg gear (2000 kg gave 3793)
    classic = classic_equivalent(m)
    assert classic.gears == (Gear(between=("gear", "pinion"), ratio=m.meshes[0].ratio),) and not classic.bearings
    cres = LumpedTwin.from_machine(classic).modes()
    assert_allclose(60.0 * cres.frequencies_hz[2], 3625.0, rtol=0.002)  # 3626.8
    shape = cres.modes[2].shape
    assert shape["compressor"] * shape["turbine"] < 0 and abs(shape["motor"]) < 0.01


def test_the_bearings_damp_the_resonant_mode_linearly():
    """The bearings' damping is nearly all the resonant mode's damping: lightly damped, its damping ratio
    is proportional to the bearings' damping (ratio 10 for 10 times the damping, to the 2 % the next-order
    terms leave at ζ = 1e-3), and the response is inversely proportional."""
    import vproto
    from vproto.studies.geared import bearing_damping_sensitivity

    m = vproto.load("geared_compressor")
    s = bearing_damping_sensitivity(m, m.gear_set, 2 * MOTOR_RPM / 60.0, dampings=(1e4, 1e5))
    a, b = s["rows"]
    assert_allclose(b["damping_ratio"] / a["damping_ratio"], 10.0, rtol=0.02)
    assert_allclose(a["per_full_load"] / b["per_full_load"], 10.0, rtol=0.02)
    assert s["printed_range_n_s_per_m"] == [1e6, 9.99e6]


def test_lumped_paths_take_meshes_and_bearings(capsys):
    from vproto.cli import main

    assert main(["modes", "geared_compressor"]) == 0
    out = capsys.readouterr().out
    assert "gear/y" in out and "pinion/y" in out
    # the example has no excitation: the sweep refuses, naming it
    assert main(["sweep", "geared_compressor", "--rpm", "1700:1800:50"]) != 0
    assert "excitation" in capsys.readouterr().err
