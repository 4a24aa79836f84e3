"""The compiled control callback of the time domain (numba ``cfunc``).

MuJoCo calls ``mjcb_control`` at every evaluation of the dynamics (four
times per RK4 step); a Python callable there costs as much as the step
itself, so the built-in controllers run in one compiled kernel.  Its force
laws are the element kinds of :mod:`vproto.sim.elements` (one module each,
with its typed parameter record); their physics lives in the controllers'
cores (:mod:`vproto.controllers`), plain numba functions, callable and tested
from Python.

The kernel is generated for the kinds a run has records of (:attr:`KernelPlan.kinds`: an I4 does
not compile the motor, the meshes or the CVT's laws), compiled once per machine and kept in the
kernel cache (:mod:`vproto.sim.native`): a later process loads its machine code in a fraction of a
second.  It finds the arrays of the current run through a context record (:data:`CTX_DTYPE`, one per
process, named in the code by a symbol, not by its address), filled by :func:`install`:

=========================  ======================================================================
``qpos``, ``nq``           ``qpos`` address and size
``qvel``, ``nv``           ``qvel`` address and size
``qfrc``                   ``qfrc_applied`` address (``nv``)
``act``, ``nact``          activations: address, size
``dact``, ``ndact``        their derivatives (:attr:`KernelPlan.dact`): address, size
``nodes``, ``nnodes``      the node → dof map (:attr:`KernelPlan.nodes`): address, size
``driver_dof``             the driver's dof (the mean-speed reference)
``time``                   address of ``mjData.time`` (0: none)
``n_nodes``                number of nodes
``work``, ``stride``       the numba callbacks' work array: address, stride (:data:`MAX_USER_NODES`)
``out``                    the probe record (:attr:`KernelPlan.out`): address
``kinds[k]``               kind ``k`` of :data:`~vproto.sim.elements.KINDS`: records address, count,
                           data address, size
=========================  ======================================================================
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass
from functools import cache

import numpy as np

from vproto.errors import SimulationError
from vproto.sim import mjcb
from vproto.sim.kernel_cache import MUJOCO_CALLBACKS, clear_context, context_dtype
from vproto.sim.elements import KINDS, PROBE_DTYPE

__all__ = ["KernelPlan", "KernelProbe", "compile_kernel", "is_compiled", "install", "uninstall", "kernel_torques",
           "kernel_state", "user_kernel", "user_functions", "callable_key", "time_offset",
           "kernel_source", "kernel_module", "fill_context", "new_context", "CTX_DTYPE"]

CTX_FIELDS = ("qpos", "nq", "qvel", "nv", "qfrc", "act", "nact", "dact", "ndact", "nodes", "nnodes", "driver_dof",
              "time", "n_nodes", "work", "stride", "out")
CTX_DTYPE = context_dtype(CTX_FIELDS, len(KINDS))  # the context record (the table above)


@dataclass(frozen=True, eq=False)
class KernelPlan:
    """Everything the kernel needs for one run (:meth:`from_description`).

    ``records[kind]``: the kind's parameter records (a numpy structured array of the kind's
    ``DTYPE``, see :mod:`vproto.sim.elements`); ``data[kind]``: its bulk float data (tables);
    ``nodes``: node → dof map (CSR in one int64 array, see :class:`~vproto.sim.elements.State`);
    ``driver``: the driver's dof; ``dact``: the activation derivatives the kernel leaves for
    ``mjcb_act_dyn``; ``out``: the probe record (:data:`~vproto.sim.elements.PROBE_DTYPE`) of the last
    evaluation.  The kernel reads the records in place: :meth:`set` changes a field during a run.
    """

    nodes: np.ndarray
    driver: int
    records: dict
    data: dict
    dact: np.ndarray
    out: np.ndarray

    @classmethod
    def from_description(cls, d) -> "KernelPlan":
        """The plan of a :class:`~vproto.sim.elements.RunDescription`: each kind fills its records (a kind
        with a controller class only when the run has one of its controllers, or of its ``RECORDS_FOR``)."""
        A = d.build.node_map(d.model)
        n = A.shape[0]
        ptr, dofs = [n + 1], []
        for i in range(n):
            dofs.extend(int(j) for j in np.flatnonzero(A[i]))
            ptr.append(n + 1 + len(dofs))
        records, data = {}, {}
        for kind in KINDS:
            ctl = getattr(kind, "CONTROLLER", None)
            given = getattr(kind, "RECORDS_FOR", (ctl,) if ctl is not None else ())
            recs, x = kind.records(d) if not given or any(d.of(c) for c in given) else \
                (np.zeros(0, kind.DTYPE), np.zeros(0))
            records[kind.NAME] = np.ascontiguousarray(recs, dtype=kind.DTYPE)
            data[kind.NAME] = np.ascontiguousarray(x, dtype=np.float64)
        return cls(nodes=np.array(ptr + dofs, dtype=np.int64), driver=d.driver_dof, records=records, data=data,
                   dact=np.zeros(max(8, d.model.na)), out=np.zeros(1, PROBE_DTYPE))

    @property
    def kinds(self) -> tuple[str, ...]:
        """The names of the kinds this run has records of, in the order of :data:`KINDS`: the kernel
        compiles only these."""
        return tuple(k.NAME for k in KINDS if self.records[k.NAME].size)

    def set(self, kind: str, **fields) -> None:
        """Set fields of every record of ``kind`` (takes effect at the next evaluation of the dynamics)."""
        recs = self.records[kind]
        for name, value in fields.items():
            recs[name] = value

    def probes(self, names) -> np.ndarray:
        """The probes ``names`` of the last evaluation, as floats in that order."""
        return np.array([self.out[0][n] for n in names])

    def set_hold_torque(self, torque: float) -> None:
        """The mean-speed hold's torque on its node [N m]."""
        self.set("hold", torque=torque)

    def set_motor_mode(self, mode: int, v_d: float = 0.0, v_q: float = 0.0) -> None:
        """Switch the motor's supply (:mod:`vproto.sim.elements.motor` modes; voltages [V peak])."""
        self.set("motor", mode=mode, v_d=v_d, v_q=v_q)


SYMBOL = "vproto_crank_train_context"  # the context block's symbol in the compiled code


@cache
def _context() -> np.ndarray:
    """This process's context block, bound to :data:`SYMBOL` (the kernels read it through that name)."""
    from vproto.sim import kernel_cache

    ctx = new_context()
    kernel_cache.bind_symbol(SYMBOL, ctx.ctypes.data)
    return ctx


def new_context() -> np.ndarray:
    """A context record (a one-element array of :data:`CTX_DTYPE`), every field zero."""
    return np.zeros(1, CTX_DTYPE)


_WORK = np.zeros(0)


def _work() -> np.ndarray:
    """Angle, speed and torque by node for numba callbacks (``3 * MAX_USER_NODES``, allocated once)."""
    global _WORK
    if _WORK.size == 0:
        _WORK = np.zeros(4 * MAX_USER_NODES)  # a fourth as slack after the torques
    return _WORK


_HEADER = '''"""The crank-train kernel for the element kinds {names}{users}.

Generated by vproto.sim.kernel (do not edit: the file is named by the hash of its text and of the
sources it compiles, and numba keeps its machine code beside it)."""

import numpy as np
import numba
from numba import carray, types

from vproto.controllers._jit import _register
from vproto.sim.elements import PROBE_DTYPE, State
from vproto.sim.kernel import CTX_DTYPE
from vproto.sim.native import global_address, voidptr
{imports}

_register()
context_address = global_address("{symbol}")
{adapters}


@numba.njit(cache=True, nogil=True)
def body(c):
    """Every kind's force law on the arrays of context record ``c``; returns the state."""
    qpos = carray(voidptr(c.qpos), (c.nq,), dtype=np.float64)
    qvel = carray(voidptr(c.qvel), (c.nv,), dtype=np.float64)
    qfrc = carray(voidptr(c.qfrc), (c.nv,), dtype=np.float64)
    act = carray(voidptr(c.act), (c.nact,), dtype=np.float64)
    dact = carray(voidptr(c.dact), (c.ndact,), dtype=np.float64)
    nodes = carray(voidptr(c.nodes), (c.nnodes,), dtype=np.int64)
    out = carray(voidptr(c.out), (1,), dtype=PROBE_DTYPE)
    for k in range(qfrc.size):
        qfrc[k] = 0.0
    t = 0.0
    if c.time != 0:
        t = carray(voidptr(c.time), (1,), dtype=np.float64)[0]
    s = State(nodes, qpos, qvel, qfrc, act, dact, qpos[c.driver_dof], qvel[c.driver_dof], t, out)
{calls}
    return s


@numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True, cache=True)
def callback(m_, d_):
    body(carray(voidptr(context_address()), (1,), dtype=CTX_DTYPE)[0])


@numba.cfunc(types.float64(types.voidptr, types.voidptr, types.int32), nopython=True, cache=True)
def act_dyn(m_, d_, i):
    """d(act_i)/dt: what the kernel left in ``dact`` (the motor's flux derivatives)."""
    c = carray(voidptr(context_address()), (1,), dtype=CTX_DTYPE)[0]
    return carray(voidptr(c.dact), (c.ndact,), dtype=np.float64)[i]
'''

_USER_PART = '''

from vproto.sim.kernel import user_functions

{fns} = user_functions("{key}")


@numba.njit(nogil=True)
def user_torques(t, s, n_nodes, angle, speed, torque):
    """The user's callbacks on the node angles and speeds; their torques added at the nodes."""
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
{user_calls}
    for n in range(n_nodes):
        for j in range(nodes[n], nodes[n + 1]):
            s.qfrc[nodes[j]] += torque[n]


@numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True, cache={cacheable})
def user_callback(m_, d_):
    c = carray(voidptr(context_address()), (1,), dtype=CTX_DTYPE)[0]
    s = body(c)
    w = carray(voidptr(c.work), (3 * c.stride,), dtype=np.float64)
    n, nw = c.n_nodes, c.stride
    user_torques(s.t, s, n, w[:n], w[nw:nw + n], w[2 * nw:2 * nw + n])
'''


def kernel_source(kinds: tuple[str, ...], user: tuple[str, int, bool] | None = None) -> str:
    """The kernel module's source for the kinds named ``kinds`` (and the user callbacks ``user``:
    their registry key, count and whether they may be cached)."""
    from vproto.sim import kernel_cache

    index = {k.NAME: (i, k) for i, k in enumerate(KINDS)}
    lines = kernel_cache.kind_lines([index[name] for name in kinds])
    text = _HEADER.format(names=", ".join(kinds) or "(none)", users="" if user is None else " and user callbacks",
                          symbol=SYMBOL, **{**lines, "calls": lines["calls"] or "    pass"})
    if user is not None:
        key, count, cacheable = user
        names = [f"fn{k}" for k in range(count)]
        text += _USER_PART.format(fns=", ".join(names) + ("," if count == 1 else ""), key=key,
                                  user_calls="\n".join(f"    {f}(t, angle, speed, torque)" for f in names),
                                  cacheable=cacheable)
    return text


def kernel_module(kinds: tuple[str, ...], user: tuple[str, int, bool] | None = None):
    """The compiled kernel module for these kinds (compiled once per machine, then loaded from the cache)."""
    from vproto.sim import native

    _context()
    source = kernel_source(kinds, user)
    if user is not None and not user[2]:  # callbacks numba cannot cache: compiled in this process only
        return _uncached_module(source)
    return native.generated_module("crank_train_kernel", source, machine_code=tuple(MUJOCO_CALLBACKS))


@cache
def callbacks(kinds: tuple[str, ...]) -> dict:
    """The kernel's MuJoCo callbacks for these kinds as ctypes function pointers (``callback``,
    ``act_dyn``): from the kernel cache's machine code when it is there (no numba import), else from
    the module numba compiles or loads (:func:`kernel_module`)."""
    from vproto.sim import kernel_cache

    _context()
    return kernel_cache.mujoco_callbacks("crank_train_kernel", kernel_source(kinds), lambda: kernel_module(kinds))


@cache
def _uncached_module(source: str):
    import types as pytypes

    module = pytypes.ModuleType("vproto_kernels.crank_train_kernel_uncached")
    exec(compile(source.replace("cache=True", "cache=False"), "<vproto kernel>", "exec"), module.__dict__)
    return module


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


def fill_context(c: np.ndarray, plan: KernelPlan, qpos, qvel, qfrc, act, time_address: int = 0) -> None:
    """Write the context record ``c`` (:func:`new_context`) for these arrays (the caller keeps them alive
    while it is used)."""
    clear_context(c)
    c["qpos"], c["nq"] = qpos.ctypes.data, qpos.size
    c["qvel"], c["nv"] = qvel.ctypes.data, qvel.size
    c["qfrc"] = qfrc.ctypes.data
    c["act"], c["nact"] = act.ctypes.data, act.size
    c["dact"], c["ndact"] = plan.dact.ctypes.data, plan.dact.size
    c["nodes"], c["nnodes"] = plan.nodes.ctypes.data, plan.nodes.size
    c["driver_dof"] = plan.driver
    c["time"] = time_address
    c["n_nodes"] = plan.nodes[0] - 1  # the CSR's first entry is the position of the first dof: n_nodes + 1
    c["out"] = plan.out.ctypes.data
    kinds = c["kinds"][0]
    for k, kind in enumerate(KINDS):
        recs, data = plan.records[kind.NAME], plan.data[kind.NAME]
        kinds[k] = recs.ctypes.data, recs.size, data.ctypes.data, data.size


_USER: dict[str, tuple] = {}
MAX_USER_NODES = 4096


def user_functions(key: str) -> tuple:
    """The numba callbacks registered under ``key`` (read by a generated kernel when it is imported)."""
    return _USER[key]


def user_kernel(plan: KernelPlan, fns, n_nodes: int):
    """The ``cfunc`` running the built-in kernel of ``plan``, then each numba function ``fn(t, angle,
    speed, torque)`` of ``fns`` in turn (arrays by node index; each adds torques [N m] into ``torque``).

    Compiled once per machine when numba can cache the callbacks (functions of a module, their
    globals numbers, strings, arrays, modules or other such functions: :func:`callable_key`),
    else once per process."""
    if n_nodes > MAX_USER_NODES:
        raise SimulationError(f"numba callbacks serve trains of up to {MAX_USER_NODES} nodes, this one has {n_nodes}")
    fns = tuple(fns)
    keys = [callable_key(f) for f in fns]
    cacheable = all(k is not None for k in keys)
    key = hashlib.sha256("|".join(keys).encode()).hexdigest()[:20] if cacheable else f"process-{id(fns[0])}-" \
        + "-".join(str(id(f)) for f in fns)
    known = _USER.get(key)
    if known is not None and not all(a is b for a, b in zip(known, fns)):
        key += f"-{id(fns)}"  # another function of the same key in this process: its own kernel
    _USER.setdefault(key, fns)
    return kernel_module(plan.kinds, (key, len(fns), cacheable)).user_callback


def callable_key(fn) -> str | None:
    """A text naming a numba function by what its compiled code depends on (qualified name, byte code,
    constants and file, the values of its globals and closure cells), or None where that cannot
    be told (a global or cell of another type, a function of no imported module: the function is then
    compiled without the disk cache)."""
    import marshal
    import types as pytypes

    import sys

    py = getattr(fn, "py_func", None)
    if py is None or py.__module__ not in sys.modules:
        # numba names the environment of a function whose module cannot be imported "<dynamic>", and
        # the cached kernel could not be loaded in another process
        return None
    h = hashlib.sha256(py.__qualname__.encode())  # the code object names its file
    h.update(marshal.dumps(py.__code__))
    names = set(_code_names(py.__code__))
    values = [(n, py.__globals__[n]) for n in sorted(names) if n in py.__globals__]
    values += [(f"cell{k}", c.cell_contents) for k, c in enumerate(py.__closure__ or ())]
    for name, v in values:
        h.update(name.encode())
        if isinstance(v, (bool, int, float, complex, str, bytes, type(None))):
            h.update(repr(v).encode())
        elif isinstance(v, np.ndarray):
            h.update(f"{v.dtype}{v.shape}".encode() + np.ascontiguousarray(v).tobytes())
        elif isinstance(v, pytypes.ModuleType):
            h.update(v.__name__.encode())
        elif hasattr(v, "py_func") and v is not fn:
            sub = callable_key(v)
            if sub is None:
                return None
            h.update(sub.encode())
        else:
            return None
    return h.hexdigest()


def _code_names(code):
    yield from code.co_names
    for c in code.co_consts:
        if hasattr(c, "co_names"):
            yield from _code_names(c)


def compile_kernel(plan: KernelPlan, say: bool = False) -> None:
    """Compile the kernel of ``plan`` now, or load it from the kernel cache, rather than in the first step;
    with ``say``, tell on stderr when it compiles (once per machine: otherwise the first seconds of a run
    show nothing)."""
    if not say or is_compiled(plan):
        callbacks(plan.kinds)
        return
    import sys
    import time

    t0 = time.perf_counter()
    print("vproto: compiling the time-domain kernel (once)...", file=sys.stderr, flush=True)
    callbacks(plan.kinds)
    print(f"vproto: kernel compiled in {time.perf_counter() - t0:.1f} s and cached", file=sys.stderr, flush=True)


def is_compiled(plan: KernelPlan) -> bool:
    """Whether the kernel of ``plan`` is loaded in this process or in the kernel cache (then free or a
    fraction of a second)."""
    from vproto.sim import kernel_cache

    return kernel_cache.is_compiled("crank_train_kernel", kernel_source(plan.kinds))


def install(model, data, plan: KernelPlan, *, python_hook=None, numba_callback=None) -> None:
    """Point the kernel at ``data`` and ``plan`` and register it as MuJoCo's control callback
    (through :func:`vproto.sim.mjcb.register`: one run per process at a time).

    ``python_hook(data)``, if given, runs after the kernel at every evaluation of the dynamics (a
    Python control callback: the kernel is then called through ctypes).  ``numba_callback`` is a
    ``cfunc`` from :func:`user_kernel` (of the same plan), registered instead of the plain kernel.
    """
    compiled = callbacks(plan.kinds)
    kernel = numba_callback.ctypes if numba_callback is not None else compiled["callback"]
    if python_hook is None:
        control = kernel
    else:
        def control(m, d):
            kernel(None, None)
            python_hook(d)

    act = data.act if model.na else np.zeros(1)
    time_address = data._address + time_offset(data)
    mjcb.register(control, compiled["act_dyn"] if model.na else None, keep=(data, act, plan))
    ctx = _context()
    fill_context(ctx, plan, data.qpos, data.qvel, data.qfrc_applied, act, time_address)
    work = _work()
    ctx["work"], ctx["stride"] = work.ctypes.data, MAX_USER_NODES


def uninstall() -> None:
    mjcb.unregister()
    clear_context(_context())


def kernel_torques(plan: KernelPlan, qpos: np.ndarray, qvel: np.ndarray,
                   act: np.ndarray | None = None) -> np.ndarray:
    """The generalised forces the kernel writes for one state (for tests and probes): the same compiled
    ``body`` as the MuJoCo callback's."""
    return kernel_state(plan, qpos, qvel, act)[0]


class KernelProbe:
    """The kernel evaluated at many states through one context (a run's recorded probes): ``probe(qpos, qvel,
    act, t)`` returns ``(qfrc, dact, out)`` in arrays of its own, overwritten at the next call (the run's
    ``plan.dact`` and ``plan.out`` are left alone; the records are the plan's, so :meth:`KernelPlan.set`
    applies); ``t`` [s] is the time the force laws see (a starter's).  Filling a context costs more than
    the kernel: this fills it once."""

    def __init__(self, plan: KernelPlan, nq: int, nv: int, na: int) -> None:
        self.plan = dataclasses.replace(plan, dact=np.zeros_like(plan.dact), out=np.zeros_like(plan.out))
        self.qpos, self.qvel, self.qfrc, self.act = np.zeros(nq), np.zeros(nv), np.zeros(nv), np.zeros(max(na, 1))
        self.time = np.zeros(1)
        self.context = new_context()
        fill_context(self.context, self.plan, self.qpos, self.qvel, self.qfrc, self.act, self.time.ctypes.data)
        self._body = kernel_module(plan.kinds).body

    def __call__(self, qpos, qvel, act=None, t: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self.qpos[:], self.qvel[:] = qpos, qvel
        if act is not None:
            self.act[:len(act)] = act
        self.time[0] = t
        self._body(self.context[0])
        return self.qfrc, self.plan.dact, self.plan.out


def kernel_state(plan: KernelPlan, qpos: np.ndarray, qvel: np.ndarray,
                 act: np.ndarray | None = None, t: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the kernel writes for one state at time ``t``: ``(qfrc, dact, out)``, the generalised forces, the
    activation derivatives (the first ``act.size``) and the probe record, in arrays of their own (a run's
    ``plan.dact`` and ``plan.out`` are left as they are; the records are the plan's)."""
    na = 0 if act is None else np.size(act)
    qfrc, dact, out = KernelProbe(plan, np.size(qpos), np.size(qvel), na)(qpos, qvel, act, t)
    return qfrc, dact[:max(na, 1)], out
