"""Rerun recordings (``.rrd``) of simulations and torsional mode shapes.

Two recordings, both written headless to a file (open with ``rerun file.rrd``):

* :func:`record_simulation` replays a :class:`~vproto.results.sim.SimResult` on
  the 3-D mechanism of its :class:`~vproto.mujoco.build.MujocoBuild` and plots
  every signal in engineering units, on the duration timeline ``sim_time``.
* :func:`record_mode_shapes` animates the torsional mode shapes on the
  mechanism (exaggerated twist, slider-cranks following), one entity subtree
  and one 3-D view per mode, on the timeline ``mode_cycle`` where one second
  of animation is one period of the mode.

Entity layout of a simulation recording::

    world                                 ViewCoordinates RIGHT_HAND_Z_UP (static)
    world/<body>                          Transform3D per sample (world pose of the MuJoCo body)
    world/<body>/visual                   Asset3D (STL, static) in the body frame, with the geom colour
    signals/<kind>/<element>/<quantity>   Scalars per sample, SeriesLines name with the unit (static)
    signals/derived/crank_twist           angle(a) - angle(b) of ``machine.twist_nodes`` [deg]

Body names are single entity-path parts (``cyl1/rod`` is escaped as
``cyl1\\/rod``), so every body's transform is its world pose, never composed
with another body's.  Signals are converted for display: rad/s → rev/min,
rad → deg, Pa → bar, m → mm, N*m → N m.

Entity layout of a mode-shape recording (``<mode>`` is e.g. ``mode1_496Hz``)::

    modes/summary                         TextDocument: table of all modes (static)
    modes/<mode>                          ViewCoordinates + Transform3D offset in y (static)
    modes/<mode>/<body>                   Transform3D per animation frame
    modes/<mode>/<body>/visual            Asset3D (static)
    modes/<mode>/shape/curve              LineStrips3D: the mode shape above the train, along the shafts (static)
    modes/<mode>/shape/zero               LineStrips3D: its zero line (static)
    modes/<mode>/shape/nodes              Points3D labelled "<node> <shape value>" (static)
    modes/<mode>/description              TextDocument: frequency, damping ratio, node amplitudes (static)

Rerun is imported inside the functions, so ``import vproto`` stays light.
No global rerun state is used: each call creates its own
``rr.RecordingStream`` and writes the file atomically (temporary file in the
same folder, then rename).  Quaternions are reordered from MuJoCo's
``w, x, y, z`` to rerun's ``x, y, z, w`` in :func:`wxyz_to_xyzw` only.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from vproto.io import write_atomic
from vproto.units import RPM_PER_RAD_S
from vproto.errors import MissingFileError, UsageError

if TYPE_CHECKING:  # pragma: no cover
    import mujoco
    import rerun

    from vproto.lumped.modes import ModalResult
    from vproto.mujoco.build import MujocoBuild
    from vproto.results.sim import SimResult

__all__ = [
    "SIM_TIMELINE",
    "MODE_TIMELINE",
    "wxyz_to_xyzw",
    "display_unit",
    "body_poses",
    "log_mechanism",
    "log_result",
    "simulation_blueprint",
    "record_simulation",
    "mode_entity",
    "record_mode_shapes",
]

SIM_TIMELINE = "sim_time"  # duration timeline of the simulated time [s]
MODE_TIMELINE = "mode_cycle"  # duration timeline of the mode animation: 1 s = one period

# SI unit of a SimResult signal -> (display unit, factor)
_DISPLAY_UNITS: dict[str, tuple[str, float]] = {
    "rad/s": ("rev/min", RPM_PER_RAD_S),
    "rad": ("deg", 180.0 / math.pi),
    "Pa": ("bar", 1e-5),
    "m": ("mm", 1e3),
    "N*m": ("N m", 1.0),
    "N m": ("N m", 1.0),
    "N": ("N", 1.0),
}

_MODE_SHAPE_COLOR = (230, 90, 40, 255)
_MODE_ZERO_COLOR = (150, 150, 150, 255)


# ---------------------------------------------------------------- helpers

def wxyz_to_xyzw(q) -> np.ndarray:
    """Reorder quaternions from MuJoCo's ``(w, x, y, z)`` to rerun's ``(x, y, z, w)``.

    Works on one quaternion ``(4,)`` or on any array ``(..., 4)``; returns a
    new float array.  This is the only place the order is changed.
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,):
        raise UsageError(f"wxyz_to_xyzw: expected quaternions with 4 components in the last axis, got shape {q.shape}")
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def display_unit(unit: str) -> tuple[str, float]:
    """``(display unit, factor)`` for a SI unit of a signal (unknown units are kept, factor 1)."""
    return _DISPLAY_UNITS.get(unit, (unit, 1.0))


def _part(name: str) -> str:
    import rerun as rr

    return rr.escape_entity_path_part(name)


def _label_path(label: str) -> str:
    """Entity path of a signal label: each ``/``-separated part escaped, under ``signals/``."""
    return "signals/" + "/".join(_part(p) for p in label.split("/"))


def _app_id(machine: str, what: str) -> str:
    """A rerun application id (letters, digits, ``_`` and ``-`` only), e.g. ``vproto-i4_crank-simulation``."""
    return re.sub(r"[^A-Za-z0-9_-]", "_", f"vproto-{machine}-{what}")


def _rgba8(rgba) -> list[int]:
    return [int(round(255 * min(max(float(c), 0.0), 1.0))) for c in rgba]


@dataclass(frozen=True)
class _Visual:
    body: str  # MuJoCo body name
    geom: str
    stl: bytes
    pos: np.ndarray  # geom frame in the body frame (as specified, before MuJoCo recentres the mesh)
    quat_wxyz: np.ndarray
    rgba: tuple[float, float, float, float]


def _visuals(build: "MujocoBuild") -> list[_Visual]:
    """Every mesh geom of the spec with its STL data (in-memory assets, else the spec's ``meshdir``)."""
    spec = build.spec
    out = []
    for g in spec.geoms:
        if not g.meshname:
            continue
        mesh = spec.mesh(g.meshname)
        file_name = mesh.file if mesh is not None else build.mesh_files.get(g.meshname, "")
        data = spec.assets.get(file_name)
        if data is None:
            path = Path(spec.meshdir or ".") / file_name
            if not path.is_file():
                raise MissingFileError(f"mesh {g.meshname!r} of geom {g.name!r}: no STL data in the spec's "
                                        f"assets and no file {path}")
            data = path.read_bytes()
        out.append(_Visual(body=g.parent.name, geom=g.name, stl=bytes(data), pos=np.array(g.pos, float),
                           quat_wxyz=np.array(g.quat, float), rgba=tuple(float(c) for c in g.rgba)))
    return out


def _primitive_geoms(build: "MujocoBuild") -> list:
    """The visual geoms drawn as primitives (spheres, capsules, cylinders: an element kind's pendulums and
    valves), in spec order."""
    import mujoco

    kinds = (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER)
    return [g for g in build.spec.geoms if not g.meshname and g.type in kinds and g.contype == 0 and g.group == 2]


def _log_primitive(rec: "rerun.RecordingStream", path: str, g) -> None:
    """One primitive visual geom, static in its body's frame: a sphere as an ellipsoid, a capsule (its
    ``fromto`` segment or its frame's z axis) and a cylinder (its frame's z axis, ``size = [r, half-length]``)."""
    import mujoco
    import rerun as rr

    color = [_rgba8(g.rgba)]
    fill = rr.components.FillMode.Solid
    r = float(g.size[0])
    if g.type == mujoco.mjtGeom.mjGEOM_SPHERE:
        rec.log(path, rr.Ellipsoids3D(centers=[list(g.pos)], half_sizes=[[r, r, r]], colors=color, fill_mode=fill),
                static=True)
        return
    fromto = np.asarray(g.fromto, float)
    if np.all(np.isfinite(fromto)) and np.any(fromto[:3] != fromto[3:]):
        a, axis = fromto[:3], fromto[3:] - fromto[:3]
    else:
        z = np.zeros(3)
        mujoco.mju_rotVecQuat(z, np.array([0.0, 0.0, 1.0]), np.asarray(g.quat, float))
        z *= 2.0 * float(g.size[1])
        a, axis = np.asarray(g.pos, float) - 0.5 * z, z
    length = float(np.linalg.norm(axis))
    q_wxyz = np.zeros(4)
    mujoco.mju_quatZ2Vec(q_wxyz, axis)  # the rotation of the z axis onto the segment
    q = wxyz_to_xyzw(q_wxyz)
    if g.type == mujoco.mjtGeom.mjGEOM_CAPSULE:
        rec.log(path, rr.Capsules3D(translations=[a], quaternions=[q], lengths=[length], radii=[r], colors=color),
                static=True)
    else:
        rec.log(path, rr.Cylinders3D(centers=[a + 0.5 * axis], quaternions=[q], lengths=[length], radii=[r],
                                     colors=color, fill_mode=fill), static=True)


def _moving_bodies(model: "mujoco.MjModel", build: "MujocoBuild") -> list[str]:
    """Names of the bodies that carry a mesh geom or a primitive visual, in body order."""
    have = {g.parent.name for g in build.spec.geoms if g.meshname} | {g.parent.name for g in _primitive_geoms(build)}
    return [model.body(i).name for i in range(1, model.nbody) if model.body(i).name in have]


def body_poses(model: "mujoco.MjModel", qpos: np.ndarray,
               bodies: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """World poses of ``bodies`` at every row of ``qpos`` (``mj_kinematics``).

    Returns ``(translation (n, nb, 3) [m], quaternion (n, nb, 4) x, y, z, w)``.
    """
    import mujoco

    qpos = np.atleast_2d(np.asarray(qpos, dtype=float))
    if qpos.shape[1] != model.nq:
        raise UsageError(f"qpos: expected {model.nq} columns (model.nq), got shape {qpos.shape}")
    ids = [model.body(b).id for b in bodies]
    data = mujoco.MjData(model)
    pos = np.empty((qpos.shape[0], len(ids), 3))
    quat = np.empty((qpos.shape[0], len(ids), 4))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos[i] = data.xpos[ids]
        quat[i] = data.xquat[ids]
    return pos, wxyz_to_xyzw(quat)


def log_mechanism(rec: "rerun.RecordingStream", build: "MujocoBuild", root: str = "world") -> list[str]:
    """Log every visual mesh of ``build`` once, static, at ``<root>/<body>/visual`` (and every primitive
    visual of an element kind at ``<root>/<body>/<geom>``); returns the body names.

    Each mesh is an ``Asset3D`` (the STL data as built, media type
    ``model/stl``, the geom colour as albedo) with a static ``Transform3D``
    of the geom frame in its body; the body poses are logged separately at
    ``<root>/<body>``.
    """
    import rerun as rr

    visuals = _visuals(build)
    for v in visuals:
        path = f"{root}/{_part(v.body)}/visual"
        rec.log(path, rr.Transform3D(translation=v.pos, quaternion=wxyz_to_xyzw(v.quat_wxyz)), static=True)
        rec.log(path, rr.Asset3D(contents=v.stl, media_type=rr.MediaType.STL, albedo_factor=_rgba8(v.rgba)),
                static=True)
    primitives = _primitive_geoms(build)  # an element kind's own visuals (pendulums, valves)
    for g in primitives:
        _log_primitive(rec, f"{root}/{_part(g.parent.name)}/{_part(g.name.rsplit('/', 1)[-1])}", g)
    return list(dict.fromkeys([v.body for v in visuals] + [g.parent.name for g in primitives]))


def _send_poses(rec: "rerun.RecordingStream", root: str, bodies: Sequence[str], index,
                pos: np.ndarray, quat_xyzw: np.ndarray) -> None:
    import rerun as rr

    for j, b in enumerate(bodies):
        rec.send_columns(f"{root}/{_part(b)}", indexes=[index],
                         columns=rr.Transform3D.columns(translation=pos[:, j], quaternion=quat_xyzw[:, j]))


# ---------------------------------------------------------------- simulation

def _result_qpos(result: "SimResult", build: "MujocoBuild", model: "mujoco.MjModel") -> np.ndarray:
    """The result's ``qpos``, else rebuilt from the node angles (slider-cranks closed exactly)."""
    meta = result.meta or {}
    # a run's joint coordinates belong to its formulation (vproto.mujoco.build); runs saved before the
    # formulation was recorded were all relative.  Another build replays it from the node angles.
    formulation = meta.get("formulation", "relative" if "integrator" in meta else build.formulation)
    if result.qpos is not None and formulation == build.formulation:
        q = np.asarray(result.qpos, dtype=float)
        if q.shape != (result.time.size, model.nq):
            raise UsageError(f"SimResult.qpos: expected shape ({result.time.size}, {model.nq}) "
                             f"(samples, model.nq), got {q.shape}; pass the build the result was simulated "
                             "on (vproto.sim.runtime builds with build_spec(..., driver=True))")
        return q
    names = build.machine.node_names
    labels = [f"node/{n}/angle" for n in names]
    missing = [x for x in labels if x not in result]
    if missing:
        raise UsageError("SimResult has no qpos and not every node angle, so the mechanism cannot be replayed; "
                         f"missing {missing}")
    angles = np.column_stack([result[x] for x in labels])
    return np.array([build.qpos(model, row) for row in angles])


def _series_name(label: str, unit: str) -> str:
    parts = label.split("/")
    what = f"{parts[1]} {parts[2]}" if len(parts) == 3 else label
    return f"{what} [{unit}]" if unit else what


def log_result(result: "SimResult", build: "MujocoBuild", rec: "rerun.RecordingStream", *,
               model: "mujoco.MjModel | None" = None) -> dict[str, list[str]]:
    """Log a result into ``rec``: static meshes, body poses and signals on ``sim_time``.

    Returns the entity paths of the signals grouped by the title of the view
    that shows them (``"Speeds [rev/min]"``, ``"Shaft torques [N m]"``, ...),
    for :func:`simulation_blueprint`.
    """
    import rerun as rr

    model = build.compile() if model is None else model
    time = np.asarray(result.time, dtype=float)
    index = rr.TimeColumn(SIM_TIMELINE, duration=time)

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    log_mechanism(rec, build, "world")
    bodies = _moving_bodies(model, build)
    pos, quat = body_poses(model, _result_qpos(result, build, model), bodies)
    _send_poses(rec, "world", bodies, index, pos, quat)

    groups: dict[str, list[str]] = {}
    for j, (lab, unit) in enumerate(zip(result.labels, result.units)):
        shown, factor = display_unit(unit)
        path = _label_path(lab)
        rec.log(path, rr.SeriesLines(names=_series_name(lab, shown)), static=True)
        rec.send_columns(path, indexes=[index], columns=rr.Scalars.columns(scalars=result.data[:, j] * factor))
        groups.setdefault(_view_title(lab, shown), []).append(path)

    a, b = build.machine.twist_nodes
    if f"node/{a}/angle" in result and f"node/{b}/angle" in result:
        path = "signals/derived/crank_twist"
        twist = (result[f"node/{a}/angle"] - result[f"node/{b}/angle"]) * (180.0 / math.pi)
        rec.log(path, rr.SeriesLines(names=f"crank twist {a} - {b} [deg]"), static=True)
        rec.send_columns(path, indexes=[index], columns=rr.Scalars.columns(scalars=twist))
        groups.setdefault(_view_title("derived/crank_twist", "deg"), []).append(path)
    return groups


# title of the time-series view of a signal group (kind, quantity); _MAIN_VIEWS form the right-hand column
_VIEW_TITLES = {
    ("node", "speed"): "Speeds [rev/min]",
    ("driver", "speed"): "Speeds [rev/min]",
    ("shaft", "torque"): "Shaft torques [N m]",
    ("cylinder", "pressure"): "Cylinder pressures [bar]",
    ("derived", "crank_twist"): "Crank twist [deg]",
    ("shaft", "twist"): "Shaft twists [deg]",
    ("node", "angle"): "Node angles [deg]",
    ("driver", "angle"): "Node angles [deg]",
    ("cylinder", "piston_force"): "Piston forces [N]",
    ("cylinder", "piston_position"): "Piston positions [mm]",
    ("constraint", "residual"): "Loop-closure residual [mm]",
    ("governor", "torque"): "Governor torque [N m]",
}
_MAIN_VIEWS = ("Speeds [rev/min]", "Shaft torques [N m]", "Cylinder pressures [bar]", "Crank twist [deg]")


def _view_title(label: str, unit: str) -> str:
    """Title of the time-series view that shows signal ``label`` (display ``unit``)."""
    parts = label.split("/")
    kind, quantity = parts[0], parts[-1]
    return _VIEW_TITLES.get((kind, quantity), f"{kind.capitalize()} {quantity.replace('_', ' ')} [{unit}]")


def simulation_blueprint(groups: Mapping[str, Sequence[str]], machine_name: str = ""):
    """Layout: the mechanism in 3-D on the left (secondary signals in tabs below it), the main signals on the right.

    ``groups`` maps a view title to its signal entity paths (as returned by :func:`log_result`).
    """
    import rerun.blueprint as rrb

    def view(title: str):
        return rrb.TimeSeriesView(name=title, origin="/signals",
                                  contents=["/" + p.lstrip("/") for p in groups[title]])

    right = [view(t) for t in _MAIN_VIEWS if groups.get(t)]
    more = [view(t) for t, paths in groups.items() if t not in _MAIN_VIEWS and paths]
    title = f"{machine_name} mechanism" if machine_name else "Mechanism"
    left: object = rrb.Spatial3DView(name=title, origin="/world")
    if more:
        left = rrb.Vertical(left, rrb.Tabs(*more, name="More signals"), row_shares=[3, 2])
    layout = rrb.Horizontal(left, rrb.Vertical(*right, name="Signals"), column_shares=[3, 2]) if right else left
    return rrb.Blueprint(layout, rrb.TimePanel(timeline=SIM_TIMELINE), collapse_panels=False)


def _write(path: str | Path, application_id: str, name: str, fill) -> Path:
    """Record into a fresh ``RecordingStream`` saved to a temporary file, then rename it onto ``path``."""
    import rerun as rr

    def writer(tmp: Path) -> None:
        rec = rr.RecordingStream(application_id=application_id)
        rec.save(tmp)
        rec.send_recording_name(name)
        try:
            fill(rec)
        finally:
            rec.flush()
            rec.disconnect()  # finalises the file sink (footer) before the rename
        tmp.chmod(0o644)  # mkstemp creates 0600; a recording is meant to be shared

    return write_atomic(path, writer)


def record_simulation(result: "SimResult", build: "MujocoBuild", path: str | Path, *, blueprint: bool = True,
                      application_id: str | None = None) -> Path:
    """Write an ``.rrd`` replaying ``result`` on the 3-D mechanism of ``build``; returns the path.

    The body poses come from ``result.qpos`` (or, without it, from the node
    angles through :meth:`~vproto.mujoco.build.MujocoBuild.qpos`) by
    ``mj_kinematics``; every signal is plotted in display units (module
    docstring).  ``blueprint=True`` adds the default layout
    (:func:`simulation_blueprint`).
    """
    machine = build.machine.name
    app = application_id or _app_id(machine, "simulation")

    def fill(rec) -> None:
        groups = log_result(result, build, rec)
        if blueprint:
            rec.send_blueprint(simulation_blueprint(groups, machine))

    return _write(path, app, f"{machine} simulation", fill)


# ---------------------------------------------------------------- mode shapes

def mode_entity(index: int, frequency_hz: float) -> str:
    """Entity-path part of mode ``index`` (1-based), e.g. ``mode1_496Hz``."""
    return f"mode{index}_{frequency_hz:.0f}Hz"


def _bounds(model: "mujoco.MjModel", qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    import mujoco

    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    r = model.geom_rbound[:, None]
    lo, hi = np.min(data.geom_xpos - r, axis=0), np.max(data.geom_xpos + r, axis=0)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        lo, hi = np.zeros(3), np.ones(3)
    return lo, hi


def _mode_text(k: int, mode, amplitude_deg: float, names: Sequence[str]) -> str:
    rows = "\n".join(f"| {n} | {mode.shape.get(n, 0.0):+.3f} | {amplitude_deg * mode.shape.get(n, 0.0):+.2f} |"
                     for n in names)
    return (f"## Mode {k}: {mode.frequency_hz:.1f} Hz\n\n"
            f"- undamped natural frequency: **{mode.frequency_hz:.2f} Hz**\n"
            f"- damping ratio: **ζ = {100 * mode.damping_ratio:.2f} %**"
            f" (damped frequency {mode.damped_frequency_hz:.2f} Hz)\n"
            f"- animation: twist exaggerated to {amplitude_deg:g}° at the largest node; "
            "1 s on the timeline = one period\n\n"
            "| node | shape | animated amplitude [deg] |\n|---|---|---|\n" + rows + "\n")


def _summary_text(modes: "ModalResult", shown: int, amplitude_deg: float) -> str:
    rows = "\n".join(f"| {k} | {m.frequency_hz:.2f} | {100 * m.damping_ratio:.2f} | "
                     f"{'3-D view' if k <= shown else '-'} |" for k, m in enumerate(modes.modes, 1))
    name = modes.machine_name or "machine"
    return (f"# Torsional modes of {name}\n\n"
            f"Engine: {modes.engine}; rigid-body modes: {modes.rigid_body_modes}.\n\n"
            "| mode | frequency [Hz] | damping ratio [%] | shown |\n|---|---|---|---|\n" + rows + "\n\n"
            f"Each 3-D view animates one mode: node angle = A · shape(node) · sin(2π t), the largest node "
            f"turning ±{amplitude_deg:g}° (greatly exaggerated), the connecting rods and pistons following "
            "the crank throws exactly.  The orange line above the train is the mode shape (amplitude per "
            "node, zero line in grey).  Time axis `mode_cycle`: 1 s = one period of every mode.\n")


def _shape_geometry(build: "MujocoBuild", model: "mujoco.MjModel", q_rest: np.ndarray, shape: Mapping[str, float],
                    z0: float, height: float) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray, list[str]]:
    """Line segments (along shafts and tuned-damper rubbers) of the shape curve and the zero line, node points."""
    import mujoco

    data = mujoco.MjData(model)
    data.qpos[:] = q_rest
    mujoco.mj_kinematics(model, data)
    mc = build.machine
    names = list(mc.node_names)
    base = {n: data.xpos[model.body(build.node_body[n]).id].copy() for n in names}
    point = {n: np.array([base[n][0], base[n][1], z0 + height * shape.get(n, 0.0)]) for n in names}
    zero = {n: np.array([base[n][0], base[n][1], z0]) for n in names}
    links = [s.between for s in mc.shafts] + [(t.at, t.name) for t in mc.tuned_dampers]
    curve = [np.array([point[a], point[b]]) for a, b in links]
    zero_line = [np.array([zero[a], zero[b]]) for a, b in links]
    return curve, zero_line, np.array([point[n] for n in names]), names


def record_mode_shapes(modes: "ModalResult", build: "MujocoBuild", path: str | Path, *, n_modes: int = 4,
                       amplitude_deg: float = 15.0, cycles: int = 2, frames_per_cycle: int = 48,
                       crank_angle: float = 0.0, blueprint: bool = True,
                       application_id: str | None = None) -> Path:
    """Write an ``.rrd`` animating the first ``n_modes`` torsional mode shapes on the 3-D mechanism.

    For mode k the node angles are ``θ(t) = θ_rest + A·shape·sin(2π t)``,
    ``t`` in periods (``cycles`` periods of ``frames_per_cycle`` frames),
    ``A`` such that the largest node turns ``amplitude_deg``; ``θ_rest`` is
    the train turned rigidly to ``crank_angle`` [rad].  Poses come from
    :meth:`~vproto.mujoco.build.MujocoBuild.qpos` (slider-cranks closed
    exactly) and ``mj_kinematics``.  Each mode is its own subtree
    ``modes/<mode>`` (shifted in y so that all modes sit side by side) with
    its own 3-D view, a mode-shape line and a text description.
    """
    import rerun as rr

    if int(n_modes) < 1 or int(cycles) < 1 or int(frames_per_cycle) < 2:
        raise UsageError(f"record_mode_shapes: need n_modes >= 1, cycles >= 1, frames_per_cycle >= 2; got "
                         f"{n_modes!r}, {cycles!r}, {frames_per_cycle!r}")
    if not (math.isfinite(amplitude_deg) and amplitude_deg > 0):
        raise UsageError(f"amplitude_deg: expected a positive angle [deg], got {amplitude_deg!r}")
    shown = list(modes.modes[: int(n_modes)])
    if not shown:
        raise UsageError(f"record_mode_shapes: {modes.machine_name or 'the machine'} has no flexible modes to show")
    model = build.compile()
    names = list(build.machine.node_names)
    rest = build.rigid_node_angles(crank_angle)
    q_rest = build.qpos(model, rest)
    bodies = _moving_bodies(model, build)
    lo, hi = _bounds(model, q_rest)
    extent = float(np.max(hi - lo)) or 1.0
    pitch_y = 1.4 * float(hi[1] - lo[1]) + 0.2 * extent
    z0, height = float(hi[2]) + 0.15 * extent, 0.25 * extent
    t = np.arange(int(cycles) * int(frames_per_cycle)) / int(frames_per_cycle)  # [periods]
    index = rr.TimeColumn(MODE_TIMELINE, duration=t)
    amp = math.radians(amplitude_deg)
    machine = build.machine.name
    app = application_id or _app_id(machine, "modes")
    entities = [mode_entity(k, m.frequency_hz) for k, m in enumerate(shown, 1)]

    def fill(rec) -> None:
        rec.log("modes/summary", rr.TextDocument(_summary_text(modes, len(shown), amplitude_deg),
                                                 media_type=rr.MediaType.MARKDOWN), static=True)
        for k, (mode, ent) in enumerate(zip(shown, entities), 1):
            root = f"modes/{ent}"
            shape = {n: float(mode.shape.get(n, 0.0)) for n in names}
            scale = amp / max(max(abs(v) for v in shape.values()), 1e-300)
            rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            rec.log(root, rr.Transform3D(translation=[0.0, -(k - 1) * pitch_y, 0.0]), static=True)
            log_mechanism(rec, build, root)
            s = np.sin(2.0 * np.pi * t)
            qpos = np.array([build.qpos(model, {n: rest[n] + scale * shape[n] * si for n in names}) for si in s])
            pos, quat = body_poses(model, qpos, bodies)
            _send_poses(rec, root, bodies, index, pos, quat)
            curve, zero_line, points, labels = _shape_geometry(build, model, q_rest, shape, z0, height)
            rec.log(f"{root}/shape/zero", rr.LineStrips3D(zero_line, colors=_MODE_ZERO_COLOR, radii=0.0015),
                    static=True)
            rec.log(f"{root}/shape/curve", rr.LineStrips3D(curve, colors=_MODE_SHAPE_COLOR, radii=0.003),
                    static=True)
            rec.log(f"{root}/shape/nodes", rr.Points3D(points, colors=_MODE_SHAPE_COLOR, radii=0.006,
                                                       labels=[f"{n} {shape[n]:+.2f}" for n in labels]),
                    static=True)
            rec.log(f"{root}/description", rr.TextDocument(_mode_text(k, mode, amplitude_deg, names),
                                                           media_type=rr.MediaType.MARKDOWN), static=True)
        if blueprint:
            rec.send_blueprint(_modes_blueprint(shown, entities))

    return _write(path, app, f"{machine} torsional modes", fill)


def _modes_blueprint(shown, entities):
    import rerun.blueprint as rrb

    views = [rrb.Spatial3DView(name=f"Mode {k}: {m.frequency_hz:.1f} Hz, ζ = {100 * m.damping_ratio:.2f} %",
                               origin=f"/modes/{ent}", contents=["$origin/**", f"- /modes/{ent}/description"])
             for k, (m, ent) in enumerate(zip(shown, entities), 1)]
    texts = [rrb.TextDocumentView(name=f"Mode {k}", origin=f"/modes/{ent}/description")
             for k, ent in enumerate(entities, 1)]
    side = rrb.Vertical(rrb.TextDocumentView(name="Mode table", origin="/modes/summary"),
                        rrb.Tabs(*texts, name="Mode details"), row_shares=[1, 1])
    layout = rrb.Horizontal(rrb.Grid(*views, name="Mode shapes (exaggerated)"), side, column_shares=[3, 1])
    return rrb.Blueprint(layout, rrb.TimePanel(timeline=MODE_TIMELINE, play_state="playing", loop_mode="all"),
                         collapse_panels=False)
