"""MuJoCo build: topology choices, slider-crank kinematics, export round trip, smoke runs.

Tolerance policy: geometry and static closure are exact to rounding
(1e-12 and below); time-domain constraint tracking uses the bounds measured
in the project notes for solref (2·dt, 1) / solimp 0.9999 (µm on the piston,
1e-6 relative on the gear speed ratio).
"""

from __future__ import annotations

import math
import shutil
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from vproto.model import slider_crank
from vproto.errors import BuildError
from vproto.lumped.twin import tuned_damper_stiffness
from vproto.model.kinds.damper import Damper
from vproto.model.machine import Gear, Inertia, Machine, Shaft, TunedDamper
from vproto.mujoco.meshes import build_meshes, generate_meshes, stl_bytes
from vproto.mujoco.build import SOLIMP, MujocoBuild, build_spec, constraint_solref, export_mjcf, gear_solref

pytestmark = pytest.mark.mujoco


def geared_machine() -> Machine:
    """Motor → bull gear driving two pinions; pinion 1's shaft carries gear3 meshing a wheel → load."""
    return Machine(
        name="geared",
        inertias=(
            Inertia(name="motor", inertia=2.0),
            Inertia(name="bull", inertia=0.3),
            Inertia(name="pinion1", inertia=0.02),
            Inertia(name="comp1", inertia=0.05),
            Inertia(name="gear3", inertia=0.01),
            Inertia(name="wheel", inertia=0.08),
            Inertia(name="load", inertia=0.4),
            Inertia(name="pinion2", inertia=0.015),
            Inertia(name="comp2", inertia=0.04),
        ),
        shafts=(
            Shaft(name="m-b", between=("motor", "bull"), stiffness=2e6, damping=20.0),
            Shaft(name="p1-c1", between=("pinion1", "comp1"), stiffness=3e5, damping=3.0),
            Shaft(name="p1-g3", between=("pinion1", "gear3"), stiffness=4e5),
            Shaft(name="w-l", between=("wheel", "load"), stiffness=1e6, damping=5.0),
            Shaft(name="p2-c2", between=("pinion2", "comp2"), stiffness=2.5e5, damping=1.0),
        ),
        gears=(
            Gear(between=("bull", "pinion1"), ratio=-3.0),
            Gear(between=("bull", "pinion2"), ratio=-4.5),
            Gear(between=("gear3", "wheel"), ratio=-0.4),
        ),
        elements=(Damper(at="comp1", damping=2.0), Damper(at="bull", damping=1.0), Damper(at="motor", damping=0.5)),
    )


def loop_machine() -> Machine:
    """Shafts a-b, b-c, c-a (a loop) and two parallel shafts c-d."""
    return Machine(
        name="loop",
        inertias=tuple(Inertia(name=n, inertia=j) for n, j in (("a", 0.1), ("b", 0.05), ("c", 0.08), ("d", 0.2))),
        shafts=(
            Shaft(name="ab", between=("a", "b"), stiffness=1e5, damping=1.0),
            Shaft(name="bc", between=("b", "c"), stiffness=2e5, damping=2.0),
            Shaft(name="ca", between=("c", "a"), stiffness=1.5e5),
            Shaft(name="cd1", between=("c", "d"), stiffness=3e5, damping=0.5),
            Shaft(name="cd2", between=("c", "d"), stiffness=1e5),
        ),
    )


def eccentric(machine: Machine) -> Machine:
    """The I4 with cylinder and pin offsets (e from −13 to +17 mm)."""
    cyls = tuple(replace(c, offset=0.01 * (i - 1.5), pin_offset=0.002) for i, c in enumerate(machine.cylinders))
    return replace(machine, name=machine.name + "_offset", cylinders=cyls)


def tendon_coefs(model: mujoco.MjModel, name: str) -> dict[str, float]:
    t = model.tendon(name).id
    adr, num = model.tendon_adr[t], model.tendon_num[t]
    return {model.joint(int(model.wrap_objid[k])).name: float(model.wrap_prm[k]) for k in range(adr, adr + num)}


# ---------------------------------------------------------------- topology

def test_nodes_are_bodies_with_inertia_on_the_body(i4_damper):
    b = build_spec(i4_damper)
    m = b.compile()
    for n in i4_damper.node_names:
        body = m.body(b.node_body[n])
        assert body.inertia[0] == pytest.approx(i4_damper.inertia_of(n), rel=1e-15)
        assert body.inertia[1] == body.inertia[2] >= body.inertia[0] / 2.0  # sensible disk transverse value
        np.testing.assert_array_equal(body.ipos, 0.0)
        np.testing.assert_array_equal(body.iquat, [1.0, 0.0, 0.0, 0.0])
        j = m.joint(b.node_joint[n])
        assert j.type[0] == mujoco.mjtJoint.mjJNT_HINGE
        np.testing.assert_array_equal(m.jnt_axis[j.id], [1.0, 0.0, 0.0])
        assert m.dof_armature[m.jnt_dofadr[j.id]] == 0.0
    # the visual geoms add no inertia: body inertia is exactly the node value
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0) and np.all(m.geom_group == 2)


def test_shafts_form_nested_hinges_with_shaft_stiffness(i4):
    b = build_spec(i4, formulation="relative")
    m = b.compile()
    assert b.node_parent["nose"] is None
    assert m.body(b.node_body["nose"]).parentid[0] == 0  # root hinged to the world
    for s in i4.shafts:
        kind, jname = b.shaft_element[s.name]
        assert kind == "joint"
        parent, child = s.between
        assert b.node_parent[child] == parent and jname == b.node_joint[child]
        assert m.jnt_stiffness[m.joint(jname).id] == s.stiffness
        assert m.body(child).parentid[0] == m.body(parent).id
    assert m.jnt_stiffness[m.joint(b.node_joint["nose"]).id] == 0.0


def test_loop_shafts_are_tendons_over_absolute_angles():
    mc = loop_machine()
    b = build_spec(mc, formulation="relative")
    m = b.compile()
    assert b.node_parent == {"a": None, "b": "a", "c": "a", "d": "c"}
    assert b.shaft_element["bc"] == ("tendon", "bc/twist")
    assert b.shaft_element["cd2"] == ("tendon", "cd2/twist")
    # abs(b) − abs(c) = (a + b) − (a + c): the shared ancestor cancels, no duplicate joints
    assert tendon_coefs(m, "bc/twist") == {"b/hinge": 1.0, "c/hinge": -1.0}
    assert tendon_coefs(m, "cd2/twist") == {"d/hinge": -1.0}
    assert m.tendon_stiffness[m.tendon("bc/twist").id] == 2e5
    assert m.tendon_damping[m.tendon("bc/twist").id] == 2.0


def test_gears_use_joint_equality_between_roots_else_tendon_equality():
    mc = geared_machine()
    b = build_spec(mc, timestep=1e-5, formulation="relative")
    m = b.compile()
    roots = {n for n, p in b.node_parent.items() if p is None}
    assert roots == {"bull", "pinion1", "wheel", "pinion2"}  # first gear node of each shaft line
    eq = m.equality(b.gear_equality["gear bull-pinion1"])
    assert eq.type[0] == mujoco.mjtEq.mjEQ_JOINT
    assert m.joint(int(eq.obj1id[0])).name == "pinion1/hinge" and m.joint(int(eq.obj2id[0])).name == "bull/hinge"
    np.testing.assert_array_equal(eq.data[:5], [0.0, -3.0, 0.0, 0.0, 0.0])
    eq3 = m.equality(b.gear_equality["gear gear3-wheel"])
    assert eq3.type[0] == mujoco.mjtEq.mjEQ_TENDON  # gear3 hangs off pinion1's shaft
    assert tendon_coefs(m, "gear3/angle") == {"gear3/hinge": 1.0, "pinion1/hinge": 1.0}
    for e in b.gear_equality.values():
        np.testing.assert_allclose(m.equality(e).solref, gear_solref(1e-5, "implicitfast"))
        np.testing.assert_allclose(m.equality(e).solimp, SOLIMP)
    assert constraint_solref(1e-5, "implicitfast") == (2e-5, 1.0)
    assert constraint_solref(1e-5, "RK4") == (5e-5, 1.0)
    assert gear_solref(1e-5, "implicitfast") == (2e-5, 1.0)
    assert gear_solref(1e-5, "RK4") == (1e-5, 1.0)  # below MuJoCo's refsafe floor: the flag is off
    rk4 = build_spec(mc, timestep=1e-5, integrator="RK4").compile()
    assert rk4.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_REFSAFE
    np.testing.assert_allclose(rk4.equality(b.gear_equality["gear gear3-wheel"]).solref, (1e-5, 1.0))


def test_absolute_dampers_on_root_joint_or_angle_tendon():
    mc = geared_machine()
    b = build_spec(mc, formulation="relative")
    m = b.compile()
    assert m.dof_damping[m.jnt_dofadr[m.joint("bull/hinge").id]] == 1.0  # root: joint damping
    assert m.tendon_damping[m.tendon("comp1/angle").id] == 2.0
    assert tendon_coefs(m, "comp1/angle") == {"comp1/hinge": 1.0, "pinion1/hinge": 1.0}
    assert m.tendon_damping[m.tendon("motor/angle").id] == 0.5
    # the motor hinge itself carries the shaft damping (relative), not the absolute damper
    assert m.dof_damping[m.jnt_dofadr[m.joint("motor/hinge").id]] == 20.0


def test_cylinder_damping_on_throw_absolute_speed(i4):
    b = build_spec(i4, formulation="relative")
    m = b.compile()
    for c in i4.cylinders:
        t = m.tendon(b.node_tendon[c.at])
        assert m.tendon_damping[t.id] == c.damping
        assert set(tendon_coefs(m, t.name)) == {b.node_joint[a] for a in b.ancestors(c.at)}


def test_tuned_damper_ring_is_child_of_hub(i4_damper):
    b = build_spec(i4_damper, formulation="relative")
    m = b.compile()
    (td,) = i4_damper.tuned_dampers
    assert b.node_parent[td.name] == td.at
    j = m.joint(b.tuned_damper_joint[td.name])
    k = tuned_damper_stiffness(i4_damper)[td.name]
    assert m.jnt_stiffness[j.id] == pytest.approx(k, rel=1e-15)
    wd = math.sqrt(k / td.ring_inertia)
    assert m.dof_damping[m.jnt_dofadr[j.id]] == pytest.approx(k / (td.dynamic_magnifier * wd), rel=1e-15)
    np.testing.assert_allclose(m.body(td.name).inertia[0], td.ring_inertia, rtol=1e-15)


def test_explicit_tuned_damper_stiffness_is_used(i4):
    mc = replace(i4, tuned_dampers=(TunedDamper(name="ring", at="nose", ring_inertia=3e-3, dynamic_magnifier=3.5,
                                                stiffness=2.0e4),))
    b = build_spec(mc, formulation="relative")
    m = b.compile()
    assert m.jnt_stiffness[m.joint(b.tuned_damper_joint["ring"]).id] == 2.0e4


def test_info_names_the_machine_element(i4):
    b = build_spec(i4)
    assert "shaft 'K1'" in b.spec.joint("throw2/hinge").info
    assert "cylinder 'cyl3'" in b.spec.body("cyl3/rod").info
    assert "slider-crank" in b.spec.equality("cyl3/loop").info


# ---------------------------------------------------------------- slider-crank kinematics

@pytest.mark.parametrize("offset", [False, True])
def test_crank_pin_on_cylinder_axis_at_tdc(i4, offset):
    mc = eccentric(i4) if offset else i4
    b = build_spec(mc)
    m = b.compile()
    d = mujoco.MjData(m)
    for c in mc.cylinders:
        d.qpos[:] = b.qpos(m, b.rigid_node_angles(c.tdc_angle))
        mujoco.mj_forward(m, d)
        pin = d.site(f"{c.name}/crank_pin").xpos - d.body(c.at).xpos
        np.testing.assert_allclose(pin, [0.0, 0.0, c.throw], atol=1e-15)


@pytest.mark.parametrize("offset", [False, True])
def test_piston_position_matches_exact_slider_crank(i4, offset):
    """Turn the crank in small steps from qpos0 (only the node angles are set), close the loops by
    Gauss-Newton on MuJoCo's own constraint residuals over the rod and piston dofs, and compare the
    piston with x(θ) = r cos θ + √(l² − (r sin θ − e)²) at 12 crank angles."""
    mc = eccentric(i4) if offset else i4
    b = build_spec(mc)
    m = b.compile()
    m.opt.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    d = mujoco.MjData(m)
    free = [m.jnt_dofadr[m.joint(j).id] for c in mc.cylinders
            for j in (b.cylinder_rod_joint[c.name], b.cylinder_piston_joint[c.name])]
    node_dofs = [m.jnt_qposadr[m.joint(b.node_joint[n]).id] for n in mc.node_names]
    worst = 0.0
    checks = set(range(5, 121, 10))  # θ = 0.5, 1.5, ... 11.5 rad (almost two turns)
    for k in range(1, 121):
        theta = 0.1 * k
        exact_q = b.qpos(m, b.rigid_node_angles(theta))
        d.qpos[node_dofs] = exact_q[node_dofs]  # crank angle set; rods and pistons from the previous step
        for _ in range(30):
            mujoco.mj_forward(m, d)
            J = d.efc_J[: d.nefc * m.nv].reshape(d.nefc, m.nv)[:, free]
            step = np.linalg.lstsq(J, -d.efc_pos[: d.nefc], rcond=None)[0]
            d.qpos[free] += step
            if np.max(np.abs(step)) < 1e-15:
                break
        if k not in checks:
            continue
        mujoco.mj_forward(m, d)
        assert np.max(np.abs(d.efc_pos[: d.nefc])) < 1e-14
        for c in mc.cylinders:
            x = d.joint(b.cylinder_piston_joint[c.name]).qpos[0]
            xe = slider_crank.piston_position(theta - c.tdc_angle, c.throw, c.rod_length, c.eccentricity)
            worst = max(worst, abs(x - xe))
            assert d.site(f"{c.name}/piston_pin").xpos[2] == pytest.approx(x, abs=1e-15)
        # the closed-form qpos of the build (rod angles wrapped to (−π, π]) is the same configuration
        np.testing.assert_allclose(np.remainder(d.qpos - exact_q + np.pi, 2 * np.pi) - np.pi, 0.0, atol=1e-12)
    assert worst < 1e-12


def test_initial_state_has_no_constraint_violation(i4):
    b = build_spec(eccentric(i4))
    m = b.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert np.max(np.abs(d.efc_pos[: d.nefc])) < 1e-15


def spin(b: MujocoBuild, m: mujoco.MjModel, omega: float, theta: float = 0.0) -> mujoco.MjData:
    """Data of the rigid train at crank angle θ turning at ω (geared nodes follow their ratios)."""
    d = mujoco.MjData(m)
    angles = b.rigid_node_angles(theta)
    unit = b.rigid_node_angles(1.0)
    d.qpos[:] = b.qpos(m, angles)
    d.qvel[:] = b.qvel(m, angles, {n: omega * unit[n] for n in unit})
    mujoco.mj_forward(m, d)
    return d


def test_consistent_initial_speed_satisfies_velocity_constraints(i4):
    b = build_spec(eccentric(i4))
    m = b.compile()
    m.opt.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    d = spin(b, m, 600.0, theta=0.4)
    J = d.efc_J[: d.nefc * m.nv].reshape(d.nefc, m.nv)
    assert np.max(np.abs(J @ d.qvel)) < 1e-12 * 600.0


def test_piston_tracks_exact_formula_while_running(i4):
    """Free run from 6000 rev/min for 15 ms (a revolution; cylinder damping slows it), implicitfast
    dt = 2e-5, solref (2dt, 1), solimp 0.9999.  The notes measured 4.1 µm at dt = 1e-5; the violation
    scales with dt², so ≈ 16 µm here (measured 15 µm with the offsets); bound 30 µm."""
    b = build_spec(eccentric(i4))
    m = b.compile()
    omega = 6000 * 2 * np.pi / 60
    d = spin(b, m, omega)
    A = b.node_map(m)
    worst = 0.0
    for _ in range(750):
        mujoco.mj_step(m, d)
        theta = A @ d.qpos[: m.nv]
        for c in b.machine.cylinders:
            x = d.joint(b.cylinder_piston_joint[c.name]).qpos[0]
            th = theta[b.machine.node_names.index(c.at)]
            worst = max(worst, abs(x - slider_crank.piston_position(th - c.tdc_angle, c.throw, c.rod_length,
                                                                     c.eccentricity)))
    assert np.all(d.warning.number == 0)
    assert float(A[0] @ d.qpos[: m.nv]) > 2.0 * np.pi  # it did turn
    assert worst < 3e-5, worst


def test_gear_speed_ratio_in_simulation():
    """Drive the motor with 500 N m from rest: absolute node speeds keep the gear ratios (1e-6 relative)."""
    mc = geared_machine()
    b = build_spec(mc, timestep=1e-5)
    m = b.compile()
    d = mujoco.MjData(m)
    A = b.node_map(m)
    idx = {n: i for i, n in enumerate(mc.node_names)}
    d.qfrc_applied[:] = A[idx["motor"]] * 500.0  # a torque on the motor's absolute angle
    for _ in range(2000):
        mujoco.mj_step(m, d)
    w = A @ d.qvel
    assert abs(w[idx["bull"]]) > 1.0
    for g in mc.gears:
        a, bb = g.between
        assert w[idx[bb]] == pytest.approx(g.ratio * w[idx[a]], rel=1e-6)
    assert np.all(d.warning.number == 0)


def test_no_warnings_after_1000_unforced_steps(i4_damper):
    for mc in (i4_damper, eccentric(i4_damper), geared_machine(), loop_machine()):
        b = build_spec(mc)
        m = b.compile()
        d = spin(b, m, 300.0, theta=0.2)
        d.qvel[:] += 1e-2 * np.sin(np.arange(m.nv))  # some twist vibration on top (violates loops slightly)
        for _ in range(1000):
            mujoco.mj_step(m, d)
        assert np.all(d.warning.number == 0), [mujoco.mjtWarning(i).name for i in np.flatnonzero(d.warning.number)]
        assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))


# ---------------------------------------------------------------- export

def _same_model(m1: mujoco.MjModel, m2: mujoco.MjModel) -> None:
    for f in ("body_inertia", "body_mass", "body_pos", "body_quat", "body_ipos", "body_iquat", "body_parentid",
              "jnt_type", "jnt_axis", "jnt_stiffness", "qpos0", "qpos_spring", "dof_damping", "dof_armature",
              "tendon_stiffness", "tendon_damping", "tendon_lengthspring", "wrap_prm", "site_pos",
              "eq_type", "eq_obj1id", "eq_obj2id", "eq_objtype", "eq_data", "eq_solref", "eq_solimp"):
        np.testing.assert_array_equal(getattr(m1, f), getattr(m2, f), err_msg=f)
    assert m1.opt.timestep == m2.opt.timestep and m1.opt.integrator == m2.opt.integrator
    np.testing.assert_array_equal(m1.opt.gravity, m2.opt.gravity)


@pytest.mark.parametrize("which", ["i4_damper", "geared"])
def test_export_reload_round_trip(tmp_path, i4_damper, which):
    mc = eccentric(i4_damper) if which == "i4_damper" else geared_machine()
    b = build_spec(mc)
    m1 = b.compile()
    scene = export_mjcf(mc, tmp_path / mc.name)
    m2 = mujoco.MjModel.from_xml_path(str(scene))
    m3 = mujoco.MjModel.from_xml_path(str(tmp_path / mc.name / f"{mc.name}.xml"))
    assert m2.ngeom == m1.ngeom + 1  # the scene adds the floor only
    _same_model(m1, m2)
    _same_model(m1, m3)
    d1, d2 = spin(b, m1, 400.0, 0.3), spin(b, m2, 400.0, 0.3)
    d1.qvel[:] += 1e-2 * np.cos(np.arange(m1.nv))
    d2.qvel[:] = d1.qvel
    for _ in range(300):
        mujoco.mj_step(m1, d1)
        mujoco.mj_step(m2, d2)
    np.testing.assert_allclose(d2.qpos, d1.qpos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d2.qvel, d1.qvel, rtol=0, atol=1e-12 * np.max(np.abs(d1.qvel)))


def test_exported_folder_loads_on_its_own(tmp_path, i4_damper):
    export_mjcf(i4_damper, tmp_path / "made")
    moved = shutil.copytree(tmp_path / "made", tmp_path / "elsewhere" / "i4")
    shutil.rmtree(tmp_path / "made")
    model = mujoco.MjModel.from_xml_path(str(moved / "scene.xml"))
    assert model.nmesh == len(build_meshes(i4_damper))
    text = (moved / f"{i4_damper.name}.xml").read_text()
    assert '<compiler angle="radian" meshdir="assets"' in text
    assert "<!-- shaft 'K0' between 'nose' and 'throw1'" in text  # provenance of each element
    assert sorted(p.name for p in (moved / "assets").iterdir()) == sorted(
        f"{n}.stl" for n in build_meshes(i4_damper))
    readme = (moved / "README.md").read_text()
    for n in i4_damper.node_names:
        assert f"| `{n}` |" in readme
    assert "examples/i4_crank_damper.toml" in readme or "i4_crank_damper.toml" in readme
    assert "floor" in (moved / "scene.xml").read_text()


def test_meshdir_writes_stl_files_and_compiles(tmp_path, i4):
    b = build_spec(i4, meshdir=tmp_path / "meshes")
    m = b.compile()
    assert sorted(p.name for p in (tmp_path / "meshes").iterdir()) == sorted(b.mesh_files.values())
    np.testing.assert_array_equal(m.body_inertia, build_spec(i4).compile().body_inertia)


def test_meshes_are_deterministic_and_closed(tmp_path, i4_damper):
    a = generate_meshes(i4_damper, tmp_path / "a")
    b = generate_meshes(i4_damper, tmp_path / "b")
    assert a.keys() == b.keys()
    for name in a:
        assert a[name].read_bytes() == b[name].read_bytes()
    for mesh in build_meshes(geared_machine()).values():
        assert mesh.volume > 0
    assert stl_bytes(build_meshes(i4_damper)["nose_pulley"])[:80] == bytes(80)


# ---------------------------------------------------------------- errors

@pytest.mark.validation
def test_build_errors_are_clear(i4):
    with pytest.raises(BuildError, match=r"integrator: expected 'implicitfast', 'Euler', 'implicit' or 'RK4'"):
        build_spec(i4, integrator="discrete")
    with pytest.raises(BuildError, match=r"timestep: expected a positive time step \[s\], got -1"):
        build_spec(i4, timestep=-1.0)
    # a node named like a generated element: MuJoCo's compile error comes back as a BuildError
    clash = replace(i4, inertias=i4.inertias + (Inertia(name="cyl1/rod", inertia=1.0),),
                    shafts=i4.shafts + (Shaft(name="X", between=("flywheel", "cyl1/rod"), stiffness=1.0),))
    with pytest.raises(BuildError, match=r"machine 'i4_crank': MuJoCo could not compile the model: .*cyl1/rod"):
        build_spec(clash)
    assert issubclass(BuildError, ValueError)
