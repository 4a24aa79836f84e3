"""The mechanism picture of a report (issue 27, item 4): MuJoCo's offscreen render of the real bodies,
framed on the whole machine, its node names where the nodes are, a frame per flexible mode with the mode's
shape on the mechanism; and a clear note, not a failure, where the machine cannot render offscreen."""

from __future__ import annotations

import math

import numpy as np
import pytest

import vproto
from vproto.model.air_engine_machine import air_engine_of
from vproto.output import mechanism
from vproto.errors import RenderUnavailable
from vproto.output.mechanism import (
    MODE_ANGLE,
    SCENE,
    Renderer,
    air_engine_picture,
    frame_camera,
    machine_picture,
    mechanism_block,
    write_mechanism,
)

from _trains import geared_train

pytestmark = pytest.mark.mujoco

try:  # the machine's own answer: can it render offscreen at all?
    mechanism.offscreen_context(8, 8).free()
    RENDERS = True
except RenderUnavailable:
    RENDERS = False
needs_gl = pytest.mark.skipif(not RENDERS, reason="no offscreen OpenGL (EGL, OSMesa) here: the fallback is tested")


def _png_size(path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


@needs_gl
@pytest.mark.parametrize("name", ["i4_crank", "geared_compressor", "air_engine"])
def test_the_picture_is_written(name, tmp_path):
    path, note = write_mechanism(vproto.load(name), tmp_path)
    assert note is None and path == tmp_path / "mechanism.png"
    w, h = _png_size(path)
    assert w > 1000 and h > 800


def _label_anchors(picture) -> dict[str, tuple[bool, bool]]:
    """Per labelled body: (its projected origin is a pixel of the body, it is a pixel of some body), read
    from the segmentation render, so the label's anchor is where MuJoCo draws the body (or the body in front
    of it: coaxial discs hide each other)."""
    import mujoco

    W, H = SCENE["main"]
    camera = frame_camera(picture.model, picture.rest, W, H, picture.azimuth)
    render = Renderer(picture.model, W, H)
    try:
        ids = render(picture.rest, camera, W, H, segment=True)
    finally:
        render.close()
    d = mujoco.MjData(picture.model)
    d.qpos[:] = picture.rest
    mujoco.mj_kinematics(picture.model, d)
    out = {}
    for name, body in picture.labels.items():
        geoms = [g for g in range(picture.model.ngeom) if picture.model.geom_bodyid[g] == body]
        x, y = camera.project(d.geom_xpos[geoms[0]] if geoms else d.xpos[body], W, H)[0]
        assert 0 <= x < W and 0 <= y < H, (name, x, y)  # framed: every node inside the view
        window = ids[max(0, int(y) - 3):int(y) + 4, max(0, int(x) - 3):int(x) + 4]
        out[name] = (bool(np.isin(window, geoms).any()), bool((window >= 0).any()))
    return out


@needs_gl
@pytest.mark.parametrize("seed", [3, 11])
def test_every_node_is_in_view_and_its_label_points_at_the_machine(seed):
    machine = geared_train(seed, gears=2)
    picture = machine_picture(machine)
    assert set(picture.labels) == set(machine.node_names)
    anchors = _label_anchors(picture)
    assert all(on_machine for _, on_machine in anchors.values()), anchors
    assert sum(own for own, _ in anchors.values()) >= len(anchors) / 3  # the rest behind a disc in front


@needs_gl
def test_the_air_engines_labels_land_on_its_valves():
    anchors = _label_anchors(air_engine_picture(air_engine_of(vproto.load("air_engine"))))
    assert anchors["intake/valve"] == anchors["exhaust/valve"] == (True, True)
    assert all(on_machine for _, on_machine in anchors.values()), anchors


def test_a_mode_frame_turns_the_largest_node_by_the_mode_angle():
    machine = vproto.load("i4_crank")
    modes = vproto.modes(machine)
    picture = machine_picture(machine, modes, n_modes=2)
    assert [t for t, _, _ in picture.frames] == ["mode 1: 496 Hz", "mode 2: 1361 Hz"]
    from vproto.mujoco.build import build_spec

    build = build_spec(machine, integrator="RK4")
    A = build.node_map(picture.model)  # node angles from qpos
    for (_, q, shape), mode in zip(picture.frames, modes.modes):
        turned = A @ (q - picture.rest)
        peak = max(shape, key=lambda n: abs(shape[n]))
        i = list(machine.node_names).index(peak)
        np.testing.assert_allclose(abs(turned[i]), MODE_ANGLE, rtol=1e-12)
        np.testing.assert_allclose(turned / turned[i], [shape[n] / shape[peak] for n in machine.node_names],
                                   atol=1e-12)


def test_without_offscreen_opengl_the_report_says_why(monkeypatch, tmp_path):
    def unavailable(width, height):
        raise RenderUnavailable("no offscreen OpenGL context for MuJoCo's renderer (egl: test)")

    monkeypatch.setattr(mechanism, "offscreen_context", unavailable)
    block = mechanism_block(vproto.load("i4_crank"), tmp_path)
    assert block == {"mechanism_note": "no offscreen OpenGL context for MuJoCo's renderer (egl: test)"}
    assert not (tmp_path / "mechanism.png").exists()


def test_frequencies_have_three_significant_figures():
    machine = geared_train(5, gears=1)
    picture = machine_picture(machine, n_modes=3)
    for title, _, _ in picture.frames:
        f = title.split(": ")[1].removesuffix(" Hz")
        digits = f.replace(".", "").lstrip("0")
        assert len(digits) == 3 or (float(f) >= 100 and "." not in f), title
        assert math.isfinite(float(f))


def _boxes_overlap(a, b, w=110.0, h=26.0):
    return abs(a[0] - b[0]) < w and abs(a[1] - b[1]) < h


@pytest.mark.parametrize("seed", range(8))
def test_labels_keep_off_the_drawn_parts_and_each_other(seed):
    """Generated label layouts of a wide train: a label whose first side is over a drawn part goes to the
    other side when that is clearer; no two labels' boxes overlap; the labels of a crowded row stand in
    their bodies' order (no leaders crossing there)."""
    rng = np.random.default_rng(seed)
    W, H = 1440, 640
    n = int(rng.integers(4, 16))
    px = np.column_stack([np.sort(rng.uniform(300, 1100, n)), rng.uniform(250, 400, n)])
    # the parts above every third body (pistons over a crank train)
    parts = np.array([(x, y - dy) for k, (x, y) in enumerate(px) if k % 3 == 1 for dy in (60, 140, 220)])
    out = mechanism.label_positions(px, W, H, obstacles=parts)
    for k, (x, y) in enumerate(out):
        if k % 3 == 1:
            first_above = (k % 2 == 0)  # the alternation's first side for this rank (bodies sorted by x)
            near = np.min(np.hypot(parts[:, 0] - x, parts[:, 1] - y))
            assert near >= mechanism.CLEARANCE or not first_above, (k, x, y, near)
        assert 0 <= y <= H
    for a in range(n):
        for b in range(a + 1, n):
            same_side = (out[a][1] < px[a, 1]) == (out[b][1] < px[b, 1])
            assert not (same_side and _boxes_overlap(out[a], out[b])), (a, b, out[a], out[b])
    rows = {}
    for k, (x, y) in enumerate(out):
        rows.setdefault(round(y, 3), []).append(k)
    for members in rows.values():
        xs = [out[k][0] for k in sorted(members, key=lambda k: px[k, 0])]
        assert xs == sorted(xs)


def test_a_label_over_a_part_moves_to_the_clear_side():
    px = np.array([[400.0, 300.0], [700.0, 300.0], [1000.0, 300.0]])
    free = mechanism.label_positions(px, 1440, 640)
    assert free[0][1] < 300 and free[1][1] > 300  # alternating: above, below, above
    parts = np.array([[1000.0, 300.0 - 0.22 * 640]])  # a part where the third label would go, above
    moved = mechanism.label_positions(px, 1440, 640, obstacles=parts)
    assert moved[2][1] > 300 and moved[:2] == free[:2]
