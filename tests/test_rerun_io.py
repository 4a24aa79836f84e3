"""Rerun recordings of simulations and mode shapes (vproto.output.recording), read back with rerun's own reader."""

from __future__ import annotations

import io
import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

import vproto
from vproto.mujoco.build import build_spec
from vproto.results.sim import SimResult

rr = pytest.importorskip("rerun")
from vproto.output import recording as rerun_io # noqa: E402
from vproto.output.recording import wxyz_to_xyzw  # noqa: E402

pytestmark = pytest.mark.mujoco

RPM = 3000.0
STEPS, EVERY = 200, 10


# ---------------------------------------------------------------- fixtures

@pytest.fixture(scope="module")
def machine():
    return vproto.load_machine(vproto.example_model("i4_crank"))


@pytest.fixture(scope="module", params=["relative", "absolute"])
def build(machine, request):
    return build_spec(machine, integrator="implicitfast", timestep=2e-5, formulation=request.param)


@pytest.fixture(scope="module")
def model(build):
    return build.compile()


@pytest.fixture(scope="module")
def result(machine, build, model):
    """200 steps of the free I4 from 3000 rpm, sampled every 10 steps, with qpos."""
    data = mujoco.MjData(model)
    w = RPM * math.pi / 30.0
    angles = {n: 0.0 for n in machine.node_names}
    data.qpos[:] = build.qpos(model, angles)
    data.qvel[:] = build.qvel(model, angles, {n: w for n in machine.node_names})
    A = build.node_map(model)  # absolute node angles from the joint coordinates of either formulation
    idx = {n: i for i, n in enumerate(machine.node_names)}
    shafts = list(machine.shafts)
    times, rows, qs = [], [], []
    for i in range(STEPS + 1):
        if i % EVERY == 0:
            times.append(data.time)
            qs.append(data.qpos.copy())
            angle = A @ data.qpos
            torque = [s.stiffness * (angle[idx[s.between[0]]] - angle[idx[s.between[1]]]) for s in shafts]
            rows.append(np.concatenate([angle, A @ data.qvel, torque, [1e5, 2e-9]]))
        mujoco.mj_step(model, data)
    names = machine.node_names
    labels = tuple([f"node/{n}/angle" for n in names] + [f"node/{n}/speed" for n in names]
                   + [f"shaft/{s.name}/torque" for s in shafts] + ["cylinder/cyl1/pressure", "constraint/residual"])
    units = tuple(["rad"] * len(names) + ["rad/s"] * len(names) + ["N*m"] * len(shafts) + ["Pa", "m"])
    return SimResult(np.array(times), np.array(rows), labels, units,
                     {"machine": machine.name, "formulation": build.formulation}, np.array(qs))


@pytest.fixture(scope="module")
def sim_rrd(result, build, tmp_path_factory):
    return rerun_io.record_simulation(result, build, tmp_path_factory.mktemp("rrd") / "i4_sim.rrd")


@pytest.fixture(scope="module")
def modes(machine):
    return vproto.modes(machine)


@pytest.fixture(scope="module")
def modes_rrd(modes, build, tmp_path_factory):
    return rerun_io.record_mode_shapes(modes, build, tmp_path_factory.mktemp("rrd") / "i4_modes.rrd",
                                       n_modes=3, cycles=1, frames_per_cycle=24)


# ---------------------------------------------------------------- reading back

def chunks(path, blueprint: bool = False):
    reader = rr.chunk.RrdReader(path)
    store = reader.blueprints()[0] if blueprint else None
    return list(reader.stream(store=store))


def entities(path) -> set[str]:
    return {c.entity_path for c in chunks(path)}


def column(path, entity: str, component: str, *, static: bool = False) -> tuple[np.ndarray | None, np.ndarray]:
    """(sim time [s] or None, values) of one component of one entity."""
    for c in chunks(path):
        if c.entity_path != entity or c.is_static != static:
            continue
        rb = c.to_record_batch()
        if component not in rb.schema.names:
            continue
        values = np.array([np.asarray(v, dtype=float) for v in rb.column(component).to_pylist()])
        times = [n for n in rb.schema.names if n in (rerun_io.SIM_TIMELINE, rerun_io.MODE_TIMELINE)]
        t = None if not times else np.array(rb.column(times[0]).cast("int64").to_pylist()) * 1e-9
        return t, values
    raise AssertionError(f"{entity} has no {'static ' if static else ''}component {component}")


def blueprint_strings(path, key: str) -> list:
    out = []
    for c in chunks(path, blueprint=True):
        rb = c.to_record_batch()
        for name in rb.schema.names:
            if name.endswith(key):
                out += [x for row in rb.column(name).to_pylist() for x in (row or [])]
    return out


def layout(path):
    """The blueprint's container tree: ``(kind, children)`` for containers, the display name for views."""
    import uuid

    rows = {}
    for c in chunks(path, blueprint=True):
        rb = c.to_record_batch()
        rows[c.entity_path.lstrip("/")] = {n.split(":")[-1]: rb.column(n).to_pylist()[0] for n in rb.schema.names
                                           if ":" in n}
    kinds = {1: "tabs", 2: "horizontal", 3: "vertical", 4: "grid"}

    def node(key):
        row = rows[key]
        if key.startswith("view/"):
            return row["display_name"][0]
        return kinds[row["container_kind"][0]], [node(k) for k in row["contents"]]

    root = uuid.UUID(bytes=bytes(rows["viewport"]["root_container"][0]))
    return node(f"container/{root}")


def body_entity(root: str, body: str) -> str:
    return f"/{root}/{rr.escape_entity_path_part(body)}"


# ---------------------------------------------------------------- quaternion order

def test_wxyz_to_xyzw_reorders_one_and_many():
    np.testing.assert_array_equal(wxyz_to_xyzw([1.0, 0.0, 0.0, 0.0]), [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(wxyz_to_xyzw([0.1, 0.2, 0.3, 0.4]), [0.2, 0.3, 0.4, 0.1])
    q = np.arange(24.0).reshape(2, 3, 4)
    out = wxyz_to_xyzw(q)
    assert out.shape == q.shape
    np.testing.assert_array_equal(out[..., 3], q[..., 0])
    np.testing.assert_array_equal(out[..., :3], q[..., 1:])


def test_wxyz_to_xyzw_gives_the_same_rotation_in_scalar_last_convention():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(1)
    for q in rng.normal(size=(5, 4)):
        q /= np.linalg.norm(q)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, q)  # MuJoCo: w, x, y, z
        np.testing.assert_allclose(Rotation.from_quat(wxyz_to_xyzw(q)).as_matrix(), mat.reshape(3, 3), atol=1e-12)


def test_wxyz_to_xyzw_rejects_other_shapes():
    with pytest.raises(ValueError, match="4 components"):
        wxyz_to_xyzw([1.0, 0.0, 0.0])


# ---------------------------------------------------------------- simulation recording

def test_simulation_rrd_is_written_atomically_and_readable(sim_rrd):
    assert sim_rrd.stat().st_size > 10_000
    assert sim_rrd.read_bytes()[:3] == b"RRF"  # rerun's file magic
    assert [p.name for p in sim_rrd.parent.iterdir()] == [sim_rrd.name]  # no temporary file left
    reader = rr.chunk.RrdReader(sim_rrd)
    (rec,) = reader.recordings()
    assert rec.application_id == "vproto-i4_crank-simulation"
    assert len(reader.blueprints()) == 1
    assert len(reader.store()) > 0  # the footer/manifest is there (LazyStore needs it)


def test_simulation_entities(sim_rrd, build, result):
    ents = entities(sim_rrd)
    assert "/world" in ents
    bodies = [g.parent.name for g in build.spec.geoms if g.meshname]
    assert len(bodies) == 14  # 6 nodes, 4 rods, 4 pistons
    for b in bodies:
        assert body_entity("world", b) in ents
        assert body_entity("world", b) + "/visual" in ents
    for lab in result.labels:
        assert "/signals/" + lab in ents
    assert "/signals/derived/crank_twist" in ents


def test_meshes_are_static_stl_assets(sim_rrd, build):
    path = body_entity("world", "cyl1/piston") + "/visual"
    assets = [c.to_record_batch() for c in chunks(sim_rrd)
              if c.entity_path == path and "Asset3D:blob" in c.to_record_batch().schema.names]
    assert len(assets) == 1 and all(c.is_static for c in chunks(sim_rrd) if c.entity_path == path)
    rb = assets[0]
    assert rb.num_rows == 1
    assert rb.column("Asset3D:media_type").to_pylist() == [["model/stl"]]
    assert bytes(rb.column("Asset3D:blob").to_pylist()[0][0]) == build.spec.assets["cyl1_piston.stl"]
    r, g, b, a = (int(round(255 * c)) for c in build.spec.geom("cyl1/piston_visual").rgba)
    assert rb.column("Asset3D:albedo_factor").to_pylist() == [[(r << 24) | (g << 16) | (b << 8) | a]]  # geom colour


def test_body_transforms_match_mj_kinematics(sim_rrd, result, model):
    data = mujoco.MjData(model)
    for body in ("throw3", "cyl2/rod", "cyl4/piston"):
        t, trans = column(sim_rrd, body_entity("world", body), "Transform3D:translation")
        _, quat = column(sim_rrd, body_entity("world", body), "Transform3D:quaternion")
        np.testing.assert_allclose(t, result.time, atol=1e-9)
        assert trans.shape == (result.time.size, 1, 3)
        for i in (0, result.time.size // 2, result.time.size - 1):
            data.qpos[:] = result.qpos[i]
            mujoco.mj_kinematics(model, data)
            bid = model.body(body).id
            np.testing.assert_allclose(trans[i, 0], data.xpos[bid], atol=1e-6)
            np.testing.assert_allclose(quat[i, 0], wxyz_to_xyzw(data.xquat[bid]), atol=1e-6)


def test_signals_are_in_engineering_units(sim_rrd, result):
    t, speed = column(sim_rrd, "/signals/node/nose/speed", "Scalars:scalars")
    np.testing.assert_allclose(t, result.time, atol=1e-9)
    np.testing.assert_allclose(speed[:, 0], result["node/nose/speed"] * 30.0 / math.pi)
    assert speed[0, 0] == pytest.approx(RPM)
    _, pressure = column(sim_rrd, "/signals/cylinder/cyl1/pressure", "Scalars:scalars")
    np.testing.assert_allclose(pressure[:, 0], 1.0)  # 1e5 Pa = 1 bar
    _, twist = column(sim_rrd, "/signals/derived/crank_twist", "Scalars:scalars")
    np.testing.assert_allclose(twist[:, 0], np.degrees(result["node/nose/angle"] - result["node/flywheel/angle"]))
    names = {}
    for c in chunks(sim_rrd):
        rb = c.to_record_batch()
        if c.is_static and "SeriesLines:names" in rb.schema.names:
            names[c.entity_path] = rb.column("SeriesLines:names").to_pylist()[0][0]
    assert names["/signals/node/nose/speed"] == "nose speed [rev/min]"
    assert names["/signals/node/throw1/angle"] == "throw1 angle [deg]"
    assert names["/signals/shaft/K0/torque"] == "K0 torque [N m]"
    assert names["/signals/cylinder/cyl1/pressure"] == "cyl1 pressure [bar]"
    assert names["/signals/derived/crank_twist"] == "crank twist nose - flywheel [deg]"
    assert names["/signals/constraint/residual"] == "constraint/residual [mm]"


def test_simulation_blueprint_views(sim_rrd):
    views = blueprint_strings(sim_rrd, "display_name")
    for name in ("i4_crank mechanism", "Speeds [rev/min]", "Shaft torques [N m]", "Cylinder pressures [bar]",
                 "Crank twist [deg]", "Node angles [deg]", "Loop-closure residual [mm]"):
        assert name in views
    origins = blueprint_strings(sim_rrd, "space_origin")
    assert "/world" in origins and "/signals" in origins
    queries = blueprint_strings(sim_rrd, "query")
    assert "/signals/node/nose/speed" in queries
    # the mechanism on the left, the main signals on the right, top to bottom
    kind, (left, right) = layout(sim_rrd)
    assert kind == "horizontal"
    assert left[0] == "vertical" and left[1][0] == "i4_crank mechanism" and left[1][1][0] == "tabs"
    assert right == ("vertical", ["Speeds [rev/min]", "Shaft torques [N m]", "Cylinder pressures [bar]",
                                  "Crank twist [deg]"])


def test_raw_stl_in_body_frame_matches_the_compiled_mesh(result, build, model):
    """The logged STL (body frame) under the logged body pose lies where MuJoCo puts the recentred mesh."""
    import trimesh

    data = mujoco.MjData(model)
    data.qpos[:] = result.qpos[-1]
    mujoco.mj_kinematics(model, data)
    for g in build.spec.geoms:
        stl = trimesh.load(io.BytesIO(build.spec.assets[build.spec.mesh(g.meshname).file]), file_type="stl")
        bid = model.body(g.parent.name).id
        R = data.xmat[bid].reshape(3, 3)
        ours = np.asarray(stl.vertices) @ R.T + data.xpos[bid]
        gid = model.geom(g.name).id
        m = model.geom_dataid[gid]
        verts = model.mesh_vert[model.mesh_vertadr[m]: model.mesh_vertadr[m] + model.mesh_vertnum[m]]
        theirs = verts @ data.geom_xmat[gid].reshape(3, 3).T + data.geom_xpos[gid]
        np.testing.assert_allclose(ours.min(axis=0), theirs.min(axis=0), atol=1e-6)
        np.testing.assert_allclose(ours.max(axis=0), theirs.max(axis=0), atol=1e-6)


def test_replay_without_qpos_uses_the_node_angles(result, build, model, tmp_path):
    bare = SimResult(result.time, result.data, result.labels, result.units, dict(result.meta))
    path = rerun_io.record_simulation(bare, build, tmp_path / "bare.rrd", blueprint=False)
    assert rr.chunk.RrdReader(path).blueprints() == []
    _, trans = column(path, body_entity("world", "cyl3/piston"), "Transform3D:translation")
    data = mujoco.MjData(model)
    data.qpos[:] = result.qpos[-1]
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(trans[-1, 0], data.xpos[model.body("cyl3/piston").id], atol=1e-5)


def test_a_run_replayed_on_the_other_formulation_has_the_same_poses(result, build, machine, tmp_path):
    """The joint coordinates belong to the run's formulation: the recording of another build replays
    the node angles (slider-cranks closed exactly), so the bodies sit where the run put them."""
    other = build_spec(machine, integrator="implicitfast", timestep=2e-5,
                       formulation="absolute" if build.formulation == "relative" else "relative")
    a = rerun_io.record_simulation(result, build, tmp_path / "own.rrd", blueprint=False)
    b = rerun_io.record_simulation(result, other, tmp_path / "other.rrd", blueprint=False)
    for body in ("throw2", "cyl3/piston", "cyl1/rod"):
        for comp in ("Transform3D:translation", "Transform3D:quaternion"):
            ta, va = column(a, body_entity("world", body), comp)
            tb, vb = column(b, body_entity("world", body), comp)
            np.testing.assert_array_equal(ta, tb)
            np.testing.assert_allclose(va, vb, rtol=0, atol=1e-5)  # the loop's soft closure in the run: µm


def test_bad_qpos_leaves_no_file(result, build, tmp_path):
    target = tmp_path / "bad.rrd"
    target.write_bytes(b"old")
    bad = SimResult(result.time, result.data, result.labels, result.units, {}, result.qpos[:, :3])
    with pytest.raises(ValueError, match="model.nq"):
        rerun_io.record_simulation(bad, build, target)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["bad.rrd"]


# ---------------------------------------------------------------- mode shapes

def test_mode_recording_has_one_subtree_per_mode(modes_rrd, modes, build):
    ents = entities(modes_rrd)
    roots = sorted({e.split("/")[2] for e in ents if e.startswith("/modes/") and e != "/modes/summary"})
    expected = [rerun_io.mode_entity(k, m.frequency_hz) for k, m in enumerate(modes.modes[:3], 1)]
    assert roots == sorted(expected)
    assert expected[0] == f"mode1_{modes.modes[0].frequency_hz:.0f}Hz"
    for root in expected:
        for b in ("nose", "flywheel", "cyl1/rod", "cyl4/piston"):
            assert body_entity(f"modes/{root}", b) in ents
            assert body_entity(f"modes/{root}", b) + "/visual" in ents
        for part in ("description", "shape/curve", "shape/nodes"):
            assert f"/modes/{root}/{part}" in ents
    assert "/modes/summary" in ents


def test_mode_texts_give_frequency_and_damping(modes_rrd, modes):
    texts = {}
    for c in chunks(modes_rrd):
        rb = c.to_record_batch()
        if "TextDocument:text" in rb.schema.names:
            texts[c.entity_path] = rb.column("TextDocument:text").to_pylist()[0][0]
    m1 = modes.modes[0]
    d1 = texts[f"/modes/{rerun_io.mode_entity(1, m1.frequency_hz)}/description"]
    assert f"{m1.frequency_hz:.2f} Hz" in d1 and f"{100 * m1.damping_ratio:.2f} %" in d1
    assert all(f"{m.frequency_hz:.2f}" in texts["/modes/summary"] for m in modes.modes)
    views = blueprint_strings(modes_rrd, "display_name")
    assert f"Mode 1: {m1.frequency_hz:.1f} Hz, ζ = {100 * m1.damping_ratio:.2f} %" in views
    assert "Mode table" in views
    kind, (grid, side) = layout(modes_rrd)
    assert kind == "horizontal" and grid[0] == "grid" and len(grid[1]) == 3
    assert side[1][0] == "Mode table"


def test_mode_animation_twists_the_nodes_by_the_shape(modes_rrd, modes, model):
    """Rotation of each node body about x over the animation = amplitude · shape · sin(2π t)."""
    m = modes.modes[1]
    root = f"modes/{rerun_io.mode_entity(2, m.frequency_hz)}"
    for node in ("nose", "throw2", "flywheel"):
        t, quat = column(modes_rrd, body_entity(root, node), "Transform3D:quaternion")
        assert t.size == 24
        np.testing.assert_allclose(t, np.arange(24) / 24.0, atol=1e-9)
        q = quat[:, 0]  # x, y, z, w; rotation about the shaft axis x only
        np.testing.assert_allclose(q[:, 1:3], 0.0, atol=1e-6)
        angle = 2.0 * np.arctan2(q[:, 0], q[:, 3])
        expected = np.radians(15.0) * m.shape[node] * np.sin(2 * np.pi * t)
        np.testing.assert_allclose(angle, expected, atol=1e-5)


def test_mode_animation_keeps_the_slider_cranks_closed(modes_rrd, modes, build, model):
    """From the recorded poses: the rod's small end coincides with the piston pin in every frame."""
    m = modes.modes[0]
    root = f"modes/{rerun_io.mode_entity(1, m.frequency_hz)}"
    cyl = build.machine.cylinders[2]
    _, rod_p = column(modes_rrd, body_entity(root, f"{cyl.name}/rod"), "Transform3D:translation")
    _, rod_q = column(modes_rrd, body_entity(root, f"{cyl.name}/rod"), "Transform3D:quaternion")
    _, pis_p = column(modes_rrd, body_entity(root, f"{cyl.name}/piston"), "Transform3D:translation")
    from scipy.spatial.transform import Rotation

    small_end = rod_p[:, 0] + Rotation.from_quat(rod_q[:, 0]).apply([0.0, 0.0, cyl.rod_length])
    np.testing.assert_allclose(small_end, pis_p[:, 0], atol=1e-6)
    assert np.ptp(pis_p[:, 0, 2]) > 1e-4  # the piston visibly moves


def test_mode_recording_arguments(modes, build, tmp_path):
    path = rerun_io.record_mode_shapes(modes, build, tmp_path / "all.rrd", n_modes=99, cycles=1,
                                       frames_per_cycle=4, blueprint=False)
    roots = {e.split("/")[2] for e in entities(path) if e.startswith("/modes/mode")}
    assert len(roots) == len(modes.modes)
    with pytest.raises(ValueError, match="amplitude_deg"):
        rerun_io.record_mode_shapes(modes, build, tmp_path / "x.rrd", amplitude_deg=0.0)
    with pytest.raises(ValueError, match="frames_per_cycle"):
        rerun_io.record_mode_shapes(modes, build, tmp_path / "x.rrd", frames_per_cycle=1)
    assert not (tmp_path / "x.rrd").exists()


def test_import_vproto_does_not_import_rerun():
    code = "import sys, vproto, vproto.output.recording; assert 'rerun' not in sys.modules, 'rerun imported'"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=str(__import__("pathlib").Path(__file__).parents[1]))


# ---------------------------------------------------------------- the element kinds' own bodies

@pytest.mark.parametrize("example,bodies,parts", [
    ("i4_crank_absorber", [f"flywheel_absorber/pendulum{k}" for k in range(4)], ("arm", "bob")),
    ("i4_valve_train", [f"{v}/valve{k}" for v in ("intake", "exhaust") for k in range(4)], ("stem",)),
])
def test_the_element_kinds_bodies_are_recorded_with_their_primitive_visuals_and_poses(example, bodies, parts,
                                                                                      tmp_path):
    """A pendulum absorber's pendulums and a valve train's valves: primitive visuals, static in their
    bodies' frames, and the bodies' poses over the run (the pendulums swing, the valves lift)."""
    from vproto.sim.runtime import SimConfig, simulate

    m = vproto.load(example)
    run = simulate(m, SimConfig(rpm=3000.0, cycles=2, check_timestep=False))
    b = build_spec(m, driver=True, integrator="RK4", formulation=run.meta["formulation"])  # the run's own build
    path = rerun_io.record_simulation(run, b, tmp_path / "run.rrd")
    ents = entities(path)
    model = b.compile()
    for body in bodies:
        ent = body_entity("world", body)
        for part in parts:
            assert f"{ent}/{part}" in ents
        _, tr = column(path, ent, "Transform3D:translation")
        pos, _ = rerun_io.body_poses(model, run.qpos, [body])
        np.testing.assert_allclose(tr[:, 0], pos[:, 0], rtol=0, atol=1e-6)  # float32 in the recording
        assert np.ptp(pos[:, 0], axis=0).max() > 1e-4  # it moves: the pendulum swings, the valve lifts
