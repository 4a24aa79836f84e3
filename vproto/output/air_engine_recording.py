"""Rerun recording (``.rrd``) of an air-engine run: :func:`record_simulation`.

The run's joint positions are replayed on the MuJoCo mechanism the run was built on
(:class:`vproto.sim.air_engine.Mechanism`, rebuilt from ``result.engine`` with visuals): for each of
at most ``max_frames`` evenly spaced samples, ``mj_kinematics`` gives the
world pose of every body — crank (with the flywheel), rod, piston, camshaft and, per
valve, follower (with its pushrod), rocker and valve — logged on the duration
timeline ``sim_time`` [s].  Written headless to a file (open with
``rerun file.rrd``).

Entity layout::

    world                                  ViewCoordinates RIGHT_HAND_Z_UP (static)
    world/<body>                           Transform3D per frame (world pose of the MuJoCo body)
    world/<body>/visual/<geom>             Transform3D (geom frame in the body, static) + Mesh3D (static)
    world/fixed/visual/<geom>              the world body's geoms (the cylinder liner), static
    signals/crank/speed                    crank speed [rev/min]
    signals/cylinder/pressure              cylinder pressure [MPa]
    signals/cylinder/temperature           gas temperature [K]
    signals/<valve>/lift                   valve lift [mm]                  (<valve> = intake, exhaust)
    signals/<valve>/cam_force              cam-follower contact force [N]
    signals/<valve>/push_force             pushrod-rocker contact force [N]
    signals/load/torque                    load torque [N m] (absorbed by the load, > 0 when braking)

Body and geom names are single entity-path parts (``intake/valve`` is
escaped as ``intake\\/valve``), as in :mod:`vproto.output.recording`, so every body's
transform is its world pose, never composed with another body's.  Mesh geoms
(the cams) come from the compiled model's ``mesh_vert``/``mesh_face`` with
the compiled ``geom_pos``/``geom_quat`` (MuJoCo re-centres mesh vertices on
their centroid and inertia axes and moves the geom frame accordingly);
primitive geoms (cylinder, capsule, box, sphere, ellipsoid) are tessellated
with trimesh from ``geom_size`` as MuJoCo reads it.  The signals are logged
at every recorded sample (not decimated, so contact-force peaks are kept).

As in :mod:`vproto.output.recording`: rerun is imported inside the functions, each
call has its own ``rr.RecordingStream`` (no global rerun state), and the file
is written atomically (temporary file in the same folder, then rename).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vproto.errors import UsageError
from vproto.output.recording import (
    SIM_TIMELINE,
    _app_id,
    _label_path,
    _part,
    _rgba8,
    _send_poses,
    _write,
    body_poses,
    wxyz_to_xyzw,
)

if TYPE_CHECKING:  # pragma: no cover
    import mujoco
    import rerun

    from vproto.sim.air_engine import AirEngineResult

__all__ = ["FIXED", "SIGNALS", "decimate", "record_simulation"]

FIXED = "fixed"  # entity-path part of the world body's (static) geoms under ``world``

# entity label (under signals/) -> (series name with unit, view title, probe/gas-state name, factor)
_VALVE_SIGNALS = {
    "lift": ("valve lift [mm]", "Valve lift [mm]", "lift", 1e3),
    "cam_force": ("cam-follower force [N]", "Valve-train forces [N]", "cam_force", 1.0),
    "push_force": ("pushrod-rocker force [N]", "Valve-train forces [N]", "push_force", 1.0),
}
SIGNALS: dict[str, tuple[str, str, str, float]] = {
    "crank/speed": ("crank speed [rev/min]", "Crank speed [rev/min]", "", 1.0),
    "cylinder/pressure": ("cylinder pressure [MPa]", "Cylinder pressure [MPa]", "pressure", 1e-6),
    "cylinder/temperature": ("gas temperature [K]", "Gas temperature [K]", "temperature", 1.0),
    **{f"{v}/{k}": (f"{v} {name}", view, f"{sig}_{v[:2]}", f)
       for k, (name, view, sig, f) in _VALVE_SIGNALS.items() for v in ("intake", "exhaust")},
    "load/torque": ("load torque [N m]", "Load torque [N m]", "load_torque", -1.0),
}
_VIEWS = ("Crank speed [rev/min]", "Cylinder pressure [MPa]", "Gas temperature [K]", "Valve lift [mm]",
          "Valve-train forces [N]", "Load torque [N m]")


def decimate(n: int, max_frames: int) -> np.ndarray:
    """Indices of at most ``max_frames`` evenly spaced samples out of ``n`` (first and last included)."""
    if int(max_frames) < 1:
        raise UsageError(f"max_frames: expected at least 1 frame, got {max_frames!r}")
    if n <= 0:
        return np.zeros(0, dtype=np.int64)
    k = min(int(n), int(max_frames))
    if k == 1:
        return np.zeros(1, dtype=np.int64)
    return np.unique(np.round(np.linspace(0.0, n - 1, k)).astype(np.int64))


def _signal_values(result: AirEngineResult, label: str) -> np.ndarray:
    _, _, name, factor = SIGNALS[label]
    y = result.speed_rpm if label == "crank/speed" else result.signal(name)
    return np.asarray(y, dtype=float) * factor


def _primitive(kind: int, size: np.ndarray):
    """Trimesh of a MuJoCo primitive geom in its own frame, or None for types without a closed surface."""
    import mujoco
    import trimesh

    G = mujoco.mjtGeom
    if kind == G.mjGEOM_CYLINDER:  # radius, half-length along z
        return trimesh.creation.cylinder(radius=size[0], height=2.0 * size[1], sections=48)
    if kind == G.mjGEOM_CAPSULE:  # radius, half-length of the cylinder part along z
        return trimesh.creation.capsule(height=2.0 * size[1], radius=size[0], count=[16, 32])
    if kind == G.mjGEOM_BOX:  # half-extents
        return trimesh.creation.box(extents=2.0 * size[:3])
    if kind == G.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=3, radius=size[0])
    if kind == G.mjGEOM_ELLIPSOID:
        m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
        m.apply_scale(size[:3])
        return m
    return None


def _geom_mesh(model: mujoco.MjModel, g: int):
    """The geom's surface in the geom frame (trimesh), shaded smoothly except along sharp edges."""
    import mujoco
    import trimesh

    kind = int(model.geom_type[g])
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        m = int(model.geom_dataid[g])
        v0, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
        f0, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
        mesh = trimesh.Trimesh(vertices=np.array(model.mesh_vert[v0:v0 + nv], dtype=float),
                               faces=np.array(model.mesh_face[f0:f0 + nf], dtype=np.int64), process=False)
    else:
        mesh = _primitive(kind, np.array(model.geom_size[g], dtype=float))
        if mesh is None:
            return None
    return mesh.smooth_shaded


def _geom_name(model: mujoco.MjModel, g: int) -> str:
    return model.geom(g).name or f"geom{g}"


def log_visuals(rec: rerun.RecordingStream, model: mujoco.MjModel, root: str = "world") -> list[str]:
    """Log every geom of ``model`` once, static, at ``<root>/<body>/visual/<geom>``; returns the entity paths.

    Each entity holds a static ``Transform3D`` of the compiled geom frame in
    its body and a ``Mesh3D`` (vertex normals, the geom colour as albedo).
    The world body's geoms go to ``<root>/fixed/visual/<geom>``.
    """
    import rerun as rr

    paths = []
    for g in range(model.ngeom):
        mesh = _geom_mesh(model, g)
        if mesh is None:
            continue
        b = int(model.geom_bodyid[g])
        body = FIXED if b == 0 else _part(model.body(b).name)
        path = f"{root}/{body}/visual/{_part(_geom_name(model, g))}"
        rec.log(path, rr.Transform3D(translation=np.array(model.geom_pos[g], dtype=float),
                                     quaternion=wxyz_to_xyzw(model.geom_quat[g])), static=True)
        rec.log(path, rr.Mesh3D(vertex_positions=np.asarray(mesh.vertices, dtype=np.float32),
                                triangle_indices=np.asarray(mesh.faces, dtype=np.uint32),
                                vertex_normals=np.asarray(mesh.vertex_normals, dtype=np.float32),
                                albedo_factor=_rgba8(model.geom_rgba[g])), static=True)
        paths.append(path)
    return paths


def _blueprint(name: str):
    import rerun.blueprint as rrb

    groups: dict[str, list[str]] = {}
    for label, (_, view, _, _) in SIGNALS.items():
        groups.setdefault(view, []).append("/" + _label_path(label))
    views = [rrb.TimeSeriesView(name=t, origin="/signals", contents=groups[t]) for t in _VIEWS]
    layout = rrb.Horizontal(rrb.Spatial3DView(name=f"{name} mechanism", origin="/world"),
                            rrb.Vertical(*views, name="Signals"), column_shares=[3, 2])
    return rrb.Blueprint(layout, rrb.TimePanel(timeline=SIM_TIMELINE), collapse_panels=False)


def record_simulation(result: AirEngineResult, path: str | Path, *, max_frames: int = 3000) -> Path:
    """Write an ``.rrd`` replaying an air-engine run on its 3-D mechanism, with its signals; returns the path.

    The mechanism is rebuilt from ``result.engine`` at its time step; the body
    poses of at most ``max_frames`` evenly spaced samples (:func:`decimate`)
    come from ``result.qpos`` by ``mj_kinematics``.  Layout in the module
    docstring.  The file is written atomically.
    """
    import rerun as rr

    from vproto.sim.air_engine import Mechanism

    model = Mechanism.of(result.engine, visuals=True).model
    t = np.asarray(result.t, dtype=float)
    qpos = np.asarray(result.qpos, dtype=float)
    if qpos.shape != (t.size, model.nq):
        raise UsageError(f"record_simulation: result.qpos has shape {qpos.shape}, expected ({t.size}, {model.nq}) "
                         f"(samples, model.nq of {result.engine.name!r})")
    idx = decimate(t.size, max_frames)
    bodies = [model.body(i).name for i in range(1, model.nbody)]
    name = result.engine.name

    def fill(rec) -> None:
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        log_visuals(rec, model, "world")
        if idx.size:
            pos, quat = body_poses(model, qpos[idx], bodies)
            _send_poses(rec, "world", bodies, rr.TimeColumn(SIM_TIMELINE, duration=t[idx]), pos, quat)
        index = rr.TimeColumn(SIM_TIMELINE, duration=t)
        for label, (series, _, _, _) in SIGNALS.items():
            entity = _label_path(label)
            rec.log(entity, rr.SeriesLines(names=series), static=True)
            if t.size:
                rec.send_columns(entity, indexes=[index],
                                 columns=rr.Scalars.columns(scalars=_signal_values(result, label)))
        rec.send_blueprint(_blueprint(name))

    from vproto.io import safe_name

    return _write(path, _app_id(safe_name(name, 40), "air_engine_run"), f"{name} run", fill)
