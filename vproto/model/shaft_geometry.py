"""Shafts given by geometry: stiffness from length, diameters and shear modulus; their own distributed mass
as finite elements.

Stiffness of a uniform (hollow) circular shaft, Saint-Venant torsion (Timoshenko & Goodier, *Theory of
Elasticity*, 3rd ed., §101; Young & Budynas, *Roark's Formulas for Stress and Strain*, 7th ed., Table 10.1,
case 1)::

    k = G I_p / L,   I_p = π (D⁴ − d⁴) / 32

with D the outer and d the inner diameter.  Stepped sections act in series: ``1/k = Σ L_i / (G I_p,i)``.

Own mass: the shaft is cut into N two-node torsion elements (per section ``n_i`` of them; a section's
elements are equal).  An element of length ``L_e`` has the stiffness matrix ``(G I_p / L_e) [[1, −1], [−1,
1]]`` and the consistent mass matrix (linear shape functions; e.g. Friswell, Penny, Garvey & Lees,
*Dynamics of Rotating Machines*, CUP 2010, §3.4 and eq. 3.52; Petyt, *Introduction to Finite Element
Vibration Analysis*, 2nd ed., §2.3)::

    M_e = (ρ I_p L_e / 6) [[2, 1], [1, 2]]

or, lumped, ``(ρ I_p L_e / 2) [[1, 0], [0, 1]]``: half the element's polar mass moment ``ρ I_p L_e`` on
each end.  The consistent mass gives frequencies converging from above, the lumped mass from below, both
with an error ~ 1/N².

At the description level a shaft with ``elements`` (or ``element_length``) is *expanded*
(:func:`expand`): its N − 1 inner stations become inertia nodes ``<shaft>.1`` … ``<shaft>.N-1`` with the
lumped inertia (half of each neighbouring element), its ends' inertias gain half an element each, and
the shaft becomes N element shafts ``<shaft>.e1`` … ``<shaft>.eN`` (one element: the shaft keeps its
name).  Every engine sees ordinary nodes and shafts; the :class:`DistributedShaft` record in
``Machine.distributed_shafts`` keeps the origin and the mass model, and the lumped twin
(:mod:`vproto.lumped.twin`) replaces the lumped element masses by the consistent ones when
``mass_model = "consistent"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from vproto.errors import ModelError
from vproto.model.fields import check, spec

# "Inertia" and "Shaft" in the annotations are vproto.model.machine's records, named, not imported: machine
# imports this module and hands :func:`expand` its record types
__all__ = ["Material", "MATERIALS", "ShaftSection", "DistributedShaft", "polar_moment", "MAX_ELEMENTS",
           "MASS_MODELS", "expand", "discretise"]

MAX_ELEMENTS = 500  # finite elements of one shaft (a model of 500 stations per shaft is not a typo's result)
MASS_MODELS = ("consistent", "lumped")


@dataclass(frozen=True)
class Material:
    """Documented elastic and mass data of a ``material`` name."""

    shear_modulus: float  # G [Pa]
    density: float  # rho [kg/m^3]
    source: str


# Representative values, within the ranges of Gere, *Mechanics of Materials* (App. H, Tables H-1 and H-2:
# steel G 75–80 GPa and 7850 kg/m³, aluminium alloys 26–30 GPa and 2600–2800 kg/m³, cast iron 32–69 GPa
# and 7000–7400 kg/m³, bronze 36–44 GPa and 8200–8800 kg/m³, titanium alloys 39–44 GPa); the shear moduli
# as Budynas & Nisbett, *Shigley's Mechanical Engineering Design*, Table A-5, tabulates them (carbon steel
# 79.3, stainless 18-8 73.1, grey cast iron 41.4, aluminium alloys 26.9, titanium alloys 42.4 GPa).  A real
# forging's certificate overrides them: give shear_modulus and density.
MATERIALS: dict[str, Material] = {
    "steel": Material(79.3e9, 7850.0, "carbon and low-alloy steel (shaft forgings): Shigley A-5, Gere H-2"),
    "stainless_steel": Material(73.1e9, 7750.0, "stainless steel 18-8: Shigley A-5"),
    "cast_iron": Material(41.4e9, 7200.0, "grey cast iron: Shigley A-5, Gere H-2"),
    "aluminium": Material(26.9e9, 2710.0, "aluminium alloys: Shigley A-5, Gere H-2"),
    "titanium": Material(42.4e9, 4430.0, "titanium alloys: Shigley A-5"),
    "bronze": Material(41.4e9, 8200.0, "bronze: Gere H-1, H-2 (36-44 GPa, 8200-8800 kg/m^3)"),
}


def polar_moment(diameter: float, inner_diameter: float = 0.0) -> float:
    """Polar second moment of area ``π (D⁴ − d⁴) / 32`` [m⁴]."""
    return math.pi * (diameter ** 4 - inner_diameter ** 4) / 32.0


def section_modulus(diameter: float, inner_diameter: float = 0.0) -> float:
    """Polar section modulus ``W_p = π (D⁴ − d⁴) / (16 D)`` [m³]: the shear stress at the surface is
    ``τ = T / W_p``."""
    return math.pi * (diameter ** 4 - inner_diameter ** 4) / (16.0 * diameter)


@dataclass(frozen=True, kw_only=True)
class ShaftSection:
    """One step of a stepped shaft (``sections = [{length = ..., diameter = ...}, ...]``, in order a → b)."""

    length: float = spec("length", positive=True, doc="length of the step")
    diameter: float = spec("length", positive=True, doc="outer diameter D")
    inner_diameter: float = spec("length", 0.0, lo=0.0, doc="bore d of a hollow step (< diameter)")

    def __post_init__(self) -> None:
        el = "[[shaft]] sections"
        check(self, el)
        if not self.inner_diameter < self.diameter:
            raise ModelError(file=None, element=el, field="inner_diameter",
                             allowed=f"a bore below the outer diameter {self.diameter:.6g} m",
                             given=self.inner_diameter)

    @property
    def polar_moment(self) -> float:
        return polar_moment(self.diameter, self.inner_diameter)

    @property
    def section_modulus(self) -> float:
        return section_modulus(self.diameter, self.inner_diameter)


@dataclass(frozen=True, kw_only=True)
class DistributedShaft:
    """Record of a shaft carrying its own mass, expanded into element shafts and station nodes.

    ``shaft``: the shaft as given (geometry, material, ``elements``); ``nodes``: the N + 1 stations from
    ``between[0]`` to ``between[1]`` (the inner ones ``<shaft>.1`` … ``<shaft>.N-1`` are inertias of the
    machine); ``elements``: the N element shaft names (in ``Machine.shafts``); ``element_inertias``: each
    element's polar mass moment ``ρ I_p L_e`` [kg m²]; ``mass_model``: "consistent" (lumped twin:
    ``(ρ I_p L_e / 6) [[2, 1], [1, 2]]`` per element) or "lumped" (half to each end, as every engine's
    node inertias hold it).
    """

    shaft: "Shaft"
    nodes: tuple[str, ...]
    elements: tuple[str, ...]
    element_inertias: tuple[float, ...]
    mass_model: str = "consistent"

    @property
    def name(self) -> str:
        return self.shaft.name

    @property
    def inner_nodes(self) -> tuple[str, ...]:
        return self.nodes[1:-1]

    @property
    def mass_inertia(self) -> float:
        """The shaft's whole polar mass moment of inertia ``Σ ρ I_p L_e`` [kg m²]."""
        return math.fsum(self.element_inertias)


def _counts(lengths: Sequence[float], n: int | None, h: float | None) -> list[int]:
    """Elements per section: ``ceil(L_i / h)``, or ``n`` shared in proportion to length (at least one each,
    largest remainders)."""
    if h is not None:
        return [max(1, math.ceil(L / h * (1 - 1e-12))) for L in lengths]
    total = math.fsum(lengths)
    share = [n * L / total for L in lengths]
    c = [max(1, int(math.floor(s))) for s in share]
    while sum(c) < n:
        i = max(range(len(c)), key=lambda j: share[j] - c[j])
        c[i] += 1
    while sum(c) > n:
        i = max((j for j in range(len(c)) if c[j] > 1), key=lambda j: c[j] - share[j])
        c[i] -= 1
    return c


def discretise(shaft: "Shaft") -> list[tuple[float, float, float]]:
    """The elements of a shaft with ``elements`` or ``element_length``: (length, polar moment, section
    modulus) of each, a → b."""
    secs = shaft.segments
    counts = _counts([s.length for s in secs], shaft.elements, shaft.element_length)
    return [(s.length / c, s.polar_moment, s.section_modulus) for s, c in zip(secs, counts) for _ in range(c)]


def expand(inertias: Sequence["Inertia"], shafts: Sequence["Shaft"], *, inertia_type: type, shaft_type: type,
           source: str | None = None) -> tuple[tuple["Inertia", ...], tuple["Shaft", ...], tuple[DistributedShaft, ...]]:
    """Inertias, shafts and records with every mass-carrying shaft cut into its elements.

    Inner stations are inserted right after the shaft's first node (so a train written in order stays in
    order); the end nodes (which must be ``[[inertia]]`` nodes) gain half an element's inertia each."""
    from dataclasses import replace

    Inertia, Shaft = inertia_type, shaft_type  # the machine's record types (shafts of that exact type carry mass)
    out_inertias = list(inertias)
    position = {i.name: k for k, i in enumerate(out_inertias)}
    used = set(position)
    out_shafts: list[Shaft] = []
    records: list[DistributedShaft] = []
    for s in shafts:
        if not s.carries_mass:
            out_shafts.append(s)
            continue
        el = f"[[shaft]] '{s.name}'"
        for end in s.between:
            if end not in position:
                raise ModelError(file=source, element=el, field="between",
                                 allowed=f"[[inertia]] nodes (a shaft with its own mass adds half an element's "
                                         f"inertia to each end): one of {sorted(position)}", given=list(s.between))
        parts = discretise(s)
        rho, G = s.mass_density, s.modulus
        n = len(parts)
        inner = [f"{s.name}.{i}" for i in range(1, n)]
        for name in inner:
            if name in used:
                raise ModelError(file=source, element=el, field="elements",
                                 allowed=f"station names not already used: the inner stations are named "
                                         f"'{s.name}.1' … '{s.name}.{n - 1}'", given=name)
            used.add(name)
        nodes = (s.between[0], *inner, s.between[1])
        m = [rho * Ip * Le for Le, Ip, _ in parts]
        k = [G * Ip / Le for Le, Ip, _ in parts]
        names = (s.name,) if n == 1 else tuple(f"{s.name}.e{i}" for i in range(1, n + 1))
        for i in range(n):  # damping in proportion to stiffness: the series of the elements is the shaft's
            out_shafts.append(Shaft(name=names[i], between=(nodes[i], nodes[i + 1]), stiffness=k[i],
                                    damping=s.damping * k[i] / s.stiffness, allowable_torque=s.allowable_torque,
                                    section_modulus=parts[i][2], stress_concentration=s.stress_concentration))
        for end, add in ((s.between[0], m[0] / 2.0), (s.between[1], m[-1] / 2.0)):
            j = position[end]
            out_inertias[j] = replace(out_inertias[j], inertia=out_inertias[j].inertia + add)
        new = [Inertia(name=inner[i], inertia=(m[i] + m[i + 1]) / 2.0) for i in range(n - 1)]
        at = position[s.between[0]] + 1
        out_inertias[at:at] = new
        position = {i.name: k for k, i in enumerate(out_inertias)}
        records.append(DistributedShaft(shaft=s, nodes=nodes, elements=names, element_inertias=tuple(m),
                                        mass_model=s.mass_model))
    return tuple(out_inertias), tuple(out_shafts), tuple(records)
