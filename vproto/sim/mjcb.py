"""MuJoCo's control callbacks, one owner at a time: the install path every compiled kernel uses.

``mjcb_control`` and ``mjcb_act_dyn`` are process-global, so one run at a time may hold them:
:func:`register` takes the process's lock (refusing a second run with a
:class:`~vproto.errors.SimulationError`), sets the callbacks and keeps alive what they point at;
:func:`unregister` clears them and releases the lock.  :func:`numba_tools` is the numba setup the
kernels share (the controller cores registered, an intrinsic turning an address into a pointer);
:func:`kinds_forces` the generated function that runs every element kind of a kernel.
"""

from __future__ import annotations

import threading
from functools import cache

from vproto.errors import SimulationError

__all__ = ["register", "unregister", "numba_tools", "kinds_forces"]

_LOCK = threading.Lock()
_KEEP: list = []  # what the installed callbacks point at, kept alive while they run


def register(control, act_dyn=None, *, keep=()) -> None:
    """Install ``control`` (and ``act_dyn``, if given) as MuJoCo's callbacks: numba ``cfunc`` pointers
    (``cfunc.ctypes``) or Python callables ``f(model, data)``; ``keep``: objects they point into."""
    import mujoco

    if not _LOCK.acquire(blocking=False):
        raise SimulationError("another vproto simulation is running in this process; MuJoCo's control "
                              "callback is process-global: run simulations one after another or in processes")
    _KEEP[:] = [control, act_dyn, *keep]
    mujoco.set_mjcb_control(control)
    mujoco.set_mjcb_act_dyn(act_dyn)


def unregister() -> None:
    """Clear MuJoCo's callbacks and release the lock (harmless when nothing is installed)."""
    import mujoco

    mujoco.set_mjcb_control(None)
    mujoco.set_mjcb_act_dyn(None)
    _KEEP.clear()
    if _LOCK.locked():
        _LOCK.release()


@cache
def numba_tools():
    """``(numba, numba.types, voidptr)``: ``voidptr(address)`` is an address (int64) as a ``void*``, for
    ``numba.carray``.  Registers the controller cores (``LazyJit``) as numba dispatchers."""
    import numba
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    from vproto.controllers._jit import _register

    _register()

    @intrinsic
    def voidptr(typingctx, src):
        sig = types.voidptr(src)

        def codegen(cgctx, builder, sig, args):
            return builder.inttoptr(args[0], cgutils.voidptr_t)

        return sig, codegen

    return numba, types, voidptr


def kinds_forces(kinds, first_slot: int):
    """One numba function ``forces(c, s)`` calling each kind's ``apply`` on its records, in the order
    of ``kinds``: generated source, one line per kind.  Kind ``k`` finds its records and bulk data in
    the context block ``c`` at ``first_slot + 4k``: records address, count, data address, length.

    The adapters and ``forces`` are inlined into the kernel (numba ``inline="always"``): one function
    to type and lower instead of one per kind keeps the compile time near that of a single
    hand-written kernel."""
    import numpy as np

    numba, _, voidptr = numba_tools()
    from numba import carray

    env = {"carray": carray, "voidptr": voidptr, "f8": np.float64}
    src = ["def forces(c, s):"]
    for k, kind in enumerate(kinds):
        at = first_slot + 4 * k
        env[f"apply{k}"] = numba.njit(cache=False, nogil=True, inline="always")(kind.apply.py_func)
        env[f"dtype{k}"] = kind.DTYPE
        src.append(f"    apply{k}(carray(voidptr(c[{at}]), (c[{at + 1}],), dtype=dtype{k}), "
                   f"carray(voidptr(c[{at + 2}]), (c[{at + 3}],), dtype=f8), s)  # {kind.NAME}")
    exec("\n".join(src), env)
    return numba.njit(cache=False, nogil=True, inline="always")(env["forces"])
