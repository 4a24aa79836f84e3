"""The machine description: frozen, typed, SI inside.

A :class:`Machine` is what a model file (:mod:`vproto.model.files`) or a Python
script produces and what every engine (lumped twin, MuJoCo build) consumes.
All angles are radians, all speeds rad/s, every other quantity SI.

Sign convention (one for everything): every node turns about the same
positive axis; a positive torque accelerates a node in the positive sense; a
shaft ``between = [a, b]`` carries the torque ``k (θa − θb) + c (θ̇a − θ̇b)``
(positive when ``a`` leads ``b``); a gear ``between = [a, b]`` imposes
``θb = ratio · θa``; an elastic mesh ``between = [a, b]`` loads its teeth with
``δ = r_a θa + r_b θb + y_a + y_b`` (``y``: bearing translations along the line
of action), so in contact ``speed of b = −(r_a / r_b) · speed of a``.
"""

from __future__ import annotations

import cmath
import math
from functools import lru_cache
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Optional

from vproto.errors import ModelError, UnknownNameError, UsageError
from vproto.model.fields import check, spec, specs
from vproto.model.shaft_geometry import MASS_MODELS, MATERIALS, MAX_ELEMENTS, DistributedShaft, ShaftSection, expand
from vproto.units import limit_text, within_limit
from vproto.model.rigid_motion import RATIO_TOLERANCE, links, propagate
from vproto.model.driveline import GROUND, Clutch, EngineMap, Planetary, Variator, Vehicle

if TYPE_CHECKING:  # pragma: no cover
    from vproto.model.air_engine_runs import AirEngineRuns
    from vproto.model.cvt_runs import CvtRuns
    from vproto.model.gear_set import GearSet
    from vproto.model.motor import MotorSpec
    from vproto.model.pressure import PressureTables
    from vproto.model.harmonics import TangentialHarmonics
    from vproto.model.scenario import Scenario
    from vproto.model.element import Element


def _need(element: str, field: str, ok: bool, allowed: str, given: object) -> None:
    """A relation between fields (each field's own range is its declaration's, see :mod:`vproto.model.fields`)."""
    if not ok:
        raise ModelError(file=None, element=element, field=field, allowed=allowed, given=given)


# Plausibility bounds and sizes (see the README's "Limits" section)
MIN_GEAR_RATIO = 1e-3  # |speed ratio| of one gear stage from 1/1000 to 1000
MAX_ORDER = 200.0  # highest order of an [[excitation]], --orders or [analysis] max_order
MAX_PHASE = 4 * math.pi  # |tdc_angle|, |phase| <= 720 deg
MAX_BORE = 2.0  # [m] bore and throw; rods up to 4x
RECIPROCATING_DENSITY = 7850.0 * math.pi / 4 * 8  # [kg/m^3 of bore^3]: steel cylinder, bore diameter, 8 bores long
MAX_HARMONICS_POINTS = 2 ** 18  # samples per cycle of the harmonic analysis
MAX_RPM = 1e6  # [rev/min]
MIN_RPM = 1e-3  # [rev/min] slowest speed of a sweep (the rigid-body response grows as 1/speed²)
MAX_SPEEDS = 20_000  # speeds of one sweep (about 25 s of sweep on two cores)
MIN_SHEAR_MODULUS = 1e8  # [Pa] 0.1 GPa: below any shaft material (polymers ~1 GPa); "80 bar" for "80 GPa"
MIN_DENSITY = 100.0  # [kg/m^3]: below any solid shaft; "7.85 kg/m^3" for "7.85 g/cm^3"
MIN_INERTIA = 1e-20  # [kg m^2]: below, stiffness / inertia overflows the eigensolver (a unit slip anyway)


def _inertia(doc: str):
    return spec("inertia", lo=MIN_INERTIA, hint="check the unit", doc=doc)


_BETWEEN = "[a, b]: the two nodes it joins"


__all__ = [
    "Inertia",
    "Shaft",
    "DamperShaft",
    "Coupling",
    "ViscousDamper",
    "CompressorLoad",
    "Gear",
    "Mesh",
    "Bearing",
    "Cylinder",
    "TunedDamper",
    "Governor",
    "Variator",
    "Clutch",
    "Planetary",
    "Vehicle",
    "EngineMap",
    "AnalysisSettings",
    "Machine",
]


@dataclass(frozen=True, kw_only=True)
class Inertia:
    """A lumped rotating inertia (a node of the train)."""

    name: str = spec("str", doc="node name")
    inertia: float = _inertia("polar moment of inertia")

    def __post_init__(self) -> None:
        check(self, f"[[inertia]] '{self.name}'")


@dataclass(frozen=True, kw_only=True)
class Shaft:
    """Torsional spring with relative viscous damping between two nodes.

    Give ``stiffness``, or the geometry (``length`` and ``diameter`` [+ ``inner_diameter``], or stepped
    ``sections``) and ``shear_modulus`` or ``material``: then ``stiffness = G π (D⁴ − d⁴) / (32 L)``,
    sections in series (:mod:`vproto.model.shaft_geometry`).  With ``elements`` (or ``element_length``)
    and ``density`` (or ``material``) the shaft carries its own mass as finite elements: a
    :class:`Machine` expands it into element shafts and station nodes (``Machine.distributed_shafts``).
    Without them it is massless.
    """

    name: str = spec("str", doc="shaft name")
    between: tuple[str, str] = spec("nodes", doc=_BETWEEN + "; torque k (θa − θb) + c (θ̇a − θ̇b)")
    stiffness: float = spec("stiffness", None, positive=True, what="torsional stiffness",
                            doc="or: the geometry (length and diameter, or sections) and shear_modulus or material")
    damping: float = spec("damping", 0.0, lo=0.0, what="relative damping", doc="relative viscous damping")
    allowable_torque: Optional[float] = spec("torque", None, positive=True,
                                             doc="peak torque allowed in normal transients")
    length: Optional[float] = spec("length", None, positive=True, doc="uniform shaft: length (with diameter)")
    diameter: Optional[float] = spec("length", None, positive=True, doc="uniform shaft: outer diameter D")
    inner_diameter: float = spec("length", 0.0, lo=0.0, doc="uniform shaft: bore d (< diameter)")
    sections: Optional[tuple[ShaftSection, ...]] = spec(
        "tables", None, record=ShaftSection, doc="stepped shaft: [{length, diameter, inner_diameter}, ...] "
        "from a to b, in series (instead of length and diameter)")
    shear_modulus: Optional[float] = spec("modulus", None, lo=MIN_SHEAR_MODULUS, hint="check the unit",
                                          doc="G of the geometry (default: the material's)")
    material: Optional[str] = spec("str", None, choices=tuple(MATERIALS),
                                   doc="G and density from the materials of docs/model-files/index.md (shafts from geometry)")
    density: Optional[float] = spec("density", None, lo=MIN_DENSITY, hint="check the unit",
                                    doc="with elements or element_length (default: the material's)")
    elements: Optional[int] = spec("int", None, lo=1, hi=MAX_ELEMENTS,
                                   doc="N finite elements carrying the shaft's own mass (stations <shaft>.1 ...)")
    element_length: Optional[float] = spec("length", None, positive=True,
                                           doc="or: target element length (ceil(L/h) elements per section)")
    mass_model: str = spec("str", "consistent", choices=MASS_MODELS,
                           doc="lumped twin: consistent element mass matrix or half to each end")
    section_modulus: Optional[float] = spec("volume", None, positive=True,
                                            doc="polar section modulus W_p of the stress SCF T / W_p (default: "
                                                "pi (D^4 - d^4) / (16 D) of the geometry, its smallest section)")
    stress_concentration: float = spec("ratio", 1.0, lo=1.0, hi=10.0, what="stress concentration factor",
                                       doc="SCF of the shaft's vibratory shear stress (keyways, shoulders)")

    def __post_init__(self) -> None:
        el = f"[[shaft]] '{self.name}'"
        check(self, el)
        if type(self) is Shaft:
            self._resolve(el)

    # geometry ---------------------------------------------------------------------------------------
    @property
    def has_geometry(self) -> bool:
        return self.length is not None or self.diameter is not None or self.sections is not None

    @property
    def stress_factor(self) -> Optional[float]:
        """``SCF / W_p`` [1/m³]: the vibratory shear stress per N m of torque, ``τ = SCF · T / W_p``, with
        ``section_modulus`` or, from the geometry, the smallest section's ``π (D⁴ − d⁴) / (16 D)`` (the
        highest stress along the shaft); None without either."""
        if self.section_modulus is not None:
            w = self.section_modulus
        elif self.segments:
            w = min(seg.section_modulus for seg in self.segments)
        else:
            return None
        return self.stress_concentration / w

    @property
    def carries_mass(self) -> bool:
        """The shaft has its own mass (``elements`` or ``element_length``): a Machine expands it."""
        return self.elements is not None or self.element_length is not None

    @property
    def segments(self) -> tuple[ShaftSection, ...]:
        """The sections a → b (one for a uniform shaft); empty without geometry."""
        if self.sections is not None:
            return tuple(self.sections)
        if self.length is None or self.diameter is None:
            return ()
        return (ShaftSection(length=self.length, diameter=self.diameter, inner_diameter=self.inner_diameter),)

    @property
    def modulus(self) -> Optional[float]:
        """Shear modulus G [Pa]: ``shear_modulus`` or the material's."""
        if self.shear_modulus is not None:
            return self.shear_modulus
        return MATERIALS[self.material].shear_modulus if self.material is not None else None

    @property
    def mass_density(self) -> Optional[float]:
        """Density ρ [kg/m³]: ``density`` or the material's."""
        if self.density is not None:
            return self.density
        return MATERIALS[self.material].density if self.material is not None else None

    @property
    def total_length(self) -> Optional[float]:
        segs = self.segments
        return math.fsum(s.length for s in segs) if segs else None

    def _resolve(self, el: str) -> None:
        geo = self.has_geometry
        if self.stiffness is None and not geo:
            _need(el, "stiffness", False, "a value (required field 'stiffness' is missing; or give the geometry: "
                  "length and diameter, or sections)", "<missing>")
        if not geo:
            for f in ("shear_modulus", "material", "density", "elements", "element_length"):
                _need(el, f, getattr(self, f) is None, "this field only with the geometry (length and diameter, "
                      "or sections) instead of stiffness", getattr(self, f))
            _need(el, "inner_diameter", self.inner_diameter == 0.0, "this field only with length and diameter",
                  self.inner_diameter)
            return
        if self.sections is not None:
            for f in ("length", "diameter"):
                _need(el, f, getattr(self, f) is None, "either sections or length and diameter, not both",
                      getattr(self, f))
            _need(el, "inner_diameter", self.inner_diameter == 0.0,
                  "the bore of each section in sections, not here", self.inner_diameter)
            _need(el, "sections", len(self.sections) > 0, "at least one section", [])
        else:
            for f in ("length", "diameter"):
                _need(el, f, getattr(self, f) is not None, "a value: length and diameter give the geometry "
                      "(or sections)", "<missing>")
            _need(el, "inner_diameter", self.inner_diameter < self.diameter,
                  f"a bore below the outer diameter {self.diameter:.6g} m", self.inner_diameter)
        G = self.modulus
        _need(el, "shear_modulus", G is not None, "a shear modulus G (or a material) for the geometry",
              "<missing>")
        k = 1.0 / math.fsum(s.length / (G * s.polar_moment) for s in self.segments)
        spec_k = specs(Shaft)["stiffness"]
        if not (math.isfinite(k) and spec_k.contains(k) and within_limit(k, "stiffness")):
            _need(el, "stiffness", False, f"a geometry whose stiffness G π (D⁴ − d⁴) / (32 L) is a positive "
                  f"torsional stiffness, {limit_text('stiffness')}", k)
        # a stiffness beside the geometry only as the geometry's own (dataclasses.replace of a resolved shaft)
        _need(el, "stiffness", self.stiffness is None or abs(self.stiffness - k) <= 1e-12 * k,
              f"either stiffness or the geometry (length, diameter, sections), not both (the geometry gives "
              f"{k:.9g} N*m/rad)", self.stiffness)
        object.__setattr__(self, "stiffness", k)
        if self.carries_mass:
            _need(el, "element_length", self.elements is None or self.element_length is None,
                  "either elements or element_length, not both", self.element_length)
            _need(el, "density", self.mass_density is not None,
                  "a density (or a material) for the shaft's own mass (elements)", "<missing>")
            n = len(self.segments)
            if self.elements is not None:
                _need(el, "elements", self.elements >= n, f"at least one element per section ({n})", self.elements)
            else:
                count = sum(max(1, math.ceil(s.length / self.element_length * (1 - 1e-12))) for s in self.segments)
                _need(el, "element_length", count <= MAX_ELEMENTS,
                      f"an element length giving at most {MAX_ELEMENTS} elements", self.element_length)
        else:
            _need(el, "density", self.density is None,
                  "this field only with elements or element_length (the shaft's own mass)", self.density)


@dataclass(frozen=True, kw_only=True)
class DamperShaft(Shaft):
    """The fluid of a :class:`ViscousDamper` as a shaft between housing and ring.

    Unlike a plain :class:`Shaft` its stiffness may be 0 (a ring coupled by
    damping only); it is made by :meth:`ViscousDamper.elements`, not listed in
    model files (``[[viscous_damper]]`` creates it, named ``<ring>_fluid``).
    """

    stiffness: float = spec("stiffness", lo=0.0)
    damping: float = spec("damping", positive=True, what="viscous damping")

    def __post_init__(self) -> None:
        check(self, f"[[viscous_damper]] '{self.between[1]}'")


@dataclass(frozen=True, kw_only=True)
class Coupling:
    """Highly flexible coupling between two nodes (the record; the element itself is a :class:`Shaft`).

    Catalogue data: ``stiffness`` (dynamic torsional stiffness), ``relative_damping``
    ψ (damping energy per cycle / elastic energy at the amplitude) and the
    allowable torques: ``allowable_torque`` T_Kmax (normal transients: start-up,
    passing through resonance) and optional ``allowable_fault_torque`` T_Kmax2
    (short circuit and other faults; >= T_Kmax).  In every engine the coupling
    is the shaft of the same name with that stiffness.

    ``damping_model = "hysteretic"`` (the default: rubber and steel-spring couplings lose the same share
    of their energy per cycle at any frequency): the complex stiffness ``k (1 + i ψ/2π)`` at every frequency
    in the frequency domain (the sweep), each mode's own viscous equivalent ``ψ k / (2π ω_n)`` in the damped
    modes, and in the time domain a Maxwell chain fitted to it over ``[band_low, band_high]``
    (:mod:`vproto.model.maxwell`, with the fit's error); its shaft carries no viscous damping.

    ``damping_model = "viscous"``: the equivalent viscous damping ``c = ψ k / (2π ω_ref)``,
    ``ω_ref = 2π · reference_frequency``, in every engine (a viscous damper dissipates ``π c ω A²`` per
    cycle of amplitude A, the spring's peak energy is ``k A²/2``: equal to ψ times it exactly at ω_ref, and
    ``ω/ω_ref`` times it elsewhere).

    ``reference_frequency`` [Hz] ``None`` means the train's first flexible natural frequency (undamped,
    lumped twin); :func:`vproto.lumped.twin.with_couplings` and the model-file loader resolve it, and for a
    hysteretic coupling the modes with 1 % or more of their strain energy in it (:attr:`chain_modes`, which
    set the band's defaults and where the chain is held closest), so in a resolved :class:`Machine` they are set.
    """

    name: str = spec("str", doc="coupling (and shaft) name")
    between: tuple[str, str] = spec("nodes", doc=_BETWEEN)
    stiffness: float = spec("stiffness", positive=True, what="torsional stiffness",
                            doc="dynamic torsional stiffness")
    relative_damping: float = spec("ratio", lo=0.0, what="relative damping psi",
                                   doc="psi: damping energy per cycle / elastic energy")
    allowable_torque: float = spec("torque", positive=True, what="allowable torque T_Kmax",
                                   doc="T_Kmax: normal transients (start-up, resonance passing)")
    allowable_fault_torque: Optional[float] = spec("torque", None, positive=True,
                                                   what="allowable fault torque T_Kmax2",
                                                   doc="T_Kmax2 (short circuit), >= T_Kmax")
    reference_frequency: Optional[float] = spec("frequency", None, positive=True,
                                                doc="viscous: where c = psi k / (2 pi w_ref) holds (default: the "
                                                    "first mode)")
    damping_model: str = spec("str", "hysteretic", choices=("hysteretic", "viscous"),
                              doc="hysteretic: k (1 + i psi/2pi) at every frequency (a Maxwell chain over the band "
                                  "in the time domain); viscous: c = psi k / (2 pi w_ref)")
    rated_torque: Optional[float] = spec("torque", None, positive=True, what="rated torque T_KN",
                                         doc="T_KN: the catalogue's nominal torque (reported beside the checks)")
    vibratory_torque: Optional[float] = spec("torque", None, positive=True, what="permissible vibratory torque T_KW",
                                             doc="T_KW: the continuous vibratory torque amplitude allowed (at the "
                                                 "installation's frequency and temperature, as the catalogue "
                                                 "corrects it): the sweep's synthesised torque is checked against it")
    dissipated_power: Optional[float] = spec("power", None, positive=True, what="permissible damping power P_KV",
                                             doc="P_KV: the heat the coupling may dissipate continuously (at the "
                                                 "installation's ambient temperature): the sweep's power summed "
                                                 "over the orders is checked against it")
    band_low: Optional[float] = spec("frequency", None, positive=True,
                                     doc="hysteretic, time domain: the band the chain holds the loss over, from "
                                         "(default: half the lowest mode with 1 % or more of its strain energy "
                                         "in the coupling)")
    band_high: Optional[float] = spec("frequency", None, positive=True,
                                      doc="hysteretic, time domain: ... up to (default: 1.5 times the highest mode "
                                          "with 1 % or more of its strain energy in the coupling, at least 4 "
                                          "times the lowest)")
    #: ``(frequency [Hz], share)``: the modes with 1 % or more of their strain energy in the coupling, which
    #: its chain holds closest (the resolve step fills them, :func:`vproto.lumped.twin.resolved`)
    chain_modes: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        el = f"[[coupling]] '{self.name}'"
        check(self, el)
        if self.allowable_fault_torque is not None:
            _need(el, "allowable_fault_torque", self.allowable_fault_torque >= self.allowable_torque,
                  f"a fault torque T_Kmax2 >= allowable_torque T_Kmax = {self.allowable_torque:.6g} N*m",
                  self.allowable_fault_torque)
        if self.band_low is not None and self.band_high is not None:
            _need(el, "band_high", self.band_high >= 1.5 * self.band_low,
                  f"band_high at least 1.5 band_low ({1.5 * self.band_low:.6g} Hz)", self.band_high)

    @property
    def hysteretic(self) -> bool:
        return self.damping_model == "hysteretic"

    def loss_modulus(self, omega):
        """``Im K*(ω)`` [N m/rad] at ``omega`` [rad/s]: ``η k`` (hysteretic) or ``c ω`` (viscous); the power it
        dissipates at a twist amplitude ``A`` is ``½ ω Im K* A²``, ``ψ k A² f / 2`` for a hysteretic one (the
        catalogues' ``P = ψ T² f / (2 k)`` with ``T = k A``)."""
        import numpy as np

        w = np.asarray(omega, float)
        return self.loss_factor * self.stiffness + 0.0 * w if self.hysteretic else self.damping * w

    @property
    def loss_factor(self) -> float:
        """``η = ψ / (2π)``: the imaginary part of the complex stiffness over ``k``."""
        return self.relative_damping / (2.0 * math.pi)

    def damping_at(self, reference_frequency: float) -> float:
        """Equivalent viscous damping ``ψ k / (2π ω_ref)`` [N m s/rad] at ``reference_frequency`` [Hz]."""
        return self.relative_damping * self.stiffness / (2.0 * math.pi * 2.0 * math.pi * reference_frequency)

    @property
    def damping(self) -> float:
        """The shaft's viscous damping [N m s/rad]: 0 for a hysteretic coupling, else the equivalent at the
        (resolved) reference frequency."""
        if self.hysteretic:
            return 0.0
        if self.reference_frequency is None:
            raise UsageError(f"coupling {self.name!r}: reference_frequency is not resolved "
                             "(use vproto.lumped.twin.with_couplings)")
        return self.damping_at(self.reference_frequency)

    def band(self) -> tuple[float, float]:
        """The time-domain chain's band [Hz]: ``band_low``, ``band_high`` (the resolve step's defaults: half the
        lowest and 1.5 times the highest of :attr:`chain_modes`; without them ``f1/2`` and ``4 f1`` from the
        reference frequency)."""
        f1 = self.reference_frequency
        fs = [f for f, _ in self.chain_modes] or ([f1] if f1 is not None else [])
        lo = self.band_low if self.band_low is not None else (0.5 * min(fs) if fs else None)
        hi = self.band_high if self.band_high is not None else (
            max(1.5 * max(fs), 4.0 * min(fs)) if fs else None)
        if lo is None or hi is None:
            raise UsageError(f"coupling {self.name!r}: the band is not resolved (use vproto.lumped.twin.with_couplings)")
        if hi < 1.5 * lo:
            raise ModelError(file=None, element=f"[[coupling]] '{self.name}'", field="band_high",
                             allowed=f"band_high at least 1.5 band_low ({1.5 * lo:.6g} Hz)", given=hi)
        return float(lo), float(hi)

    def maxwell_chain(self):
        """The time-domain law of a hysteretic coupling: :class:`vproto.model.maxwell.MaxwellChain` over
        :meth:`band` (fitted once per stiffness, loss and band)."""
        lo, hi = self.band()
        return _chain(self.stiffness, self.loss_factor, lo, hi, tuple(m for m in self.chain_modes if lo <= m[0] <= hi))

    def chain_states(self) -> tuple[str, ...]:
        """The time domain's states of a hysteretic coupling: one per branch of its chain (the actuators
        ``<name>/maxwell<i>``, :mod:`vproto.sim.elements.maxwell`); none for a viscous one."""
        if not self.hysteretic:
            return ()
        return tuple(f"{self.name}/maxwell{i}" for i in range(len(self.maxwell_chain().branches)))

    def shaft(self, reference_frequency: float | None = None) -> Shaft:
        """The coupling as a shaft (damping at ``reference_frequency`` [Hz], default the record's own; none
        for a hysteretic coupling)."""
        f = self.reference_frequency if reference_frequency is None else reference_frequency
        c = 0.0 if f is None or self.hysteretic else self.damping_at(f)
        return Shaft(name=self.name, between=self.between, stiffness=self.stiffness, damping=c,
                     allowable_torque=self.allowable_torque)


@lru_cache(maxsize=256)
def _chain(k: float, eta: float, lo: float, hi: float, modes: tuple = ()):
    from vproto.model.maxwell import fit_maxwell_chain

    return fit_maxwell_chain(k, eta, lo, hi, modes)


@dataclass(frozen=True, kw_only=True)
class ViscousDamper:
    """Houdaille damper: a ring (node ``name``) in a housing (the existing node ``at``).

    The ring is coupled to the housing by viscous ``damping`` (and optional
    ``stiffness``, default 0).  In every engine the ring is an :class:`Inertia`
    ``name`` and the fluid a :class:`DamperShaft` ``<name>_fluid`` between
    ``at`` and the ring (MuJoCo: the ring is a child body of the housing,
    hinged with that joint damping and stiffness).  With ``stiffness = 0`` the
    undamped modal analysis has one more zero-frequency mode (the ring turning
    against the housing), counted in ``rigid_body_modes``.
    """

    name: str = spec("str", doc="the ring node (adds a node)")
    at: str = spec("str", doc="the housing: an existing [[inertia]]")
    ring_inertia: float = _inertia("inertia of the ring")
    damping: float = spec("damping", positive=True, what="viscous damping", doc="ring to housing")
    stiffness: float = spec("stiffness", 0.0, lo=0.0, doc="ring to housing")

    def __post_init__(self) -> None:
        check(self, f"[[viscous_damper]] '{self.name}'")

    @property
    def shaft_name(self) -> str:
        return f"{self.name}_fluid"

    def elements(self) -> tuple[Inertia, DamperShaft]:
        """The ring node and the fluid shaft (housing → ring) that represent the damper."""
        return (Inertia(name=self.name, inertia=self.ring_inertia),
                DamperShaft(name=self.shaft_name, between=(self.at, self.name), stiffness=self.stiffness,
                            damping=self.damping))


@dataclass(frozen=True, kw_only=True)
class CompressorLoad:
    """Compressor cylinder settings (``load = "compressor"`` of a ``[[cylinder]]``).

    Ideal check-valve indicator diagram per chamber
    (:mod:`vproto.controllers.compressor`): suction and discharge pressures
    (absolute), polytropic exponent, clearance volume as a fraction of each
    chamber's swept volume; double-acting cylinders have a crank-end chamber of
    area ``A − π d_rod²/4``.  ``unloaded``: suction valves held open, both
    chambers at suction pressure.  See :mod:`vproto.model.compressor`.
    """

    suction_pressure: float = spec("pressure", positive=True, what="absolute suction pressure",
                                   doc='absolute; with load = "compressor"')
    discharge_pressure: float = spec("pressure", positive=True, what="absolute discharge pressure",
                                     doc="absolute (or: pressure_ratio)")
    polytropic_exponent: float = spec("ratio", 1.3, lo=1.0, open_lo=True, hi=1.67)
    clearance: float = spec("ratio", 0.1, lo=0.0, open_lo=True, hi=1.0, open_hi=True,
                            what="clearance volume fraction", doc="fraction of each chamber's swept volume")
    double_acting: bool = spec("bool", True, doc="false: the crank end is open")
    piston_rod_diameter: float = spec("length", 0.0, lo=0.0, doc="for the crank-end area")
    unloaded: bool = spec("bool", False, doc="true: suction valves held open (both chambers at suction)")

    def __post_init__(self) -> None:
        el = "[[cylinder]] compressor"
        check(self, el)
        _need(el, "discharge_pressure", self.discharge_pressure > self.suction_pressure,
              f"a discharge pressure above the suction pressure {self.suction_pressure:.6g} Pa "
              "(pressure_ratio > 1)", self.discharge_pressure)
        n, c = self.polytropic_exponent, self.clearance
        # the re-expanding clearance gas must reach suction pressure before the bottom dead centre
        ratio = self.discharge_pressure / self.suction_pressure
        _need(el, "clearance", c * (ratio ** (1.0 / n) - 1.0) < 1.0,
              f"a clearance whose re-expansion ends before the dead centre: clearance < "
              f"1/(ratio^(1/n) - 1) = {1.0 / (ratio ** (1.0 / n) - 1.0):.4g} at pressure ratio {ratio:.4g}", c)

    @property
    def pressure_ratio(self) -> float:
        return self.discharge_pressure / self.suction_pressure


@dataclass(frozen=True, kw_only=True)
class Gear:
    """Rigid gear mesh: ``θb = ratio · θa`` (ratio = speed of b / speed of a)."""

    between: tuple[str, str] = spec("nodes", doc=_BETWEEN)
    ratio: float = spec("ratio", lo=MIN_GEAR_RATIO, hi=1.0 / MIN_GEAR_RATIO, magnitude=True,
                        what="non-zero speed ratio (speed of b / speed of a)",
                        doc="speed of b / speed of a (negative: the sense reversed)")

    def __post_init__(self) -> None:
        check(self, f"[[gear]] '{self.name}'")

    @property
    def name(self) -> str:
        return f"gear {self.between[0]}-{self.between[1]}"


MAX_PITCH_ERROR_ORDER = 100  # harmonics of the speed of a mesh's first node


@dataclass(frozen=True, kw_only=True)
class Mesh:
    """Elastic external gear mesh along the line of action: tooth spring, oil damping, backlash, pitch error.

    The relative displacement of the pitch points is ``δ = r_a θ_a + r_b θ_b + y_a + y_b`` (``y``: the
    translation of a node's shaft centre in its :class:`Bearing` along the line of action, 0 without
    one); the teeth turn the two nodes in opposite senses, ``speed of b = −(r_a / r_b) · speed of a``
    when they stay in contact.  The lumped twin takes the mesh in contact: stiffness ``k`` and damping
    ``c`` on ``δ``.  The time domain uses the full law (:mod:`vproto.controllers.gear_mesh`): dead band
    ``|δ| ≤ b/2``, damping that never pulls the teeth together, and ``E sin(order · θ_a)`` added to δ.
    """

    between: tuple[str, str] = spec("nodes", doc=_BETWEEN + "; speed of b = −(r_a / r_b) × speed of a")
    pitch_radius: tuple[float, float] = spec("list", of="length",
                                             doc="[r_a, r_b]: pitch radii of the two wheels [m]")
    stiffness: float = spec("linear_stiffness", positive=True, what="tooth stiffness",
                            doc="along the line of action [N/m]")
    damping: float = spec("linear_damping", 0.0, lo=0.0, what="tooth damping",
                          doc="oil damping between the teeth [N*s/m]")
    backlash: float = spec("length", 0.0, lo=0.0, hi=0.1, doc="total dead band along the line of action")
    pitch_error: float = spec("length", 0.0, lo=0.0, hi=0.01,
                              doc="half amplitude E of the cumulative pitch error (time domain)")
    pitch_error_order: float = spec("ratio", 2.0, positive=True, hi=MAX_PITCH_ERROR_ORDER,
                                    what="pitch-error order", doc="harmonic of the speed of a")

    def __post_init__(self) -> None:
        el = f"[[mesh]] '{self.name}'"
        if isinstance(self.pitch_radius, list):
            object.__setattr__(self, "pitch_radius", tuple(self.pitch_radius))
        check(self, el)
        r = self.pitch_radius
        ok = (isinstance(r, tuple) and len(r) == 2
              and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                      and 0 < x <= 10.0 for x in r))
        _need(el, "pitch_radius", ok, "two positive pitch radii [r_a, r_b] of at most 10 m", r)
        ratio = r[0] / r[1]
        _need(el, "pitch_radius", MIN_GEAR_RATIO <= ratio <= 1.0 / MIN_GEAR_RATIO,
              f"radii whose ratio r_a / r_b lies from {MIN_GEAR_RATIO:g} to {1 / MIN_GEAR_RATIO:g}", list(r))

    @property
    def name(self) -> str:
        return f"mesh {self.between[0]}-{self.between[1]}"

    @property
    def ratio(self) -> float:
        """Speed of b / speed of a with the teeth in contact: ``−r_a / r_b``."""
        return -self.pitch_radius[0] / self.pitch_radius[1]


@dataclass(frozen=True, kw_only=True)
class Bearing:
    """The shaft centre of node ``at`` (a :class:`Mesh` node) translating along the line of action in its
    bearings: a mass on a spring and damper to ground.  Adds the coordinate ``<at>/y`` [m]."""

    at: str = spec("str", doc="the mesh node whose shaft moves in its bearings")
    mass: float = spec("mass", positive=True, what="translating mass", doc="wheel and shaft [kg]")
    stiffness: float = spec("linear_stiffness", positive=True, what="bearing stiffness",
                            doc="to ground along the line of action [N/m]")
    damping: float = spec("linear_damping", 0.0, lo=0.0, what="bearing damping", doc="to ground [N*s/m]")

    def __post_init__(self) -> None:
        check(self, f"[[bearing]] at '{self.at}'")

    @property
    def coordinate(self) -> str:
        """The name of its translation in the lumped twin's coordinates and results."""
        return f"{self.at}/y"


@dataclass(frozen=True, kw_only=True)
class Cylinder:
    """One slider-crank unit acting on the throw node ``at``.

    ``tdc_angle`` is the crank angle of this cylinder's firing TDC; the
    cylinder's local crank angle is ``θ − tdc_angle``.  The kinematic offset
    is ``offset + pin_offset`` (crank axis to the line of the piston pin).
    """

    # plausibility bounds: a slip of the unit (km for mm, t for kg) is refused, every real engine passes
    name: str = spec("str", doc="default cyl1, cyl2, ...", required=False)
    at: str = spec("str", doc="the throw node")
    bore: float = spec("length", positive=True, hi=MAX_BORE, hint="check the unit")
    throw: float = spec("length", positive=True, hi=MAX_BORE, what="crank throw (radius)", hint="check the unit")
    rod_length: float = spec("length", positive=True, hi=4 * MAX_BORE, hint="check the unit",
                             doc="> throw + |offset + pin_offset|")
    reciprocating_mass: float = spec("mass", lo=0.0, doc="piston + ~1/3 rod")
    tdc_angle: float = spec("angle", lo=0.0, hi=MAX_PHASE, magnitude=True,
                            doc="crank angle of this cylinder's firing TDC")
    offset: float = spec("length", 0.0, lo=0.0, hi=MAX_BORE, magnitude=True,
                         doc="cylinder offset; the kinematic offset is offset + pin_offset")
    pin_offset: float = spec("length", 0.0, lo=0.0, hi=MAX_BORE, magnitude=True)
    damping: float = spec("damping", 0.0, lo=0.0, what="cylinder damping",
                          doc="at this throw, to the mean-speed reference (as [[damper]])")
    pressure: Optional["PressureTables"] = spec("prefix", None, doc="tables PREFIX.<rpm> beside the model file")
    motored_pressure: Optional["PressureTables"] = spec("prefix", None,
                                                        doc="tables of a misfiring cylinder (time domain)")
    harmonics: Optional["TangentialHarmonics"] = spec(
        "prefix", None, doc="or: the engine builder's tangential-pressure harmonics, a CSV beside the model file "
        "(order,load_bar,cos_bar,sin_bar; docs/case-studies/propulsion-line.md: engine-builder harmonics)")
    misfire_harmonics: Optional["TangentialHarmonics"] = spec(
        "prefix", None, doc="with harmonics: the misfiring (motored) cylinder's coefficients, one load (its own p_mi); "
        "the misfire case of the sweep ([analysis] misfire) and of a run (--misfire)")
    indicated_pressure: Optional[float] = spec("pressure", None, positive=True, hi=1e8,
                                               doc="p_mi: the load the harmonics are read at (interpolated) and the "
                                                   "mean gas torque p_mi V_s / cycle")
    compressor: Optional[CompressorLoad] = None  # compressor cylinder: `pressure` is always built from it

    def __post_init__(self) -> None:
        el = f"[[cylinder]] '{self.name}'"
        check(self, el)
        m_max = RECIPROCATING_DENSITY * self.bore ** 3
        _need(el, "reciprocating_mass", self.reciprocating_mass <= m_max,
              f"a reciprocating mass <= {m_max:.4g} kg for a {self.bore * 1e3:.4g} mm bore (a solid steel "
              "cylinder of the bore's diameter, 8 bores long; check the unit)", self.reciprocating_mass)
        e = abs(self.offset + self.pin_offset)
        _need(el, "rod_length", self.rod_length > self.throw + e,
              f"a rod longer than throw + |offset + pin_offset| = {self.throw + e:.6g} m",
              self.rod_length)
        if self.harmonics is not None:
            _need(el, "harmonics", self.pressure is None and self.compressor is None,
                  "either pressure tables (or load = 'compressor') or harmonics, not both", "both")
            _need(el, "indicated_pressure", self.indicated_pressure is not None or len(self.harmonics.loads) == 1,
                  f"the mean indicated pressure to read the harmonics at (they are given at "
                  f"{len(self.harmonics.loads)} loads)", None)
        if self.misfire_harmonics is not None:
            _need(el, "misfire_harmonics", self.harmonics is not None,
                  "misfire harmonics beside harmonics (a cylinder with pressure tables misfires on motored_pressure)",
                  "<given without harmonics>")
            _need(el, "misfire_harmonics", len(self.misfire_harmonics.loads) == 1,
                  "coefficients at one load, the motored cylinder's own p_mi",
                  f"{len(self.misfire_harmonics.loads)} loads")
        if self.compressor is not None:
            _need(el, "compressor", isinstance(self.compressor, CompressorLoad),
                  "a vproto.model.machine.CompressorLoad", self.compressor)
            _need(el, "piston_rod_diameter", self.compressor.piston_rod_diameter < self.bore,
                  f"a piston rod thinner than the bore {self.bore:.6g} m", self.compressor.piston_rod_diameter)
            _need(el, "motored_pressure", self.motored_pressure is None,
                  "no motored_pressure on a compressor cylinder (load = 'compressor')", "<given>")
            # the pressure of a compressor cylinder is always derived (equivalent-pressure table of its
            # indicator diagram), so that dataclasses.replace of any field cannot leave a stale table
            from vproto.model.compressor import compressor_tables

            object.__setattr__(self, "pressure", compressor_tables(self))

    @property
    def piston_area(self) -> float:
        return math.pi * self.bore**2 / 4.0

    @property
    def can_misfire(self) -> bool:
        """It has a misfiring description: motored pressure tables, or misfire harmonics."""
        return self.motored_pressure is not None or self.misfire_harmonics is not None

    def misfiring(self) -> "Cylinder":
        """The cylinder misfiring: on its motored pressure tables, or its misfire harmonics read at their own
        load (a :class:`~vproto.errors.ModelError` naming what is missing where it has neither)."""
        if self.misfire_harmonics is not None:
            return replace(self, harmonics=self.misfire_harmonics, indicated_pressure=None)
        if self.motored_pressure is not None:
            return replace(self, pressure=self.motored_pressure)
        raise ModelError(file=None, element=f"[[cylinder]] '{self.name}'",
                         field="misfire_harmonics" if self.harmonics is not None else "motored_pressure",
                         allowed="misfire harmonics (the motored coefficients) to misfire a cylinder given by harmonics"
                         if self.harmonics is not None else "motored pressure tables to misfire the cylinder",
                         given="<missing>")

    @property
    def eccentricity(self) -> float:
        """Kinematic offset e = offset + pin_offset [m]."""
        return self.offset + self.pin_offset

    @property
    def mean_inertia(self) -> float:
        """Classical mean reciprocating inertia ``Mrec r² / 2`` [kg m^2]."""
        return self.reciprocating_mass * self.throw**2 / 2.0

    @property
    def harmonics_load(self) -> Optional[float]:
        """The mean indicated pressure [Pa] the harmonics are read at (``indicated_pressure``, else their only
        load); None without harmonics."""
        if self.harmonics is None:
            return None
        return self.indicated_pressure if self.indicated_pressure is not None else self.harmonics.loads[0]

    def harmonic_gas_torque(self, cycle: float) -> tuple[float, dict[float, complex]]:
        """The gas torque of engine-builder harmonics: its mean ``p_mi · 2 A r / cycle`` [N m] and per order
        ``n`` the complex amplitude ``A r (a_n − i b_n) e^{−i n tdc_angle}`` of ``Re(c_n e^{i n θ})``, θ the
        first node's crank angle (:mod:`vproto.model.harmonics`)."""
        h = self.harmonics
        a, b = h.at(self.harmonics_load)
        ar = self.piston_area * self.throw
        mean = self.harmonics_load * 2.0 * ar / cycle
        return mean, {float(o): complex(ar * (x - 1j * y) * cmath.exp(-1j * o * self.tdc_angle))
                      for o, x, y in zip(h.orders, a, b)}


@dataclass(frozen=True, kw_only=True)
class TunedDamper:
    """Tuned rubber damper: a ring inertia on node ``at`` through a rubber element.

    Give either ``tuning_ratio`` (ring frequency / first flexible mode of the
    train without any tuned damper) or ``stiffness``.  The rubber's loss factor
    is ``1 / dynamic_magnifier``: complex stiffness ``k (1 + i/M)`` in the
    frequency domain, equivalent viscous ``c = k / (M ω_d)`` (ω_d the ring's
    tuned frequency ``sqrt(k / I_ring)``) in the time domain and damped modes.
    """

    name: str = spec("str", doc="the ring node (adds a node); default <at>_damper_ring", required=False)
    at: str = spec("str", doc="the hub node")
    ring_inertia: float = _inertia("inertia of the ring")
    dynamic_magnifier: float = spec("ratio", positive=True, what="dynamic magnifier (1/loss factor)",
                                    doc="M: the rubber's loss factor is 1/M")
    tuning_ratio: Optional[float] = spec("ratio", None, positive=True,
                                         doc="ring frequency / first flexible mode without dampers (or: stiffness)")
    stiffness: Optional[float] = spec("stiffness", None, positive=True, what="rubber stiffness")

    def __post_init__(self) -> None:
        el = f"[[tuned_damper]] '{self.name}'"
        _need(el, "tuning_ratio", (self.tuning_ratio is None) != (self.stiffness is None),
              "exactly one of 'tuning_ratio' and 'stiffness'",
              "both" if self.tuning_ratio is not None else "neither")
        check(self, el)


@dataclass(frozen=True, kw_only=True)
class Governor:
    """Mean-speed governor at node ``at`` for the time domain.

    A torsional spring and damper to a driver turning at the reference speed:
    ``T = stiffness (θ_ref − θ) + damping (Ω_ref − ω)``.  This is also the PI
    speed governor ``T = kp (Ω_ref − ω) + ki ∫(Ω_ref − ω) dt`` with
    ``kp = damping`` and ``ki = stiffness``.
    """

    at: str = spec("str", doc="the governed node (default: the flywheel)", required=False)
    stiffness: float = spec("stiffness", lo=0.0, what="governor stiffness (ki)", required=False,
                            doc="spring to the driver (with damping)")
    damping: float = spec("damping", lo=0.0, what="governor damping (kp)", required=False,
                          doc="damper to the driver turning at the reference speed")

    def __post_init__(self) -> None:
        el = f"[governor] at '{self.at}'"
        check(self, el)
        _need(el, "stiffness", self.stiffness > 0 or self.damping > 0,
              "a governor with stiffness (ki) or damping (kp) > 0", "both zero")


@dataclass(frozen=True, kw_only=True)
class AnalysisSettings:
    """Report and analysis settings (``[analysis]`` table of the model file)."""

    max_order: float = spec("ratio", 12.0, lo=0.5, hi=MAX_ORDER, what="highest order",
                            doc="cylinder orders analysed by default: 0.5, 1, ... (2-stroke: from 1)")
    harmonics_points: int = spec("int", 720, lo=64, hi=MAX_HARMONICS_POINTS,
                                 doc="samples per cycle of the cylinder-torque harmonic analysis "
                                     "(at least 4 per period of max_order)")
    nose: Optional[str] = spec("str", None, doc="node checked against nose_limit (default: first inertia)")
    flywheel: Optional[str] = spec("str", None, doc="node for the speed variation (default: largest inertia)")
    twist: Optional[tuple[str, str]] = spec("nodes", None, doc="crank twist = θa − θb (default: nose, flywheel)")
    nose_limit: Optional[float] = spec("angle", None, positive=True, what="amplitude limit",
                                       doc="per order at the nose (default: none, no order is checked)")
    strokes: int = spec("int", 4, choices=(2, 4), doc="4: 720 deg cycle, half orders; 2: 360 deg")
    sweep_rpm: tuple[float, float, float] = spec("rpm3", (750.0, 6500.0, 250.0),
                                                 doc="speeds of `vproto run` [rev/min], stop included")
    time_domain: bool = spec("bool", False, doc="`vproto run` adds the time-domain studies")
    misfire: tuple[str, ...] = spec("names", (), doc="cylinders whose misfire `vproto run` sweeps, each alone (its "
                                    "motored tables or misfire harmonics), with every check; the worst is reported")

    def __post_init__(self) -> None:
        el = "[analysis]"
        check(self, el)
        lowest = 2.0 / self.strokes  # the cycle's fundamental: 0.5 (4-stroke) or 1 (2-stroke)
        _need(el, "max_order", isinstance(self.max_order, (int, float)) and math.isfinite(self.max_order)
              and lowest <= self.max_order <= MAX_ORDER,
              f"a highest order from {lowest:g} (the {self.strokes}-stroke cycle's lowest) to {MAX_ORDER:g}",
              self.max_order)
        need_points = max(64, int(math.ceil(4 * self.max_order * self.strokes / 2)))
        _need(el, "harmonics_points", isinstance(self.harmonics_points, int)
              and need_points <= self.harmonics_points <= MAX_HARMONICS_POINTS,
              f"an integer from {need_points} (4 samples per period of max_order {self.max_order:g}) to "
              f"{MAX_HARMONICS_POINTS}", self.harmonics_points)
        a, b, c = self.sweep_rpm
        _need(el, "sweep_rpm", all(math.isfinite(x) for x in (a, b, c)) and MIN_RPM <= a <= b <= MAX_RPM and c > 0,
              f"[start, stop, step] in rev/min with {MIN_RPM:g} <= start <= stop <= {MAX_RPM:g} and step > 0",
              list(self.sweep_rpm))
        n = (b - a) / c + 1 if c > 0 else math.inf
        _need(el, "sweep_rpm", n <= MAX_SPEEDS, f"at most {MAX_SPEEDS} speeds ((stop - start) / step + 1)",
              list(self.sweep_rpm))
        if self.twist is not None:
            _need(el, "twist", len(self.twist) == 2 and self.twist[0] != self.twist[1],
                  "two different node names", list(self.twist))


@dataclass(frozen=True, kw_only=True)
class Machine:
    """A drive train: nodes, elements, excitations and settings."""

    name: str
    inertias: tuple[Inertia, ...]
    shafts: tuple[Shaft, ...] = ()
    gears: tuple[Gear, ...] = ()
    cylinders: tuple[Cylinder, ...] = ()
    tuned_dampers: tuple[TunedDamper, ...] = ()
    analysis: AnalysisSettings = field(default_factory=AnalysisSettings)
    governor: Optional[Governor] = None
    motor: Optional["MotorSpec"] = None  # [motor]: induction motor for start-up / shut-down scenarios
    scenarios: tuple["Scenario", ...] = ()  # [[scenario]]: runs of the motor-driven train
    gear_set: Optional["GearSet"] = None  # [gear_set]: the geared set's runs (vproto.studies.geared)
    cvt_runs: Optional["CvtRuns"] = None  # [cvt_runs]: a CVT powertrain's runs (vproto.studies.cvt)
    # an air engine's runs and studies (its start, settings, study levels; vproto.model.air_engine_machine)
    air_engine: Optional["AirEngineRuns"] = None
    source: Optional[str] = None  # the model file it came from, if any
    # records of elements that are represented by shafts and inertias above (see each class)
    couplings: tuple[Coupling, ...] = ()  # each is also the Shaft of the same name
    viscous_dampers: tuple[ViscousDamper, ...] = ()  # each is also an Inertia (ring) and a DamperShaft
    # shafts with their own mass: each is also element shafts and station inertias above (shaft_geometry.expand)
    distributed_shafts: tuple[DistributedShaft, ...] = ()
    meshes: tuple[Mesh, ...] = ()  # [[mesh]]: elastic gear meshes
    bearings: tuple[Bearing, ...] = ()  # [[bearing]]: translating shaft centres of mesh nodes
    # driveline (vproto.model.driveline; time domain: vproto.sim.elements.variator, clutch, road_load, engine)
    variators: tuple[Variator, ...] = ()  # [[variator]]: variable-ratio contacts, held at their `ratio`
    clutches: tuple[Clutch, ...] = ()  # [[clutch]]: locked (rigid) or open in the lumped twin; brakes to ground
    planetaries: tuple[Planetary, ...] = ()  # [[planetary]]: kinematic constraints
    vehicle: Optional[Vehicle] = None  # [vehicle]: its node (an Inertia of mass r_w^2) under road load
    engine_map: Optional[EngineMap] = None  # [engine_map]: torque over speed x throttle (time domain)
    # elements of the kinds of vproto.model.kinds (the element protocol: each declares its own fields and its
    # contributions to every layer), by kind in registry order, each kind in file order
    elements: tuple["Element", ...] = ()

    @property
    def torque_sources(self) -> tuple:
        """The records whose torque has a speed slope the lumped twin linearises (each by its ``lumped``):
        the ``[vehicle]``'s road load, the ``[[clutch]]``es, a ``[motor]``, the ``[engine_map]``."""
        return tuple(x for x in (self.vehicle, *self.clutches, self.motor, self.engine_map) if x is not None)

    @property
    def has_driveline(self) -> bool:
        """Any of the driveline kinds (variators, clutches, planetaries, vehicle, engine map): the MuJoCo
        build does not take them yet."""
        return bool(self.variators or self.clutches or self.planetaries or self.vehicle is not None
                    or self.engine_map is not None)

    def __post_init__(self) -> None:
        try:
            if any(s.carries_mass for s in self.shafts if type(s) is Shaft):
                inertias, shafts, records = expand(self.inertias, self.shafts, inertia_type=Inertia, shaft_type=Shaft,
                                                   source=self.source)
                object.__setattr__(self, "inertias", inertias)
                object.__setattr__(self, "shafts", shafts)
                object.__setattr__(self, "distributed_shafts", tuple(self.distributed_shafts) + records)
            _validate_topology(self)
        except ModelError as exc:
            if exc.file is None and self.source is not None:
                raise ModelError(file=self.source, element=exc.element, field=exc.field,
                                 allowed=exc.allowed, given=exc.given) from None
            raise

    @property
    def node_names(self) -> tuple[str, ...]:
        """All nodes: the inertias in file order, then the tuned-damper rings."""
        return tuple(i.name for i in self.inertias) + tuple(t.name for t in self.tuned_dampers)

    @property
    def train_order(self) -> tuple[str, ...]:
        """Nodes in the order to draw them along the train: from the first node along the elements that
        join them (shafts, couplings, gears, meshes, tuned dampers, driveline links), depth first, each
        node that hangs on another alone (a damper ring, a tuned-damper ring) next to it, on the outside
        when that is the first node; nodes no element reaches last, in file order."""
        from vproto.model.rigid_motion import links

        names = list(self.node_names)
        index = {n: k for k, n in enumerate(names)}
        near: dict[str, list[str]] = {n: [] for n in names}
        for a, b, _, _ in links(self):
            if a in near and b in near and a != b:
                near[a].append(b)
                near[b].append(a)
        for v in near.values():
            v.sort(key=index.__getitem__)
        order: list[str] = []
        seen: set[str] = set()
        for root in names:
            if root in seen:
                continue
            stack = [root]
            while stack:
                node = stack.pop()
                if node in seen:
                    continue
                seen.add(node)
                order.append(node)
                leaves = [m for m in near[node] if m not in seen and len(near[m]) == 1]
                for leaf in leaves:
                    seen.add(leaf)
                    order.insert(order.index(node) if len(order) == 1 else len(order), leaf)
                stack.extend(reversed([m for m in near[node] if m not in seen]))
        return tuple(order)

    @property
    def nose(self) -> str:
        return self.analysis.nose or self.inertias[0].name

    @property
    def flywheel(self) -> str:
        if self.analysis.flywheel:
            return self.analysis.flywheel
        stations = {n for d in self.distributed_shafts for n in d.inner_nodes}
        return max((i for i in self.inertias if i.name not in stations), key=lambda i: i.inertia).name

    @property
    def twist_nodes(self) -> tuple[str, str]:
        return self.analysis.twist or (self.nose, self.flywheel)

    @property
    def cycle_angle(self) -> float:
        """Length of the working cycle [rad]: 4π for 4-stroke, 2π for 2-stroke."""
        return 2.0 * math.pi * self.analysis.strokes / 2.0

    @property
    def speed_dependent(self) -> bool:
        """Some part's linearisation depends on the mean speed: an element kind that says so (a pendulum
        absorber) or a variator's traction contact (its damper over the rolling speed)."""
        return any(e.speed_dependent for e in self.elements) or any(v.contact == "traction" for v in self.variators)

    def of_kind(self, table: str) -> tuple:
        """The elements of one kind of :mod:`vproto.model.kinds`, by its table name (``"mount"``)."""
        return tuple(e for e in self.elements if e.table == table)

    @property
    def element_coordinates(self) -> tuple:
        """The coordinates the elements add to the lumped twin (:meth:`vproto.model.element.Element.coordinates`)."""
        return tuple(c for e in self.elements for c in e.coordinates())

    @property
    def grounded_nodes(self) -> tuple[str, ...]:
        """Nodes the elements hold at rest in rigid motion (mounts)."""
        return tuple(n for e in self.elements for n in e.grounded())

    def misfiring(self, cylinder: Cylinder) -> Cylinder:
        """``cylinder`` (one of this machine's) misfiring (:meth:`Cylinder.misfiring`); the error where it cannot
        names this machine's file."""
        try:
            return cylinder.misfiring()
        except ModelError as exc:
            raise ModelError(file=self.source, element=exc.element, field=exc.field, allowed=exc.allowed,
                             given=exc.given) from None

    def with_misfire(self, cylinder: str) -> "Machine":
        """The machine with ``cylinder`` misfiring (:meth:`Cylinder.misfiring`: its motored tables or misfire
        harmonics), the others firing."""
        names = [c.name for c in self.cylinders]
        if cylinder not in names:
            raise UnknownNameError(f"no cylinder {cylinder!r}; the cylinders are {names}")
        return replace(self, cylinders=tuple(self.misfiring(c) if c.name == cylinder else c for c in self.cylinders))

    def without_tuned_dampers(self) -> "Machine":
        return replace(self, tuned_dampers=())

    @property
    def resolved(self) -> bool:
        """Every coupling has its reference frequency and a hysteretic one its modes
        (:func:`vproto.lumped.twin.resolved` fills the defaults from the lumped twin's modes)."""
        return all(c.reference_frequency is not None and (c.chain_modes or not c.hysteretic) for c in self.couplings)

    def input_files(self) -> dict[str, str]:
        """The files the model read beside its own file (the cylinders' pressure tables), each with the
        SHA-256 of its bytes: what a study's cases and a report's manifest are keyed on, so that an edited
        table never passes for the one a result was computed from."""
        out: dict[str, str] = {}
        for c in self.cylinders:
            for tables in (getattr(c, "pressure", None), getattr(c, "motored_pressure", None)):
                if tables is not None and hasattr(tables, "files"):
                    out.update(tables.files)
        return dict(sorted(out.items()))

    def inertia_of(self, node: str) -> float:
        for i in self.inertias:
            if i.name == node:
                return i.inertia
        for t in self.tuned_dampers:
            if t.name == node:
                return t.ring_inertia
        raise UnknownNameError(node)


def _component(adj: dict[str, list], seed: str) -> set[str]:
    """The nodes reachable from ``seed`` in the adjacency ``adj`` (node -> [(neighbour, ratio)])."""
    group, stack = {seed}, [seed]
    while stack:
        for v, _ in adj[stack.pop()]:
            if v not in group:
                group.add(v)
                stack.append(v)
    return group


def _validate_topology(m: Machine) -> None:
    """Cross-element checks: names, references, connectivity, gear loops."""
    _need("machine", "name", isinstance(m.name, str) and m.name.strip() != "", "a non-empty name", m.name)
    _need("machine", "inertia", len(m.inertias) > 0, "at least one [[inertia]]", "none")
    seen: dict[str, str] = {}
    for kind, items in (("inertia", m.inertias), ("tuned_damper", m.tuned_dampers)):
        for it in items:
            _need(f"[[{kind}]] '{it.name}'", "name", isinstance(it.name, str) and it.name.strip() != "",
                  "a non-empty node name", it.name)
            _need(f"[[{kind}]] '{it.name}'", "name", it.name not in seen,
                  f"a node name not already used by a [[{seen.get(it.name)}]]", it.name)
            seen[it.name] = kind
    nodes = set(seen)
    known = f"one of the nodes {sorted(nodes)}"

    def ref(el: str, fld: str, name: str) -> None:
        _need(el, fld, name in nodes, known, name)

    shaft_names: set[str] = set()
    coupling_names = {c.name for c in m.couplings}
    for s in m.shafts:
        el, fields = f"[[shaft]] '{s.name}'", ("between", "between")
        if isinstance(s, DamperShaft):  # name the element the user wrote
            el, fields = f"[[viscous_damper]] '{s.between[1]}'", ("at", "name")
        elif s.name in coupling_names:
            el = f"[[coupling]] '{s.name}'"
        _need(el, "name", s.name not in shaft_names, "a shaft name not already used", s.name)
        shaft_names.add(s.name)
        _need(el, "between", len(s.between) == 2 and s.between[0] != s.between[1],
              "two different node names", list(s.between))
        for n, fld in zip(s.between, fields):
            ref(el, fld, n)
    for table, pairs in (("gear", m.gears), ("mesh", m.meshes)):  # rigid and elastic gears
        for g in pairs:
            el = f"[[{table}]] '{g.name}'"
            _need(el, "between", len(g.between) == 2 and g.between[0] != g.between[1],
                  "two different node names", list(g.between))
            for n in g.between:
                ref(el, "between", n)
    gear_pairs = {frozenset(g.between) for g in m.gears}
    mesh_nodes: set[str] = set()
    for me in m.meshes:
        el = f"[[mesh]] '{me.name}'"
        _need(el, "between", frozenset(me.between) not in gear_pairs,
              "a pair of nodes without a rigid [[gear]] (a mesh is the elastic gear: give one or the other)",
              list(me.between))
        mesh_nodes.update(me.between)
    bearing_nodes: set[str] = set()
    for br in m.bearings:
        el = f"[[bearing]] at '{br.at}'"
        ref(el, "at", br.at)
        _need(el, "at", br.at in mesh_nodes, f"a node of a [[mesh]] ({sorted(mesh_nodes)})", br.at)
        _need(el, "at", br.at not in bearing_nodes, "a node with no other [[bearing]]", br.at)
        bearing_nodes.add(br.at)
    _validate_driveline(m, nodes, ref)
    cyl_names: set[str] = set()
    for c in m.cylinders:
        el = f"[[cylinder]] '{c.name}'"
        _need(el, "name", c.name not in cyl_names, "a cylinder name not already used", c.name)
        cyl_names.add(c.name)
        ref(el, "at", c.at)
        _need(el, "at", seen.get(c.at) != "tuned_damper", "an [[inertia]] node (a crank throw)", c.at)
    for t in m.tuned_dampers:
        ref(f"[[tuned_damper]] '{t.name}'", "at", t.at)
    _validate_records(m, seen, ref)
    _validate_elements(m, seen, ref)
    if m.governor is not None:
        ref("[governor]", "at", m.governor.at)
    if m.motor is not None:
        ref(f"[motor] at '{m.motor.at}'", "at", m.motor.at)
        if m.motor.stator is not None:
            ref(f"[motor] at '{m.motor.at}'", "stator", m.motor.stator)
            _need(f"[motor] at '{m.motor.at}'", "stator", m.motor.stator != m.motor.at,
                  "a frame node other than the rotor", m.motor.stator)
    if m.scenarios and m.motor is None:
        _need("[[scenario]]", "motor", False, "a [motor] table: scenarios switch the motor", "none")
    if m.cvt_runs is not None:
        cr = m.cvt_runs
        _need("[cvt_runs]", "tyre", any(s.name == cr.tyre for s in m.shafts),
              f"a shaft of the machine ({', '.join(s.name for s in m.shafts)})", cr.tyre)
        _need("[cvt_runs]", "lockup", any(c.name == cr.lockup for c in m.clutches),
              f"a [[clutch]] of the machine ({', '.join(c.name for c in m.clutches) or 'none'})", cr.lockup)
        for name in cr.low_damping_shafts:
            _need("[cvt_runs]", "low_damping_shafts", any(s.name == name for s in m.shafts) and name != cr.tyre,
                  f"shafts of the machine other than the tyres ({', '.join(s.name for s in m.shafts)})", name)
        for what, ok in (("[[variator]]", m.variators), ("[vehicle]", m.vehicle), ("[engine_map]", m.engine_map)):
            _need("[cvt_runs]", "tyre", bool(ok), f"a machine with a {what} (the runs drive it)", "none")
    if m.gear_set is not None:
        gs = m.gear_set
        for fld in ("motor", "compressor", "turbine"):
            ref("[gear_set]", fld, getattr(gs, fld))
        _need("[gear_set]", "coupling", any(s.name == gs.coupling for s in m.shafts),
              f"a shaft of the machine ({', '.join(s.name for s in m.shafts)})", gs.coupling)
        _need("[gear_set]", "motor", bool(m.meshes), "a machine with a [[mesh]] (the gear the runs load)", "none")
        _need("[gear_set]", "full_load_torque", gs.full_load_torque is not None or (
            m.motor is not None and m.motor.rated_power is not None and m.motor.rated_speed is not None),
            "a full-load torque, or a [motor] with rated_power and rated_speed", None)
    seen_scenarios: set[str] = set()
    for sc in m.scenarios:  # each names its result files: one name, one run
        _need(f"[[scenario]] '{sc.name}'", "name", sc.name not in seen_scenarios,
              "a scenario name not already used", sc.name)
        seen_scenarios.add(sc.name)
    a = m.analysis
    for fld, n in (("nose", a.nose), ("flywheel", a.flywheel)):
        if n is not None:
            ref("[analysis]", fld, n)
    if a.twist is not None:
        _need("[analysis]", "twist", len(a.twist) == 2, "two node names", list(a.twist))
        for n in a.twist:
            ref("[analysis]", "twist", n)
    cylinders = {c.name: c for c in m.cylinders}
    for n in a.misfire:
        _need("[analysis]", "misfire", n in cylinders, f"cylinder names, of {sorted(cylinders)}", n)
        _need("[analysis]", "misfire", cylinders[n].can_misfire,
              f"cylinders that can misfire: '{n}' has neither motored_pressure nor misfire_harmonics", n)

    # connectivity over shafts, gears and tuned dampers; gear-loop consistency
    adj: dict[str, list[tuple[str, float | None]]] = {n: [] for n in nodes}
    for s in m.shafts:
        adj[s.between[0]].append((s.between[1], None))
        adj[s.between[1]].append((s.between[0], None))
    for t in m.tuned_dampers:
        adj[t.at].append((t.name, None))
        adj[t.name].append((t.at, None))
    for g in list(m.gears) + list(m.meshes):
        adj[g.between[0]].append((g.between[1], g.ratio))
        adj[g.between[1]].append((g.between[0], 1.0 / g.ratio))
    # the driveline's elements join their nodes whatever their state (an open clutch is still in the train)
    pairs = [(v.input, v.roller) for v in m.variators] + [(v.roller, v.output) for v in m.variators]
    pairs += [tuple(c.between) for c in m.clutches if not c.is_brake]
    pairs += [(p.sun, p.carrier) for p in m.planetaries] + [(p.ring, p.carrier) for p in m.planetaries]
    for a, b in pairs:
        adj[a].append((b, None))
        adj[b].append((a, None))
    reach = _component(adj, m.node_names[0])
    grounded = set(m.grounded_nodes)
    missing = [n for n in m.node_names if n not in reach]
    # nodes apart from the train are allowed when their group is held by a mount (a motor frame)
    rest = set(missing)
    while rest:
        group = _component(adj, next(iter(rest)))
        rest -= group
        if group & grounded:
            missing = [n for n in missing if n not in group]
    _need("machine", "shaft", not missing,
          f"one connected train (every node joined to '{m.node_names[0]}' by shafts, gears or dampers)",
          f"<not connected: {', '.join(missing)}>")
    _, conflict = propagate(m.node_names, links(m))
    if conflict is not None:
        el, needed = conflict
        if isinstance(el, Mesh):
            _need(f"[[mesh]] '{el.name}'", "pitch_radius", False,
                  f"pitch radii whose ratio -r_a/r_b is consistent with the shafts and gears of its loop "
                  f"({needed:.12g}, to a relative {RATIO_TOLERANCE:g}): with any other the train cannot turn",
                  list(el.pitch_radius))
        if isinstance(el, Variator):
            _need(el.element, "ratio", False, f"a held ratio consistent with the shafts and gears of its loop "
                  f"(a stage would need {needed:.12g}, to a relative {RATIO_TOLERANCE:g}): with any other the train "
                  "cannot turn", el.ratio)
        if isinstance(el, (Clutch, Planetary)):
            kind = "clutch" if isinstance(el, Clutch) else "planetary"
            _need(f"[[{kind}]] '{el.name}'", "state" if kind == "clutch" else "ring_teeth", False,
                  f"an element that closes no loop of other ratio (it would need {needed:.12g}, to a relative "
                  f"{RATIO_TOLERANCE:g}): with it "
                  "the train cannot turn", getattr(el, "state", None) or el.ring_teeth)
        if isinstance(el, Gear):
            _need(f"[[gear]] '{el.name}'", "ratio", False,
                  f"a ratio consistent with the shafts and gears of its loop ({needed:.12g}, to a relative "
                  f"{RATIO_TOLERANCE:g}): with any other "
                  "the train cannot turn", el.ratio)
        _need(f"[[shaft]] '{el.name}'", "between", False,
              "a shaft that closes no loop through gears whose ratios multiply to other than 1 "
              "(the train could not turn)", list(el.between))


def _validate_elements(m: Machine, seen: dict[str, str], ref) -> None:
    """The elements of the protocol: their nodes known, their coordinates new names."""
    coords: set[str] = set()
    shaft_names = {s.name for s in m.shafts} | {d.name for d in m.distributed_shafts}
    taken = {n: "a node" for n in seen} | {s: "a [[shaft]]" for s in shaft_names} | {
        c.name: "a [[coupling]]" for c in m.couplings}
    for e in m.elements:  # one name, one element: its probes, kernel records and MJCF bodies are named by it
        _need(e.label, "name", e.name not in taken,
              f"a name no other element of the model has ({taken.get(e.name, '')} is named {e.name!r} too)", e.name)
        taken[e.name] = e.label
    for e in m.elements:
        el = e.label
        for fld, node in e.nodes():
            ref(el, fld, node)
        for fld, shaft in e.shafts():
            _need(el, fld, shaft in shaft_names, f"a [[shaft]] of the machine ({', '.join(sorted(shaft_names))})",
                  shaft)
        for c in e.coordinates():
            _need(el, "name", c.name not in seen and c.name not in coords,
                  "a name whose coordinates are new (not a node's or another element's)", e.name)
            coords.add(c.name)


def _validate_driveline(m: Machine, nodes: set[str], ref) -> None:
    """Variators, clutches, planetaries and the vehicle against the nodes."""
    if any(c.is_brake for c in m.clutches):
        _need("machine", "inertia", GROUND not in nodes, f'no node named "{GROUND}" with a brake (a [[clutch]] '
              f'between = [node, "{GROUND}"]: the casing)', GROUND)
    names: set[str] = set()
    for v in m.variators:
        _need(v.element, "name", v.name not in names, "a variator name not already used", v.name)
        names.add(v.name)
        for f in ("input", "roller", "output"):
            ref(v.element, f, getattr(v, f))
    names = set()
    for c in m.clutches:
        el = f"[[clutch]] '{c.name}'"
        _need(el, "name", c.name not in names, "a clutch name not already used", c.name)
        names.add(c.name)
        ref(el, "between", c.between[0])
        if not c.is_brake:
            ref(el, "between", c.between[1])
    names = set()
    members: dict[str, str] = {}
    for p in m.planetaries:
        el = f"[[planetary]] '{p.name}'"
        _need(el, "name", p.name not in names, "a planetary name not already used", p.name)
        names.add(p.name)
        for f in ("sun", "ring", "carrier"):
            n = getattr(p, f)
            ref(el, f, n)
            _need(el, f, n not in members, f"a node of no other planetary set (it is in '{members.get(n)}')", n)
            members[n] = p.name
    if m.vehicle is not None:
        el = f"[vehicle] '{m.vehicle.name}'"
        _need(el, "name", m.vehicle.name in nodes and m.inertia_of(m.vehicle.name) == m.vehicle.inertia,
              f"its node as an Inertia of mass * wheel_radius^2 = {m.vehicle.inertia:.6g} kg*m^2 "
              "(the model file adds it)", m.vehicle.name)
    if m.engine_map is not None:
        ref(f"[engine_map] at '{m.engine_map.at}'", "at", m.engine_map.at)


def _validate_records(m: Machine, seen: dict[str, str], ref) -> None:
    """Couplings, viscous dampers, loads and compressor cylinders against the elements that represent them."""
    shafts = {s.name: s for s in m.shafts}
    names: set[str] = set()
    for c in m.couplings:
        el = f"[[coupling]] '{c.name}'"
        _need(el, "name", c.name not in names, "a coupling name not already used", c.name)
        names.add(c.name)
        _need(el, "between", len(c.between) == 2 and c.between[0] != c.between[1],
              "two different node names", list(c.between))
        for n in c.between:
            ref(el, "between", n)
        s = shafts.get(c.name)
        _need(el, "name", s is not None and not isinstance(s, DamperShaft),
              "a coupling with its shaft of the same name in Machine.shafts (use vproto.lumped.twin.with_couplings)",
              c.name)
        _need(el, "between", tuple(s.between) == tuple(c.between), f"the between of its shaft {list(s.between)}",
              list(c.between))
        _need(el, "stiffness", s.stiffness == c.stiffness, f"the stiffness of its shaft ({s.stiffness:.6g} N*m/rad)",
              c.stiffness)
        _need(el, "allowable_torque", s.allowable_torque == c.allowable_torque,
              f"the allowable torque of its shaft ({s.allowable_torque!r} N*m)", c.allowable_torque)
        if c.reference_frequency is None:  # unresolved (vproto.lumped.twin.resolved): its shaft undamped
            _need(el, "relative_damping", s.damping == 0.0, "its shaft undamped until the reference frequency is "
                  "resolved (vproto.lumped.twin.resolved)", s.damping)
            continue
        want = c.damping
        _need(el, "relative_damping", abs(s.damping - want) <= 1e-12 * max(want, 1e-300) or s.damping == want,
              f"its shaft damping to be psi k / (2 pi w_ref) = {want:.9g} N*m*s/rad", s.damping)
    rings: set[str] = set()
    for v in m.viscous_dampers:
        el = f"[[viscous_damper]] '{v.name}'"
        ref(el, "at", v.at)
        _need(el, "at", seen.get(v.at) == "inertia" and v.at not in rings and v.at != v.name,
              "an [[inertia]] node (the damper housing)", v.at)
        _need(el, "name", v.name in seen and v.name not in rings,
              "the ring node as an Inertia of the machine (use ViscousDamper.elements())", v.name)
        rings.add(v.name)
        _need(el, "ring_inertia", m.inertia_of(v.name) == v.ring_inertia,
              f"the inertia of its ring node ({m.inertia_of(v.name):.6g} kg*m^2)", v.ring_inertia)
        s = shafts.get(v.shaft_name)
        _need(el, "name", isinstance(s, DamperShaft) and tuple(s.between) == (v.at, v.name)
              and s.stiffness == v.stiffness and s.damping == v.damping,
              f"its fluid DamperShaft '{v.shaft_name}' between ['{v.at}', '{v.name}'] with the same stiffness "
              "and damping (use ViscousDamper.elements())", v.name)
        others = [x.name for x in m.shafts if v.name in x.between and x.name != v.shaft_name]
        others += [g.name for g in m.gears if v.name in g.between]
        others += [c.name for c in m.cylinders if c.at == v.name]
        others += [t.name for t in m.tuned_dampers if t.at == v.name]
        _need(el, "name", not others, "a ring joined only to its housing (by the damper fluid)",
              f"<ring '{v.name}' also on {', '.join(others)}>")
    for s in m.shafts:
        if isinstance(s, DamperShaft):
            _need(f"[[shaft]] '{s.name}'", "name", any(v.shaft_name == s.name for v in m.viscous_dampers),
                  "a DamperShaft that belongs to a ViscousDamper of the machine", s.name)
    for d in m.distributed_shafts:
        el = f"[[shaft]] '{d.name}'"
        pairs = list(zip(d.nodes[:-1], d.nodes[1:]))
        _need(el, "elements", len(d.elements) == len(pairs) == len(d.element_inertias) and all(
            e in shafts and tuple(shafts[e].between) == p for e, p in zip(d.elements, pairs))
            and all(seen.get(n) == "inertia" for n in d.nodes) and d.mass_model in ("consistent", "lumped"),
            "element shafts and station inertias of the machine as vproto.model.shaft_geometry.expand makes them",
            list(d.elements))
    comp = [c for c in m.cylinders if c.compressor is not None]
    if comp:
        _need("[analysis]", "strokes", m.analysis.strokes == 2,
              f"2 for a machine with compressor cylinders ('{comp[0].name}' has load = 'compressor': "
              "a 360 deg cycle, integer orders)", m.analysis.strokes)
