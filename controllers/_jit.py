"""``njit``: a controller core that the time-domain kernels compile with numba, and that plain Python
calls as the plain function, so that importing a core (loading a model, building its pressure
tables) does not import numba.

``njit(fn)`` returns a :class:`LazyJit`.  Called from Python it runs ``fn`` itself.  Inside numba
code (a kernel's ``njit`` body naming it as a global) numba sees the compiled dispatcher: the first
:func:`dispatcher` call (the kernels make it before they compile) teaches numba's ``typeof`` that a
``LazyJit`` is its dispatcher, so cores may call cores.
"""

from __future__ import annotations

from functools import update_wrapper
from typing import Any, Callable

__all__ = ["njit", "LazyJit", "dispatcher"]


class LazyJit:
    """A numba-compilable core: plain Python when called, a numba dispatcher to numba code."""

    def __init__(self, fn: Callable) -> None:
        self.py_func = fn
        self._dispatcher: Any = None
        update_wrapper(self, fn)

    def __call__(self, *args: Any) -> Any:
        return self.py_func(*args)

    @property
    def dispatcher(self) -> Any:
        """The numba dispatcher of the core (imports numba on first use; cached on disk, see
        :mod:`vproto.sim.native`)."""
        if self._dispatcher is None:
            _register()
            import numba

            self._dispatcher = numba.njit(cache=True, nogil=True)(self.py_func)
        return self._dispatcher


def njit(fn: Callable) -> LazyJit:
    return LazyJit(fn)


def dispatcher(core: Any) -> Any:
    """The numba dispatcher of a core (``LazyJit``), or ``core`` itself if it is something else."""
    return core.dispatcher if isinstance(core, LazyJit) else core


_REGISTERED = False


def _register() -> None:
    """Make numba type a ``LazyJit`` global as its dispatcher (once per process)."""
    global _REGISTERED
    if _REGISTERED:
        return
    from numba.core.typing.typeof import typeof_impl

    @typeof_impl.register(LazyJit)
    def _typeof(val: LazyJit, c: Any) -> Any:
        return typeof_impl(val.dispatcher, c)

    _REGISTERED = True
