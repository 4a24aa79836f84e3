"""Exception hierarchy.

Every error vproto raises derives from :class:`VprotoError` and from the
builtin it refines, so callers can catch ``ValueError`` or ``RuntimeError``.
"""

from __future__ import annotations

from typing import Any

__all__ = ["VprotoError", "ModelError", "BuildError", "SimulationError"]


class VprotoError(Exception):
    """Base class of every vproto error."""


class ModelError(VprotoError, ValueError):
    """A model description (file or Python call) is invalid.

    The message names the file, the element, the field, what is allowed and
    what was given, e.g.::

        i4.toml: [[shaft]] 'K1': field 'stiffness': expected a positive torsional
        stiffness [N*m/rad], got '-3 N*m/rad'
    """

    def __init__(
        self,
        *,
        file: str | None,
        element: str,
        field: str | None,
        allowed: str,
        given: Any,
    ) -> None:
        self.file = file
        self.element = element
        self.field = field
        self.allowed = allowed
        self.given = given
        where = f"{file}: " if file else ""
        fld = f": field '{field}'" if field else ""
        given_txt = given if isinstance(given, str) and given.startswith("<") else repr(given)
        super().__init__(f"{where}{element}{fld}: expected {allowed}, got {given_txt}")


class BuildError(VprotoError, ValueError):
    """A valid description cannot be turned into a MuJoCo model."""


class SimulationError(VprotoError, RuntimeError):
    """A simulation diverged or cannot run as configured; the message says why and what to do."""
