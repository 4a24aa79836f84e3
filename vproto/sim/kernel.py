"""The compiled control callback of the time domain (numba ``cfunc``).

MuJoCo calls ``mjcb_control`` at every evaluation of the dynamics (four
times per RK4 step); a Python callable there costs as much as the step
itself, so the built-in controllers run in one compiled kernel.  Its physics
lives in the controllers' cores (:mod:`vproto.controllers`), which are plain
numba functions, callable and tested from Python.

The kernel is compiled once per process.  It finds the arrays of the current
run through a small context block (``_Context``): the addresses of ``qpos``,
``qvel``, ``qfrc_applied`` and of the run's parameter arrays.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from functools import cache

import numpy as np
from vproto.errors import SimulationError

__all__ = ["KernelPlan", "compile_kernel", "install", "uninstall", "kernel_torques", "user_kernel", "time_offset"]

CTX_SIZE = 16  # context block: 0-11 arrays of the run (see install), 12 address of mjData.time
# layout of the integer parameter block: a header of HEADER ints (see _kernel_plan), then CSR lists
HEADER = 25
# motor modes (I[22])
MOTOR_OFF, MOTOR_SUPPLY, MOTOR_SHORT, MOTOR_OPEN, MOTOR_KLOSS = 0, 1, 2, 3, 4


@dataclass(frozen=True, eq=False)
class KernelPlan:
    """Everything the kernel needs, as flat arrays (built by ``vproto.sim.runtime._kernel_plan``).

    Integer block ``I`` (header then CSR lists), float block ``P``.
    """

    I: np.ndarray  # int64
    P: np.ndarray  # float64
    tables: np.ndarray  # float64, pressure tables (n_sets*n_speeds*n_angles), uniform in angle
    scratch: np.ndarray = field(default_factory=lambda: np.zeros(8))  # motor flux derivatives for act_dyn

    def set_hold_torque(self, torque: float) -> None:
        """The mean-speed hold's torque on its node [N m] (takes effect at the next evaluation)."""
        self.P[7] = torque

    def set_motor_mode(self, mode: int, v_d: float = 0.0, v_q: float = 0.0) -> None:
        """Switch the motor's supply (takes effect at the next evaluation of the dynamics)."""
        self.I[22] = mode
        self.P[5] = v_d
        self.P[6] = v_q


def _numba():
    import numba

    from vproto.controllers._jit import _register

    _register()  # the controller cores (LazyJit) are numba dispatchers to numba code
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def voidptr(typingctx, src):
        sig = types.voidptr(src)

        def codegen(cgctx, builder, sig, args):
            return builder.inttoptr(args[0], cgutils.voidptr_t)

        return sig, codegen

    return numba, types, voidptr


@cache
def _compiled():
    """Compile the kernel (once per process) and allocate its context block."""
    numba, types, voidptr = _numba()
    from numba import carray

    from vproto.controllers.gas_pressure import table_pressure
    from vproto.controllers.governor import governor_torque
    from vproto.controllers.induction_motor import (
        electromagnetic_torque, flux_derivatives, open_circuit_derivatives,
    )
    from vproto.controllers.load import load_torque

    ctx = np.zeros(CTX_SIZE, dtype=np.int64)
    CTX = ctx.ctypes.data

    @numba.njit(cache=False, nogil=True)
    def body(qpos, qvel, qfrc, I, P, tables, act, scratch):
        nv = I[0]
        # I[1]: number of nodes (the CSR below has I[1] + 1 entries)
        n_cyl = I[2]
        n_ref = I[3]
        n_exc = I[4]
        gov_node = I[5]
        drv = I[6]
        ptr = I[7]  # node CSR start (n_nodes + 1 entries) in I
        idx = I[8]  # node CSR dof list in I
        cyl = I[9]  # per cylinder: throw node, piston dof, table set  (3 ints) in I
        refn = I[10]  # per reference damper: node (1 int)
        excn = I[11]  # per excitation: node (1 int)
        n_ang = I[12]
        n_spd = I[13]
        for k in range(nv):
            qfrc[k] = 0.0
        th_ref = qpos[drv]
        w_ref = qvel[drv]
        # ramp of the driver: P[0] = angular acceleration [rad/s²] until P[1] = end speed
        if P[0] > 0.0 and w_ref < P[1]:
            qfrc[drv] += P[0]
        elif P[0] < 0.0 and w_ref > P[1]:
            qfrc[drv] += P[0]
        # governor on node gov_node: P[2] = k, P[3] = c
        if gov_node >= 0:
            th = 0.0
            w = 0.0
            for j in range(I[ptr + gov_node], I[ptr + gov_node + 1]):
                th += qpos[I[idx + j]]
                w += qvel[I[idx + j]]
            t = governor_torque(P[2], P[3], P[4] * th_ref, P[4] * w_ref, th, w)
            for j in range(I[ptr + gov_node], I[ptr + gov_node + 1]):
                qfrc[I[idx + j]] += t
        # mean-speed hold on node I[24]: a torque P[7], held constant by the simulator over each cycle
        hold = I[24]
        if hold >= 0:
            for j in range(I[ptr + hold], I[ptr + hold + 1]):
                qfrc[I[idx + j]] += P[7]
        # reference dampers: the model damps absolute speed (−cω); adding cΩ_ref makes it −c(ω − Ω_ref)
        base = 8
        for r in range(n_ref):
            node = I[refn + r]
            t = P[base + r] * w_ref
            for j in range(I[ptr + node], I[ptr + node + 1]):
                qfrc[I[idx + j]] += t
        base += n_ref
        # harmonic excitations A cos(n θ_ref + φ)
        for e in range(n_exc):
            node = I[excn + e]
            t = P[base + 3 * e] * np.cos(P[base + 3 * e + 1] * th_ref + P[base + 3 * e + 2])
            for j in range(I[ptr + node], I[ptr + node + 1]):
                qfrc[I[idx + j]] += t
        base += 3 * n_exc
        # gas force on the pistons: p(ψ, speed)·A towards the crank
        if gov_node >= 0:  # the governed node's speed, referred to the crank
            speed_rpm = 0.0
            for j in range(I[ptr + gov_node], I[ptr + gov_node + 1]):
                speed_rpm += qvel[I[idx + j]]
            speed_rpm *= 30.0 / np.pi / P[4]
        else:  # no governor: the driver's (mean) speed
            speed_rpm = w_ref * 30.0 / np.pi
        speeds = P[base: base + n_spd]
        base += n_spd
        for c in range(n_cyl):
            node = I[cyl + 3 * c]
            dof = I[cyl + 3 * c + 1]
            tset = I[cyl + 3 * c + 2]
            if tset < 0:
                continue
            th = 0.0
            for j in range(I[ptr + node], I[ptr + node + 1]):
                th += qpos[I[idx + j]]
            psi = th - P[base + 2 * c]  # tdc angle + geometric TDC offset
            p = table_pressure(tables, tset, n_spd, n_ang, speeds, speed_rpm, psi)
            qfrc[dof] -= p * P[base + 2 * c + 1]
        base += 2 * n_cyl
        # speed-dependent loads and friction: P[base + 3 l .. +2] = constant, linear, quadratic
        n_load = I[19]
        loadn = I[20]
        for q in range(n_load):
            node = I[loadn + q]
            w = 0.0
            for j in range(I[ptr + node], I[ptr + node + 1]):
                w += qvel[I[idx + j]]
            t = load_torque(P[base + 3 * q], P[base + 3 * q + 1], P[base + 3 * q + 2], w)
            for j in range(I[ptr + node], I[ptr + node + 1]):
                qfrc[I[idx + j]] += t
        base += 3 * n_load
        # induction motor on node I[16]: flux states in act[I[17]: I[17] + I[18]], parameters at P[I[21]:]
        mode = I[22]
        motor = I[16]
        if motor >= 0 and mode != 0:
            w = 0.0
            for j in range(I[ptr + motor], I[ptr + motor + 1]):
                w += qvel[I[idx + j]]
            pm = P[I[21]:]
            t = 0.0
            if mode == 4:  # Kloss: P[I[21]] = breakdown torque, +1 breakdown slip, +2 synchronous speed
                sl = 1.0 - w / pm[2]
                if abs(sl) > 1e-12:
                    t = 2.0 * pm[0] / (sl / pm[1] + pm[1] / sl)
            else:
                nf = I[18]
                psi = act[I[17]: I[17] + nf]
                if mode == 3:
                    d = open_circuit_derivatives(pm, psi, w)
                else:
                    vd = P[5] if mode == 1 else 0.0
                    vq = P[6] if mode == 1 else 0.0
                    d = flux_derivatives(pm, psi, w, vd, vq)
                    t = electromagnetic_torque(pm, psi)
                for k in range(nf):
                    scratch[k] = d[k]
            for j in range(I[ptr + motor], I[ptr + motor + 1]):
                qfrc[I[idx + j]] += t
            stator = I[23]  # the stator reaction −T on a mounted frame (else the ground takes it)
            if stator >= 0:
                for j in range(I[ptr + stator], I[ptr + stator + 1]):
                    qfrc[I[idx + j]] -= t
        elif motor >= 0:
            for k in range(I[18]):
                scratch[k] = 0.0

    @numba.njit(cache=False, nogil=True)
    def run():
        """The kernel on the arrays of the context block; returns what a user callback needs."""
        c = carray(voidptr(CTX), (CTX_SIZE,), dtype=np.int64)
        qpos = carray(voidptr(c[0]), (c[6],), dtype=np.float64)
        qvel = carray(voidptr(c[1]), (c[7],), dtype=np.float64)
        qfrc = carray(voidptr(c[2]), (c[7],), dtype=np.float64)
        I = carray(voidptr(c[3]), (c[4] & 0xFFFFFFFF,), dtype=np.int64)
        P = carray(voidptr(c[5]), (c[4] >> 32,), dtype=np.float64)
        tables = carray(voidptr(I[14]), (I[15],), dtype=np.float64)
        act = carray(voidptr(c[8]), (c[9] + 1,), dtype=np.float64)
        scratch = carray(voidptr(c[10]), (8,), dtype=np.float64)
        body(qpos, qvel, qfrc, I, P, tables, act, scratch)
        return c, qpos, qvel, qfrc, I

    @numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True)
    def callback(m_, d_):
        run()

    @numba.cfunc(types.float64(types.voidptr, types.voidptr, types.int32), nopython=True)
    def act_dyn(m_, d_, i):
        """d(act_i)/dt: the motor flux derivatives the control kernel left in the scratch block."""
        c = carray(voidptr(CTX), (12,), dtype=np.int64)
        scratch = carray(voidptr(c[10]), (8,), dtype=np.float64)
        return scratch[i - c[11]]

    return ctx, callback, body, act_dyn, run


def _user_torques():
    """numba function adding a user's torques ``f(t, angle, speed, torque)`` (by node index) to qfrc."""
    numba, _, _ = _numba()

    @numba.njit(cache=False, nogil=True)
    def apply(fn, t, qpos, qvel, qfrc, I, angle, speed, torque):
        n_nodes = I[1]
        ptr = I[7]
        idx = I[8]
        for n in range(n_nodes):
            th = 0.0
            w = 0.0
            for j in range(I[ptr + n], I[ptr + n + 1]):
                th += qpos[I[idx + j]]
                w += qvel[I[idx + j]]
            angle[n] = th
            speed[n] = w
            torque[n] = 0.0
        fn(t, angle, speed, torque)
        for n in range(n_nodes):
            for j in range(I[ptr + n], I[ptr + n + 1]):
                qfrc[I[idx + j]] += torque[n]

    return apply


_USER: dict[int, tuple] = {}
MAX_USER_NODES = 4096


def user_kernel(fn, n_nodes: int):
    """A control callback running the built-in kernel, then the numba function ``fn(t, angle, speed,
    torque)`` (arrays by node index; ``fn`` adds torques [N m] into ``torque``), compiled into one ``cfunc``
    (once per function and process: a second or two).  Returns the ``cfunc``."""
    if n_nodes > MAX_USER_NODES:
        from vproto.errors import SimulationError

        raise SimulationError(f"numba callbacks serve trains of up to {MAX_USER_NODES} nodes, this one has {n_nodes}")
    key = id(fn)
    if key in _USER and _USER[key][0] is fn:
        return _USER[key][1]
    numba, types, voidptr = _numba()
    from numba import carray

    ctx, _, _, _, run = _compiled()
    apply = _user_torques()
    n_work = MAX_USER_NODES
    work = np.zeros(3 * n_work)  # angle, speed, torque per node
    WORK = work.ctypes.data

    @numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True)
    def callback(m_, d_):
        c, qpos, qvel, qfrc, I = run()
        t = carray(voidptr(c[12]), (1,), dtype=np.float64)[0]
        w = carray(voidptr(WORK), (3 * n_work,), dtype=np.float64)
        n = I[1]
        apply(fn, t, qpos, qvel, qfrc, I, w[:n], w[n_work:n_work + n], w[2 * n_work:2 * n_work + n])

    _USER[key] = (fn, callback, work)
    return callback


def time_offset(data) -> int:
    """Byte offset of ``time`` in the ``mjData`` struct, found once per process by writing a sentinel."""
    global _TIME_OFFSET
    if _TIME_OFFSET is None:
        _TIME_OFFSET = _find_time_offset(data)
    return _TIME_OFFSET


_TIME_OFFSET: int | None = None


def _find_time_offset(data) -> int:
    import ctypes

    saved = data.time
    try:
        data.time = 7.377031e17  # a value no other field of a fresh run holds
        for start in range(0, 2**18, 64):  # in small chunks: never read far past the field (MuJoCo 4.0: 160648)
            chunk = np.ctypeslib.as_array((ctypes.c_double * 64).from_address(data._address + 8 * start))
            hits = np.flatnonzero(chunk == data.time)
            if hits.size:
                return 8 * (start + int(hits[0]))
    finally:
        data.time = saved
    raise SimulationError("mjData.time not found in the first 2 MB of mjData")


_LOCK = threading.Lock()
_KEEP: list = []  # arrays the installed kernel points at, kept alive while it runs


def compile_kernel() -> None:
    """Compile the kernel now (a second or two, once per process) rather than in the first step."""
    _compiled()


def install(model, data, plan: KernelPlan, *, python_hook=None, numba_callback=None) -> None:
    """Point the kernel at ``data`` and ``plan`` and register it as MuJoCo's control callback.

    ``python_hook(data)``, if given, runs after the kernel at every evaluation of the dynamics (a
    Python control callback: the kernel is then called through ctypes).  ``numba_callback`` is a
    ``cfunc`` from :func:`user_kernel`, registered instead of the plain kernel.
    """
    import mujoco

    ctx, callback, _, act_dyn, _ = _compiled()
    if not _LOCK.acquire(blocking=False):
        from vproto.errors import SimulationError

        raise SimulationError("another vproto simulation is running in this process; MuJoCo's control "
                              "callback is process-global: run simulations one after another or in processes")
    plan.I[14] = plan.tables.ctypes.data
    plan.I[15] = plan.tables.size
    ctx[0] = data.qpos.ctypes.data
    ctx[1] = data.qvel.ctypes.data
    ctx[2] = data.qfrc_applied.ctypes.data
    ctx[3] = plan.I.ctypes.data
    ctx[4] = plan.I.size | (plan.P.size << 32)
    ctx[5] = plan.P.ctypes.data
    ctx[6] = model.nq
    ctx[7] = model.nv
    act = data.act if model.na else np.zeros(1)
    ctx[8] = act.ctypes.data
    ctx[9] = model.na
    ctx[10] = plan.scratch.ctypes.data
    ctx[11] = 0  # first motor actuator id
    ctx[12] = data._address + time_offset(data)
    _KEEP[:] = [act, plan, data]
    if python_hook is not None:
        kernel = (numba_callback or callback).ctypes

        def control(m, d):
            kernel(None, None)
            python_hook(d)

        _KEEP.append(control)
        mujoco.set_mjcb_control(control)
    else:
        mujoco.set_mjcb_control((numba_callback or callback).ctypes)
    if model.na:
        mujoco.set_mjcb_act_dyn(act_dyn.ctypes)


def uninstall() -> None:
    import mujoco

    mujoco.set_mjcb_control(None)
    mujoco.set_mjcb_act_dyn(None)
    ctx, *_ = _compiled()
    ctx[:] = 0
    _KEEP.clear()
    if _LOCK.locked():
        _LOCK.release()


def kernel_torques(plan: KernelPlan, qpos: np.ndarray, qvel: np.ndarray,
                   act: np.ndarray | None = None) -> np.ndarray:
    """The generalised forces the kernel writes for one state (for tests and probes)."""
    body = _compiled()[2]
    plan.I[14] = plan.tables.ctypes.data
    plan.I[15] = plan.tables.size
    qfrc = np.zeros(qvel.size)
    a = np.zeros(1) if act is None else np.ascontiguousarray(act, float)
    body(np.ascontiguousarray(qpos, float), np.ascontiguousarray(qvel, float), qfrc, plan.I, plan.P, plan.tables,
         a, plan.scratch)
    return qfrc
