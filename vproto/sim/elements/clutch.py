"""Friction clutches and brakes (``[[clutch]]``): an elasto-plastic stick spring with a kinetic slip torque.

Core: :func:`vproto.controllers.driveline.clutch_torque`.  The torque capacity is ``capacity ·
engagement`` with the engagement from the clutch's profile at the run's time or the vehicle's speed (no
profile: fully engaged).  The stick deflection ``z`` is an activation state.  Torque ``−T`` on side ``a``
and ``+T`` on side ``b`` (a brake: on ``a`` only).

Record (one per ``[[clutch]]``):

============  =======  ==========================================================
a, b          int64    the joined nodes (b = −1: a brake to ground)
z             int64    the stick deflection's activation index
axis          int64    0: profile in time; 1: in vehicle speed; 2: no profile (engaged)
veh           int64    the vehicle node (speed profiles), else −1
rw            float64  wheel radius [m] (speed profiles)
capacity      float64  torque capacity, fully engaged [N m]
k, c          float64  stick stiffness [N m/rad], stick damping [N m s/rad]
ratio         float64  static / kinetic friction
ws            float64  slip speed of the kinetic law tanh(ω / ω_s) [rad/s]
cs            float64  speed slope of the kinetic torque, fully engaged [N m s/rad]
at, n         int64    the profile's abscissae ``data[at:at+n]``, engagements ``data[at+n:at+2n]``
============  =======  ==========================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.controllers.driveline import clutch_torque, schedule
from vproto.sim.elements.state import add_torque, node_speed, table

NAME = "clutch"
DTYPE = np.dtype([("a", np.int64), ("b", np.int64), ("z", np.int64), ("axis", np.int64), ("veh", np.int64),
                  ("rw", np.float64), ("capacity", np.float64), ("k", np.float64), ("c", np.float64),
                  ("ratio", np.float64), ("ws", np.float64), ("cs", np.float64), ("at", np.int64),
                  ("n", np.int64)])


@dataclass(frozen=True)
class ClutchFriction:
    """Every ``[[clutch]]`` of the machine with its friction law; ``engaged`` overrides profiles by name
    (``{"lockup": False}`` keeps that clutch open for the whole run)."""

    engaged: tuple = ()  # ((name, bool), ...)


CONTROLLER = ClutchFriction


def stick_stiffness(machine, clutch) -> float:
    """The stick spring of a clutch: 20 times the stiffest shaft or contact at its nodes (a rigid-looking
    joint whose own mode stays within reach of the step: the run's step check sees it)."""
    ks = [s.stiffness for s in machine.shafts if set(s.between) & set(clutch.between)]
    ks += [k for v in machine.variators for k, n in ((v.input_stiffness, v.input), (v.output_stiffness, v.output))
           if n in clutch.between]
    return 20.0 * max(ks, default=1e4)


def stick_damping(machine, clutch) -> float:
    """Damping of the stick spring: 30 % of critical on the lighter side's inertia."""
    nodes = [n for n in clutch.between if n in machine.node_names]
    j = min(machine.inertia_of(n) for n in nodes)
    return 0.6 * math.sqrt(stick_stiffness(machine, clutch) * j)


def records(d):
    rows, data = [], []
    veh = d.machine.vehicle
    for ctl in d.of(ClutchFriction):
        forced = dict(ctl.engaged)
        for c in d.machine.clutches:
            prof = c.profile
            at = len(data)
            if c.name in forced:
                axis, xs, ys = 0, [0.0], [1.0 if forced[c.name] else 0.0]
            elif prof is None:
                axis, xs, ys = 2, [0.0], [1.0]
            else:
                axis, xs, ys = (0 if prof.axis == "time" else 1), list(prof.x), list(prof.y)
            data += xs + ys
            rows.append((d.node(c.between[0]), -1 if c.is_brake else d.node(c.between[1]),
                         int(d.model.actuator(f"{c.name}/stick").actadr[0]), axis,
                         d.node(veh.name) if axis == 1 else -1, veh.wheel_radius if axis == 1 else 0.0,
                         c.capacity, stick_stiffness(d.machine, c), stick_damping(d.machine, c), c.friction_ratio,
                         c.slip_speed, c.slip_damping, at, len(xs)))
    return table(DTYPE, rows), np.array(data, float)


@njit
def apply(recs, data, s):
    for r in recs:
        e = 1.0
        if r.axis != 2:
            x = s.t if r.axis == 0 else abs(node_speed(s, r.veh)) * r.rw
            e = schedule(x, data[r.at:r.at + r.n], data[r.at + r.n:r.at + 2 * r.n], r.n)
        wa = node_speed(s, r.a)
        wb = node_speed(s, r.b) if r.b >= 0 else 0.0
        t, rate = clutch_torque(s.act[r.z], wa - wb, r.capacity * e, r.k, r.c, r.ratio, r.ws, r.cs * e)
        s.dact[r.z] = rate
        add_torque(s, r.a, -t)
        if r.b >= 0:
            add_torque(s, r.b, t)
