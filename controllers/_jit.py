"""``njit``: compile a controller core with numba (the time-domain kernel calls it), or leave it as
plain Python when numba is missing, so the core stays importable and testable."""

from __future__ import annotations

__all__ = ["njit"]


def njit(fn):
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency
        return fn
    return numba.njit(cache=False, nogil=True)(fn)
