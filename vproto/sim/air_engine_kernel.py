"""The air engine's compiled control callback (numba ``cfunc`` for ``mjcb_control`` and ``mjcb_act_dyn``).

At every evaluation of the dynamics (four per RK4 step) the kernel reads the
joint coordinates and the gas activations and writes ``qfrc_applied``:

* cylinder gas (:func:`vproto.controllers.air_engine.cylinder_derivatives`):
  volume and its rate from the *simulated* piston travel, valve areas from the
  *simulated* valve lifts, gas force ``(p − p_atm) A`` on the piston; the six
  activation derivatives (gas mass, temperature, intake mass, exhaust mass,
  ``p dV/dt``, ``T ω``) are left in a scratch block that ``act_dyn`` returns;
* valve-train contacts, unilateral penalty springs with damping
  ``F = max(0, k δ + c δ̇)`` for ``δ > 0``, applied to both sides through the
  gap's gradient (``Q = −F ∂δ/∂q``): cam on follower ``δ = S(θ_cam) − y_f``
  (the reaction ``F S'`` loads the camshaft), pushrod on rocker
  ``δ = y_f − a sin ψ``, rocker on valve ``δ = b sin ψ − lash − y_v``, valve on
  its seat ``δ = −y_v``;
* crank: load ``−(M0 tanh(ω/ω_s) + c1 ω + c2 ω|ω|)``, friction
  ``−(Mf tanh(ω/ω_s) + c_f ω)`` and the starting torque.

``out`` receives the probes of the evaluation (layout :data:`PROBES`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

__all__ = ["PROBES", "KernelData", "install", "uninstall", "probe", "P_INDEX"]

# float parameter block P: scalars, then one block of VB floats per valve
P_NAMES = ("piston_area", "clearance", "p_atm", "k", "R", "T_wall", "h_wall", "bore", "p_supply", "T_supply",
           "p_exhaust", "T_exhaust", "r_lin", "load_c0", "load_c1", "load_c2", "fric_c0", "fric_c1", "w_smooth",
           "start_torque")
P_INDEX = {n: i for i, n in enumerate(P_NAMES)}
P0 = len(P_NAMES)
V_NAMES = ("rise", "ret", "whole", "advance", "lift", "ratio1", "reference", "a", "b", "lash", "k_contact",
           "c_cam", "c_push", "c_valve", "c_seat", "diameter", "seat_angle", "port_area", "cd")
V_INDEX = {n: i for i, n in enumerate(V_NAMES)}
VB = len(V_NAMES)
PROBES = ("pressure", "volume", "dvdt", "flow_in", "flow_out", "area_in", "area_out", "gas_force",
          "cam_force_in", "cam_force_ex", "push_force_in", "push_force_ex", "valve_force_in", "valve_force_ex",
          "seat_force_in", "seat_force_ex", "cam_torque", "load_torque", "friction_torque", "start_torque",
          "lift_in", "lift_ex", "cam_lift_in", "cam_lift_ex")
NOUT = len(PROBES)
NSTATE = 6


@dataclass(frozen=True, eq=False)
class KernelData:
    """Flat arrays of one run: dof indices ``I`` [crank, piston, cam, (follower, rocker, valve) × 2], ``P``."""

    I: np.ndarray
    P: np.ndarray
    scratch: np.ndarray
    out: np.ndarray

    def set(self, name: str, value: float) -> None:
        self.P[P_INDEX[name]] = value


def _contact(pen, rate, k, c):
    if pen <= 0.0:
        return 0.0
    f = k * pen + c * rate
    return f if f > 0.0 else 0.0


@cache
def _compiled():
    from numba import carray

    from vproto.controllers.air_engine import (
        cam_lift_core,
        cylinder_derivatives,
        valve_area,
        wall_area,
    )
    from vproto.sim import mjcb

    numba, types, voidptr = mjcb.numba_tools()
    contact = numba.njit(cache=False, nogil=True)(_contact)
    ctx = np.zeros(12, dtype=np.int64)
    CTX = ctx.ctypes.data

    @numba.njit(cache=False, nogil=True)
    def body(qpos, qvel, act, qfrc, I, P, scratch, out):
        nv = I[0]
        for k in range(nv):
            qfrc[k] = 0.0
        crank = I[1]
        pist = I[2]
        cam = I[3]
        w = qvel[crank]
        area = P[0]
        V = P[1] + area * qpos[pist]
        dV = area * qvel[pist]
        thc = -qpos[cam]
        wc = -qvel[cam]
        areas = np.zeros(2)
        cam_torque = 0.0
        for j in range(2):
            b0 = P0 + j * VB
            fo = I[4 + 3 * j]
            ro = I[5 + 3 * j]
            va = I[6 + 3 * j]
            s, ds, _ = cam_lift_core(thc, P[b0], P[b0 + 1], P[b0 + 2], P[b0 + 3], P[b0 + 4], P[b0 + 5], P[b0 + 6])
            kc = P[b0 + 10]
            a = P[b0 + 7]
            b = P[b0 + 8]
            # cam on follower
            f1 = contact(s - qpos[fo], ds * wc - qvel[fo], kc, P[b0 + 11])
            qfrc[fo] += f1
            qfrc[cam] += f1 * ds
            cam_torque += f1 * ds
            # pushrod on rocker
            sp = np.sin(qpos[ro])
            cp = np.cos(qpos[ro])
            f2 = contact(qpos[fo] - a * sp, qvel[fo] - a * cp * qvel[ro], kc, P[b0 + 12])
            qfrc[fo] -= f2
            qfrc[ro] += f2 * a * cp
            # rocker on valve (with the lash)
            f3 = contact(b * sp - P[b0 + 9] - qpos[va], b * cp * qvel[ro] - qvel[va], kc, P[b0 + 13])
            qfrc[ro] -= f3 * b * cp
            qfrc[va] += f3
            # valve on its seat
            f4 = contact(-qpos[va], -qvel[va], kc, P[b0 + 14])
            qfrc[va] += f4
            lift = qpos[va] if qpos[va] > 0.0 else 0.0
            areas[j] = P[b0 + 18] * valve_area(lift, P[b0 + 15], P[b0 + 16], P[b0 + 17])
            out[8 + j] = f1
            out[10 + j] = f2
            out[12 + j] = f3
            out[14 + j] = f4
            out[20 + j] = lift
            out[22 + j] = s
        m = act[0]
        T = act[1]
        dm, dT, p, gin, gout = cylinder_derivatives(
            m, T, V, dV, areas[0], areas[1], (P[8], P[9]), (P[10], P[11]),
            (P[5], P[6], wall_area(V, P[7])), (P[3], P[4]), P[12])
        fg = (p - P[2]) * area
        qfrc[pist] += fg
        scratch[0] = dm
        scratch[1] = dT
        scratch[2] = gin
        scratch[3] = gout
        scratch[4] = p * dV
        scratch[5] = T * w
        th = np.tanh(w / P[18])
        m_load = -(P[13] * th + P[14] * w + P[15] * w * abs(w))
        m_fric = -(P[16] * th + P[17] * w)
        qfrc[crank] += m_load + m_fric + P[19]
        out[0] = p
        out[1] = V
        out[2] = dV
        out[3] = gin
        out[4] = gout
        out[5] = areas[0]
        out[6] = areas[1]
        out[7] = fg
        out[16] = cam_torque
        out[17] = m_load
        out[18] = m_fric
        out[19] = P[19]

    @numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True)
    def callback(m_, d_):
        c = carray(voidptr(CTX), (12,), dtype=np.int64)
        nv = c[6]
        qpos = carray(voidptr(c[0]), (nv,), dtype=np.float64)
        qvel = carray(voidptr(c[1]), (nv,), dtype=np.float64)
        qfrc = carray(voidptr(c[2]), (nv,), dtype=np.float64)
        act = carray(voidptr(c[3]), (NSTATE,), dtype=np.float64)
        I = carray(voidptr(c[4]), (c[7],), dtype=np.int64)
        P = carray(voidptr(c[5]), (c[8],), dtype=np.float64)
        scratch = carray(voidptr(c[9]), (NSTATE,), dtype=np.float64)
        out = carray(voidptr(c[10]), (NOUT,), dtype=np.float64)
        body(qpos, qvel, act, qfrc, I, P, scratch, out)

    @numba.cfunc(types.float64(types.voidptr, types.voidptr, types.int32), nopython=True)
    def act_dyn(m_, d_, i):
        c = carray(voidptr(CTX), (12,), dtype=np.int64)
        scratch = carray(voidptr(c[9]), (NSTATE,), dtype=np.float64)
        return scratch[i]

    return ctx, callback, act_dyn, body


def compile_kernel() -> None:
    """Compile now (a few seconds, once per process) rather than in the first step."""
    _compiled()


def install(model, data, kd: KernelData) -> None:
    """Register the kernel for ``model``/``data`` (through :func:`vproto.sim.mjcb.register`: one
    simulation per process at a time)."""
    from vproto.sim import mjcb

    ctx, callback, act_dyn, _ = _compiled()
    mjcb.register(callback.ctypes, act_dyn.ctypes, keep=(data, kd))
    ctx[0] = data.qpos.ctypes.data
    ctx[1] = data.qvel.ctypes.data
    ctx[2] = data.qfrc_applied.ctypes.data
    ctx[3] = data.act.ctypes.data
    ctx[4] = kd.I.ctypes.data
    ctx[5] = kd.P.ctypes.data
    ctx[6] = model.nv
    ctx[7] = kd.I.size
    ctx[8] = kd.P.size
    ctx[9] = kd.scratch.ctypes.data
    ctx[10] = kd.out.ctypes.data


def uninstall() -> None:
    from vproto.sim import mjcb

    ctx, *_ = _compiled()
    mjcb.unregister()
    ctx[:] = 0


def probe(kd: KernelData, qpos: np.ndarray, qvel: np.ndarray, act: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evaluate the kernel at one state: ``(qfrc, activation derivatives, probes)`` (no MuJoCo involved)."""
    *_, body = _compiled()
    qfrc = np.zeros(qvel.size)
    scratch = np.zeros(NSTATE)
    out = np.zeros(NOUT)
    body(np.ascontiguousarray(qpos, float), np.ascontiguousarray(qvel, float), np.ascontiguousarray(act, float),
         qfrc, kd.I, kd.P, scratch, out)
    return qfrc, scratch, out
