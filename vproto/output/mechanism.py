"""The mechanism as MuJoCo draws it: ``mechanism.png`` of a report.

One picture per machine: a view framed on the whole train with its node names, and below it one frame
per flexible mode (up to :data:`MODES_SHOWN`) with the mode's shape put on the mechanism, exaggerated
so that its largest node turns :data:`MODE_ANGLE` (a translation, a valve's, moves :data:`MODE_SHIFT` of
the model's size).  The scene style is :data:`SCENE`, one for every machine.

MuJoCo renders offscreen through EGL, else OSMesa (:func:`offscreen_context`), whatever ``MUJOCO_GL``
chose for the ``mujoco.Renderer``: the context is made here, so a process that imported MuJoCo before
(every report run) can still render.  Where neither works, :func:`write_mechanism` writes no picture and
returns the reason, which the report records (``summary.json``: ``mechanism_note``); nothing fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from vproto.errors import RenderUnavailable

__all__ = ["offscreen_context", "Camera", "frame_camera", "Renderer", "Picture",
           "machine_picture", "air_engine_picture",
           "render_picture", "write_mechanism", "mechanism_block", "label_positions", "SCENE", "MODES_SHOWN",
           "MODE_ANGLE", "MODE_SHIFT", "CLEARANCE"]

#: the one scene style: the camera's elevation and its angle to the train's axis [deg], the background's
#: gradient (top, bottom), the headlight, the main view's and each mode frame's size [px]
SCENE: dict[str, Any] = {
    "elevation": -22.0, "azimuth_to_axis": 62.0, "sky": ((0.97, 0.98, 1.0), (0.80, 0.84, 0.90)),
    "ambient": 0.45, "diffuse": 0.55, "main": (1200, 560), "frame": (600, 360), "margin": 1.1,
}
MODES_SHOWN = 4
MODE_ANGLE = math.radians(25.0)  # the largest node's angle in a mode frame
MODE_SHIFT = 0.04  # the largest translation in a mode frame, of the model's size


def offscreen_context(width: int, height: int):
    """An offscreen OpenGL context, made current: MuJoCo's EGL one, else its OSMesa one."""
    reasons = []
    for backend in ("egl", "osmesa"):
        try:
            module = __import__(f"mujoco.{backend}", fromlist=["GLContext"])
            ctx = module.GLContext(int(width), int(height))
            ctx.make_current()
            return ctx
        except Exception as err:  # noqa: BLE001 - an unusable backend of any kind: try the next, report all
            reasons.append(f"{backend}: {type(err).__name__}: {err}".strip())
    raise RenderUnavailable("no offscreen OpenGL context for MuJoCo's renderer (" + "; ".join(reasons) + "); "
                            "install the EGL (libegl1) or OSMesa (libosmesa6) libraries to get the picture")


@dataclass
class Picture:
    """What to draw: the compiled model, its rest pose, the labelled bodies and the mode frames."""

    name: str
    model: Any
    rest: np.ndarray
    labels: Mapping[str, int]  # label -> body id
    frames: list[tuple[str, np.ndarray, Mapping[str, float]]] = field(default_factory=list)  # (title, qpos, shape)
    shape_bodies: Mapping[str, int] = field(default_factory=dict)  # a shape's coordinate -> the body it moves
    azimuth: float | None = None  # the view's azimuth [deg]; None: across the longest horizontal axis


def _style(spec) -> None:
    """The scene style on a spec: the gradient sky, the headlight, an offscreen buffer large enough."""
    import mujoco

    top, bottom = SCENE["sky"]
    spec.add_texture(name="vproto_sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=list(top), rgb2=list(bottom),
                     width=256, height=256)
    spec.visual.headlight.ambient = [SCENE["ambient"]] * 3
    spec.visual.headlight.diffuse = [SCENE["diffuse"]] * 3
    spec.visual.headlight.specular = [0.2] * 3
    w = max(SCENE["main"][0], SCENE["frame"][0])
    h = max(SCENE["main"][1], SCENE["frame"][1])
    spec.visual.global_.offwidth = max(int(spec.visual.global_.offwidth), w)
    spec.visual.global_.offheight = max(int(spec.visual.global_.offheight), h)


def _scale(shape: Mapping[str, float], angle: float) -> float:
    return angle / max(max((abs(v) for v in shape.values()), default=0.0), 1e-300)


def machine_picture(machine, modes=None, *, n_modes: int = MODES_SHOWN) -> Picture:
    """The picture of a :class:`~vproto.model.machine.Machine`: its MuJoCo build with visuals, the nodes'
    bodies labelled, the frames of the first ``n_modes`` flexible modes of ``modes`` (a
    :class:`~vproto.results.modal.ModalResult` in node angles, the lumped twin's by default)."""
    from vproto.mujoco.build import build_spec

    build = build_spec(machine, integrator="RK4")
    _style(build.spec)
    model = build.compile()
    rest_angles = build.rigid_node_angles(0.0)
    rest = build.qpos(model, rest_angles)
    stations = {n for d in machine.distributed_shafts for n in d.inner_nodes}  # a shaft's own stations: unnamed
    labels = {n: model.body(build.node_body[n]).id for n in machine.node_names
              if n in build.node_body and n not in stations}
    bodies = {n: model.body(build.node_body[n]).id for n in machine.node_names if n in build.node_body}
    if modes is None:
        from vproto.lumped.twin import LumpedTwin

        modes = LumpedTwin.from_machine(machine).modes()
    frames = []
    for k, mode in enumerate(modes.modes[: int(n_modes)], 1):
        shape = {n: float(mode.shape.get(n, 0.0)) for n in machine.node_names}
        s = _scale(shape, MODE_ANGLE)
        q = build.qpos(model, {n: rest_angles[n] + s * shape[n] for n in machine.node_names})
        frames.append((f"mode {k}: {_hz(mode.frequency_hz)}", q, shape))
    return Picture(machine.name, model, rest, labels, frames, bodies)


def air_engine_picture(engine, modes=None, *, n_modes: int = MODES_SHOWN) -> Picture:
    """The picture of an :class:`~vproto.model.air_engine.AirEngine`: its mechanism as the runs build it
    (:class:`vproto.sim.air_engine.Mechanism`, with visuals), the crank at TDC, its bodies labelled, the frames
    of the lumped twin's first ``n_modes`` modes (joint coordinates: a hinge turns by :data:`MODE_ANGLE` at
    most, a slide moves :data:`MODE_SHIFT` of the model's size)."""
    from vproto.sim.air_engine import JOINTS, Mechanism

    mech = Mechanism.of(engine, visuals=True)
    _style(mech.build.spec)
    model = mech.build.spec.compile()
    mech = Mechanism(mech.engine, mech.machine, mech.build, model, mech.plan)
    rest = mech.qpos(0.0)
    names = {"crank": "crank", "flywheel": "flywheel", "rod": "cylinder/rod", "piston": "cylinder/piston",
             "camshaft": "camshaft",
             **{f"{v}/{p}": f"{v}/{p}" for v in ("intake", "exhaust") for p in ("rocker", "valve")}}
    labels = {label: model.body(body).id for label, body in names.items()}
    if modes is None:
        from vproto.lumped.air_engine import air_engine_modes

        modes = air_engine_modes(engine)
    size = _size(model, rest)
    frames = []
    for k, mode in enumerate(modes.modes[: int(n_modes)], 1):
        q = rest.copy()
        peak = max((abs(v) for v in mode.shape.values()), default=0.0) or 1.0
        for joint, v in mode.shape.items():
            slide = model.jnt_type[model.joint(JOINTS[joint]).id] == 2  # mjJNT_SLIDE
            q[mech.qadr(joint)] += (MODE_SHIFT * size if slide else MODE_ANGLE) * v / peak
        frames.append((f"mode {k}: {_hz(mode.frequency_hz)}", q, dict(mode.shape)))
    shape_bodies = {j: model.jnt_bodyid[model.joint(JOINTS[j]).id] for m in modes.modes for j in m.shape}
    return Picture(engine.name, model, rest, labels, frames, shape_bodies)


def _hz(f: float) -> str:
    """A frequency to three significant figures (whole hertz from 100 Hz), with its unit."""
    from vproto.output.style import hz

    return f"{hz(f)} Hz"


def _bounds(model, qpos) -> tuple[np.ndarray, np.ndarray]:
    """The box around the visible geoms at ``qpos`` [m]: a mesh's by its vertices, any other by its
    bounding sphere."""
    import mujoco

    d = mujoco.MjData(model)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(model, d)
    points = []
    for g in range(model.ngeom):
        if model.geom_rgba[g, 3] <= 0 or model.geom_rbound[g] <= 0:
            continue
        centre = d.geom_xpos[g]
        mesh = int(model.geom_dataid[g]) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH else -1
        if mesh >= 0:
            a, n = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
            points.append(centre + model.mesh_vert[a:a + n] @ d.geom_xmat[g].reshape(3, 3).T)
        else:
            r = float(model.geom_rbound[g])
            points.append(np.array([centre - r, centre + r]))
    if not points:
        return np.zeros(3), np.ones(3)
    allp = np.vstack(points)
    return allp.min(axis=0), allp.max(axis=0)


def _size(model, qpos) -> float:
    lo, hi = _bounds(model, qpos)
    return float(np.max(hi - lo)) or 1.0


@dataclass(frozen=True)
class Camera:
    lookat: np.ndarray
    distance: float
    azimuth: float  # [deg]
    elevation: float  # [deg]
    fovy: float  # [deg]

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position, forward, right and up of the camera (MuJoCo's free camera)."""
        a, e = math.radians(self.azimuth), math.radians(self.elevation)
        forward = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        return self.lookat - self.distance * forward, forward, right, up

    def project(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """Pixel coordinates (x right, y down) of world points."""
        pos, forward, right, up = self.axes()
        v = np.atleast_2d(points) - pos
        z = v @ forward
        focal = 0.5 * height / math.tan(math.radians(self.fovy) / 2)
        return np.column_stack([0.5 * width + focal * (v @ right) / z, 0.5 * height - focal * (v @ up) / z])


def frame_camera(model, qpos, width: int, height: int, azimuth: float | None = None) -> Camera:
    """A camera framed on the whole mechanism at ``qpos``, looking across its longest horizontal axis: the
    distance at which the projected corners of its bounding box fill the view less the margin."""
    lo, hi = _bounds(model, qpos)
    centre, extent = 0.5 * (lo + hi), hi - lo
    if azimuth is None:  # at SCENE's angle to the train's axis, x or y
        azimuth = SCENE["azimuth_to_axis"] + (0.0 if extent[0] >= extent[1] else 90.0)
    fovy = float(model.vis.global_.fovy)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    distance = 0.5 * float(np.linalg.norm(extent)) / math.tan(math.radians(fovy) / 2) or 1.0
    for _ in range(4):  # perspective: the fill is not linear in the distance; a few rescalings settle it
        camera = Camera(centre, distance, azimuth, SCENE["elevation"], fovy)
        px = camera.project(corners, width, height)
        fill = max(np.max(np.abs(px[:, 0] - 0.5 * width)) / (0.5 * width),
                   np.max(np.abs(px[:, 1] - 0.5 * height)) / (0.5 * height))
        distance *= fill * SCENE["margin"]
    return Camera(centre, distance, azimuth, SCENE["elevation"], fovy)


class Renderer:
    """MuJoCo's renderer on one offscreen context (:func:`offscreen_context`): the scene of a model at a
    pose, as an RGB array; :meth:`close` frees the context."""

    def __init__(self, model, width: int, height: int) -> None:
        import mujoco

        self.mj, self.model = mujoco, model
        self.ctx = offscreen_context(width, height)
        self.con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.con)
        self.scene = mujoco.MjvScene(model, maxgeom=20000)
        self.option = mujoco.MjvOption()
        self.data = mujoco.MjData(model)

    def __call__(self, qpos, camera: Camera, width: int, height: int, *, segment: bool = False) -> np.ndarray:
        """The view of ``camera`` at ``qpos``: RGB, or with ``segment`` each pixel's geom id (−1: none)."""
        mj = self.mj
        self.data.qpos[:] = qpos
        mj.mj_kinematics(self.model, self.data)
        cam = mj.MjvCamera()
        cam.type = mj.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = camera.lookat
        cam.distance, cam.azimuth, cam.elevation = camera.distance, camera.azimuth, camera.elevation
        mj.mjv_updateScene(self.model, self.data, self.option, None, cam, mj.mjtCatBit.mjCAT_ALL, self.scene)
        self.scene.flags[mj.mjtRndFlag.mjRND_SEGMENT] = int(segment)
        self.scene.flags[mj.mjtRndFlag.mjRND_IDCOLOR] = int(segment)
        rect = mj.MjrRect(0, 0, int(width), int(height))
        mj.mjr_render(rect, self.scene, self.con)
        rgb = np.empty((int(height), int(width), 3), dtype=np.uint8)
        mj.mjr_readPixels(rgb, None, rect, self.con)
        rgb = np.flipud(rgb)
        if segment:  # MuJoCo's id colour: geom id + 1 in the 24 bits
            c = rgb.astype(np.int64)
            return c[..., 0] + 256 * c[..., 1] + 65536 * c[..., 2] - 1
        return rgb

    def close(self) -> None:
        self.con.free()
        self.ctx.free()


#: a label's box closer than this [px] to a drawn part goes to the other side of its body if that is clearer
CLEARANCE = 45.0


def label_positions(px: np.ndarray, width: int, height: int, gap: float = 26.0,
                     obstacles: np.ndarray | None = None) -> list[tuple[float, float]]:
    """Where each label goes.  A train wider than tall: above or below its body, alternating along the
    train (the other side where the first is over a drawn part, ``obstacles``: points of the parts in the
    picture, and the other is clearer), stacked clear of the labels already placed on that side.  A taller
    mechanism: in a column on the left or the right of it (by the body's side of the centre), evenly spaced
    in the bodies' order."""
    out: list[tuple[float, float]] = [(0.0, 0.0)] * len(px)
    if np.ptp(px[:, 1]) > np.ptp(px[:, 0]):
        centre = float(np.median(px[:, 0]))
        for side in (-1, 1):
            rows = [i for i in range(len(px)) if (px[i, 0] < centre) == (side < 0)]
            rows.sort(key=lambda i: px[i, 1])
            x = float(px[:, 0].min() - 0.12 * width) if side < 0 else float(px[:, 0].max() + 0.12 * width)
            x = float(np.clip(x, 70, width - 70))
            ys = np.linspace(0.1 * height, 0.9 * height, len(rows) + 2)[1:-1] if rows else []
            for i, y in zip(rows, ys):
                out[i] = (x, float(y))
        return out
    order = np.argsort(px[:, 0])
    placed: dict[int, list[tuple[float, float]]] = {1: [], -1: []}
    anchors: dict[int, list[float]] = {1: [], -1: []}
    pts = np.empty((0, 2)) if obstacles is None else np.asarray(obstacles, dtype=float).reshape(-1, 2)

    def clearance(x: float, y: float) -> float:
        return float(np.min(np.hypot(pts[:, 0] - x, pts[:, 1] - y))) if len(pts) else np.inf

    for rank, i in enumerate(order):
        side = 1 if rank % 2 == 0 else -1
        x = float(px[i, 0])
        here, there = (clearance(x, float(px[i, 1]) - s * 0.22 * height) for s in (side, -side))
        if here < CLEARANCE and there > here:
            side = -side
        near = sum(abs(x - a) < 30.0 for a in anchors[side])  # coaxial bodies: their leaders would coincide
        anchors[side].append(x)
        x += 70.0 * near
        y = float(px[i, 1]) - side * 0.22 * height
        edge = 14.0 if side > 0 else height - 14.0  # the picture's edge the stack grows towards

        def taken(x_: float, y_: float) -> bool:
            return any(abs(x_ - a) < 110 and abs(y_ - b) < gap for a, b in placed[side])

        while taken(x, y):
            if (y - edge) * side <= gap:  # no room further out: the free spot nearest its body along the edge
                y = edge
                x = min((x + d for d in np.arange(-12, 13) * 55.0 if 60 <= x + d <= width - 60
                         and not taken(x + d, y)), key=lambda v: abs(v - float(px[i, 0])), default=x + 110.0)
                break
            y -= side * gap
        y = float(np.clip(y, 14, height - 14))
        placed[side].append((x, y))
        out[i] = (x, y)
    rows: dict[tuple[int, float], list[int]] = {}  # the labels of one row: in their bodies' order, no leaders crossing
    for i, (x, y) in enumerate(out):
        rows.setdefault((int(np.sign(y - px[i, 1])), round(y, 3)), []).append(i)
    for members in rows.values():
        slots = sorted(out[i][0] for i in members)
        for i, x in zip(sorted(members, key=lambda i: px[i, 0]), slots):
            out[i] = (x, out[i][1])
    return out


def _stems(ax, px: np.ndarray, values: Sequence[float], width: int, height: int) -> None:
    """The mode shape drawn over a frame: from a dashed zero line near the top, a stem per coordinate at its
    body's position across the picture, its length the coordinate's share of the largest."""
    peak = max((abs(v) for v in values), default=0.0) or 1.0
    y0, reach = 0.13 * height, 0.10 * height
    x = np.clip(px[:, 0], 4, width - 4)
    ax.plot([x.min() - 10, x.max() + 10], [y0, y0], ls="--", lw=0.8, color="0.45")
    for xi, v in zip(x, values):
        y = y0 - reach * v / peak
        ax.plot([xi, xi], [y0, y], lw=1.4, color="tab:red")
        ax.plot([xi], [y], marker="o", ms=3.5, color="tab:red")
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)


def _part_points(model, data) -> np.ndarray:
    """Points of the drawn parts (world frame): each visible geom's centre and the ends of its long axis
    (a pushrod's, a rod's), where a label would hide it."""
    out = []
    for g in range(model.ngeom):
        if model.geom_rgba[g, 3] <= 0.0:
            continue
        c, axis = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)[:, 2]
        half = float(model.geom_size[g, 2] if model.geom_type[g] == 6 else model.geom_size[g, 1])  # 6: mjGEOM_BOX
        out += [c, c + half * axis, c - half * axis]
    return np.array(out) if out else np.zeros((0, 3))


def render_picture(picture: Picture, path: str | Path) -> Path:
    """Render ``picture`` to the PNG ``path`` (written atomically): the labelled view over a row of mode
    frames."""
    import mujoco

    from vproto.output.figures import new_figure, save_figure

    W, H = SCENE["main"]
    w, h = SCENE["frame"]
    render = Renderer(picture.model, max(W, w), max(H, h))
    try:
        camera = frame_camera(picture.model, picture.rest, W, H, picture.azimuth)
        main = render(picture.rest, camera, W, H)
        small = frame_camera(picture.model, picture.rest, w, h, picture.azimuth)
        frames = [(title, render(q, small, w, h), shape) for title, q, shape in picture.frames]
        d = mujoco.MjData(picture.model)
        d.qpos[:] = picture.rest
        mujoco.mj_kinematics(picture.model, d)
        names = list(picture.labels)
        px = camera.project(np.array([d.xpos[picture.labels[n]] for n in names]), W, H)
        parts = camera.project(_part_points(picture.model, d), W, H)
        coords = list(picture.shape_bodies)
        spx = small.project(np.array([d.xpos[picture.shape_bodies[c]] for c in coords]), w, h) if coords else None
    finally:
        render.close()
    cols = max(1, len(frames))
    fig = new_figure((12.0, 5.6 + (3.0 if frames else 0.0)))
    grid = fig.add_gridspec(2 if frames else 1, cols, height_ratios=[5.6, 3.0] if frames else [1.0])
    ax = fig.add_subplot(grid[0, :])
    ax.imshow(main)
    for name, (x, y), (tx, ty) in zip(names, px, label_positions(px, W, H, obstacles=parts)):
        ax.annotate(name, (x, y), (tx, ty), ha="center", va="center", fontsize=9,
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="0.6", alpha=0.9),
                    arrowprops=dict(arrowstyle="-", color="0.35", lw=0.8))
    ax.set_title(f"{picture.name}: the MuJoCo model (real bodies, joints and constraints) at rest", fontsize=11)
    ax.set_axis_off()
    for k, (title, img, shape) in enumerate(frames):
        a = fig.add_subplot(grid[1, k])
        a.imshow(img)
        if spx is not None:  # the shape over the bodies it moves: a stem per coordinate from a zero line
            _stems(a, spx, [float(shape.get(c, 0.0)) for c in coords], w, h)
        a.set_title(f"{title}, shape exaggerated", fontsize=9)
        a.set_axis_off()
    return save_figure(fig, path)


def mechanism_block(description, folder: str | Path, *, modes=None) -> dict[str, str]:
    """:func:`write_mechanism` for a report's ``summary.json``: ``{"mechanism": "mechanism.png"}``, or
    ``{"mechanism_note": why there is none}``."""
    path, note = write_mechanism(description, folder, modes=modes)
    return {"mechanism": path.name} if path is not None else {"mechanism_note": note}


def write_mechanism(description, folder: str | Path, *, modes=None,
                    picture: Callable[..., Picture] | None = None) -> tuple[Path | None, str | None]:
    """Write ``folder/mechanism.png`` of a machine or an air engine: ``(path, None)``, or ``(None, reason)``
    where this machine cannot render offscreen.  An air engine's machine (its runs, ``Machine.air_engine``) or
    description gets :func:`air_engine_picture`: its valve trains' modes at an operating point."""
    from vproto.model.air_engine import AirEngine

    if getattr(description, "air_engine", None) is not None:
        from vproto.model.air_engine_machine import air_engine_of

        description = air_engine_of(description)
    make = picture or (air_engine_picture if isinstance(description, AirEngine) else machine_picture)
    try:
        return render_picture(make(description, modes), Path(folder) / "mechanism.png"), None
    except RenderUnavailable as err:
        return None, str(err)

