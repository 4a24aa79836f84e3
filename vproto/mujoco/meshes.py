"""Visual meshes of a machine (crank throws, rods, pistons, disks, gears, rings).

Every mesh is built with trimesh in the local frame of the MuJoCo body that
carries it (shaft axis = local x) and written as binary STL.  Sizes come from
the machine description only, so the output is deterministic:

* wheels of a ``[[mesh]]``: a spur wheel at its pitch radius (:func:`wheel_size`, :func:`teeth_counts`);
* disks (flywheel, nose pulley, gears, plain inertias): a steel disk
  (:data:`STEEL_DENSITY`) of thickness ``R/2`` whose polar inertia equals the
  node's inertia, ``J = ρ π R⁴ h / 2`` → ``R = (4 J / (ρ π))^(1/5)``;
* crank throws, rods, pistons: proportions of the bore ``B``, the throw ``r``
  and the rod length ``l`` (pin radius 0.26 B, web thickness 0.14 B, ...);
* tuned-damper rings: a steel annulus around the hub's disk whose polar
  inertia equals the ring inertia.

The meshes are for looking at the mechanism only: :mod:`vproto.mujoco.build`
puts them on geoms without mass or contacts, the inertias are on the bodies.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from typing import TYPE_CHECKING

from vproto.model.machine import Cylinder, Machine

if TYPE_CHECKING:
    import trimesh


def _tm():
    """trimesh, imported on first use (0.5 s: a run without a recording or an export needs no mesh)."""
    import trimesh

    return trimesh

__all__ = [
    "STEEL_DENSITY",
    "DiskSize",
    "disk_size",
    "ring_size",
    "node_size",
    "node_kinds",
    "node_width",
    "cylinder_pitch",
    "cylinder_offsets",
    "crank_pin_local",
    "build_meshes",
    "mesh_file_name",
    "stl_bytes",
    "generate_meshes",
]

STEEL_DENSITY = 7850.0  # [kg/m^3]
_SECTIONS = 48  # facets around a circle


@dataclass(frozen=True)
class DiskSize:
    """Equivalent steel disk (or annulus) of a rotating inertia, SI."""

    radius: float  # outer radius [m]
    thickness: float  # axial length [m]
    mass: float  # [kg]
    transverse_inertia: float  # about a diameter through the centre [kg m^2]
    inner_radius: float = 0.0  # [m]


def disk_size(inertia: float) -> DiskSize:
    """Solid steel disk of thickness ``R/2`` with polar inertia ``inertia`` [kg m²]."""
    radius = (4.0 * inertia / (STEEL_DENSITY * math.pi)) ** 0.2
    thickness = radius / 2.0
    mass = 2.0 * inertia / radius**2
    transverse = inertia / 2.0 + mass * thickness**2 / 12.0
    return DiskSize(radius=radius, thickness=thickness, mass=mass, transverse_inertia=transverse)


def ring_size(inertia: float, inner_radius: float) -> DiskSize:
    """Steel annulus of inner radius ``inner_radius`` and thickness ``inner_radius/2`` with polar inertia ``inertia``."""
    h = inner_radius / 2.0
    outer = (inner_radius**4 + 2.0 * inertia / (STEEL_DENSITY * math.pi * h)) ** 0.25
    mass = STEEL_DENSITY * math.pi * (outer**2 - inner_radius**2) * h
    transverse = mass * (3.0 * (outer**2 + inner_radius**2) + h**2) / 12.0
    return DiskSize(radius=outer, thickness=h, mass=mass, transverse_inertia=transverse,
                    inner_radius=inner_radius)


def node_size(machine: Machine, node: str) -> DiskSize:
    """Equivalent steel part of a node: a disk, for a tuned-damper ring an annulus around its hub's disk,
    for a wheel of a ``[[mesh]]`` a disk of its pitch radius (see :func:`wheel_size`)."""
    for t in machine.tuned_dampers:
        if t.name == node:
            return ring_size(t.ring_inertia, 1.05 * disk_size(machine.inertia_of(t.at)).radius)
    r = pitch_radius(machine, node)
    if r is not None:
        return wheel_size(machine.inertia_of(node), r)
    return disk_size(machine.inertia_of(node))


def pitch_radius(machine: Machine, node: str) -> float | None:
    """The pitch radius [m] of ``node`` in its first ``[[mesh]]``, None if it is in none."""
    for me in machine.meshes:
        if node in me.between:
            return me.pitch_radius[me.between.index(node)]
    return None


def wheel_size(inertia: float, radius: float) -> DiskSize:
    """A toothed wheel drawn at its pitch radius, face width ``radius / 2`` (at least 40 mm); the mass is
    the node's inertia over ``radius² / 2`` (what matters of it is only drawn: the hinge carries ``J``)."""
    thickness = max(0.5 * radius, 0.04)
    mass = 2.0 * inertia / radius**2
    return DiskSize(radius=radius, thickness=thickness, mass=mass,
                    transverse_inertia=inertia / 2.0 + mass * thickness**2 / 12.0)


def node_kinds(machine: Machine) -> dict[str, str]:
    """What each node looks like: ``throw``, ``ring``, ``wheel`` (of a ``[[mesh]]``), ``gear``, ``pulley``,
    ``flywheel`` or ``disk``."""
    throws = {c.at for c in machine.cylinders}
    rings = {t.name for t in machine.tuned_dampers}
    gears = {n for g in machine.gears for n in g.between}
    wheels = {n for me in machine.meshes for n in me.between}
    kinds: dict[str, str] = {}
    for name in machine.node_names:
        if name in throws:
            kinds[name] = "throw"
        elif name in rings:
            kinds[name] = "ring"
        elif name in wheels:
            kinds[name] = "wheel"
        elif name in gears:
            kinds[name] = "gear"
        elif name == machine.nose:
            kinds[name] = "pulley"
        elif name == machine.flywheel:
            kinds[name] = "flywheel"
        else:
            kinds[name] = "disk"
    return kinds


def cylinder_pitch(cyl: Cylinder) -> float:
    """Axial space taken by one cylinder on its throw [m] (1.2 bores)."""
    return 1.2 * cyl.bore


def node_width(machine: Machine, node: str) -> float:
    """Axial length [m] a node takes on its shaft line (for the layout along x)."""
    cyls = [c for c in machine.cylinders if c.at == node]
    if cyls:
        return sum(cylinder_pitch(c) for c in cyls)
    r = pitch_radius(machine, node)
    return wheel_size(machine.inertia_of(node), r).thickness if r is not None else \
        disk_size(machine.inertia_of(node)).thickness


def cylinder_offsets(machine: Machine) -> dict[str, float]:
    """Axial offset [m] of each cylinder's line from its throw node's centre.

    Several cylinders on one throw (split pins, V banks drawn in line) sit side
    by side along the shaft; a single cylinder is centred on its throw.
    """
    out: dict[str, float] = {}
    by_node: dict[str, list[Cylinder]] = {}
    for c in machine.cylinders:
        by_node.setdefault(c.at, []).append(c)
    for cyls in by_node.values():
        x = -sum(cylinder_pitch(c) for c in cyls) / 2.0
        for c in cyls:
            out[c.name] = x + cylinder_pitch(c) / 2.0
            x += cylinder_pitch(c)
    return out


def crank_pin_local(cyl: Cylinder, dx: float = 0.0) -> np.ndarray:
    """Crank-pin position in the throw body's frame [m].

    The pin is at radius ``throw`` and angle ``−tdc_angle`` about x from +z, so
    that it lies on the cylinder axis (+z) when the throw's absolute angle is
    ``tdc_angle``.
    """
    r, a = cyl.throw, cyl.tdc_angle
    s, c = math.sin(a), math.cos(a)
    s, c = (0.0 if abs(s) < 1e-15 else s), (0.0 if abs(c) < 1e-15 else c)  # exact zeros at multiples of π/2
    return np.array([dx, r * s, r * c])


# ---------------------------------------------------------------- primitives

def _z_to_x() -> np.ndarray:
    return _tm().transformations.rotation_matrix(math.pi / 2.0, [0.0, 1.0, 0.0])


def _translate(mesh: trimesh.Trimesh, offset) -> trimesh.Trimesh:
    mesh.apply_translation(np.asarray(offset, float))
    return mesh


def _cylinder_x(radius: float, length: float, center=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    m = _tm().creation.cylinder(radius=radius, height=length, sections=_SECTIONS, transform=_z_to_x())
    return _translate(m, center)


def _revolve_x(profile: list[tuple[float, float]]) -> trimesh.Trimesh:
    """Solid of revolution about x from a closed (radius, axial) profile."""
    pts = np.array(profile + [profile[0]], float)
    m = _tm().creation.revolve(pts, sections=_SECTIONS)
    if not m.is_volume or m.volume < 0:
        m = _tm().creation.revolve(pts[::-1], sections=_SECTIONS)
    m.apply_transform(_z_to_x())
    return m


def _box(extents, center, angle_x: float = 0.0) -> trimesh.Trimesh:
    m = _tm().creation.box(extents=extents)
    m.apply_translation(np.asarray(center, float))
    if angle_x:
        m.apply_transform(_tm().transformations.rotation_matrix(angle_x, [1.0, 0.0, 0.0]))
    return m


def _join(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    return _tm().util.concatenate(parts)


# ---------------------------------------------------------------- parts

def _disk_mesh(size: DiskSize, kind: str) -> trimesh.Trimesh:
    R, h = size.radius, size.thickness
    rb = 0.15 * R  # shaft bore
    if kind == "flywheel":
        prof = [(rb, -0.5 * h), (0.3 * R, -0.5 * h), (0.3 * R, -0.2 * h), (0.8 * R, -0.2 * h),
                (0.8 * R, -0.5 * h), (R, -0.5 * h), (R, 0.5 * h), (0.8 * R, 0.5 * h),
                (0.8 * R, 0.2 * h), (0.3 * R, 0.2 * h), (0.3 * R, 0.5 * h), (rb, 0.5 * h)]
        return _revolve_x(prof)
    if kind == "pulley":
        prof = [(rb, -0.5 * h), (R, -0.5 * h), (R, -0.3 * h), (0.82 * R, 0.0), (R, 0.3 * h),
                (R, 0.5 * h), (rb, 0.5 * h)]
        return _revolve_x(prof)
    if kind == "gear":
        n_teeth = 24
        body = _revolve_x([(rb, -0.5 * h), (0.92 * R, -0.5 * h), (0.92 * R, 0.5 * h), (rb, 0.5 * h)])
        tooth_w = math.pi * R / n_teeth
        teeth = [_box((h, tooth_w, 0.12 * R), (0.0, 0.0, 0.94 * R), angle_x=2.0 * math.pi * k / n_teeth)
                 for k in range(n_teeth)]
        return _join([body] + teeth)
    return _revolve_x([(rb, -0.5 * h), (R, -0.5 * h), (R, 0.5 * h), (rb, 0.5 * h)])


def teeth_counts(machine: Machine) -> dict[str, int]:
    """Tooth count of each ``[[mesh]]`` wheel as drawn: one module per mesh, 20 teeth on its smaller wheel
    (at least 12 on any), so meshing wheels have the same tooth pitch (first mesh of a node wins)."""
    return {node: z for node, (z, _) in wheel_teeth(machine).items()}


def wheel_teeth(machine: Machine) -> dict[str, tuple[int, float]]:
    """Per ``[[mesh]]`` wheel: its tooth count (:func:`teeth_counts`) and the angle about x [rad] of its first
    tooth's centre, phased so the wheels mesh where :mod:`vproto.mujoco.build` lays them (``b`` beside
    ``a`` in +y): a gap of ``a`` faces +y (angle −π/2 from +z), a tooth of ``b`` faces −y (+π/2)."""
    out: dict[str, tuple[int, float]] = {}
    for me in machine.meshes:
        module = 2.0 * min(me.pitch_radius) / 20.0
        for side, (node, r) in enumerate(zip(me.between, me.pitch_radius)):
            z = max(12, round(2.0 * r / module))
            out.setdefault(node, (z, -0.5 * math.pi + math.pi / z if side == 0 else 0.5 * math.pi))
    return out


def _wheel_mesh(size: DiskSize, teeth: int, first: float = 0.0) -> trimesh.Trimesh:
    """A spur wheel: the rim to the root circle and ``teeth`` block teeth to the tip circle (module
    ``m = 2 R / z``: addendum ``m``, dedendum ``1.25 m``), the first centred at angle ``first`` about x."""
    R, h = size.radius, size.thickness
    m = 2.0 * R / teeth
    root, tip = R - 1.25 * m, R + m
    body = _revolve_x([(0.15 * R, -0.5 * h), (root + 0.05 * m, -0.5 * h), (root + 0.05 * m, 0.5 * h),
                       (0.15 * R, 0.5 * h)])
    width = 0.5 * math.pi * m  # half the circular pitch
    parts = [body]
    for k in range(teeth):
        parts.append(_box((h, width, tip - root), (0.0, 0.0, 0.5 * (root + tip)),
                          angle_x=first + 2.0 * math.pi * k / teeth))
    return _join(parts)


def _ring_mesh(size: DiskSize) -> trimesh.Trimesh:
    ri, ro, h = size.inner_radius, size.radius, size.thickness
    return _revolve_x([(ri, -0.5 * h), (ro, -0.5 * h), (ro, 0.5 * h), (ri, 0.5 * h)])


def _throw_mesh(machine: Machine, node: str, offsets: dict[str, float]) -> trimesh.Trimesh:
    cyls = [c for c in machine.cylinders if c.at == node]
    width = node_width(machine, node)
    bore = max(c.bore for c in cyls)
    parts = [_cylinder_x(0.3 * bore, width)]  # main journal through the throw
    for c in cyls:
        B, r = c.bore, c.throw
        rp, lp, tw = 0.26 * B, 0.3 * B, 0.14 * B
        dx = offsets[c.name]
        pin = crank_pin_local(c, dx)
        parts.append(_cylinder_x(rp, lp + 0.02 * B, pin))
        web_len = r + rp + 0.45 * r  # from the counterweight side to beyond the pin
        for side in (-1.0, 1.0):
            x = dx + side * (lp + tw) / 2.0
            # web along +z (crank direction at tdc = 0), then turned to the pin angle −tdc
            parts.append(_box((tw, 2.4 * rp, web_len), (x, 0.0, (r + rp - 0.45 * r) / 2.0),
                              angle_x=-c.tdc_angle))
    return _join(parts)


def _rod_mesh(c: Cylinder) -> trimesh.Trimesh:
    B, l = c.bore, c.rod_length
    rp, lp = 0.26 * B, 0.3 * B
    return _join([
        _cylinder_x(1.35 * rp, 0.9 * lp),  # big end around the crank pin (rod frame origin)
        _box((0.22 * B, 0.18 * B, l), (0.0, 0.0, l / 2.0)),  # shank along +z
        _cylinder_x(0.16 * B, 0.6 * lp, (0.0, 0.0, l)),  # small end at the piston pin
    ])


def _piston_mesh(c: Cylinder) -> trimesh.Trimesh:
    B = c.bore
    crown = _tm().creation.cylinder(radius=0.49 * B, height=0.75 * B, sections=_SECTIONS)
    crown.apply_translation([0.0, 0.0, 0.075 * B])  # skirt to −0.3 B, crown at +0.45 B (pin at origin)
    return _join([crown, _cylinder_x(0.14 * B, 0.9 * B)])


def build_meshes(machine: Machine) -> dict[str, trimesh.Trimesh]:
    """All visual meshes of ``machine`` keyed by mesh name, in body-local frames.

    Names: ``<node>_<kind>`` for every node (see :func:`node_kinds`),
    ``<cylinder>_rod`` and ``<cylinder>_piston`` for every cylinder.
    """
    kinds = node_kinds(machine)
    offsets = cylinder_offsets(machine)
    teeth = wheel_teeth(machine)
    out: dict[str, trimesh.Trimesh] = {}
    for node, kind in kinds.items():
        if kind == "throw":
            mesh = _throw_mesh(machine, node, offsets)
        elif kind == "ring":
            mesh = _ring_mesh(node_size(machine, node))
        elif kind == "wheel":
            mesh = _wheel_mesh(node_size(machine, node), *teeth[node])
        else:
            mesh = _disk_mesh(node_size(machine, node), kind)
        out[f"{node}_{kind}"] = mesh
    for c in machine.cylinders:
        out[f"{c.name}_rod"] = _rod_mesh(c)
        out[f"{c.name}_piston"] = _piston_mesh(c)
    return out


def mesh_file_name(mesh_name: str) -> str:
    """File name of a mesh: :func:`vproto.io.safe_name` of the name (never a path, never too long), ``.stl``."""
    from vproto.io import safe_name

    return safe_name(mesh_name) + ".stl"


def stl_bytes(mesh: trimesh.Trimesh) -> bytes:
    """Binary STL of ``mesh`` (deterministic: zero header)."""
    buf = io.BytesIO()
    mesh.export(buf, file_type="stl")
    return buf.getvalue()


def generate_meshes(machine: Machine, folder: str | Path) -> dict[str, Path]:
    """Write every visual mesh of ``machine`` as ``<folder>/<name>.stl``; returns name → path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out: dict[str, Path] = {}
    for name, mesh in build_meshes(machine).items():
        path = folder / mesh_file_name(name)
        path.write_bytes(stl_bytes(mesh))
        out[name] = path
    return out
