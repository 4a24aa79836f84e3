"""The air engine's compiled control callback (numba ``cfunc`` for ``mjcb_control`` and ``mjcb_act_dyn``).

At every evaluation of the dynamics (four per RK4 step) the kernel reads the joint coordinates and
the gas activations and writes ``qfrc_applied``.  Its force laws are the air engine's element kinds,
one module each in :mod:`vproto.sim.elements` with its typed parameter record (a numpy structured
dtype read by field name in numba), run in the order of :data:`KINDS`:

* :mod:`~vproto.sim.elements.air_engine_valve_train`: the valve-train contacts (cam on follower,
  pushrod on rocker, rocker on valve, valve on its seat) and the valves' flow areas;
* :mod:`~vproto.sim.elements.air_engine_cylinder`: the cylinder gas (volume from the *simulated*
  piston travel, the valves' areas from the *simulated* lifts), its force on the piston and the
  six activation derivatives that ``act_dyn`` returns;
* :mod:`~vproto.sim.elements.air_engine_crank`: the load and friction torques on the crank;
* :mod:`~vproto.sim.elements.air_engine_starter`: the starting torque (switched off in place).

Each kind ``apply(recs, data, s)`` sees an :data:`AirEngineState` ``s`` (``qpos``, ``qvel``,
``qfrc``, ``act``, ``dact`` and ``out``, one record of :data:`PROBE_DTYPE` receiving the probes of
the evaluation, field names :data:`PROBES`).  The kernel is compiled once per machine and kept in the
kernel cache (:mod:`vproto.sim.native`); it finds the arrays of the run through a context record
(:data:`CTX_DTYPE`) filled by :func:`install` (one per process, named in the code by a symbol):

=====================  ==============================================================
``qpos``, ``nq``       ``qpos`` address, size
``qvel``, ``nv``       ``qvel`` address, size
``qfrc``               ``qfrc_applied`` address
``act``, ``nact``      activations: address, size
``dact``, ``ndact``    their derivatives (:attr:`KernelData.dact`): address, size
``out``                the probe record (:attr:`KernelData.out`): address
``kinds[k]``           kind ``k`` of :data:`KINDS`: records address, count, data address, size
=====================  ==============================================================
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass
from functools import cache

import numpy as np

from vproto.results.air_engine import PROBES  # the layout of the probes: the results' contract
from vproto.sim.kernel_cache import clear_context, context_dtype
from vproto.sim.elements import (
    air_engine_crank, air_engine_cylinder, air_engine_starter, air_engine_valve_train,
)

__all__ = ["PROBES", "PROBE_DTYPE", "KINDS", "KernelData", "AirEngineState", "install", "uninstall", "probe",
           "compile_kernel"]

KINDS = (air_engine_valve_train, air_engine_cylinder, air_engine_crank, air_engine_starter)
PROBE_DTYPE = np.dtype([(n, np.float64) for n in PROBES])
NOUT = len(PROBES)
NSTATE = 6  # gas activations
#: the context record: the run's arrays (addresses and sizes; ``out`` the probe record), then ``kinds[k]``
CTX_FIELDS = ("qpos", "nq", "qvel", "nv", "qfrc", "act", "nact", "dact", "ndact", "out")
CTX_DTYPE = context_dtype(CTX_FIELDS, len(KINDS))

AirEngineState = namedtuple("AirEngineState", "qpos qvel qfrc act dact out")
AirEngineState.__doc__ = """What an air-engine force law sees at one evaluation of the dynamics:
``qpos``, ``qvel``, ``qfrc`` (``qfrc_applied``, zeroed before the first kind), the activations
``act`` and their derivatives ``dact``, ``out`` (one record of :data:`PROBE_DTYPE`)."""


@dataclass(frozen=True, eq=False)
class KernelData:
    """Everything the kernel needs for one run (:meth:`from_build`).

    ``records[kind]``: the kind's parameter records (structured array of the kind's ``DTYPE``);
    ``data[kind]``: its bulk float data (none of the air engine's kinds has any); ``dact``: the
    activation derivatives the kernel leaves for ``mjcb_act_dyn``; ``out``: the probe record of the
    last evaluation.  The kernel reads the records in place: :meth:`set` changes a field during a run.
    """

    records: dict
    data: dict
    dact: np.ndarray
    out: np.ndarray
    context: np.ndarray  # a context record with the kinds' records (their addresses), for probe()

    @classmethod
    def from_build(cls, b) -> "KernelData":
        """The records of an :class:`~vproto.mujoco.air_engine.AirEngineBuild`: each kind fills its own."""
        records, data = {}, {}
        for kind in KINDS:
            recs, x = kind.records(b)
            records[kind.NAME] = np.ascontiguousarray(recs, dtype=kind.DTYPE)
            data[kind.NAME] = np.ascontiguousarray(x, dtype=np.float64)
        kd = cls(records=records, data=data, dact=np.zeros(NSTATE), out=np.zeros(1, PROBE_DTYPE),
                 context=np.zeros(1, CTX_DTYPE))
        _fill_kinds(kd.context, kd)
        return kd

    def set(self, kind: str, **fields) -> None:
        """Set fields of every record of ``kind`` (takes effect at the next evaluation of the dynamics),
        e.g. ``set("starter", torque=0.0)``."""
        recs = self.records[kind]
        for name, value in fields.items():
            recs[name] = value

    def probes(self) -> np.ndarray:
        """The probes of the last evaluation as floats in the order of :data:`PROBES` (a view)."""
        return self.out.view(np.float64)


SYMBOL = "vproto_air_engine_context"

_SOURCE = '''"""The air engine's kernel for the element kinds {names}.

Generated by vproto.sim.air_engine_kernel (do not edit: the file is named by the hash of its text
and of the sources it compiles, and numba keeps its machine code beside it)."""

import numpy as np
import numba
from numba import carray, types

from vproto.controllers._jit import _register
from vproto.sim.air_engine_kernel import CTX_DTYPE, AirEngineState, NOUT, PROBE_DTYPE
from vproto.sim.native import global_address, voidptr
{imports}

_register()
context_address = global_address("{symbol}")
{adapters}


@numba.njit(cache=True, nogil=True)
def at_state(c, qpos, qvel, qfrc, act, dact, out):
    """Every kind's force law on these arrays, the records at ``c.kinds`` of context record ``c``;
    ``out`` the probes as NOUT floats (viewed as the probe record)."""
    for k in range(qfrc.size):
        qfrc[k] = 0.0
    rec = carray(voidptr(out.ctypes.data), (1,), dtype=PROBE_DTYPE)
    s = AirEngineState(qpos, qvel, qfrc, act, dact, rec)
{calls}


@numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True, cache=True)
def callback(m_, d_):
    c = carray(voidptr(context_address()), (1,), dtype=CTX_DTYPE)[0]
    at_state(c, carray(voidptr(c.qpos), (c.nq,), dtype=np.float64), carray(voidptr(c.qvel), (c.nv,), dtype=np.float64),
             carray(voidptr(c.qfrc), (c.nv,), dtype=np.float64), carray(voidptr(c.act), (c.nact,), dtype=np.float64),
             carray(voidptr(c.dact), (c.ndact,), dtype=np.float64), carray(voidptr(c.out), (NOUT,), dtype=np.float64))


@numba.cfunc(types.float64(types.voidptr, types.voidptr, types.int32), nopython=True, cache=True)
def act_dyn(m_, d_, i):
    c = carray(voidptr(context_address()), (1,), dtype=CTX_DTYPE)[0]
    return carray(voidptr(c.dact), (c.ndact,), dtype=np.float64)[i]
'''


@cache
def _source() -> str:
    from vproto.sim import kernel_cache

    return _SOURCE.format(names=", ".join(k.NAME for k in KINDS), symbol=SYMBOL,
                          **kernel_cache.kind_lines(enumerate(KINDS)))


@cache
def _context() -> np.ndarray:
    """This process's context block, bound to :data:`SYMBOL` (the kernel reads it through that name)."""
    from vproto.sim import kernel_cache

    ctx = np.zeros(1, CTX_DTYPE)
    kernel_cache.bind_symbol(SYMBOL, ctx.ctypes.data)
    return ctx


def _module():
    """The kernel module (numba): compiled once per machine, then loaded from the kernel cache."""
    from vproto.sim import kernel_cache, native

    _context()
    return native.generated_module("air_engine_kernel", _source(), machine_code=tuple(kernel_cache.MUJOCO_CALLBACKS))


@cache
def _callbacks() -> dict:
    """MuJoCo's callbacks of the kernel, from the cache's machine code where it can (no numba import)."""
    from vproto.sim import kernel_cache

    _context()
    return kernel_cache.mujoco_callbacks("air_engine_kernel", _source(), _module)


def _fill(c: np.ndarray, kd: KernelData, qpos, qvel, qfrc, act, dact, out) -> None:
    """Write the context record ``c`` for these arrays (the caller keeps them alive while it is used)."""
    clear_context(c)
    c["qpos"], c["nq"] = qpos.ctypes.data, qpos.size
    c["qvel"], c["nv"] = qvel.ctypes.data, qvel.size
    c["qfrc"] = qfrc.ctypes.data
    c["act"], c["nact"] = act.ctypes.data, act.size
    c["dact"], c["ndact"] = dact.ctypes.data, dact.size
    c["out"] = out.ctypes.data
    _fill_kinds(c, kd)


def _fill_kinds(c: np.ndarray, kd: KernelData) -> None:
    kinds = c["kinds"][0]
    for k, kind in enumerate(KINDS):
        recs, data = kd.records[kind.NAME], kd.data[kind.NAME]
        kinds[k] = recs.ctypes.data, recs.size, data.ctypes.data, data.size


def compile_kernel() -> None:
    """Compile now (a few seconds, once per machine; then loaded from the kernel cache) rather than in
    the first step."""
    _callbacks()


def install(model, data, kd: KernelData) -> None:
    """Register the kernel for ``model``/``data`` (through :func:`vproto.sim.mjcb.register`: one
    simulation per process at a time)."""
    from vproto.sim import mjcb

    compiled = _callbacks()
    mjcb.register(compiled["callback"], compiled["act_dyn"], keep=(data, kd))
    _fill(_context(), kd, data.qpos, data.qvel, data.qfrc_applied, data.act, kd.dact, kd.out)


def uninstall() -> None:
    from vproto.sim import mjcb

    mjcb.unregister()
    clear_context(_context())


def probe(kd: KernelData, qpos: np.ndarray, qvel: np.ndarray, act: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evaluate the kernel at one state: ``(qfrc, activation derivatives, probes)`` (no MuJoCo involved;
    the probes as floats in the order of :data:`PROBES`)."""
    at_state = _module().at_state
    qfrc = np.zeros(qvel.size)
    dact = np.zeros(NSTATE)
    out = np.zeros(NOUT)
    at_state(kd.context[0], np.ascontiguousarray(qpos, float), np.ascontiguousarray(qvel, float), qfrc,
             np.ascontiguousarray(act, float), dact, out)
    return qfrc, dact, out
