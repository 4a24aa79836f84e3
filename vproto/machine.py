"""The machine description: frozen, typed, SI inside.

A :class:`Machine` is what a model file (:mod:`vproto.modelfile`) or a Python
script produces and what every engine (lumped twin, MuJoCo build) consumes.
All angles are radians, all speeds rad/s, every other quantity SI.

Sign convention (one for everything): every node turns about the same
positive axis; a positive torque accelerates a node in the positive sense; a
shaft ``between = [a, b]`` carries the torque ``k (θa − θb) + c (θ̇a − θ̇b)``
(positive when ``a`` leads ``b``); a gear ``between = [a, b]`` imposes
``θb = ratio · θa``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Optional

from vproto.errors import ModelError

if TYPE_CHECKING:  # pragma: no cover
    from vproto.pressure import PressureTables


def _need(element: str, field: str, ok: bool, allowed: str, given: object) -> None:
    if not ok:
        raise ModelError(file=None, element=element, field=field, allowed=allowed, given=given)


def _pos(element: str, field: str, v: float, what: str, unit: str) -> None:
    _need(element, field, isinstance(v, (int, float)) and math.isfinite(v) and v > 0,
          f"a positive {what} [{unit}]", v)


def _nonneg(element: str, field: str, v: float, what: str, unit: str) -> None:
    _need(element, field, isinstance(v, (int, float)) and math.isfinite(v) and v >= 0,
          f"a {what} >= 0 [{unit}]", v)

__all__ = [
    "Inertia",
    "Shaft",
    "Damper",
    "Gear",
    "Excitation",
    "Cylinder",
    "TunedDamper",
    "Governor",
    "AnalysisSettings",
    "Machine",
]


@dataclass(frozen=True, kw_only=True)
class Inertia:
    """A lumped rotating inertia (a node of the train)."""

    name: str
    inertia: float  # [kg m^2], > 0

    def __post_init__(self) -> None:
        _pos(f"[[inertia]] '{self.name}'", "inertia", self.inertia, "inertia", "kg*m^2")


@dataclass(frozen=True, kw_only=True)
class Shaft:
    """Massless torsional spring with relative viscous damping between two nodes."""

    name: str
    between: tuple[str, str]
    stiffness: float  # [N m/rad], > 0
    damping: float = 0.0  # [N m s/rad], >= 0 (relative: acts on θ̇a − θ̇b)

    def __post_init__(self) -> None:
        el = f"[[shaft]] '{self.name}'"
        _pos(el, "stiffness", self.stiffness, "torsional stiffness", "N*m/rad")
        _nonneg(el, "damping", self.damping, "relative damping", "N*m*s/rad")


@dataclass(frozen=True, kw_only=True)
class Damper:
    """Absolute viscous damper from a node to a reference turning at the mean speed."""

    at: str
    damping: float  # [N m s/rad], >= 0

    def __post_init__(self) -> None:
        _nonneg(f"[[damper]] at '{self.at}'", "damping", self.damping, "damping", "N*m*s/rad")


@dataclass(frozen=True, kw_only=True)
class Gear:
    """Rigid gear mesh: ``θb = ratio · θa`` (ratio = speed of b / speed of a)."""

    between: tuple[str, str]
    ratio: float  # non-zero; negative for an external mesh if the user wants the sense reversed

    def __post_init__(self) -> None:
        _need(f"[[gear]] '{self.name}'", "ratio",
              isinstance(self.ratio, (int, float)) and math.isfinite(self.ratio) and self.ratio != 0,
              "a non-zero speed ratio (speed of b / speed of a)", self.ratio)

    @property
    def name(self) -> str:
        return f"gear {self.between[0]}-{self.between[1]}"


@dataclass(frozen=True, kw_only=True)
class Excitation:
    """Harmonic torque ``amplitude · cos(order · θ + phase)`` at a node (θ: crank angle)."""

    at: str
    order: float  # per crank revolution, > 0
    amplitude: float  # [N m]
    phase: float = 0.0  # [rad]

    def __post_init__(self) -> None:
        el = f"[[excitation]] at '{self.at}' order {self.order:g}" if isinstance(self.order, (int, float)) \
            else f"[[excitation]] at '{self.at}'"
        _pos(el, "order", self.order, "order (per crank revolution)", "1")
        _need(el, "amplitude", isinstance(self.amplitude, (int, float)) and math.isfinite(self.amplitude),
              "a finite torque amplitude [N*m]", self.amplitude)


@dataclass(frozen=True, kw_only=True)
class Cylinder:
    """One slider-crank unit acting on the throw node ``at``.

    ``tdc_angle`` is the crank angle of this cylinder's firing TDC; the
    cylinder's local crank angle is ``θ − tdc_angle``.  The kinematic offset
    is ``offset + pin_offset`` (crank axis to the line of the piston pin).
    """

    name: str
    at: str
    bore: float  # [m]
    throw: float  # crank radius r [m]
    rod_length: float  # l [m], > throw + |e|
    reciprocating_mass: float  # [kg]
    tdc_angle: float  # [rad]
    offset: float = 0.0  # [m]
    pin_offset: float = 0.0  # [m]
    damping: float = 0.0  # cylinder damping to the mean-speed reference [N m s/rad]
    pressure: Optional["PressureTables"] = None
    motored_pressure: Optional["PressureTables"] = None  # trace of a misfiring cylinder (time domain)

    def __post_init__(self) -> None:
        el = f"[[cylinder]] '{self.name}'"
        _pos(el, "bore", self.bore, "bore", "m")
        _pos(el, "throw", self.throw, "crank throw (radius)", "m")
        _pos(el, "rod_length", self.rod_length, "rod length", "m")
        _nonneg(el, "reciprocating_mass", self.reciprocating_mass, "reciprocating mass", "kg")
        _nonneg(el, "damping", self.damping, "cylinder damping", "N*m*s/rad")
        e = abs(self.offset + self.pin_offset)
        _need(el, "rod_length", self.rod_length > self.throw + e,
              f"a rod longer than throw + |offset + pin_offset| = {self.throw + e:.6g} m",
              self.rod_length)

    @property
    def piston_area(self) -> float:
        return math.pi * self.bore**2 / 4.0

    @property
    def eccentricity(self) -> float:
        """Kinematic offset e = offset + pin_offset [m]."""
        return self.offset + self.pin_offset

    @property
    def mean_inertia(self) -> float:
        """Classical mean reciprocating inertia ``Mrec r² / 2`` [kg m^2]."""
        return self.reciprocating_mass * self.throw**2 / 2.0


@dataclass(frozen=True, kw_only=True)
class TunedDamper:
    """Tuned rubber damper: a ring inertia on node ``at`` through a rubber element.

    Give either ``tuning_ratio`` (ring frequency / first flexible mode of the
    train without any tuned damper) or ``stiffness``.  The rubber's loss factor
    is ``1 / dynamic_magnifier``: complex stiffness ``k (1 + i/M)`` in the
    frequency domain, equivalent viscous ``c = k / (M ω_d)`` (ω_d the ring's
    tuned frequency ``sqrt(k / I_ring)``) in the time domain and damped modes.
    """

    name: str  # the ring node's name
    at: str
    ring_inertia: float  # [kg m^2]
    dynamic_magnifier: float  # M > 0
    tuning_ratio: Optional[float] = None
    stiffness: Optional[float] = None  # [N m/rad]

    def __post_init__(self) -> None:
        el = f"[[tuned_damper]] '{self.name}'"
        _pos(el, "ring_inertia", self.ring_inertia, "ring inertia", "kg*m^2")
        _pos(el, "dynamic_magnifier", self.dynamic_magnifier, "dynamic magnifier (1/loss factor)", "1")
        _need(el, "tuning_ratio", (self.tuning_ratio is None) != (self.stiffness is None),
              "exactly one of 'tuning_ratio' and 'stiffness'",
              "both" if self.tuning_ratio is not None else "neither")
        if self.tuning_ratio is not None:
            _pos(el, "tuning_ratio", self.tuning_ratio, "tuning ratio", "1")
        else:
            _pos(el, "stiffness", self.stiffness, "rubber stiffness", "N*m/rad")


@dataclass(frozen=True, kw_only=True)
class Governor:
    """Mean-speed governor at node ``at`` for the time domain.

    A torsional spring and damper to a driver turning at the reference speed:
    ``T = stiffness (θ_ref − θ) + damping (Ω_ref − ω)``.  This is also the PI
    speed governor ``T = kp (Ω_ref − ω) + ki ∫(Ω_ref − ω) dt`` with
    ``kp = damping`` and ``ki = stiffness``.
    """

    at: str
    stiffness: float  # [N m/rad] (PI: ki)
    damping: float  # [N m s/rad] (PI: kp)

    def __post_init__(self) -> None:
        el = f"[governor] at '{self.at}'"
        _nonneg(el, "stiffness", self.stiffness, "governor stiffness (ki)", "N*m/rad")
        _nonneg(el, "damping", self.damping, "governor damping (kp)", "N*m*s/rad")
        _need(el, "stiffness", self.stiffness > 0 or self.damping > 0,
              "a governor with stiffness (ki) or damping (kp) > 0", "both zero")


@dataclass(frozen=True, kw_only=True)
class AnalysisSettings:
    """Report and analysis settings (``[analysis]`` table of the model file)."""

    max_order: float = 12.0  # highest cylinder order analysed by default
    harmonics_points: int = 720  # samples per 720 deg cycle for the harmonic analysis
    nose: Optional[str] = None  # node whose motion is checked against the limit (default: first inertia)
    flywheel: Optional[str] = None  # node for the speed variation (default: the largest inertia)
    twist: Optional[tuple[str, str]] = None  # crank twist = θa − θb (default: nose, flywheel)
    nose_limit: float = math.radians(0.15)  # [rad] per order
    strokes: int = 4  # 4-stroke: cycle of 720 deg, half orders; 2-stroke: 360 deg
    sweep_rpm: tuple[float, float, float] = (750.0, 6500.0, 250.0)  # start, stop (included), step [rev/min]
    time_domain: bool = False  # `vproto run` adds the time-domain studies (comparison, run-up, misfire, rerun)

    def __post_init__(self) -> None:
        el = "[analysis]"
        _pos(el, "max_order", self.max_order, "highest order", "1")
        _need(el, "harmonics_points", isinstance(self.harmonics_points, int) and self.harmonics_points >= 64,
              "an integer >= 64", self.harmonics_points)
        _pos(el, "nose_limit", self.nose_limit, "amplitude limit", "rad")
        _need(el, "strokes", self.strokes in (2, 4), "2 or 4", self.strokes)
        a, b, c = self.sweep_rpm
        _need(el, "sweep_rpm", 0 < a <= b and c > 0,
              "[start, stop, step] in rev/min with 0 < start <= stop and step > 0", list(self.sweep_rpm))


@dataclass(frozen=True, kw_only=True)
class Machine:
    """A drive train: nodes, elements, excitations and settings."""

    name: str
    inertias: tuple[Inertia, ...]
    shafts: tuple[Shaft, ...] = ()
    dampers: tuple[Damper, ...] = ()
    gears: tuple[Gear, ...] = ()
    excitations: tuple[Excitation, ...] = ()
    cylinders: tuple[Cylinder, ...] = ()
    tuned_dampers: tuple[TunedDamper, ...] = ()
    analysis: AnalysisSettings = field(default_factory=AnalysisSettings)
    governor: Optional[Governor] = None
    source: Optional[str] = None  # the model file it came from, if any

    def __post_init__(self) -> None:
        try:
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
        """Nodes in the order to draw them along the train: each tuned-damper ring
        next to its hub, on the outside when the hub is the first node."""
        order = [i.name for i in self.inertias]
        for t in self.tuned_dampers:
            k = order.index(t.at)
            order.insert(k if k == 0 else k + 1, t.name)
        return tuple(order)

    @property
    def nose(self) -> str:
        return self.analysis.nose or self.inertias[0].name

    @property
    def flywheel(self) -> str:
        if self.analysis.flywheel:
            return self.analysis.flywheel
        return max(self.inertias, key=lambda i: i.inertia).name

    @property
    def twist_nodes(self) -> tuple[str, str]:
        return self.analysis.twist or (self.nose, self.flywheel)

    @property
    def cycle_angle(self) -> float:
        """Length of the working cycle [rad]: 4π for 4-stroke, 2π for 2-stroke."""
        return 2.0 * math.pi * self.analysis.strokes / 2.0

    def without_tuned_dampers(self) -> "Machine":
        from dataclasses import replace

        return replace(self, tuned_dampers=())

    def inertia_of(self, node: str) -> float:
        for i in self.inertias:
            if i.name == node:
                return i.inertia
        for t in self.tuned_dampers:
            if t.name == node:
                return t.ring_inertia
        raise KeyError(node)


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
    for s in m.shafts:
        el = f"[[shaft]] '{s.name}'"
        _need(el, "name", s.name not in shaft_names, "a shaft name not already used", s.name)
        shaft_names.add(s.name)
        _need(el, "between", len(s.between) == 2 and s.between[0] != s.between[1],
              "two different node names", list(s.between))
        for n in s.between:
            ref(el, "between", n)
    for g in m.gears:
        el = f"[[gear]] '{g.name}'"
        _need(el, "between", len(g.between) == 2 and g.between[0] != g.between[1],
              "two different node names", list(g.between))
        for n in g.between:
            ref(el, "between", n)
    for d in m.dampers:
        ref(f"[[damper]] at '{d.at}'", "at", d.at)
    for x in m.excitations:
        ref(f"[[excitation]] at '{x.at}'", "at", x.at)
    cyl_names: set[str] = set()
    for c in m.cylinders:
        el = f"[[cylinder]] '{c.name}'"
        _need(el, "name", c.name not in cyl_names, "a cylinder name not already used", c.name)
        cyl_names.add(c.name)
        ref(el, "at", c.at)
        _need(el, "at", seen.get(c.at) != "tuned_damper", "an [[inertia]] node (a crank throw)", c.at)
    for t in m.tuned_dampers:
        ref(f"[[tuned_damper]] '{t.name}'", "at", t.at)
    if m.governor is not None:
        ref("[governor]", "at", m.governor.at)
    a = m.analysis
    for fld, n in (("nose", a.nose), ("flywheel", a.flywheel)):
        if n is not None:
            ref("[analysis]", fld, n)
    if a.twist is not None:
        _need("[analysis]", "twist", len(a.twist) == 2, "two node names", list(a.twist))
        for n in a.twist:
            ref("[analysis]", "twist", n)

    # connectivity over shafts, gears and tuned dampers; gear-loop consistency
    adj: dict[str, list[tuple[str, float | None]]] = {n: [] for n in nodes}
    for s in m.shafts:
        adj[s.between[0]].append((s.between[1], None))
        adj[s.between[1]].append((s.between[0], None))
    for t in m.tuned_dampers:
        adj[t.at].append((t.name, None))
        adj[t.name].append((t.at, None))
    for g in m.gears:
        adj[g.between[0]].append((g.between[1], g.ratio))
        adj[g.between[1]].append((g.between[0], 1.0 / g.ratio))
    first = m.node_names[0]
    reach = {first}
    stack = [first]
    while stack:
        u = stack.pop()
        for v, _ in adj[u]:
            if v not in reach:
                reach.add(v)
                stack.append(v)
    missing = [n for n in m.node_names if n not in reach]
    _need("machine", "shaft", not missing,
          f"one connected train (every node joined to '{first}' by shafts, gears or dampers)",
          f"<not connected: {', '.join(missing)}>")
    factor: dict[str, float] = {}
    for start in m.node_names:
        if start in factor:
            continue
        factor[start] = 1.0
        stack = [start]
        while stack:
            u = stack.pop()
            for g in m.gears:
                for x, y, r in ((g.between[0], g.between[1], g.ratio), (g.between[1], g.between[0], 1 / g.ratio)):
                    if x != u:
                        continue
                    want = factor[u] * r
                    if y in factor:
                        _need(f"[[gear]] '{g.name}'", "ratio",
                              abs(factor[y] - want) <= 1e-9 * max(abs(want), abs(factor[y])),
                              f"a ratio consistent with the other gears of its loop ({want / factor[u]:.6g})",
                              g.ratio)
                    else:
                        factor[y] = want
                        stack.append(y)
