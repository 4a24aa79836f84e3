"""``[[air_valve]]``: a cam-driven balanced valve of an ``[[air_cylinder]]`` with its train: the cam on a
camshaft node, its follower with the pushrod, the rocker and the valve, real bodies on their springs.

**Fields.**  The valve, its timing and its train (:class:`~vproto.model.air_engine.Valve`'s fields: advance
and duration in crank angle, rise and return angles, cam lift, rocker ratio and arm, valve, port and stem
diameters, lash, the springs and preloads, the masses, the contacts' stiffness and damping ratio) and its
``side``: ``"intake"`` (timed from TDC, fills the cylinder from its supply) or ``"exhaust"`` (from BDC, empties
it).  ``examples/air_engine.toml`` has one per side.

**MuJoCo.**  The follower (with its pushrod) on a slide above the cam, its spring with the preload; the
rocker on a hinge at its pivot with a light return spring (:data:`~vproto.model.air_engine.ROCKER_SPRING_STIFFNESS`
N m/rad and the rocker preload); the valve on a slide into the cylinder, its spring with the preload.  The
springs' internal damping is :data:`~vproto.model.air_engine.SPRING_DAMPING_RATIO` of critical on each mass.
Every joint coordinate is 0 with the valve shut on the cam's base circle.  The cam is the camshaft node's
angle through its lift law (the source's "virtual cam"): the compiled kernel
(``vproto.sim.elements.air_engine_valve_train``) presses the follower, the pushrod the rocker, the rocker
the valve (with the lash) and the seat the valve, unilateral penalty contacts acting on both bodies, and
leaves the valve's flow area for the cylinder's gas.  The cam is timed in crank angle: the camshaft turns
at minus the crank's angle (1:1 timing gears, an external mesh: a ``[[gear]]`` of ratio −1), so the crank
angle is ``−θ_cam``.

**Lumped twin.**  Nothing: the valve train's inertia reduced to the camshaft varies from zero (valve shut)
to its lift's, and the air engine's own twin (:mod:`vproto.lumped.air_engine`) holds it at an operating point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vproto.errors import ModelError
from vproto.model.air_engine import ROCKER_SPRING_STIFFNESS, SPRING_DAMPING_RATIO, Valve
from vproto.model.element import Element
from vproto.model.fields import spec
from vproto.model.kinds.air_cylinder import _inertial, _visual, own_hinge

__all__ = ["AirValve", "SIDES", "cam_outline"]

SIDES = ("intake", "exhaust")
#: the contacts of :meth:`~vproto.model.air_engine.Valve.contact_masses`, as the time-step check names them
CONTACTS = {"cam": "cam on follower", "push": "pushrod on rocker", "valve": "rocker on valve", "seat": "valve seat"}
#: the reference dead centre of each side's timing: TDC for the intake, BDC for the exhaust [rad]
REFERENCE = {"intake": 0.0, "exhaust": math.pi}
COLORS = {"cam": (0.9, 0.7, 0.1, 1.0), "follower": (0.3, 0.6, 0.9, 1.0), "rocker": (0.2, 0.75, 0.4, 1.0),
          "intake": (0.2, 0.45, 0.95, 1.0), "exhaust": (0.95, 0.35, 0.2, 1.0)}
#: where the valve trains stand (their visuals; the dynamics are in the joint coordinates): beside each other
#: along the camshaft [m], the cylinder head above the crank's TDC pin [m], the rockers' pivots above it [m];
#: each follower over its cam, its rocker's pushrod arm and valve arm across the camshaft
ALONG = {"intake": -0.012, "exhaust": 0.012}
HEAD_CLEARANCE = 0.026
PIVOT_HEIGHT = 0.075


@dataclass(frozen=True, kw_only=True)
class AirValve(Valve, Element):
    """The ``side`` valve and its train on camshaft node ``at`` (the fields of
    :class:`~vproto.model.air_engine.Valve`); ``head`` the cylinder head's height above the crank axis [m],
    where the valve seats in the pictures (0: just above the machine's air cylinder, :meth:`head_height`)."""

    table = "air_valve"
    family = "air-engine"
    summary = "a cam-driven balanced valve of an air cylinder: follower, rocker and valve as bodies, contacts in the kernel"
    not_at_rest = "rides its cam through the compiled kernel's contacts, which the linearised model has not"

    at: str = spec("str", doc="the camshaft node (turning at minus the crank angle)")
    side: str = spec("str", choices=SIDES, doc="intake: timed from TDC, from the supply; exhaust: from BDC")
    head: float = spec("length", 0.0, lo=0.0, hi=10.0, doc="cylinder head above the crank axis (pictures); 0: "
                       f"{HEAD_CLEARANCE * 1e3:g} mm above the air cylinder's top dead centre")
    name: str = spec("str", "", required=False, doc="default: the side")

    __post_init__ = Element.__post_init__

    def validate(self) -> None:
        self.check_timing(self.label)

    def default_name(self) -> str:
        return self.side

    def file_checks(self) -> None:
        if self.max_valve_lift <= 0.0:  # a deactivated valve: a closed cylinder's test, a slip in a file
            raise ModelError(file=None, element=self.label, field="lash",
                             allowed=f"a lash below the lift at the valve, rocker_ratio * cam_lift = "
                                     f"{self.rocker_ratio * self.cam_lift * 1e3:g} mm (the valve would never open) [m]",
                             given=self.lash)

    @property
    def valve(self) -> AirValve:
        """Its valve and train (the fields of :class:`~vproto.model.air_engine.Valve`: itself)."""
        return self

    def joint(self, part: str) -> str:
        """``follower``, ``rocker`` or ``valve``: the joint the kernel reads (``<name>/<part>``)."""
        return f"{self.name}/{part}"

    # the physics
    def follower_lift(self, crank_angle: float) -> float:
        """The cam's lift under the follower [m] at ``crank_angle`` [rad]."""
        from vproto.controllers.air_engine import cam_lift

        return float(cam_lift(crank_angle, self.valve.timing(REFERENCE[self.side]))[0])

    def at_rest_on_cam(self, crank_angle: float) -> dict[str, float]:
        """Joint positions with the follower on the cam, the rocker on the pushrod and the valve on the rocker."""
        v = self.valve
        sf = self.follower_lift(crank_angle)
        psi = math.asin(min(1.0, sf / v.pushrod_arm))
        return {self.joint("follower"): sf, self.joint("rocker"): psi,
                self.joint("valve"): max(0.0, v.valve_arm * math.sin(psi) - v.lash)}

    def contact_rates(self) -> dict[str, float]:
        """Each contact's ``ω = √(k/m) √(1 + ζ²)`` [rad/s] on the mass it sets into motion."""
        scale = math.sqrt(self.contact_stiffness) * math.sqrt(1.0 + self.contact_damping_ratio**2)
        return {f"{self.side} {CONTACTS[name]}": scale / math.sqrt(m) for name, m in self.contact_masses().items()}

    # the element protocol (vproto.model.element)
    def nodes(self):
        return (("at", self.at),)

    def controllers(self):
        return (("air_valve_train", {"valve": self.valve, "side": self.side, "camshaft": f"{self.at}/hinge",
                                     "prefix": self.name}),)

    def time_domain_frequencies(self):
        return tuple((w / (2.0 * math.pi), f"{self.label}: {what} (contact_stiffness "
                      f"{self.valve.contact_stiffness:g} N/m)") for what, w in self.contact_rates().items())

    def head_height(self, machine) -> float:
        """Where the valve seats [m]: ``head``, or (0) :data:`HEAD_CLEARANCE` above the top dead centre of
        the machine's air cylinder (the piston pin's height at TDC, ``r + l``)."""
        if self.head > 0.0:
            return self.head
        cylinders = machine.of_kind("air_cylinder")
        g = cylinders[0] if cylinders else None
        return (g.crank_radius + g.rod_length if g is not None else 0.12) + HEAD_CLEARANCE

    def mjspec(self, build) -> None:
        own_hinge(self, build, self.at, "camshaft node")
        mj = build.mj
        v = self.valve
        cam = build.body(self.at)
        cx, cy, cz = (float(x) for x in cam.pos)
        along = ALONG[self.side]
        a, b = v.pushrod_arm, v.valve_arm
        x0 = cx + along  # the train's plane across the shaft
        z0 = cz + v.base_radius  # the follower on the base circle, over the cam
        head = self.head_height(build.machine)
        pivot_z = head + PIVOT_HEIGHT
        y_push = cy
        y_valve = y_push + a + b
        world = build.spec.worldbody
        fol = world.add_body(name=f"{self.name}/follower", pos=[x0, y_push, z0],
                             info=f"{self.label}: cam follower with its pushrod")
        _inertial(fol, v.follower_mass, [v.follower_mass * 1e-3] * 3)
        kf = v.follower_spring_stiffness
        fol.add_joint(name=self.joint("follower"), type=mj.mjtJoint.mjJNT_SLIDE, axis=[0.0, 0.0, 1.0],
                      stiffness=kf, springref=-v.follower_preload / kf,
                      damping=2 * SPRING_DAMPING_RATIO * math.sqrt(kf * v.follower_mass),
                      info=f"{self.label}: follower lift from the base circle [m]; its spring with preload")
        rock = world.add_body(name=f"{self.name}/rocker", pos=[x0, y_valve - b, pivot_z],
                              info=f"{self.label}: rocker, ratio {v.rocker_ratio:g}")
        _inertial(rock, 0.04, [v.rocker_inertia] * 3)
        rock.add_joint(name=self.joint("rocker"), type=mj.mjtJoint.mjJNT_HINGE, axis=[1.0, 0.0, 0.0],
                       stiffness=ROCKER_SPRING_STIFFNESS, springref=-v.rocker_preload / ROCKER_SPRING_STIFFNESS,
                       info=f"{self.label}: rocker angle, pushrod end up > 0 [rad]; return spring")
        vb = world.add_body(name=f"{self.name}/valve", pos=[x0, y_valve, head],
                            info=f"{self.label}: balanced valve")
        _inertial(vb, v.valve_mass, [v.valve_mass * 1e-4] * 3)
        ks = v.spring_stiffness
        vb.add_joint(name=self.joint("valve"), type=mj.mjtJoint.mjJNT_SLIDE, axis=[0.0, 0.0, -1.0], stiffness=ks,
                     springref=-v.spring_preload / ks, damping=2 * SPRING_DAMPING_RATIO * math.sqrt(ks * v.valve_mass),
                     info=f"{self.label}: valve lift from the seat [m]; valve spring with preload")
        if build.visual is None:
            return
        G = mj.mjtGeom
        verts, faces = cam_outline(self)
        build.spec.add_mesh(name=f"{self.name}_cam", uservert=verts.ravel().tolist(), userface=faces.ravel().tolist())
        cam.add_geom(name=f"{self.name}/cam", type=G.mjGEOM_MESH, meshname=f"{self.name}_cam", pos=[along, 0.0, 0.0],
                     rgba=list(COLORS["cam"]), contype=0, conaffinity=0, group=1, mass=0.0)
        length = pivot_z - z0
        _visual(fol, f"{self.name}/tappet", G.mjGEOM_CYLINDER, (0.006, 0.004), COLORS["follower"], pos=(0, 0, 0.004))
        _visual(fol, f"{self.name}/pushrod", G.mjGEOM_CAPSULE, (0.0025, 0.5 * length), COLORS["follower"],
                pos=(0, 0, 0.5 * length))
        _visual(rock, f"{self.name}/rocker_arm", G.mjGEOM_BOX, (0.004, 0.5 * (a + b), 0.003), COLORS["rocker"],
                pos=(0, 0.5 * (b - a), 0))
        _visual(vb, f"{self.name}/head", G.mjGEOM_CYLINDER, (0.5 * v.diameter, 0.0015), COLORS[self.side])
        _visual(vb, f"{self.name}/stem", G.mjGEOM_CAPSULE, (0.5 * v.stem_diameter, 0.036), COLORS[self.side],
                pos=(0, 0, 0.036))

    def qpos(self, values):
        if self.at not in values:
            return {}
        return self.at_rest_on_cam(-values[self.at])

    def qvel(self, values, speeds):
        if self.at not in values or self.at not in speeds:
            return {}
        eps = 1e-6  # the contacts' rates of the joints on the cam: a central difference of at_rest_on_cam
        hi, lo = self.at_rest_on_cam(-values[self.at] + eps), self.at_rest_on_cam(-values[self.at] - eps)
        return {j: (hi[j] - lo[j]) / (2 * eps) * -speeds[self.at] for j in hi}

    def probes(self, run) -> None:
        add = lambda what, unit, values: run.add(self.table, self.name, what, unit, values)  # noqa: E731
        add("follower_lift", "m", run.joint(self.joint("follower")))
        add("rocker_angle", "rad", run.joint(self.joint("rocker")))
        add("valve_position", "m", run.joint(self.joint("valve")))
        end = "in" if self.side == "intake" else "ex"  # the kernel's fields of this side
        add("lift", "m", run.kernel_probe(f"lift_{end}"))
        add("cam_lift", "m", run.kernel_probe(f"cam_lift_{end}"))
        add("area", "m^2", run.kernel_probe("area_in" if end == "in" else "area_out"))
        for what in ("cam_force", "push_force", "valve_force", "seat_force"):
            add(what, "N", run.kernel_probe(f"{what}_{end}"))
        add("cam_torque", "N*m", run.kernel_probe(f"cam_torque_{end}"))


def cam_outline(valve: AirValve, width: float = 0.008, n: int = 180):
    """The cam's prism in the camshaft's frame (the shaft along x): vertices and outward triangles.

    The outline is the base radius plus the follower's lift at each cam angle; the camshaft turns at minus
    the crank angle, so the lobe point that reaches the follower (+z) at crank angle θ sits at θ from +z
    measured against the camshaft's sense."""
    import numpy as np

    from vproto.controllers.air_engine import cam_lift

    th = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    rad = valve.valve.base_radius + cam_lift(th, valve.valve.timing(REFERENCE[valve.side]))[0]
    yz = np.column_stack([rad * np.sin(th), rad * np.cos(th)])
    ring = lambda x: np.column_stack([np.full(n, x), yz[:, 0], yz[:, 1]])  # noqa: E731
    verts = np.vstack([ring(-width / 2), ring(width / 2), [[-width / 2, 0.0, 0.0], [width / 2, 0.0, 0.0]]])
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, n + j, j), (i, n + i, n + j), (2 * n, i, j), (2 * n + 1, n + j, n + i)]
    return verts, np.array(faces, dtype=np.int64)


KIND = AirValve
