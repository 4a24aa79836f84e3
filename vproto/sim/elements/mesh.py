"""Elastic gear meshes with backlash (``[[mesh]]``): the tooth force along the line of action.

Core: :func:`vproto.controllers.gear_mesh.mesh_force` (dead band, damping that never pulls the teeth
together).  The relative displacement of the pitch points is ``δ = r_a θ_a + r_b θ_b + y_a + y_b``
(``y``: the shaft centres' translations in their ``[[bearing]]`` slides, 0 without one) plus the
pitch error ``E sin(n f_a θ_ref)``: a cumulative pitch error of wheel ``a`` at order ``n`` of its
mean motion (``f_a θ_ref``, ``f_a`` its gear factor; Simmons' ``G = E sin ωt``).  The force ``F``
acts as torques ``−F r_a``, ``−F r_b`` and bearing forces ``−F`` on both slides.

Record (one per ``[[mesh]]``):

=========  =======  ==========================================================
a, b       int64    the two wheels' nodes
ya, yb     int64    their bearing slides' dofs (−1: no bearing)
ra, rb     float64  pitch radii [m]
stiffness  float64  tooth stiffness k [N/m]
damping    float64  oil damping c [N s/m]
backlash   float64  total dead band b [m]
error      float64  pitch-error half amplitude E [m] (0 when the controller leaves it out)
order      float64  pitch-error order n (per revolution of a)
factor     float64  f_a, a's speed over the driver's
=========  =======  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.controllers.gear_mesh import mesh_force
from vproto.sim.elements.state import NO_DATA, add_torque, node_angle, node_speed, table

NAME = "mesh"
DTYPE = np.dtype([("a", np.int64), ("b", np.int64), ("ya", np.int64), ("yb", np.int64),
                  ("ra", np.float64), ("rb", np.float64), ("stiffness", np.float64), ("damping", np.float64),
                  ("backlash", np.float64), ("error", np.float64), ("order", np.float64), ("factor", np.float64)])


@dataclass(frozen=True)
class GearMeshes:
    """Every ``[[mesh]]`` of the machine as its tooth law; ``pitch_error=False`` leaves the pitch errors out."""

    pitch_error: bool = True


CONTROLLER = GearMeshes


def records(d):
    rows = []
    for c in d.of(GearMeshes):
        for me in d.machine.meshes:
            a, b = me.between
            ya, yb = (d.dof(d.build.bearing_joint[n]) if n in d.build.bearing_joint else -1 for n in (a, b))
            rows.append((d.node(a), d.node(b), ya, yb, *me.pitch_radius, me.stiffness, me.damping, me.backlash,
                         me.pitch_error if c.pitch_error else 0.0, me.pitch_error_order, d.factors[d.node(a)]))
    return table(DTYPE, rows), NO_DATA


@njit
def apply(recs, data, s):
    for r in recs:
        phase = r.order * r.factor * s.th_ref
        delta = r.ra * node_angle(s, r.a) + r.rb * node_angle(s, r.b) + r.error * np.sin(phase)
        rate = r.ra * node_speed(s, r.a) + r.rb * node_speed(s, r.b) + \
            r.error * r.order * r.factor * s.w_ref * np.cos(phase)
        if r.ya >= 0:
            delta += s.qpos[r.ya]
            rate += s.qvel[r.ya]
        if r.yb >= 0:
            delta += s.qpos[r.yb]
            rate += s.qvel[r.yb]
        f = mesh_force(delta, rate, r.stiffness, r.damping, r.backlash)
        add_torque(s, r.a, -f * r.ra)
        add_torque(s, r.b, -f * r.rb)
        if r.ya >= 0:
            s.qfrc[r.ya] -= f
        if r.yb >= 0:
            s.qfrc[r.yb] -= f
