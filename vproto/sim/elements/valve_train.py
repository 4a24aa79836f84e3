"""The cam on each valve of a ``[[valve_train]]``, and the valve's seat.

Core: :mod:`vproto.controllers.valve_train` (the lift law and the contact law).  Per valve the cam presses
the valve's slide with ``F = k_c δ + c_c δ̇`` while it is ahead of it (``δ = h(ψ) − x > 0``, ψ the cam angle
from the lobe's peak) and takes ``−F h'(ψ)`` on the camshaft node; the seat pushes back by the same law
below ``x = 0``.  The valve's spring and preload are the slide's own stiffness in the MuJoCo model.

Record (one per valve):

=========  =======  ==========================================================
node       int64    camshaft node
dof        int64    the valve's slide dof
peak       float64  cam angle of its lobe's peak [rad]
lift       float64  L [m]
duration   float64  D [rad]
stiffness  float64  k_c [N/m]
damping    float64  c_c [N s/m]
=========  =======  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.controllers.valve_train import contact_force, lift, lift_rate, wrap
from vproto.sim.elements.state import NO_DATA, add_torque, node_angle, node_speed, table

NAME = "valve_train"
DTYPE = np.dtype([("node", np.int64), ("dof", np.int64), ("peak", np.float64), ("lift", np.float64),
                  ("duration", np.float64), ("stiffness", np.float64), ("damping", np.float64)])


@dataclass(frozen=True)
class ValveTrainContact:
    """The cams and seats of the ``[[valve_train]]`` named ``name``."""

    name: str


CONTROLLER = ValveTrainContact


def records(d):
    named = {c.name for c in d.of(ValveTrainContact)}
    rows = [(d.node(vt.at), d.dof(joint), peak, vt.lift, vt.duration, vt.contact_stiffness, vt.contact_damping)
            for vt in d.machine.of_kind("valve_train") if vt.name in named
            for joint, peak in zip(vt.joints(), vt.peaks())]
    return table(DTYPE, rows), NO_DATA


@njit
def apply(recs, data, s):
    for r in recs:
        th = node_angle(s, r.node)
        w = node_speed(s, r.node)
        psi = wrap(th - r.peak)
        h = lift(psi, r.lift, r.duration)
        h1 = lift_rate(psi, r.lift, r.duration)
        x = s.qpos[r.dof]
        v = s.qvel[r.dof]
        f = contact_force(h, h1 * w, x, v, r.stiffness, r.damping)
        seat = contact_force(0.0, 0.0, x, v, r.stiffness, r.damping)
        s.qfrc[r.dof] += f + seat
        add_torque(s, r.node, -f * h1)
