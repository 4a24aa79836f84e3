"""Plausibility: values that pass their fields' ranges but lie far outside what the element kind meets in
practice, said as warnings with the likely unit slip (``--strict``: errors).

The ranges (:data:`RULES`) are wide on purpose: an instrument's pointer and a ship's propeller both pass.
Below them sits a number that is almost always a bare value in the wrong unit (``stiffness = 0.8`` on a
coupling meant as 0.8 MN m/rad is 0.8 N m/rad: the first mode at 0.01 Hz, damped 2,280 %).  A mode damped
above :data:`OVERDAMPED` (ten times critical) is named too: a damping or a stiffness a thousand times off.
(Overdamped modes between 100 % and that occur in real trains: the CVT's roller on its traction contacts,
224 % in ``examples/cvt_powertrain.toml``.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable

__all__ = ["Implausible", "RULES", "OVERDAMPED", "check_machine", "check_modes", "check_response"]

OVERDAMPED = 10.0  # a modal damping ratio above this (1000 % of critical) is a unit slip


@dataclass(frozen=True)
class Implausible:
    """One value far outside practice: where it is, what it is, and the likely slip."""

    file: str | None
    element: str
    field: str
    value: float
    unit: str
    practice: str
    hint: str

    @property
    def shown(self) -> str:
        """The value with its unit: ``"0.8 N*m/rad"``, ``"70,711 %"``."""
        return f"{self.value:,.0f} %" if self.unit == "%" else f"{self.value:.4g} {self.unit}"

    def __str__(self) -> str:
        where = f"{self.file}: " if self.file else ""
        return (f"{where}{self.element}: field '{self.field}': {self.shown} is far outside what "
                f"{self.practice}: {self.hint}")


@dataclass(frozen=True)
class Rule:
    elements: str  # the Machine attribute holding the elements
    label: str  # "[[shaft]]"
    field: str
    unit: str
    below: float  # a non-zero magnitude below this is implausible
    practice: str
    hint: str


RULES: tuple[Rule, ...] = (
    Rule("couplings", "[[coupling]]", "stiffness", "N*m/rad", 1.0,
         "a coupling meets in practice (catalogues: 1e2 to 1e8 N*m/rad)",
         'a bare number is N*m/rad; write the unit, e.g. "0.8 MN*m/rad"'),
    Rule("shafts", "[[shaft]]", "stiffness", "N*m/rad", 1.0,
         "a shaft meets in practice (1e2 N*m/rad for a small spindle to 1e10 for a marine crank web)",
         'a bare number is N*m/rad; write the unit, e.g. "2.5 MN*m/rad"'),
    Rule("inertias", "[[inertia]]", "inertia", "kg*m^2", 1e-9,
         "a node of a drive train meets in practice (1e-6 kg*m^2 for a small gear to 1e6 for a propeller)",
         'a bare number is kg*m^2; "1200 kg*mm^2" is 0.0012 kg*m^2'),
)


def _name(el: Any) -> str:
    return getattr(el, "name", None) or getattr(el, "at", "?")


def check_machine(machine: Any) -> list[Implausible]:
    """The implausible values of ``machine`` by :data:`RULES`."""
    out: list[Implausible] = []
    file = getattr(machine, "source", None)
    seen: set[tuple[str, str]] = set()  # a coupling is also the shaft of its name: said once, as the coupling
    for r in RULES:
        for el in getattr(machine, r.elements, ()):
            v = getattr(el, r.field, None)
            if (r.field, _name(el)) in seen:
                continue
            seen.add((r.field, _name(el)))
            if isinstance(v, (int, float)) and v != 0 and abs(v) < r.below:
                out.append(Implausible(file, f"{r.label} '{_name(el)}'", r.field, float(v), r.unit,
                                       r.practice, r.hint))
    return out


def check_modes(modes: Iterable[Any], machine: Any) -> list[Implausible]:
    """Modes damped above :data:`OVERDAMPED` times critical."""
    out = []
    for k, m in enumerate(modes, start=1):
        if m.damping_ratio > OVERDAMPED:
            out.append(Implausible(getattr(machine, "source", None), f"mode {k}", "damping_ratio",
                                   100.0 * m.damping_ratio, "%",
                                   f"a torsional mode meets in practice (0.5 to 20 % of critical; {100 * OVERDAMPED:g} % is a slip)",
                                   "check the dampers' and couplings' damping and the stiffnesses for a unit slip "
                                   "(a bare number is N*m*s/rad or N*m/rad)"))
    return out


def check_response(machine: Any, response: Any, drive: Any, orders: Any) -> list[Implausible]:
    """Where a linear response (a sweep's) leaves an element's linear range
    (:meth:`vproto.model.element.Element.check_response`; ``response(coordinate)`` per speed and order)."""
    return [f for e in getattr(machine, "elements", ()) for f in e.check_response(response, drive, orders)]
