"""The compiled control callback of the time domain (numba ``cfunc``).

MuJoCo calls ``mjcb_control`` at every evaluation of the dynamics (four
times per RK4 step); a Python callable there costs as much as the step
itself, so the built-in controllers run in one compiled kernel.  Its force
laws are the element kinds of :mod:`vproto.sim.elements` (one module each,
with its typed parameter record); their physics lives in the controllers'
cores (:mod:`vproto.controllers`), plain numba functions, callable and tested
from Python.

The kernel is compiled once per process.  It finds the arrays of the current
run through a context block of int64 (:data:`CTX_SIZE`), filled by
:func:`install`:

=====  ==================================================================
0, 1   ``qpos`` address, ``nq``
2, 3   ``qvel`` address, ``nv``
4      ``qfrc_applied`` address (``nv``)
5, 6   activations ``act``: address, size
7, 8   their derivatives ``dact`` (:attr:`KernelPlan.dact`): address, size
9, 10  the node → dof map (:attr:`KernelPlan.nodes`): address, size
11     the driver's dof (the mean-speed reference)
12     address of ``mjData.time``
13     number of nodes
16+4k  kind ``k`` of :data:`~vproto.sim.elements.KINDS`: records address, count, data address, size
=====  ==================================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from vproto.errors import SimulationError
from vproto.sim import mjcb
from vproto.sim.elements import KINDS

__all__ = ["KernelPlan", "compile_kernel", "is_compiled", "install", "uninstall", "kernel_torques", "user_kernel", "time_offset"]

KINDS_AT = 16  # first context slot of the kinds
CTX_SIZE = KINDS_AT + 4 * len(KINDS)


@dataclass(frozen=True, eq=False)
class KernelPlan:
    """Everything the kernel needs for one run (:meth:`from_description`).

    ``records[kind]``: the kind's parameter records (a numpy structured array of the kind's
    ``DTYPE``, see :mod:`vproto.sim.elements`); ``data[kind]``: its bulk float data (tables);
    ``nodes``: node → dof map (CSR in one int64 array, see :class:`~vproto.sim.elements.State`);
    ``driver``: the driver's dof; ``dact``: the activation derivatives the kernel leaves for
    ``mjcb_act_dyn``.  The kernel reads the records in place: :meth:`set` changes a field during a run.
    """

    nodes: np.ndarray
    driver: int
    records: dict
    data: dict
    dact: np.ndarray

    @classmethod
    def from_description(cls, d) -> "KernelPlan":
        """The plan of a :class:`~vproto.sim.elements.RunDescription`: each kind fills its records."""
        A = d.build.node_map(d.model)
        n = A.shape[0]
        ptr, dofs = [n + 1], []
        for i in range(n):
            dofs.extend(int(j) for j in np.flatnonzero(A[i]))
            ptr.append(n + 1 + len(dofs))
        records, data = {}, {}
        for kind in KINDS:
            recs, x = kind.records(d)
            records[kind.NAME] = np.ascontiguousarray(recs, dtype=kind.DTYPE)
            data[kind.NAME] = np.ascontiguousarray(x, dtype=np.float64)
        return cls(nodes=np.array(ptr + dofs, dtype=np.int64), driver=d.driver_dof, records=records, data=data,
                   dact=np.zeros(max(8, d.model.na)))

    def set(self, kind: str, **fields) -> None:
        """Set fields of every record of ``kind`` (takes effect at the next evaluation of the dynamics)."""
        recs = self.records[kind]
        for name, value in fields.items():
            recs[name] = value

    def set_hold_torque(self, torque: float) -> None:
        """The mean-speed hold's torque on its node [N m]."""
        self.set("hold", torque=torque)

    def set_motor_mode(self, mode: int, v_d: float = 0.0, v_q: float = 0.0) -> None:
        """Switch the motor's supply (:mod:`vproto.sim.elements.motor` modes; voltages [V peak])."""
        self.set("motor", mode=mode, v_d=v_d, v_q=v_q)


@cache
def _compiled():
    """Compile the kernel (once per process) and allocate its context block."""
    numba, types, voidptr = mjcb.numba_tools()
    from numba import carray

    from vproto.sim.elements import State

    ctx = np.zeros(CTX_SIZE, dtype=np.int64)
    CTX = ctx.ctypes.data

    forces = mjcb.kinds_forces(KINDS, KINDS_AT)

    @numba.njit(cache=False, nogil=True, inline="always")
    def body(c):
        """Every kind's force law on the arrays of context block ``c``; returns the state."""
        qpos = carray(voidptr(c[0]), (c[1],), dtype=np.float64)
        qvel = carray(voidptr(c[2]), (c[3],), dtype=np.float64)
        qfrc = carray(voidptr(c[4]), (c[3],), dtype=np.float64)
        act = carray(voidptr(c[5]), (c[6],), dtype=np.float64)
        dact = carray(voidptr(c[7]), (c[8],), dtype=np.float64)
        nodes = carray(voidptr(c[9]), (c[10],), dtype=np.int64)
        for k in range(qfrc.size):
            qfrc[k] = 0.0
        t = 0.0
        if c[12] != 0:
            t = carray(voidptr(c[12]), (1,), dtype=np.float64)[0]
        s = State(nodes, qpos, qvel, qfrc, act, dact, qpos[c[11]], qvel[c[11]], t)
        forces(c, s)
        return s

    @numba.njit(cache=False, nogil=True)
    def run():
        """The kernel on the installed context block; returns it and the state (for a user callback)."""
        c = carray(voidptr(CTX), (CTX_SIZE,), dtype=np.int64)
        return c, body(c)

    @numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True)
    def callback(m_, d_):
        run()

    @numba.cfunc(types.float64(types.voidptr, types.voidptr, types.int32), nopython=True)
    def act_dyn(m_, d_, i):
        """d(act_i)/dt: what the kernel left in ``dact`` (the motor's flux derivatives)."""
        c = carray(voidptr(CTX), (CTX_SIZE,), dtype=np.int64)
        return carray(voidptr(c[7]), (c[8],), dtype=np.float64)[i]

    return ctx, callback, body, act_dyn, run


def _fill(c: np.ndarray, plan: KernelPlan, qpos, qvel, qfrc, act, time_address: int = 0) -> None:
    """Write the context block ``c`` for these arrays (the caller keeps them alive while it is used)."""
    c[:] = 0
    c[0:2] = qpos.ctypes.data, qpos.size
    c[2:4] = qvel.ctypes.data, qvel.size
    c[4] = qfrc.ctypes.data
    c[5:7] = act.ctypes.data, act.size
    c[7:9] = plan.dact.ctypes.data, plan.dact.size
    c[9:11] = plan.nodes.ctypes.data, plan.nodes.size
    c[11] = plan.driver
    c[12] = time_address
    c[13] = plan.nodes[0] - 1  # the CSR's first entry is the position of the first dof: n_nodes + 1
    for k, kind in enumerate(KINDS):
        recs, data = plan.records[kind.NAME], plan.data[kind.NAME]
        c[KINDS_AT + 4 * k: KINDS_AT + 4 * k + 4] = recs.ctypes.data, recs.size, data.ctypes.data, data.size


def _user_torques():
    """numba function adding a user's torques ``f(t, angle, speed, torque)`` (by node index) to qfrc."""
    numba, _, _ = mjcb.numba_tools()

    @numba.njit(cache=False, nogil=True)
    def apply(fn, t, s, n_nodes, angle, speed, torque):
        nodes = s.nodes
        for n in range(n_nodes):
            th = 0.0
            w = 0.0
            for j in range(nodes[n], nodes[n + 1]):
                th += s.qpos[nodes[j]]
                w += s.qvel[nodes[j]]
            angle[n] = th
            speed[n] = w
            torque[n] = 0.0
        fn(t, angle, speed, torque)
        for n in range(n_nodes):
            for j in range(nodes[n], nodes[n + 1]):
                s.qfrc[nodes[j]] += torque[n]

    return apply


_USER: dict[int, tuple] = {}
MAX_USER_NODES = 4096


def user_kernel(fn, n_nodes: int):
    """A control callback running the built-in kernel, then the numba function ``fn(t, angle, speed,
    torque)`` (arrays by node index; ``fn`` adds torques [N m] into ``torque``), compiled into one ``cfunc``
    (once per function and process: a second or two).  Returns the ``cfunc``."""
    if n_nodes > MAX_USER_NODES:
        raise SimulationError(f"numba callbacks serve trains of up to {MAX_USER_NODES} nodes, this one has {n_nodes}")
    key = id(fn)
    if key in _USER and _USER[key][0] is fn:
        return _USER[key][1]
    numba, types, voidptr = mjcb.numba_tools()
    from numba import carray

    ctx, _, _, _, run = _compiled()
    apply = _user_torques()
    n_work = MAX_USER_NODES
    work = np.zeros(3 * n_work)  # angle, speed, torque per node
    WORK = work.ctypes.data

    @numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True)
    def callback(m_, d_):
        c, s = run()
        t = carray(voidptr(c[12]), (1,), dtype=np.float64)[0]
        w = carray(voidptr(WORK), (3 * n_work,), dtype=np.float64)
        n = c[13]
        apply(fn, t, s, n, w[:n], w[n_work:n_work + n], w[2 * n_work:2 * n_work + n])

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


def compile_kernel(say: bool = False) -> None:
    """Compile the kernel now (a few seconds, once per process) rather than in the first step; with ``say``,
    tell so on stderr (otherwise the first seconds of a run show nothing)."""
    if not say or is_compiled():
        _compiled()
        return
    import sys
    import time

    t0 = time.perf_counter()
    print("vproto: compiling the time-domain kernel (once per process, a few seconds)...", file=sys.stderr,
          flush=True)
    _compiled()
    print(f"vproto: kernel compiled in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)


def is_compiled() -> bool:
    """Whether this process has compiled the kernel already (:func:`compile_kernel` is then free)."""
    return _compiled.cache_info().currsize > 0


def install(model, data, plan: KernelPlan, *, python_hook=None, numba_callback=None) -> None:
    """Point the kernel at ``data`` and ``plan`` and register it as MuJoCo's control callback
    (through :func:`vproto.sim.mjcb.register`: one run per process at a time).

    ``python_hook(data)``, if given, runs after the kernel at every evaluation of the dynamics (a
    Python control callback: the kernel is then called through ctypes).  ``numba_callback`` is a
    ``cfunc`` from :func:`user_kernel`, registered instead of the plain kernel.
    """
    ctx, callback, _, act_dyn, _ = _compiled()
    kernel = (numba_callback or callback).ctypes
    if python_hook is None:
        control = kernel
    else:
        def control(m, d):
            kernel(None, None)
            python_hook(d)

    act = data.act if model.na else np.zeros(1)
    time_address = data._address + time_offset(data)
    mjcb.register(control, act_dyn.ctypes if model.na else None, keep=(data, act, plan))
    _fill(ctx, plan, data.qpos, data.qvel, data.qfrc_applied, act, time_address)


def uninstall() -> None:
    ctx, *_ = _compiled()
    mjcb.unregister()
    ctx[:] = 0


def kernel_torques(plan: KernelPlan, qpos: np.ndarray, qvel: np.ndarray,
                   act: np.ndarray | None = None) -> np.ndarray:
    """The generalised forces the kernel writes for one state (for tests and probes)."""
    body = _compiled()[2]
    c = np.zeros(CTX_SIZE, dtype=np.int64)
    qfrc = np.zeros(qvel.size)
    a = np.zeros(1) if act is None else np.ascontiguousarray(act, float)
    qpos, qvel = np.ascontiguousarray(qpos, float), np.ascontiguousarray(qvel, float)
    _fill(c, plan, qpos, qvel, qfrc, a)
    body(c)
    return qfrc
