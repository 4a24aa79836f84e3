"""The absolute-angle MuJoCo formulation (every node hinged to the world, shafts as fixed tendons)
moves exactly like the nested one (twist hinges) on generated trains.

Both integrate the same equations of motion with RK4 from the same state, so they differ only by
round-off in a different summation order and by the gear constraints' soft impedance acting on
joint instead of tendon coordinates (the same solref and the same physical constraint).  Over
2000 steps of a lightly damped train the node speeds agree to 2e-10 of the largest flexible
speed excursion (measured on these cases); we allow 1e-8.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose

import vproto
from vproto.errors import BuildError, ModelError
from vproto.mujoco.build import build_spec, resolve_formulation
from vproto.mujoco.linearise import linearize_build, mujoco_modes
from vproto.sim.runtime import SimConfig, simulate
from tests._trains import geared_train

pytestmark = pytest.mark.mujoco


def _motion(machine, formulation, steps=2000, h=2e-5):
    """Node angles over ``steps`` RK4 steps: the train turning rigidly at 50 rad/s on its first node,
    its flexible modes excited by a torque pulse of 50 steps on the first node."""
    build = build_spec(machine, timestep=h, integrator="RK4", formulation=formulation)
    model = build.compile()
    data = mujoco.MjData(model)
    angles = build.rigid_node_angles(0.3)
    speeds = {n: 50.0 * r for n, r in build.rigid_node_angles(1.0).items()}
    data.qpos[:] = build.qpos(model, angles)
    data.qvel[:] = build.qvel(model, angles, speeds)
    A = build.node_map(model)
    first = model.body(build.node_body[machine.node_names[0]]).id
    out = []
    for k in range(steps):  # a torque about the shaft axis x on the body (a joint force would be a twist pair)
        data.xfrc_applied[first, 3] = 200.0 if k < 50 else 0.0
        mujoco.mj_step(model, data)
        out.append(A @ data.qvel)
    return np.array(out)


CASES = ["i4_crank_damper"] + [(seed, gears) for gears in (1, 2) for seed in range(4)]


@pytest.mark.parametrize("case", CASES, ids=str)
def test_absolute_formulation_moves_like_the_nested_one(case):
    """The I4 with its tuned damper and slider-cranks, and random chains with one or two gears of
    either sign (the generator draws the signs and ratios 1/4 … 4)."""
    m = vproto.load(case) if isinstance(case, str) else geared_train(case[0], gears=case[1])
    rel = _motion(m, "relative")
    ab = _motion(m, "absolute")
    flex = rel - rel[:, :1] * np.array(list(build_spec(m).rigid_node_angles(1.0).values()))
    assert_allclose(ab, rel, rtol=0, atol=1e-8 * np.max(np.abs(flex)))


def test_absolute_formulation_has_every_node_on_the_world_and_shafts_as_tendons():
    m = vproto.load("i4_crank_damper")
    build = build_spec(m, formulation="absolute")
    model = build.compile()
    assert all(p is None for p in build.node_parent.values())
    assert all(kind == "tendon" for kind, _ in build.shaft_element.values())
    for n in m.node_names:
        assert model.body_parentid[model.body(n).id] == 0  # the world
    assert_allclose(build.node_map(model)[:, [model.jnt_dofadr[model.joint(build.node_joint[n]).id]
                                              for n in m.node_names]], np.eye(len(m.node_names)))


def test_unknown_formulation_is_refused():
    with pytest.raises(BuildError, match="formulation: expected 'auto', 'relative' or 'absolute', got 'flat'"):
        build_spec(vproto.load("i4_crank"), formulation="flat")
    with pytest.raises(ModelError, match="formulation"):
        SimConfig(rpm=3000.0, cycles=1, formulation="flat")


# ---------------------------------------------------------------- the choice

@pytest.mark.parametrize("integrator,expected", [("RK4", "absolute"), ("rk4", "absolute"), ("Euler", "relative"),
                                                 ("implicit", "relative"), ("implicitfast", "relative")])
def test_auto_formulation_is_absolute_with_rk4_only(integrator, expected):
    """RK4 integrates both formulations alike and the absolute one is faster at every size measured;
    the Euler-type integrators keep the nested build, whose joint damping they treat implicitly."""
    assert resolve_formulation("auto", integrator) == expected
    m = vproto.load("i4_crank")
    assert build_spec(m, integrator=integrator).formulation == expected
    assert build_spec(m, integrator=integrator, formulation="relative").formulation == "relative"
    assert build_spec(m, integrator=integrator, formulation="absolute").formulation == "absolute"


def test_the_run_records_its_formulation_and_the_cli_can_choose_it(capsys):
    from vproto.cli import main

    m = vproto.load("i4_crank")
    assert simulate(m, SimConfig(rpm=3000.0, cycles=1)).meta["formulation"] == "absolute"
    assert simulate(m, SimConfig(rpm=3000.0, cycles=1, integrator="implicitfast", timestep=1e-5)
                    ).meta["formulation"] == "relative"
    assert main(["simulate", "i4_crank", "--rpm", "3000", "--cycles", "1", "--quiet", "--formulation",
                 "relative"]) == 0
    assert "simulated" in capsys.readouterr().out


# ---------------------------------------------------------------- consumers: probes, recordings, modes

def _runs(machine, rpm, cycles):
    """The same time-domain run on both formulations (RK4, the periodic start, the default controllers)."""
    return {f: simulate(machine, SimConfig(rpm=rpm, cycles=cycles, formulation=f)) for f in ("relative", "absolute")}


def _assert_same_signals(runs):
    """Every signal equal to 1e-6 of the largest variation among the signals of its unit (angles about
    the rigid rotation; a hold torque of 1e-7 N m is compared on the scale of the shaft torques); the
    constraints' soft residuals equally small."""
    rel, ab = runs["relative"], runs["absolute"]
    assert rel.labels == ab.labels and rel.units == ab.units
    np.testing.assert_array_equal(rel.time, ab.time)
    drv = rel["driver/driver/angle"]

    def moving(lbl, x):
        if lbl.startswith("node/") and lbl.endswith("/angle"):  # about the rigid rotation
            return x - np.polyfit(drv, rel[lbl], 1)[0] * drv
        return x

    groups: dict[str, float] = {}
    for k, lbl in enumerate(rel.labels):
        x = moving(lbl, rel.data[:, k])
        key = rel.units[k]
        groups[key] = max(groups.get(key, 0.0), float(np.max(np.abs(x - np.mean(x)))))
    for k, lbl in enumerate(rel.labels):
        x, y = rel.data[:, k], ab.data[:, k]
        if lbl.startswith("constraint/"):  # soft residuals: equally small, not equal
            assert np.max(np.abs(y)) < 2 * np.max(np.abs(x)) + 1e-9, lbl
            continue
        key = rel.units[k]
        assert_allclose(moving(lbl, y), moving(lbl, x), rtol=0, atol=1e-6 * groups[key] + 1e-12, err_msg=lbl)


@pytest.fixture(scope="module")
def i4_runs():
    return _runs(vproto.load("i4_crank"), 3000.0, 3)


def test_i4_probes_are_equal_between_formulations(i4_runs):
    """Node angles and speeds, shaft twists and torques, piston positions, pressures, the hold torque:
    every signal of a 3-cycle I4 run at 3000 rev/min, to 1e-6 of its own variation (the slider-cranks'
    soft loop closures see different joint coordinates; measured up to a few 1e-8)."""
    _assert_same_signals(i4_runs)
    assert i4_runs["absolute"].meta["formulation"] == "absolute"
    assert i4_runs["relative"].meta["formulation"] == "relative"


@pytest.mark.parametrize("seed,gears", [(0, 1), (3, 2)])
def test_geared_train_probes_are_equal_between_formulations(seed, gears):
    m = geared_train(seed, gears=gears)
    _assert_same_signals(_runs(m, 600.0, 3))


def test_recordings_are_equal_between_formulations(i4_runs, tmp_path):
    """Each run recorded on its own build: the body poses (from each run's qpos) and the signals."""
    pytest.importorskip("rerun")
    import rerun as rr

    from vproto.output.recording import record_simulation

    m = vproto.load("i4_crank")
    files = {}
    for f, run in i4_runs.items():
        build = build_spec(m, timestep=run.meta["timestep"], integrator="RK4", driver=True, formulation=f)
        files[f] = record_simulation(run, build, tmp_path / f"{f}.rrd", blueprint=False)

    def columns(path):
        out = {}
        for c in rr.chunk.RrdReader(path).stream():
            rb = c.to_record_batch()
            for name in rb.schema.names:
                if name.startswith(("Transform3D:translation", "Scalars:scalars")):
                    out[(c.entity_path, name)] = np.array([np.asarray(v, float) for v in rb.column(name).to_pylist()])
        return out

    a, b = columns(files["relative"]), columns(files["absolute"])
    assert a.keys() == b.keys() and any("piston" in k[0] for k in a)
    for key in a:
        scale = max(float(np.max(np.abs(a[key]))), 1e-3)
        assert_allclose(b[key], a[key], rtol=0, atol=1e-6 * scale, err_msg=str(key))


def shaft_line(n: int) -> vproto.Machine:
    """n nodes in a line, 0.1 kg m² each, 1e6 N m/rad shafts, a 2:1 gear between the middle two
    (the generator of benchmarks/formulation.py)."""
    names = [f"n{i}" for i in range(n)]
    mid = n // 2
    shafts = [vproto.Shaft(name=f"s{i}", between=(names[i], names[i + 1]), stiffness=1e6, damping=1.0)
              for i in range(n - 1) if i != mid - 1]
    return vproto.Machine(name=f"line{n}", inertias=tuple(vproto.Inertia(name=x, inertia=0.1) for x in names),
                          shafts=tuple(shafts), gears=(vproto.Gear(between=(names[mid - 1], names[mid]), ratio=2.0),))


def _modes_case(case):
    from test_mujoco_build import geared_machine, loop_machine

    if case == "geared":
        return geared_machine()
    if case == "loop":
        return loop_machine()
    if case == "line":
        return shaft_line(25)
    return vproto.load(case) if isinstance(case, str) else geared_train(case[0], gears=case[1])


@pytest.mark.parametrize("case", ["i4_crank_damper", "geared", "loop", "line", (1, 2)], ids=str)
def test_mujoco_modes_are_equal_between_formulations(case):
    m = _modes_case(case)
    rel = mujoco_modes(m, formulation="relative", progress=False)
    ab = mujoco_modes(m, formulation="absolute", progress=False)
    assert_allclose(ab.frequencies_hz, rel.frequencies_hz, rtol=1e-11)
    assert_allclose(ab.damping_ratios, rel.damping_ratios, rtol=0, atol=1e-11)
    assert_allclose(ab.shapes(), rel.shapes(), rtol=0, atol=1e-9)
    for theta in (0.0, 1.1):
        lr = linearize_build(build_spec(m, formulation="relative"), crank_angle=theta)
        la = linearize_build(build_spec(m, formulation="absolute"), crank_angle=theta)
        for x, y in ((lr.M, la.M), (lr.K, la.K), (lr.C, la.C)):
            assert_allclose(y, x, rtol=0, atol=1e-12 * max(float(np.max(np.abs(x))), 1e-300))


@pytest.mark.parametrize("formulation", ["relative", "absolute"])
def test_passive_matrices_from_the_model_equal_finite_differences(formulation):
    """K and C read from joint and tendon stiffness/damping (tendon Jacobians) against central finite
    differences of qfrc_passive, on the I4 with its tuned damper (both formulations)."""
    b = build_spec(vproto.load("i4_crank_damper"), formulation=formulation)
    model = b.compile()
    fast = linearize_build(b, model, crank_angle=0.7)
    fd = linearize_build(b, model, crank_angle=0.7, finite_differences=True)
    for x, y in ((fd.K, fast.K), (fd.C, fast.C)):
        assert_allclose(y, x, rtol=0, atol=1e-7 * np.max(np.abs(x)))
    assert_allclose(fast.M, fd.M, rtol=0, atol=0)


def test_400_node_line_mujoco_modes_equal_the_lumped_twin():
    """A 400-node geared shaft line (as in benchmarks/formulation.py): every mode to 1e-6."""
    from vproto.lumped.twin import LumpedTwin

    m = shaft_line(400)
    mj = mujoco_modes(m, progress=False)
    lt = LumpedTwin.from_machine(m).modes()
    assert len(mj.frequencies_hz) == len(lt.frequencies_hz) == 398
    assert_allclose(mj.frequencies_hz, lt.frequencies_hz, rtol=1e-6)
    assert_allclose(mj.damping_ratios, lt.damping_ratios, rtol=0, atol=1e-9)
