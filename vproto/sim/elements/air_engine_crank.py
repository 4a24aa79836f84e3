"""Air engine: the load and the friction torque on the crank.

``M_load = −(M0 tanh(ω/ω_s) + c1 ω + c2 ω|ω|)`` and ``M_fric = −(Mf tanh(ω/ω_s) + c_f ω)`` at the
crank speed ω (``ω_s`` the smoothing speed of the Coulomb parts).

Record (one per crank):

========  =======  =====================================================
crank     int64    crank hinge dof
load_c0   float64  constant load M0 [N m]
load_c1   float64  linear load c1 [N m s/rad]
load_c2   float64  quadratic load c2 [N m s²/rad²]
fric_c0   float64  Coulomb friction Mf [N m]
fric_c1   float64  viscous friction c_f [N m s/rad]
w_smooth  float64  smoothing speed ω_s [rad/s]
========  =======  =====================================================
"""

from __future__ import annotations

import numpy as np

from vproto.controllers._jit import njit
from vproto.sim.elements.state import NO_DATA, table

NAME = "crank"
DTYPE = np.dtype([("crank", np.int64)] + [(n, np.float64) for n in (
    "load_c0", "load_c1", "load_c2", "fric_c0", "fric_c1", "w_smooth")])


def records(b):
    e = b.engine
    return table(DTYPE, [(b.dadr("crank"), e.load.constant, e.load.linear, e.load.quadratic, e.friction.constant,
                          e.friction.viscous, e.friction.smoothing_speed)]), NO_DATA


@njit
def apply(recs, data, s):
    o = s.out[0]
    for r in recs:
        w = s.qvel[r.crank]
        th = np.tanh(w / r.w_smooth)
        m_load = -(r.load_c0 * th + r.load_c1 * w + r.load_c2 * w * abs(w))
        m_fric = -(r.fric_c0 * th + r.fric_c1 * w)
        s.qfrc[r.crank] += m_load + m_fric
        o.load_torque = m_load
        o.friction_torque = m_fric
