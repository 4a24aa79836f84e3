"""MuJoCo's control callbacks, one owner at a time: the install path every compiled kernel uses.

``mjcb_control`` and ``mjcb_act_dyn`` are process-global, so one run at a time may hold them:
:func:`register` takes the process's lock (refusing a second run with a
:class:`~vproto.errors.SimulationError`), sets the callbacks and keeps alive what they point at;
:func:`unregister` clears them and releases the lock.  The kernels' numba side (intrinsics, the
kernel cache) is :mod:`vproto.sim.native`.
"""

from __future__ import annotations

import threading

from vproto.errors import SimulationError

__all__ = ["register", "unregister"]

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
