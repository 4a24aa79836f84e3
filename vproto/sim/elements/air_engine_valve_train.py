"""Air engine: the valve train's contacts and the valves' flow areas (one record per valve).

Unilateral penalty springs with damping ``F = max(0, k δ + c δ̇)`` for ``δ > 0``, applied to both
sides through the gap's gradient (``Q = −F ∂δ/∂q``): cam on follower ``δ = S(θ_cam) − y_f`` (the
reaction ``F S'`` loads the camshaft), pushrod on rocker ``δ = y_f − a sin ψ``, rocker on valve
``δ = b sin ψ − lash − y_v``, valve on its seat ``δ = −y_v``.  The valve's effective flow area
``c_d A(lift)`` goes to the probes (``area_in``, ``area_out``), where the cylinder's gas
(:mod:`vproto.sim.elements.air_engine_cylinder`, after this kind) reads it.

Cores: :func:`vproto.controllers.air_engine.cam_lift_core` (the 3-4-5 lift law, crank-angle
timing) and :func:`~vproto.controllers.air_engine.valve_area` (curtain area, capped by the port).

Controller: :class:`CamValveTrain` (one per valve, an ``[[air_valve]]``: on the joints ``<prefix>/follower``,
``<prefix>/rocker``, ``<prefix>/valve`` and the ``camshaft``'s hinge).

Record (one per valve, intake first):

===========  =======  ==============================================================
side         int64    0 intake (probes ``*_in``), 1 exhaust (``*_ex``, ``area_out``)
cam          int64    camshaft dof (turning at −θ: the cam angle is ``−q_cam``)
follower     int64    follower slide dof
rocker       int64    rocker hinge dof
valve        int64    valve slide dof
rise         float64  cam rise angle θ_o [rad]
ret          float64  cam return angle θ_c [rad]
whole        float64  event duration λ [rad]
advance      float64  advance θ_a [rad]
lift         float64  cam (follower) lift H [m]
ratio        float64  lift ratio of the law (1: the rocker is a joint of its own)
reference    float64  reference dead centre [rad] (0 intake, π exhaust)
a            float64  rocker's pushrod arm [m]
b            float64  rocker's valve arm [m]
lash         float64  valve lash [m]
k_contact    float64  contact stiffness [N/m]
c_cam        float64  damping of cam on follower [N s/m]
c_push       float64  damping of pushrod on rocker [N s/m]
c_valve      float64  damping of rocker on valve [N s/m]
c_seat       float64  damping of the valve on its seat [N s/m]
diameter     float64  valve diameter [m]
seat_angle   float64  seat angle [rad]
port_area    float64  port throat area [m²] (the area's cap)
cd           float64  discharge coefficient
===========  =======  ==============================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.errors import ModelError
from vproto.controllers.air_engine import cam_lift_core, valve_area
from vproto.sim.elements.state import NO_DATA, table


@dataclass(frozen=True)
class CamValveTrain:
    """The cam, follower, rocker and valve of one :class:`~vproto.model.air_engine.Valve`; ``side``
    ``"intake"`` (timed from TDC, probes ``*_in``) or ``"exhaust"`` (from BDC, probes ``*_ex``)."""

    valve: object
    side: str
    camshaft: str = "camshaft"
    prefix: str = ""  # its joints are <prefix>/follower, <prefix>/rocker, <prefix>/valve (default: the side)


VALVES = ("intake", "exhaust")
NAME = "air_valve_train"
CONTROLLER = CamValveTrain
PROBES = ("area_in", "area_out", "cam_force_in", "cam_force_ex", "push_force_in", "push_force_ex", "valve_force_in",
          "valve_force_ex", "seat_force_in", "seat_force_ex", "cam_torque", "cam_torque_in", "cam_torque_ex",
          "lift_in", "lift_ex", "cam_lift_in", "cam_lift_ex")
DTYPE = np.dtype([("side", np.int64), ("cam", np.int64), ("follower", np.int64), ("rocker", np.int64),
                  ("valve", np.int64)] + [(n, np.float64) for n in (
                      "rise", "ret", "whole", "advance", "lift", "ratio", "reference", "a", "b", "lash", "k_contact",
                      "c_cam", "c_push", "c_valve", "c_seat", "diameter", "seat_angle", "port_area", "cd")])


def records(d):
    trains = d.of(CamValveTrain)
    sides = [c.side for c in trains]
    if len(set(sides)) < len(sides):  # each side's probes (area_in, lift_in, ...) are one field of the record
        raise ModelError(file=getattr(d.machine, "source", None), element="[[air_valve]]", field="side",
                         allowed="one intake and one exhaust valve per machine (each side's flow area is one field "
                                 "of the kernel's record)", given=sides)
    rows = []
    for c in trains:
        v, valve = c.side, c.valve
        side = VALVES.index(v)
        t = valve.timing(0.0 if v == "intake" else math.pi)
        cd = valve.contact_damping()
        j = c.prefix or v
        rows.append((side, d.dof(c.camshaft), d.dof(f"{j}/follower"), d.dof(f"{j}/rocker"), d.dof(f"{j}/valve"),
                     t.rise_angle, t.return_angle, t.duration, t.advance, t.lift, 1.0, t.reference,
                     valve.pushrod_arm, valve.valve_arm, valve.lash, valve.contact_stiffness,
                     cd["cam"], cd["push"], cd["valve"], cd["seat"], valve.diameter, valve.seat_angle,
                     valve.port_area, valve.discharge_coefficient))
    return table(DTYPE, rows), NO_DATA


@njit
def contact(pen, rate, k, c):
    """Force [N] of a unilateral penalty contact at penetration ``pen`` [m] closing at ``rate`` [m/s]."""
    if pen <= 0.0:
        return 0.0
    f = k * pen + c * rate
    return f if f > 0.0 else 0.0


@njit
def apply(recs, data, s):
    o = s.out[0]
    o.cam_torque = 0.0
    for r in recs:
        qpos = s.qpos
        qvel = s.qvel
        qfrc = s.qfrc
        fo = r.follower
        ro = r.rocker
        va = r.valve
        thc = -qpos[r.cam]
        wc = -qvel[r.cam]
        sl, ds, _ = cam_lift_core(thc, r.rise, r.ret, r.whole, r.advance, r.lift, r.ratio, r.reference)
        kc = r.k_contact
        a = r.a
        b = r.b
        # cam on follower
        f1 = contact(sl - qpos[fo], ds * wc - qvel[fo], kc, r.c_cam)
        qfrc[fo] += f1
        qfrc[r.cam] += f1 * ds
        o.cam_torque += f1 * ds
        # pushrod on rocker
        sp = np.sin(qpos[ro])
        cp = np.cos(qpos[ro])
        f2 = contact(qpos[fo] - a * sp, qvel[fo] - a * cp * qvel[ro], kc, r.c_push)
        qfrc[fo] -= f2
        qfrc[ro] += f2 * a * cp
        # rocker on valve (with the lash)
        f3 = contact(b * sp - r.lash - qpos[va], b * cp * qvel[ro] - qvel[va], kc, r.c_valve)
        qfrc[ro] -= f3 * b * cp
        qfrc[va] += f3
        # valve on its seat
        f4 = contact(-qpos[va], -qvel[va], kc, r.c_seat)
        qfrc[va] += f4
        lift = qpos[va] if qpos[va] > 0.0 else 0.0
        area = r.cd * valve_area(lift, r.diameter, r.seat_angle, r.port_area)
        if r.side == 0:
            o.area_in = area
            o.cam_force_in = f1
            o.push_force_in = f2
            o.valve_force_in = f3
            o.seat_force_in = f4
            o.lift_in = lift
            o.cam_lift_in = sl
            o.cam_torque_in = f1 * ds
        else:
            o.area_out = area
            o.cam_force_ex = f1
            o.push_force_ex = f2
            o.valve_force_ex = f3
            o.seat_force_ex = f4
            o.lift_ex = lift
            o.cam_lift_ex = sl
            o.cam_torque_ex = f1 * ds
