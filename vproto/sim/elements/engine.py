"""The engine's torque (``[engine_map]``): the map at the engine's speed and the throttle, with firing
harmonics ``T (1 + Σ a_k cos(n_k θ))`` of the engine's own angle.

Core: :func:`vproto.controllers.driveline.engine_torque` and ``schedule`` (the throttle over time).

Record (one per :class:`EngineDrive`):

===========  =======  ==========================================================
node         int64    the engine node
ns, nt       int64    map speeds, map throttles
sp, th, tb   int64    offsets in data: speeds [rad/s], throttles, torques (row-major per throttle)
tt, tn       int64    throttle schedule: times ``data[tt:tt+tn]``, throttles ``data[tt+tn:tt+2tn]``
hat, hn      int64    harmonics: orders ``data[hat:hat+hn]``, relative amplitudes ``data[hat+hn:hat+2hn]``
===========  =======  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.controllers.driveline import engine_torque, schedule
from vproto.sim.elements.state import add_torque, node_angle, node_speed, table

NAME = "engine"
DTYPE = np.dtype([("node", np.int64), ("ns", np.int64), ("nt", np.int64), ("sp", np.int64), ("th", np.int64),
                  ("tb", np.int64), ("tt", np.int64), ("tn", np.int64), ("hat", np.int64), ("hn", np.int64)])


@dataclass(frozen=True)
class EngineDrive:
    """The ``[engine_map]`` torque on its node: at constant ``throttle`` (default the map's) or along
    ``throttle_map`` ``((time [s], throttle), ...)``; ``harmonics`` ``((order, amplitude / mean), ...)``."""

    throttle: float | None = None
    throttle_map: tuple = ()
    harmonics: tuple = ()


CONTROLLER = EngineDrive


def records(d):
    em = d.machine.engine_map
    rows, data = [], []
    for c in d.of(EngineDrive):
        if em is None:
            continue
        sp = len(data)
        data += list(em.speeds)
        th = len(data)
        data += [r.throttle for r in em.rows]
        tb = len(data)
        for r in em.rows:
            data += list(r.torque)
        pts = c.throttle_map or ((0.0, em.throttle if c.throttle is None else c.throttle),)
        tt = len(data)
        data += [float(t) for t, _ in pts] + [float(x) for _, x in pts]
        hat = len(data)
        data += [float(o) for o, _ in c.harmonics] + [float(a) for _, a in c.harmonics]
        rows.append((d.node(em.at), len(em.speeds), len(em.rows), sp, th, tb, tt, len(pts), hat, len(c.harmonics)))
    return table(DTYPE, rows), np.array(data, float)


@njit
def apply(recs, data, s):
    for r in recs:
        thr = schedule(s.t, data[r.tt:r.tt + r.tn], data[r.tt + r.tn:r.tt + 2 * r.tn], r.tn)
        t = engine_torque(node_speed(s, r.node), thr, data[r.sp:r.sp + r.ns], r.ns, data[r.th:r.th + r.nt], r.nt,
                          data[r.tb:r.tb + r.ns * r.nt])
        if r.hn:
            theta = node_angle(s, r.node)
            f = 1.0
            for k in range(r.hn):
                f += data[r.hat + r.hn + k] * np.cos(data[r.hat + k] * theta)
            t *= f
        add_torque(s, r.node, t)
