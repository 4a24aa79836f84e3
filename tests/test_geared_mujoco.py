"""Elastic meshes and bearings in MuJoCo (issue 13, the time-domain half): the build (wheels on their
bearing slides), the linearisation against the lumped twin on generated trains, the kernel's tooth law
against its linearisation, small-amplitude time response against the pitch-error sweep, a free backlash
impact's energy, the prescribed torques' time plumbing, the geared-set studies and their refusals."""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose

import vproto
from vproto import Inertia, Machine, Mesh, LumpedTwin
from vproto.errors import BuildError, ModelError
from vproto.lumped.geared import pitch_error_frequency, pitch_error_response, shaft_torque_amplitude
from vproto.mujoco.build import build_spec
from vproto.mujoco.linearise import linearize_build, mesh_jacobian, mujoco_modes
from vproto.sim.elements.drive_torque import DriveTorque
from vproto.sim.elements.mesh import GearMeshes
from vproto.sim.elements.reference_damping import ReferenceDamping
from vproto.sim.kernel import kernel_torques
from vproto.sim.runtime import SimConfig, kernel_plan, simulate

from _trains import meshed_train


@pytest.fixture(scope="module")
def geared():
    return vproto.load("geared_compressor")


def lock_in(t: np.ndarray, x: np.ndarray, f: float) -> complex:
    """The complex amplitude of ``x`` at ``f`` [Hz] by least squares over the samples (with a mean and a
    linear trend: a node angle turns with the train)."""
    A = np.column_stack([np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t), np.ones_like(t), t - t.mean()])
    c = np.linalg.lstsq(A, x, rcond=None)[0]
    return complex(c[0], -c[1])


# the build ------------------------------------------------------------------------------------------

def test_wheels_hinge_on_bearing_slides(geared):
    b = build_spec(geared)
    model = b.compile()
    assert b.formulation == "absolute"  # bearings: every wheel on its slide, hinged to the world
    joints = [model.joint(i).name for i in range(model.njnt)]
    assert joints == ["motor/hinge", "gear/slide", "gear/hinge", "pinion/slide", "pinion/hinge",
                      "compressor/hinge", "turbine/hinge"]
    (ra, rb) = geared.meshes[0].pitch_radius
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    assert_allclose(d.xpos[model.body("pinion").id] - d.xpos[model.body("gear").id], [0.0, ra + rb, 0.0], atol=1e-12)
    # +y presses the teeth together on both sides: x × (towards the partner)
    assert_allclose(model.jnt_axis[model.joint("gear/slide").id], [0, 0, 1])
    assert_allclose(model.jnt_axis[model.joint("pinion/slide").id], [0, 0, -1])
    for br in geared.bearings:
        j = model.joint(f"{br.at}/slide").id
        assert model.jnt_stiffness[j] == br.stiffness and model.dof_damping[model.jnt_dofadr[j]] == br.damping
        assert model.body_mass[model.body(br.at).id] == br.mass  # the translating mass
        assert model.body_inertia[model.body(br.at).id][0] == pytest.approx(geared.inertia_of(br.at), rel=1e-12)
    g = mesh_jacobian(b, model, geared.meshes[0].name)
    want = np.zeros(model.nv)
    for name, v in (("gear/hinge", ra), ("pinion/hinge", rb), ("gear/slide", 1.0), ("pinion/slide", 1.0)):
        want[model.jnt_dofadr[model.joint(name).id]] = v
    assert_allclose(g, want, rtol=1e-15)
    # the mesh tendon reads delta; it has no stiffness of its own (the kernel applies the law)
    t = model.tendon(b.mesh_tendon[geared.meshes[0].name]).id
    assert model.tendon_stiffness[t] == 0.0 and model.tendon_damping[t] == 0.0


def test_relative_formulation_is_refused_with_bearings(geared):
    with pytest.raises(BuildError, match=r"\[\[bearing\]\]s builds in the 'absolute' formulation only"):
        build_spec(geared, formulation="relative")
    # without bearings both formulations build
    no_bearings = replace(geared, bearings=(), gear_set=None)
    assert build_spec(no_bearings, formulation="relative").formulation == "relative"


def test_wheel_meshes_have_the_pitch_radius_and_matching_tooth_pitch(geared):
    from vproto.mujoco import meshes

    teeth = meshes.teeth_counts(geared)
    (ra, rb) = geared.meshes[0].pitch_radius
    assert teeth["pinion"] == 20 and teeth["gear"] == round(20 * ra / rb)
    objs = meshes.build_meshes(geared)
    gear = objs["gear_wheel"]
    m = 2 * ra / teeth["gear"]  # module
    r_out = np.max(np.linalg.norm(gear.vertices[:, 1:], axis=1))
    assert r_out == pytest.approx(ra + m, rel=0.02)  # tip circle = pitch radius + one module


def test_export_mjcf_of_a_geared_set_loads(geared, tmp_path):
    from vproto.mujoco.build import export_mjcf

    path = export_mjcf(geared, tmp_path / "set")
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.joint("pinion/slide").type == mujoco.mjtJoint.mjJNT_SLIDE
    tendons = {model.tendon(i).name for i in range(model.ntendon)}  # absolute: the shafts are tendons too
    assert tendons == {"gear-pinion/mesh", "motor_gear/twist", "pinion_compressor/twist", "compressor_turbine/twist"}


# linear: MuJoCo = twin -------------------------------------------------------------------------------

@pytest.mark.parametrize("seed,meshes", [(s, 1 + s % 2) for s in range(8)])
def test_mujoco_linearisation_equals_the_twin(seed, meshes):
    m = meshed_train(seed, meshes=meshes, bearings=seed != 3)
    twin = LumpedTwin.from_machine(m)
    lin = linearize_build(build_spec(m, formulation="absolute", visuals=False))
    assert lin.coordinates == twin.coordinates
    for a, b in ((lin.M, twin.Jr), (lin.K, twin.Kr), (lin.C, twin.Cr)):
        assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())
    mj, lm = mujoco_modes(m, progress=False), twin.modes()
    assert_allclose(mj.frequencies_hz, lm.frequencies_hz, rtol=1e-9)
    assert_allclose(mj.damping_ratios, lm.damping_ratios, rtol=1e-7, atol=1e-12)


def test_mujoco_modes_of_the_example_equal_the_twin(geared):
    mj, lm = mujoco_modes(geared, progress=False), vproto.modes(geared)
    assert mj.node_names == lm.node_names == ("motor", "gear", "pinion", "compressor", "turbine", "gear/y",
                                              "pinion/y")
    assert_allclose(mj.frequencies_hz, lm.frequencies_hz, rtol=1e-10)
    assert_allclose(mj.damping_ratios, lm.damping_ratios, rtol=1e-8)


def test_kernel_tooth_force_jacobian_is_the_linearisation_in_contact(geared):
    m = replace(geared, meshes=(replace(geared.meshes[0], damping=3e4),))  # damping that shows in C
    b = build_spec(m, integrator="RK4", driver=True, visuals=False)
    model = b.compile()
    plan = kernel_plan(m, b, model, [GearMeshes(pitch_error=False)])
    me = m.meshes[0]
    g = mesh_jacobian(b, model, me.name)
    q0 = np.zeros(model.nq)
    q0[model.jnt_qposadr[model.joint("gear/hinge").id]] = (me.backlash / 2 + 2e-5) / me.pitch_radius[0]
    v0 = np.zeros(model.nv)
    assert g @ q0 == pytest.approx(me.backlash / 2 + 2e-5)  # pressed 20 µm beyond the dead band
    h = 1e-9
    K = np.zeros((model.nv, model.nv))
    C = np.zeros((model.nv, model.nv))
    for j in range(model.nv):
        e = np.zeros(model.nv)
        e[j] = h
        K[:, j] = -(kernel_torques(plan, q0 + e, v0) - kernel_torques(plan, q0 - e, v0)) / (2 * h)
        C[:, j] = -(kernel_torques(plan, q0, v0 + e * 1e3) - kernel_torques(plan, q0, v0 - e * 1e3)) / (2e3 * h)
    assert_allclose(K, me.stiffness * np.outer(g, g), rtol=1e-6, atol=1e-6 * me.stiffness)
    assert_allclose(C, me.damping * np.outer(g, g), rtol=1e-5, atol=1e-5 * me.damping)
    # inside the dead band: no force at all
    q1 = q0 * (0.4 * me.backlash / 2) / (g @ q0)
    assert not np.any(kernel_torques(plan, q1, v0 + 0.1))


# time domain at small amplitude = the pitch-error sweep ----------------------------------------------

def _set_loads(m: Machine, torque: float) -> list:
    """Balanced steady torques loading the example's gear: motor drives, compressor absorbs."""
    from vproto.studies.geared import load_sharing

    gs = replace(m.gear_set, full_load_torque=torque)
    return load_sharing(m, gs, 1.0)


@pytest.mark.parametrize("rpm", [1700.0, 1811.0, 1900.0])
def test_time_domain_at_small_amplitude_equals_the_pitch_error_sweep(geared, rpm):
    """From the linear periodic start the run stays on the twin's steady state (teeth in contact): a wrong
    force law would drift from it within the third mode's decay time (0.27 s)."""
    ctrl = [ReferenceDamping(), GearMeshes(), *_set_loads(geared, 80e3)]
    res = simulate(geared, SimConfig(rpm=rpm, duration=1.0, timestep=5e-5, start="periodic"), controllers=ctrl)
    f = float(pitch_error_frequency(geared, rpm)[0])
    sel = res.time >= 0.5
    want = shaft_torque_amplitude(geared, "compressor_turbine", [f], pitch_error_response(geared, [f]))[0]
    got = abs(lock_in(res.time[sel], res["shaft/compressor_turbine/torque"][sel], f))
    assert got == pytest.approx(want, rel=1e-6)  # RK4 at ω h = 0.02: (ω h)^4 / 120 ≈ 1e-9
    assert np.all(res["mesh/gear-pinion/force"] > 0)  # the teeth never part


def test_response_builds_up_from_rest_to_the_sweep(geared):
    """From the static deflection (no oscillation) the response builds up to the twin's amplitude."""
    rpm = 1811.0
    ctrl = [ReferenceDamping(), GearMeshes(), *_set_loads(geared, 80e3)]
    res = simulate(geared, SimConfig(rpm=rpm, duration=3.5, timestep=5e-5, start="static"), controllers=ctrl)
    f = float(pitch_error_frequency(geared, rpm)[0])
    x = res["shaft/compressor_turbine/torque"]
    want = shaft_torque_amplitude(geared, "compressor_turbine", [f], pitch_error_response(geared, [f]))[0]
    early = abs(lock_in(res.time[res.time < 0.25], x[res.time < 0.25], f))
    late = res.time >= 2.5
    got = abs(lock_in(res.time[late], x[late], f))
    assert early < 0.7 * want
    # the build-up transient decays as exp(-zeta w t): exp(-0.0098 * 379 * 2.5) = 1e-4 left at 2.5 s
    assert got == pytest.approx(want, rel=2e-3)


@pytest.mark.parametrize("seed", [0, 1, 2, 5])
def test_generated_trains_time_domain_equals_the_sweep_near_resonance(seed):
    """Random meshed trains (either wheel the larger, bearings on some wheels, light damping), a pitch
    error near a resonance, the mesh preloaded: the MuJoCo run equals the twin's phasors, node by node."""
    base = meshed_train(seed, meshes=1, zeta_scale=0.3)
    me = replace(base.meshes[0], pitch_error=2e-7, pitch_error_order=3.0)
    m = replace(base, meshes=(me,))
    twin = LumpedTwin.from_machine(m)
    u = twin.rigid_motion
    f_res = twin.modes().frequencies_hz[1]  # the second flexible mode
    f = 1.01 * f_res
    rpm = 60.0 * f / (me.pitch_error_order * abs(u[m.node_names.index(me.between[0])]))
    # preload: a torque on the first node and its balance on the last, beyond any oscillation
    names = m.node_names
    first, last = names[0], names[len(names) - 1]
    t0 = 2e-5 * me.stiffness * min(me.pitch_radius)
    ctrl = [ReferenceDamping(), GearMeshes(), DriveTorque(at=first, steady=t0),
            DriveTorque(at=last, steady=-t0 * u[0] / u[names.index(last)])]
    res = simulate(m, SimConfig(rpm=rpm, duration=0.4, timestep=1e-5, start="periodic"), controllers=ctrl)
    assert np.all(np.abs(res["mesh/" + "-".join(me.between) + "/force"]) > 0)
    X = pitch_error_response(m, [f], twin=twin)[0]
    sel = res.time >= 0.2
    for i, n in enumerate(names):
        got = lock_in(res.time[sel], res[f"node/{n}/angle"][sel], f)
        sign = math.copysign(1.0, u[names.index(me.between[0])])  # E sin(order f_a theta_ref)
        assert abs(got - sign * X[i]) <= 1e-5 * np.abs(X[: len(names)]).max(), n


# a free backlash impact --------------------------------------------------------------------------------

def test_free_backlash_impact_conserves_energy_in_mujoco():
    """Two free wheels, undamped teeth with a dead band: they close the gap, bounce off the tooth spring
    and part again; kinetic plus tooth energy stays what it was, and the rigid-body angular momentum
    (r_b J_a ω_a − r_a J_b ω_b, the impulse acting along δ) is conserved."""
    from vproto.controllers.gear_mesh import mesh_potential

    m = Machine(name="impact", inertias=(Inertia(name="a", inertia=0.8), Inertia(name="b", inertia=0.05)),
                meshes=(Mesh(between=("a", "b"), pitch_radius=(0.2, 0.05), stiffness=2e8, backlash=1e-3),))
    # the force is continuous but its slope jumps at the dead band's edges, so RK4 drops to low order at
    # the two crossings: the energy error measured 6e-4 at 20 µs, 2e-4 at 10 µs, 1.1e-6 at 2.5 µs
    b = build_spec(m, integrator="RK4", driver=True, visuals=False, timestep=2.5e-6)
    model = b.compile()
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    plan = kernel_plan(m, b, model, [GearMeshes()])
    ja, jb = (model.jnt_dofadr[model.joint(f"{n}/hinge").id] for n in "ab")
    d.qvel[ja], d.qvel[jb] = 1.0, 2.0  # delta grows at 0.3 m/s: the gap of 0.5 mm closes in 1.7 ms
    from vproto.sim import kernel as native

    me = m.meshes[0]

    def energy() -> float:
        delta = 0.2 * d.qpos[ja] + 0.05 * d.qpos[jb]
        return 0.5 * (0.8 * d.qvel[ja] ** 2 + 0.05 * d.qvel[jb] ** 2) + mesh_potential(delta, me.stiffness, me.backlash)

    def momentum() -> float:
        return 0.05 * 0.8 * d.qvel[ja] - 0.2 * 0.05 * d.qvel[jb]

    e0, p0 = energy(), momentum()
    native.install(model, d, plan)
    deltas = []
    try:
        for _ in range(8000):  # 20 ms
            mujoco.mj_step(model, d)
            deltas.append(0.2 * d.qpos[ja] + 0.05 * d.qpos[jb])
            assert energy() == pytest.approx(e0, rel=1e-5)
    finally:
        native.uninstall()
    deltas = np.array(deltas)
    assert deltas.max() > me.backlash / 2 and deltas[-1] < me.backlash / 2  # contact made and lost again
    assert 0.2 * d.qvel[ja] + 0.05 * d.qvel[jb] == pytest.approx(-0.3, rel=1e-5)  # elastic: the rate reversed
    assert momentum() == pytest.approx(p0, rel=1e-9)


# prescribed torques -----------------------------------------------------------------------------------

def test_switch_on_envelope_core():
    from vproto.controllers.transient_torque import envelope, enveloped_sine

    T = 0.8
    assert envelope(0.0, T) == envelope(T, T) == envelope(-0.1, T) == envelope(1.2 * T, T) == 0.0
    # Simmons' eq. 2 with t in seconds: ½ [1 + sin π(2√t − ½)], the same function at T = 1 s
    for t in (0.01, 0.1, 0.25, 0.5, 0.9):
        assert envelope(t, 1.0) == pytest.approx(0.5 * (1 + math.sin(math.pi * (2 * math.sqrt(t) - 0.5))), abs=1e-15)
    assert envelope(T / 4, T) == pytest.approx(1.0)  # the peak at a quarter of the envelope (0.25 s of 1 s)
    assert envelope(0.99 * T / 4, T) < 1.0 and envelope(1.01 * T / 4, T) < 1.0
    eps = 1e-6  # no step at switch-on: rising linearly with slope π²/T; zero slope at the end
    assert envelope(eps, T) / eps == pytest.approx(math.pi**2 / T, rel=1e-4)
    assert envelope(T - eps, T) / eps < 1e-4
    assert enveloped_sine(T / 4, 4.0, 2 * math.pi * 60.0, T) == pytest.approx(4.0 * math.sin(2 * math.pi * 60 * T / 4))


def test_drive_torque_acts_at_the_simulation_time():
    """A free inertia under a steady torque and a switch-on pulsation: its speed is the time integral of
    the torque over J (the kernel reads mjData.time)."""
    from scipy.integrate import quad

    from vproto.controllers.transient_torque import enveloped_sine

    J = 2.0
    m = Machine(name="free", inertias=(Inertia(name="a", inertia=J),))
    pulse = DriveTorque(at="a", steady=3.0, amplitude=50.0, frequency=20.0, start=0.1, duration=0.3)
    res = simulate(m, SimConfig(rpm=600.0, duration=0.5, timestep=1e-4, start="rigid", check_timestep=False),
                   controllers=[pulse])
    t = res.time[::10]

    def pulsation(x: float) -> float:
        return enveloped_sine(x - 0.1, 50.0, 2 * math.pi * 20.0, 0.3)

    want = [600.0 * math.pi / 30.0 + (3.0 * x + quad(pulsation, 0.0, x, limit=200, epsabs=1e-12)[0]) / J for x in t]
    # RK4 evaluates the torque at each stage's time: exact to its error law (the run: 2e-8 rad/s)
    assert_allclose(res["node/a/speed"][::10], want, rtol=0, atol=1e-6)


# the geared-set studies ---------------------------------------------------------------------------------

def test_gear_set_studies_reproduce_the_papers_findings(geared, tmp_path):
    """A coarse version of `vproto run` on the example: the paper's findings hold."""
    from vproto.output.geared_report import FILES, geared_report

    gs = replace(geared.gear_set, sweep_points=5, sweep_span=1.5, gear_loads=(1.0, 0.05, 0.0), settle_time=3.0)
    m = replace(geared, gear_set=gs)
    s = geared_report(m, tmp_path, progress=False)
    for f in FILES:
        assert (tmp_path / f).stat().st_size > 0
    assert abs(s["resonance_cpm"] / s["twice_motor_speed_cpm"] - 1) < 0.03  # the paper: 3625 against 3560
    assert abs(s["resonance_cpm"] - s["resonance_cpm_twin"]) < 10.0  # the runs find the twin's peak
    assert s["antiphase_compressor_turbine"]
    assert s["largest_oscillating_torque_shaft"] == "compressor_turbine"
    pk = s["peak_coupling_torque_nm"]
    assert pk["switch_on"] < pk["pitch_error"]  # the transient gives less than the sustained excitation
    assert s["load_shift"][0]["separated"] is False and s["load_shift"][1]["separated"] is True
    # the teeth part where the mean tooth force falls below the twin's oscillating tooth force at
    # resonance: the bisection (6 halvings of 1.0 - 0.05) finds that load to its step
    assert_allclose(s["separation_load_fraction"], _separation_of_twin(m, s["resonance_cpm"] / 60.0),
                    atol=0.95 / 2**6)
    assert s["response_ratio_with_separation"] < 1.0  # separation detunes
    assert s["load_shift"][-1]["amplitude_nm"] < 0.1 * pk["pitch_error"]  # zero load: "did not respond at all"
    assert (tmp_path / "bearing_damping.png").stat().st_size > 10_000
    r = vproto.load_result(tmp_path / "geared_set.npz")
    assert r.summary["resonance_cpm"] == s["resonance_cpm"]
    assert len(r.sweep) == 5 and r.resonance_run is not None


def _separation_of_twin(machine, frequency_hz: float) -> float:
    """The gear load fraction at which the twin's tooth-force amplitude at ``frequency_hz`` equals the
    mean tooth force (the motor's share of full load over the gear's pitch radius)."""
    from vproto.lumped.geared import mesh_gradients
    from vproto.studies.geared import full_load_torque

    tw = LumpedTwin.cached(machine)
    me = machine.meshes[0]
    g = mesh_gradients(machine, {c: i for i, c in enumerate(tw.node_names)})[0]
    x = pitch_error_response(machine, [frequency_hz])[0]
    w = 2 * math.pi * frequency_hz
    force = abs((me.stiffness + 1j * w * me.damping) * (g @ x - 1j * me.pitch_error))
    return force * me.pitch_radius[0] / full_load_torque(machine, machine.gear_set)


def test_switch_on_equals_the_linear_twins_transient(geared):
    """The envelope switch-on at full load (the teeth stay in contact: linear) against the lumped twin's
    state-space response to the same torque (scipy lsim from rest, superposed on the static load): the
    coupling's oscillation to 2 % (the runs are sampled at 5 kHz, the twin at 10 kHz; RK4 at 50 us)."""
    from scipy.signal import StateSpace, lsim

    from vproto.lumped.twin import resolved
    from vproto.studies.geared import full_load_torque, oscillating_amplitude, switch_on

    m = resolved(geared)
    gs = m.gear_set
    f0 = 60.5
    run = switch_on(m, gs, f0, tail=0.5)
    period = 1.0 / f0
    td = oscillating_amplitude(run.time, run[f"shaft/{gs.coupling}/torque"], period)
    tw = LumpedTwin.cached(m)
    T, J, K, C = tw.transform, tw.Jr, tw.Kr, tw.Cr
    n, names = J.shape[0], tw.node_names
    Ji = np.linalg.inv(J)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Ji @ K, -Ji @ C]])
    f = np.zeros(len(names))
    f[names.index(gs.motor)] = 1.0
    B = np.concatenate([np.zeros(n), Ji @ (T.T @ f)])[:, None]
    sh = next(x for x in m.shafts if x.name == gs.coupling)
    row = np.zeros(len(names))
    row[names.index(sh.between[0])], row[names.index(sh.between[1])] = sh.stiffness, -sh.stiffness
    out = np.concatenate([row @ T, np.zeros(n)])[None, :]
    t = np.arange(0.0, run.time[-1], 1e-4)
    tau = t - 0.1
    env = np.where((tau > 0) & (tau < 1.0), 0.5 * (1 - np.cos(2 * np.pi * np.sqrt(np.clip(tau, 0, 1)))), 0.0)
    u = gs.switch_on_peak * full_load_torque(m, gs) * env * np.sin(2 * np.pi * f0 * tau)
    _, y, _ = lsim(StateSpace(A, B, out, np.zeros((1, 1))), u, t)
    lin = oscillating_amplitude(t, y, period)
    assert_allclose(td, lin, rtol=0.02)


def test_gear_set_checks(geared, tmp_path):
    from vproto.model.gear_set import GearSet

    with pytest.raises(ModelError, match=r"\[gear_set\].*gear_loads.*decreasing"):
        GearSet(motor="motor", compressor="compressor", turbine="turbine", coupling="x", gear_loads=(0.5, 1.0))
    with pytest.raises(ModelError, match=r"\[gear_set\].*turbine.*three different nodes"):
        GearSet(motor="motor", compressor="motor", turbine="turbine", coupling="x")
    text = (vproto.assets.example_model("geared_compressor")).read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('coupling = "compressor_turbine"', 'coupling = "nowhere"'))
    with pytest.raises(ModelError) as err:
        vproto.load(bad)
    msg = str(err.value)
    assert "bad.toml" in msg and "[gear_set]" in msg and "coupling" in msg and "nowhere" in msg
    bad.write_text(text.replace("sweep_points = 13", "sweep_points = 1"))
    with pytest.raises(ModelError, match="sweep_points"):
        vproto.load(bad)


def test_run_takes_one_geared_set_and_refuses_a_mix(tmp_path):
    from vproto.assets import example_model
    from vproto.output.report import run_report

    with pytest.raises(ModelError, match=r"one geared-set model \(\[gear_set\]\) per `vproto run`"):
        run_report([example_model("geared_compressor"), example_model("i4_crank")], tmp_path / "r", progress=False)
    assert not (tmp_path / "r").exists()  # refused before any work


def test_simulate_cli_runs_a_geared_set(capsys):
    from vproto.cli import main

    assert main(["simulate", "geared_compressor", "--rpm", "1780", "--cycles", "2"]) == 0
    assert "geared_compressor: simulated" in capsys.readouterr().out
