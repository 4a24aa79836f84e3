"""Induction motor: air-gap torque on a node, the reaction on its stator (a mounted frame or the ground).

Cores: :mod:`vproto.controllers.induction_motor` (``flux_derivatives``, ``electromagnetic_torque``,
``open_circuit_derivatives``: the dq machine, its flux linkages integrated by MuJoCo as actuator
activations; or the steady Kloss curve ``T = 2 T_b / (s/s_b + s_b/s)``).

Record (one per :class:`InductionMotor`):

=======  ============  ======================================================
node     int64         rotor node
stator   int64         node of the mounted stator taking −T (−1: the ground)
mode     int64         supply: OFF, SUPPLY, SHORT, OPEN or KLOSS; written in place during the run
act      int64         first activation (flux state) in ``act``/``dact``
n_flux   int64         flux states (4 single cage, 6 double cage; 0 Kloss)
v_d      float64       d-axis stator voltage [V peak] in SUPPLY mode; written in place
v_q      float64       q-axis stator voltage [V peak]; written in place
params   float64 (17)  the dq machine packed (``induction_motor.pack``); Kloss: breakdown torque
                       [N m], breakdown slip, synchronous speed [rad/s]
=======  ============  ======================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.controllers.induction_motor import (
    P_SIZE, electromagnetic_torque, flux_derivatives, open_circuit_derivatives,
)
from vproto.sim.elements.state import NO_DATA, add_torque, node_speed, table

NAME = "motor"
OFF, SUPPLY, SHORT, OPEN, KLOSS = 0, 1, 2, 3, 4
DTYPE = np.dtype([("node", np.int64), ("stator", np.int64), ("mode", np.int64), ("act", np.int64),
                  ("n_flux", np.int64), ("v_d", np.float64), ("v_q", np.float64), ("params", np.float64, (P_SIZE,))])


@dataclass(frozen=True)
class InductionMotor:
    """Induction motor air-gap torque on node ``at`` (reaction on the grounded stator).

    ``kloss=False``: the dq machine (stator and rotor flux linkages integrated
    by MuJoCo as actuator activations, with the switching transient); ``True``:
    the steady Kloss torque–slip curve.  ``events``: ``(time [s], what)`` with
    ``what`` in ``"on"`` (direct-on-line at voltage angle ``alpha``), ``"off"``
    (supply cut: stator current zero) or ``"short"`` (terminal short circuit).
    """

    at: str
    params: object  # vproto.controllers.induction_motor.InductionMotorParams
    kloss: bool = False
    stator: str | None = None  # node of a mounted frame carrying the reaction −T (None: the ground)
    events: tuple = ((0.0, "on"),)
    alpha: float = 0.0  # voltage phase angle at switch-on [rad]
    initial_slip: float | None = None  # start with the steady fluxes at this slip (None: zero fluxes)


CONTROLLER = InductionMotor
FLUX_ACTUATOR = "motor/flux0"  # the first flux state's actuator in the MuJoCo build


def records(d):
    from vproto.controllers.induction_motor import breakdown, n_flux, pack

    rows = []
    for m in d.of(InductionMotor):
        p = np.zeros(P_SIZE)
        if m.kloss:
            p[:3] = (*breakdown(m.params), m.params.synchronous_speed)
            nf, act = 0, 0
        else:
            p[:] = pack(m.params)
            nf, act = n_flux(m.params), int(d.model.actuator(FLUX_ACTUATOR).id)
        rows.append((d.node(m.at), -1 if m.stator is None else d.node(m.stator), KLOSS if m.kloss else OFF,
                     act, nf, 0.0, 0.0, p))
    return table(DTYPE, rows), NO_DATA


@njit
def apply(recs, data, s):
    for r in recs:
        if r.mode == OFF:
            for k in range(r.n_flux):
                s.dact[r.act + k] = 0.0
            continue
        w = node_speed(s, r.node)
        t = 0.0
        if r.mode == KLOSS:
            sl = 1.0 - w / r.params[2]
            if abs(sl) > 1e-12:
                t = 2.0 * r.params[0] / (sl / r.params[1] + r.params[1] / sl)
        else:
            psi = s.act[r.act:r.act + r.n_flux]
            if r.mode == OPEN:
                d = open_circuit_derivatives(r.params, psi, w)
            else:
                vd = r.v_d if r.mode == SUPPLY else 0.0
                vq = r.v_q if r.mode == SUPPLY else 0.0
                d = flux_derivatives(r.params, psi, w, vd, vq)
                t = electromagnetic_torque(r.params, psi)
            for k in range(r.n_flux):
                s.dact[r.act + k] = d[k]
        add_torque(s, r.node, t)
        if r.stator >= 0:
            add_torque(s, r.stator, -t)
