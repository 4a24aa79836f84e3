"""The registry of element kinds: one module per kind (:mod:`vproto.model.element` says what each declares).

Every module of this package defines ``KIND``, its :class:`~vproto.model.element.Element` subclass; the
registry finds the modules by listing the package, so a new kind is its module and nothing else.  The
loader (:mod:`vproto.model.files`) maps each kind's ``[[table]]`` to it; a machine holds the elements in
``Machine.elements`` (by kind in registry order, each kind in file order).
"""

from __future__ import annotations

import importlib
import pkgutil
from functools import cache

__all__ = ["kinds"]


@cache
def kinds() -> dict[str, type]:
    """``{table: kind}`` of every module of this package, in module-name order."""
    out: dict[str, type] = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        cls = importlib.import_module(f"{__name__}.{info.name}").KIND
        if cls.table in out:  # pragma: no cover - a packaging mistake, not a user's
            raise RuntimeError(f"kinds {out[cls.table].__name__} and {cls.__name__} both read [[{cls.table}]]")
        out[cls.table] = cls
    return out
