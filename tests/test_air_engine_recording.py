"""Rerun recording of an air-engine run (vproto.output.air_engine_recording), read back with rerun's own reader.

One short run of the shipped example (0.4 s from rest, about 2000 samples)
is recorded with ``max_frames = 500`` and checked: the file is a complete
``.rrd`` written atomically; every body and geom has its entity; the valve
bodies have one transform per decimated sample, at the decimated sample
times, and the intake valve's world z is the seat height minus its joint
coordinate, so that while the valve is open z = seat − lift and the change
of z between frames is minus the change of ``result.valve_lift["intake"]``
(1e-6 m); the crank turns about y by the crank angle; the cam meshes, moved
by their logged geom frames, are the cam prisms as built (MuJoCo re-centres
mesh vertices); every visual's extent matches MuJoCo's geom bounding box;
signals are at full resolution in display units with the unit in the series
name.
"""

from __future__ import annotations


import numpy as np
import pytest
from numpy.testing import assert_allclose

from vproto.model.load import load_air_engine
from vproto.assets import example_model

rr = pytest.importorskip("rerun")
from vproto.output import air_engine_recording as recording
from vproto.model.kinds.air_valve import ALONG, SIDES as VALVES, cam_outline
from vproto.model.air_engine_machine import air_engine_machine
from vproto.sim.air_engine import Mechanism, simulate

pytestmark = pytest.mark.mujoco

MAX_FRAMES = 500


@pytest.fixture(scope="module")
def engine():
    return load_air_engine(example_model("air_engine"))


@pytest.fixture(scope="module")
def result(engine):
    return simulate(engine, duration=0.4, progress=False)


@pytest.fixture(scope="module")
def built(engine):
    return Mechanism.of(engine, visuals=True)


@pytest.fixture(scope="module")
def rrd(result, tmp_path_factory):
    return recording.record_simulation(result, tmp_path_factory.mktemp("rrd") / "air_engine.rrd", max_frames=MAX_FRAMES)


@pytest.fixture(scope="module")
def chunks(rrd):
    return list(rr.chunk.RrdReader(rrd).stream())


@pytest.fixture(scope="module")
def frames(result):
    return recording.decimate(result.t.size, MAX_FRAMES)


def part(name: str) -> str:
    return rr.escape_entity_path_part(name)


def column(chunks, entity: str, component: str, *, static: bool = False):
    """(sim time [s] or None, values) of one component of one entity, over all its chunks."""
    ts, vs = [], []
    for c in chunks:
        if c.entity_path != entity or c.is_static != static:
            continue
        rb = c.to_record_batch()
        if component not in rb.schema.names:
            continue
        vs += [np.asarray(v, dtype=float) for v in rb.column(component).to_pylist()]
        if recording.SIM_TIMELINE in rb.schema.names:
            ts += rb.column(recording.SIM_TIMELINE).cast("int64").to_pylist()
    if not vs:
        raise AssertionError(f"{entity} has no {'static ' if static else ''}component {component}")
    return (np.array(ts) * 1e-9 if ts else None), np.array([v.ravel() for v in vs])  # one row per log call


def series_name(chunks, entity: str) -> str:
    for c in chunks:
        if c.entity_path == entity and c.is_static:
            rb = c.to_record_batch()
            if "SeriesLines:names" in rb.schema.names:
                (name,) = rb.column("SeriesLines:names").to_pylist()[0]
                return name
    raise AssertionError(f"{entity} has no series name")


def visual(chunks, body: str, geom: str):
    """(translation, quaternion xyzw, vertices) of a static visual."""
    path = f"/world/{body}/visual/{part(geom)}"
    _, pos = column(chunks, path, "Transform3D:translation", static=True)
    _, quat = column(chunks, path, "Transform3D:quaternion", static=True)
    _, verts = column(chunks, path, "Mesh3D:vertex_positions", static=True)
    return pos[0], quat[0], verts[0].reshape(-1, 3)


def rotate(q_xyzw, v):
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(q_xyzw).apply(v)


# ---------------------------------------------------------------- file and entities

def test_decimate_spaces_frames_evenly_and_keeps_the_ends():
    assert recording.decimate(10, 3000).tolist() == list(range(10))
    idx = recording.decimate(2002, 500)
    assert idx.size == 500 and idx[0] == 0 and idx[-1] == 2001 and np.all(np.diff(idx) >= 4)
    assert recording.decimate(7, 1).tolist() == [0]
    with pytest.raises(ValueError, match="max_frames"):
        recording.decimate(7, 0)


def test_rrd_is_written_atomically_and_readable(rrd, chunks):
    assert rrd.is_file() and rrd.stat().st_size > 10_000
    assert rrd.read_bytes()[:3] == b"RRF"  # rerun's file magic
    assert [p.name for p in rrd.parent.iterdir()] == [rrd.name]  # no temporary file left
    assert len(chunks) > 10
    assert len(rr.chunk.RrdReader(rrd).blueprints()) == 1


def test_entities_of_bodies_cams_and_signals(chunks, built):
    ents = {c.entity_path for c in chunks}
    model = built.model
    for i in range(1, model.nbody):
        assert f"/world/{part(model.body(i).name)}" in ents
    assert "/world/intake\\/valve" in ents
    for v in VALVES:
        assert f"/world/camshaft/visual/{part(v + '/cam')}" in ents
    assert "/world/fixed/visual/cylinder\\/liner" in ents
    n_visuals = sum(1 for e in ents if "/visual/" in e)
    assert n_visuals == model.ngeom
    for label in recording.SIGNALS:
        assert "/signals/" + label in ents


# ---------------------------------------------------------------- motion

def test_one_transform_per_decimated_sample(chunks, result, frames):
    assert result.t.size > MAX_FRAMES  # the decimation is exercised
    for body in ("intake/valve", "exhaust/valve", "crank"):
        t, trans = column(chunks, f"/world/{part(body)}", "Transform3D:translation")
        assert trans.shape == (frames.size, 3) == (MAX_FRAMES, 3)
        assert_allclose(t, result.t[frames], atol=1e-9)


def test_valve_translation_follows_the_valve_lift(chunks, result, frames, built):
    _, trans = column(chunks, "/world/intake\\/valve", "Transform3D:translation")
    seat = built.model.body("intake/valve").pos[2]  # the valve body sits on its seat at joint coordinate 0
    q = result.signal("intake/valve")[frames]
    lift = result.valve_lift["intake"][frames]
    z = trans[:, 2]
    assert lift.max() > 1e-3  # the intake valve opened in the run (lift 2.8 mm)
    assert_allclose(trans[:, :2], np.tile(trans[0, :2], (len(z), 1)), atol=1e-12)  # it slides along z only
    assert_allclose(z, seat - q, atol=1e-9)
    open_ = lift > 0
    assert open_.sum() > 50 and (~open_).sum() > 10
    assert_allclose(z[open_], seat - lift[open_], atol=1e-6)
    both = open_[1:] & open_[:-1]
    assert_allclose(np.diff(z)[both], -np.diff(lift)[both], atol=1e-6)
    # seated: pressed into the seat by the spring preload on the penalty contact, a few µm above it
    valve = result.engine.intake_valve
    assert np.all(z[~open_] >= seat - 1e-12)
    assert np.all(z[~open_] - seat < 2 * valve.spring_preload / valve.contact_stiffness)


def test_crank_turns_about_x_by_the_crank_angle(chunks, result, frames):
    _, quat = column(chunks, "/world/crank", "Transform3D:quaternion")
    th = result.theta[frames]
    expected = np.column_stack([np.sin(th / 2), np.zeros_like(th), np.zeros_like(th), np.cos(th / 2)])
    sign = np.sign(np.sum(quat * expected, axis=1))[:, None]  # q and −q are the same rotation
    assert_allclose(quat * sign, expected, atol=1e-9)


# ---------------------------------------------------------------- visuals

def test_cam_meshes_are_the_built_cam_prisms(chunks, engine):
    from scipy.spatial import cKDTree

    for valve in air_engine_machine(engine).of_kind("air_valve"):
        pos, quat, verts = visual(chunks, "camshaft", f"{valve.side}/cam")
        body_frame = rotate(quat, verts) + pos
        built_verts, _ = cam_outline(valve)
        expected = built_verts + [ALONG[valve.side], 0.0, 0.0]
        d, _ = cKDTree(expected).query(body_frame)
        assert d.max() < 1e-6
        d, _ = cKDTree(body_frame).query(expected)
        assert d.max() < 1e-6


def test_visual_extents_match_mujoco_bounding_boxes(chunks, built):
    model = built.model
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        body = "fixed" if b == 0 else part(model.body(b).name)
        _, _, verts = visual(chunks, body, model.geom(g).name)
        centre, half = model.geom_aabb[g][:3], model.geom_aabb[g][3:]
        assert_allclose(verts.min(axis=0), centre - half, atol=1e-6, err_msg=model.geom(g).name)
        assert_allclose(verts.max(axis=0), centre + half, atol=1e-6, err_msg=model.geom(g).name)


# ---------------------------------------------------------------- signals

def test_signals_in_display_units_at_full_resolution(chunks, result):
    t, speed = column(chunks, "/signals/crank/speed", "Scalars:scalars")
    assert_allclose(t, result.t, atol=1e-9)
    assert_allclose(speed.ravel(), result.speed_rpm)
    _, p = column(chunks, "/signals/cylinder/pressure", "Scalars:scalars")
    assert_allclose(p.ravel(), result.signal("pressure") / 1e6)
    _, lift = column(chunks, "/signals/intake/lift", "Scalars:scalars")
    assert_allclose(lift.ravel(), result.valve_lift["intake"] * 1e3)
    _, load = column(chunks, "/signals/load/torque", "Scalars:scalars")
    assert_allclose(load.ravel(), -result.signal("load_torque"))
    names = {label: series_name(chunks, "/signals/" + label) for label in recording.SIGNALS}
    assert names["intake/cam_force"] == "intake cam-follower force [N]"
    assert names["exhaust/push_force"] == "exhaust pushrod-rocker force [N]"
    units = {"crank/speed": "[rev/min]", "cylinder/pressure": "[MPa]", "cylinder/temperature": "[K]",
             "intake/lift": "[mm]", "exhaust/lift": "[mm]", "intake/cam_force": "[N]", "exhaust/push_force": "[N]",
             "load/torque": "[N m]"}
    for label, unit in units.items():
        assert names[label].endswith(unit), (label, names[label])
