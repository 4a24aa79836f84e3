"""Parameter studies on any model file: crank and drive trains, the air engine (``vproto study``).

A study varies model-file values (*factors*), runs every case of a design through the one
resumable case runner (:func:`vproto.studies.doe.run_cases`: per-case atomic records,
resume, failed cases recorded, serial / local processes / Dask) and evaluates named
*objectives* (:data:`OBJECTIVES`) of each case.

**Factors** address a value of the model file in the file's own terms:

- ``table.element.field`` for an array of tables: ``tuned_damper.damper_ring.tuning_ratio``,
  ``shaft.K2.stiffness``, ``coupling.coupling.stiffness``, ``scenario.start_loaded.duration``.
  The element is found by its ``name``; an element without one (``[[damper]]``, ``[[mount]]``,
  ``[[load]]``, ``[[excitation]]``) by its ``at`` node when that is unique
  (``damper.nose.damping``), or by its position in the file counted from 0
  (``damper.0.damping``; error messages count from #1). An element name with dots is written
  whole: the table is the first part and the field the last.
- ``table.field`` for a single table: ``analysis.nose_limit``, ``motor.rated_power``,
  ``governor.frequency``.

Only scalar fields (numbers with units, integers, true/false, text) can be varied; a field the
element does not set yet (a default) may be varied too.

**Levels** (``FIELD=LEVELS``) are written as in the file: bare numbers are SI (radians for
angles), strings carry units. ``a,b,c`` is a list (``1e6,2e6``, ``"1 MN*m/rad,2 MN*m/rad"``;
a unit after the last of bare numbers applies to all: ``1,2,3 MN*m/rad``), ``START:STOP:N`` are
N evenly spaced values, STOP included (``0.8:1.0:5``, ``1:3:5 MN*m/rad``); text and true/false
levels are lists. Every case puts its values into the parsed TOML document and builds the
machine with the normal loader (:mod:`vproto.model.files`), so a bad value fails that case with
the loader's message (file, element, field, allowed range, value) and the others go on.

**Designs**: ``full`` (every combination, first factor slowest), ``taguchi`` (the smallest
orthogonal array of :mod:`vproto.studies.doe` holding the level counts, with dummy levels if
needed), ``lhs`` (a Latin hypercube of N cases over each numeric factor's range from its
smallest to its largest level, from pyDOE3's ``lhs`` with the ``maximin`` criterion, seeded)
and ``random`` (N cases uniform over the same ranges, ``numpy.random.default_rng(seed)``). A
factor of text or true/false levels takes the level of the stratum its unit coordinate falls in.

The values of a case are the model-file values (``changes``); results report them in SI.
``fixed`` (``--set FIELD=VALUE``) holds a value in every case (it enters the case id).

**The air engine** is a model like the others: its factors are the fields of its machine file
(``air_cylinder.cylinder.supply_pressure``, ``air_valve.intake.advance``, ``crank_load.crank_load.load_linear``,
``air_engine_runs.duration``), its objectives the steady indicators of one run (``ideal_power_w``,
``efficiency``, ...;
:mod:`vproto.studies.air_engine_case`). ``vproto doe`` is a preset of this study
(:func:`vproto.studies.air_engine.timing_plan`).

**Analysis steps** (:mod:`vproto.studies.analysis`, ``--analysis grey_relational``) run on the
finished cases: the grey relational grade of the objectives, its ranking and main effects.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import math
import re
import sys
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from vproto.errors import DesignError, ModelError, OptionError, UnknownNameError
from vproto.results.param_study import ParamStudyResult
from vproto.studies import air_engine_case
from vproto.studies.air_engine_case import OBJECTIVES as AIR_ENGINE_OBJECTIVES
from vproto.studies.analysis import GreyRelational

__all__ = [
    "OBJECTIVES", "DESIGNS", "Factor", "Objective", "StudyPlan", "plan_study", "parameter_study", "run_plan",
    "study_case", "parse_factor", "parse_levels", "den_hartog", "objective_names", "MAX_CASES",
]

DESIGNS = ("full", "taguchi", "lhs", "random")
MAX_CASES = 100_000  #: the most cases one study may have (a full factorial grows fast)
_NUM = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_NUM_UNIT_RE = re.compile(rf"^\s*({_NUM})\s*([^\s\d+\-.:,][^:,]*?)?\s*$")
_SCALAR_KINDS = ("str", "bool", "int", "prefix")


# --------------------------------------------------------------------------------------------
# factors
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Factor:
    """One varied model-file value and its levels.

    ``levels`` are the values as written into the file (numbers SI, strings with units, text,
    true/false); ``si`` the same in SI (what results report); ``unit`` the unit the levels were
    given in (``None``: SI), ``si_unit`` the SI unit of the field's kind (``""`` for text).
    """

    field: str  #: as given: ``table.element.field`` or ``table.field``
    table: str
    index: int | None  #: position of the element in its [[table]] array (None: a single [table])
    key: str
    element: str  #: how the loader names the element in messages
    kind: str  #: the field's unit kind (vproto.units.DIMENSIONS) or int / bool / str
    levels: tuple
    si: tuple
    unit: str | None
    si_unit: str

    @property
    def numeric(self) -> bool:
        return self.kind not in ("str", "bool", "prefix")

    @property
    def range_si(self) -> tuple[float, float]:
        return (float(min(self.si)), float(max(self.si))) if self.numeric else (0.0, 0.0)

    def file_value(self, x: float) -> Any:
        """The file value of a numeric factor at ``x`` in the levels' unit (a Latin-hypercube point)."""
        if self.kind == "int":
            return int(round(x))
        if self.unit is None:
            return float(x)
        return f"{float(x)!r} {self.unit}"


def _doc_tables() -> tuple[dict, tuple[str, ...], tuple[str, ...]]:
    from vproto.model.files import SINGLE, TABLES

    arrays = tuple(k for k in TABLES if k not in SINGLE)
    return TABLES, arrays, SINGLE


def _element_label(table: str, index: int, entry: dict) -> str:
    name = entry.get("name")
    if isinstance(name, str) and name.isprintable():
        return f"[[{table}]] '{name}'"
    at = entry.get("at")
    tail = f" (at '{at}')" if isinstance(at, str) and at.isprintable() else ""
    return f"[[{table}]] #{index + 1}{tail}"


def _field_error(option: str, text: str, allowed: str) -> OptionError:
    return OptionError(option, allowed, text)


def resolve_field(doc: Mapping[str, Any], text: str, *,
                  option: str = "--vary") -> tuple[str, int | None, str, str, Any]:
    """``(table, index, key, element label, spec)`` of a factor address in the parsed model file ``doc``."""
    from vproto.model.fields import keys

    tables, arrays, single = _doc_tables()
    parts = text.split(".")
    if len(parts) < 2 or not all(parts):
        raise _field_error(option, text, "FIELD=LEVELS with FIELD as table.element.field (arrays of tables, e.g. "
                           "shaft.K2.stiffness) or table.field (single tables, e.g. motor.rated_power)")
    table, key = parts[0], parts[-1]
    middle = ".".join(parts[1:-1])
    if table not in tables:
        raise _field_error(option, text, f"a table of the model file as the first part, one of {sorted(tables)}")
    decl = keys(*tables[table])
    if table in single:
        if middle:
            raise _field_error(option, text, f"[{table}] is a single table: address its fields as {table}.FIELD")
        if table not in doc and table != "analysis":
            raise _field_error(option, text, f"a table the model file has ([{table}] is not in it)")
        index, element = None, f"[{table}]"
    else:
        entries = doc.get(table, [])
        if not isinstance(entries, list) or not entries:
            raise _field_error(option, text, f"an element of a [[{table}]] array in the model file (it has none)")
        if not middle:
            raise _field_error(option, text, f"table.element.field for the [[{table}]] array: the element by its "
                               "name, its 'at' node or its position from 0, e.g. "
                               f"{table}.{_element_key(entries, 0)}.{key}")
        index = _find_element(entries, table, middle, text, option)
        element = _element_label(table, index, entries[index])
    spec = decl.get(key)
    if spec is None or not spec.in_file:
        fields_ = sorted(k for k, s in decl.items() if s.in_file)
        raise _field_error(option, text, f"a field of {element}, one of {fields_}")
    if key in ("name", "at", "between"):
        raise _field_error(option, text, f"a value of {element}, not its '{key}' (the names the study finds it by)")
    from vproto.units import DIMENSIONS

    if spec.kind not in DIMENSIONS and spec.kind not in _SCALAR_KINDS:
        raise _field_error(option, text, f"a scalar field (number with unit, integer, true/false or text); "
                           f"'{key}' of {element} is a {spec.kind}")
    return table, index, key, element, spec


def _element_key(entries: list, i: int) -> str:
    e = entries[i] if isinstance(entries[i], dict) else {}
    return str(e.get("name") or e.get("at") or i)


def _find_element(entries: list, table: str, middle: str, text: str, option: str) -> int:
    named = [i for i, e in enumerate(entries) if isinstance(e, dict) and e.get("name") == middle]
    if len(named) == 1:
        return named[0]
    at = [i for i, e in enumerate(entries) if isinstance(e, dict) and "name" not in e and e.get("at") == middle]
    if len(at) == 1:
        return at[0]
    if len(at) > 1:
        raise _field_error(option, text, f"one [[{table}]] element: {len(at)} are at '{middle}', address one by "
                           f"its position from 0 ({', '.join(f'{table}.{i}' for i in at)})")
    if re.fullmatch(r"\d+", middle) and int(middle) < len(entries):
        return int(middle)
    known = [_element_key(entries, i) for i in range(len(entries))]
    raise _field_error(option, text, f"an element of [[{table}]] by name, 'at' node or position 0..{len(entries) - 1}"
                       f" (the file has {known})")


def parse_levels(text: str, kind: str, *, option: str = "--vary", field: str = "") -> tuple[list, str | None]:
    """The levels of ``FIELD=LEVELS`` as file values, and the unit they were given in (None: bare SI numbers)."""
    where = f"{field}={text}" if field else text
    text = text.strip().strip("'\"").strip()
    if not text:
        raise OptionError(option, "levels after '=': a list a,b,c or START:STOP:N", where)
    if kind == "bool":
        out = []
        for part in text.split(","):
            p = part.strip().lower()
            if p not in ("true", "false"):
                raise OptionError(option, "true/false levels such as true,false", where)
            out.append(p == "true")
        return out, None
    if kind in ("str", "prefix"):
        return [p.strip().strip("'\"") for p in text.split(",") if p.strip()], None
    if text.count(":") == 2:
        a, b, n = (p.strip().strip("'\"") for p in text.split(":"))
        mn = _NUM_UNIT_RE.match(n)
        if not mn:
            raise OptionError(option, "START:STOP:N with N a whole number of levels >= 1 (STOP included)", where)
        n_text, unit = mn.group(1), (mn.group(2) or "").strip() or None
        ma, mb = _NUM_UNIT_RE.match(a), _NUM_UNIT_RE.match(b)
        if not (ma and mb) or not re.fullmatch(r"\d+", n_text) or not 1 <= int(n_text) <= MAX_CASES:
            raise OptionError(option, "START:STOP:N with numbers START and STOP (a unit after either or after N) "
                              "and N a whole number of levels from 1", where)
        units = {u.strip() for u in (ma.group(2), mb.group(2), unit) if u and u.strip()}
        if len(units) > 1:
            raise OptionError(option, "START:STOP:N in one unit", where, f"units {sorted(units)}")
        unit = units.pop() if units else None
        lo, hi, count = float(ma.group(1)), float(mb.group(1)), int(n_text)
        # evenly spaced, rounded to 12 digits so that 0.8:1.0:5 gives 0.85, not 0.8500000000000001
        vals = np.array([float(f"{lo + (hi - lo) * i / (count - 1):.12g}") for i in range(count)]) \
            if count > 1 else np.array([lo])
        if kind == "int" and (unit is not None or not np.all(vals == np.round(vals))):
            raise OptionError(option, "whole-number levels for an integer field", where)
        return [_file_number(v, unit, kind == "int") for v in vals], unit
    items = [p.strip().strip("'\"") for p in text.split(",")]
    if any(not p for p in items):
        raise OptionError(option, "a list a,b,c of numbers (SI) or numbers with units", where)
    parsed = []
    for p in items:
        m = _NUM_UNIT_RE.match(p)
        if not m:
            raise OptionError(option, "a list a,b,c of numbers (SI) or numbers with units, e.g. 1e6,2e6 or "
                              "'1 MN*m/rad,2 MN*m/rad', or START:STOP:N", where)
        parsed.append((m.group(1), (m.group(2) or "").strip() or None))
    if parsed[-1][1] is not None and all(u is None for _, u in parsed[:-1]):
        parsed = [(x, parsed[-1][1]) for x, _ in parsed]  # a trailing unit applies to every bare number
    units = {u for _, u in parsed}
    unit = units.pop() if len(units) == 1 else "mixed"
    out = []
    for x, u in parsed:
        if kind == "int":
            if u is not None or not re.fullmatch(r"[+-]?\d+", x):
                raise OptionError(option, "whole numbers for an integer field", where)
            out.append(int(x))
        elif u is None:
            out.append(float(x))
        else:
            out.append(f"{x} {u}")
    return out, (None if unit == "mixed" else unit)


def _file_number(v: float, unit: str | None, ints: bool) -> Any:
    if ints:
        return int(round(float(v)))
    v = float(v)
    return v if unit is None else f"{v!r} {unit}"


def _si(value: Any, kind: str) -> Any:
    from vproto.units import DIMENSIONS, to_si

    if kind in DIMENSIONS:
        try:
            return float(to_si(value, kind))
        except (ValueError, TypeError):
            return None  # a level the loader will refuse: the case fails with its message
    return value


def parse_factor(doc: Mapping[str, Any], text: str, *, option: str = "--vary") -> Factor:
    """A :class:`Factor` from ``FIELD=LEVELS`` against the parsed model file ``doc``."""
    from vproto.units import DIMENSIONS

    if "=" not in text:
        raise OptionError(option, "FIELD=LEVELS, e.g. shaft.K2.stiffness=1e6,2e6 or "
                          "tuned_damper.damper_ring.tuning_ratio=0.8:1.0:5", text)
    name, _, levels_text = text.partition("=")
    name = name.strip()
    table, index, key, element, spec = resolve_field(doc, name, option=option)
    levels, unit = parse_levels(levels_text, spec.kind, option=option, field=name)
    if len(set(map(repr, levels))) != len(levels):
        raise OptionError(option, "distinct levels", text)
    si = tuple(_si(v, spec.kind) for v in levels)
    return Factor(field=name, table=table, index=index, key=key, element=element, kind=spec.kind,
                  levels=tuple(levels), si=si, unit=unit,
                  si_unit=DIMENSIONS[spec.kind][1] if spec.kind in DIMENSIONS else "")


def apply_changes(doc: Mapping[str, Any], factors: Sequence[Factor], changes: Mapping[str, Any]) -> dict:
    """A deep copy of the parsed model file with each factor's value of ``changes`` set."""
    out = copy.deepcopy(dict(doc))
    for f in factors:
        if f.field in changes:
            _set(out, f.table, f.index, f.key, changes[f.field])
    return out


def _set(doc: dict, table: str, index: int | None, key: str, value: Any) -> None:
    """Put ``value`` at ``table[index].key`` of the parsed file (``valve.intake``: a table in a table)."""
    if index is not None:
        doc[table][index][key] = value
        return
    t = doc
    for part in table.split("."):
        t = t.setdefault(part, {})
    t[key] = value


# --------------------------------------------------------------------------------------------
# objectives
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ObjectiveKind:
    """One entry of :data:`OBJECTIVES`: a named result of a case."""

    base: str
    args: str  #: the arguments after the name, e.g. ``"<order>"`` ("" for none)
    unit: str
    doc: str
    needs: str  #: "modes", "sweep" or "scenario"


#: every objective a study can evaluate: ``name[.args]`` -> what it is (``vproto study --list-objectives``)
OBJECTIVES: dict[str, ObjectiveKind] = {o.base: o for o in (
    ObjectiveKind("first_mode_hz", "", "Hz", "first flexible undamped natural frequency of the lumped twin", "modes"),
    ObjectiveKind("mode_hz", "<k>", "Hz", "k-th flexible undamped natural frequency of the lumped twin (k from 1)",
                  "modes"),
    ObjectiveKind("max_twist_deg", "<order>", "deg", "largest twist amplitude of [analysis] twist (θa − θb) at "
                  "that order over the sweep speeds (vproto.lumped.sweep)", "sweep"),
    ObjectiveKind("max_twist_total_deg", "", "deg", "largest synthesised twist (every excited order, half peak-to-"
                  "peak) over the sweep speeds", "sweep"),
    ObjectiveKind("max_nose_deg", "<order>", "deg", "largest amplitude of the [analysis] nose node at that order over "
                  "the sweep speeds", "sweep"),
    ObjectiveKind("nose_orders_over_limit", "", "1", "number of excited orders whose nose amplitude exceeds [analysis] "
                  "nose_limit somewhere in the sweep", "sweep"),
    ObjectiveKind("max_torque_nm", "<shaft>.<order>", "N m", "largest vibratory torque amplitude of the shaft (or "
                  "coupling) at that order over the sweep speeds", "sweep"),
    ObjectiveKind("peak_torque_nm", "<shaft>.<scenario>", "N m", "peak |torque| of the shaft in the [[scenario]] of a "
                  "motor-driven model (MuJoCo time domain, vproto.studies.scenarios.run_scenario; seconds per case)",
                  "scenario"),
    ObjectiveKind("line_share", "<shaft>.<scenario>", "1", "share of the shaft torque's variance within ±15 % of line "
                  "frequency in the [[scenario]] (time domain)", "scenario"),
    *(ObjectiveKind(name, "", unit, f"air engine: {doc} (one MuJoCo run of [air_engine_runs] duration)", "air_engine")
      for name, (unit, doc) in AIR_ENGINE_OBJECTIVES.items()),
)}


@dataclass(frozen=True)
class Objective:
    """An objective bound to its arguments: ``max_twist_deg.6`` is ``max_twist_deg`` of order 6."""

    name: str
    base: str
    order: float | None = None
    k: int | None = None
    shaft: str | None = None
    scenario: str | None = None

    @property
    def unit(self) -> str:
        return OBJECTIVES[self.base].unit

    @property
    def needs(self) -> str:
        return OBJECTIVES[self.base].needs


def objective_names() -> list[str]:
    """``name.<args>`` of every objective."""
    return [o.base + (f".{o.args}" if o.args else "") for o in OBJECTIVES.values()]


def _order(text: str, name: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise OptionError("--objective", f"{name.split('.')[0]}.<order> with a positive order, e.g. "
                          f"{name.split('.')[0]}.6", name)
    return v


def _is_engine(model: Any) -> bool:
    return getattr(model, "air_engine", None) is not None  # a machine with an air engine's runs


def resolve_objective(name: str, machine: Any) -> Objective:
    """Parse ``name`` against ``machine`` (its shafts, scenarios, orders and modes); an unknown name lists them."""
    from vproto.lumped.excitation import check_orders

    base, _, rest = name.partition(".")
    kind = OBJECTIVES.get(base)
    if kind is None:
        raise OptionError("--objective", f"an objective of `vproto study --list-objectives`: "
                          f"{', '.join(objective_names())}", name)
    if bool(rest) != bool(kind.args):
        raise OptionError("--objective", f"{base}{'.' + kind.args if kind.args else ''} ({kind.doc})", name)
    engine = _is_engine(machine)
    if engine != (kind.needs == "air_engine"):
        mine = [n for n in objective_names() if (OBJECTIVES[n.split(".")[0]].needs == "air_engine") == engine]
        raise OptionError("--objective", f"an objective of {'an air-engine' if engine else 'a drive-train'} model: "
                          f"{', '.join(mine)}", name)
    if kind.args == "":
        return Objective(name=name, base=base)
    if kind.args == "<k>":
        if not re.fullmatch(r"\d+", rest) or int(rest) < 1:
            raise OptionError("--objective", f"{base}.<k> with k = 1, 2, ... (the k-th flexible mode)", name)
        return Objective(name=name, base=base, k=int(rest))
    if kind.args == "<order>":
        o = _order(rest, name)
        check_orders([o], machine)
        return Objective(name=name, base=base, order=o)
    shafts = [s.name for s in machine.shafts]
    if kind.args == "<shaft>.<order>":
        for cut in range(len(rest)):
            if rest[cut] == "." and rest[:cut] in shafts:
                o = _order(rest[cut + 1:], name)
                check_orders([o], machine)
                return Objective(name=name, base=base, shaft=rest[:cut], order=o)
        raise OptionError("--objective", f"{base}.<shaft>.<order> with a shaft of the model, one of {shafts}", name)
    # <shaft>.<scenario>
    if machine.motor is None or not machine.scenarios:
        raise OptionError("--objective", f"{base} on a motor-driven model with [[scenario]] tables ({kind.doc})",
                          name, "the model has no [motor] or no [[scenario]]")
    scenarios = [s.name for s in machine.scenarios]
    for cut in range(len(rest)):
        if rest[cut] == "." and rest[:cut] in shafts and rest[cut + 1:] in scenarios:
            return Objective(name=name, base=base, shaft=rest[:cut], scenario=rest[cut + 1:])
    raise OptionError("--objective", f"{base}.<shaft>.<scenario> with a shaft of the model ({shafts}) and one of its "
                      f"scenarios ({scenarios})", name)


class _Evaluation:
    """What the objectives of one case need, each computed once (twin, modes, one sweep, scenario runs)."""

    def __init__(self, machine: Any, objectives: Sequence[Objective], rpm: np.ndarray | None) -> None:
        self.machine = machine
        self.objectives = objectives
        self.rpm = rpm
        self._scenarios: dict[str, Any] = {}

    @cached_property
    def frequencies(self) -> np.ndarray:
        from vproto.lumped.twin import LumpedTwin

        return np.asarray(LumpedTwin.from_machine(self.machine).natural_frequencies_hz, dtype=float)

    @cached_property
    def sweep(self) -> Any:
        from vproto.lumped.sweep import sweep

        sw = [o for o in self.objectives if o.needs == "sweep"]
        if any(o.order is None for o in sw):
            orders = None  # every excited order
        else:
            orders = sorted({o.order for o in sw})
        return sweep(self.machine, self.speeds, orders=orders)

    @cached_property
    def speeds(self) -> np.ndarray:
        if self.rpm is not None:
            return np.asarray(self.rpm, dtype=float)
        from vproto.lumped.sweep import parse_rpm_range

        a, b, c = self.machine.analysis.sweep_rpm
        return parse_rpm_range(f"{a!r}:{b!r}:{c!r}", field="[analysis] sweep_rpm")

    @cached_property
    def engine_run(self) -> dict[str, float]:
        names = [o.base for o in self.objectives if o.needs == "air_engine"]
        from vproto.model.air_engine_machine import air_engine_of

        return air_engine_case.evaluate(air_engine_of(self.machine), names)

    def scenario(self, name: str) -> Any:
        if name not in self._scenarios:
            from vproto.studies.scenarios import run_scenario

            sc = {s.name: s for s in self.machine.scenarios}[name]
            self._scenarios[name] = run_scenario(self.machine, sc)
        return self._scenarios[name]

    def value(self, o: Objective) -> float:
        b = o.base
        if o.needs == "air_engine":
            return self.engine_run[b]
        if b in ("first_mode_hz", "mode_hz"):
            k = 1 if b == "first_mode_hz" else int(o.k)
            f = self.frequencies
            if len(f) < k:
                raise UnknownNameError(f"{o.name}: the lumped twin has {len(f)} flexible mode(s)")
            return float(f[k - 1])
        if b == "max_twist_deg":
            return float(np.max(self.sweep.twist_deg(o.order)))
        if b == "max_twist_total_deg":
            return float(np.max(self.sweep.twist_total_deg))
        if b == "max_nose_deg":
            return float(np.max(self.sweep.amplitude_deg(self.sweep.nose, o.order)))
        if b == "nose_orders_over_limit":
            return float(len(self.sweep.nose_exceedances()))
        if b == "max_torque_nm":
            return float(np.max(self.sweep.shaft_torque_nm(o.shaft, o.order)))
        res = self.scenario(o.scenario)
        if b == "peak_torque_nm":
            return float(res.peaks[o.shaft]["peak_nm"])
        if b == "line_share":
            return float(res.band_energy(o.shaft)["line_frequency"])
        raise AssertionError(b)  # pragma: no cover - every registered objective is handled above


# --------------------------------------------------------------------------------------------
# the case function (top level: worker processes import it by name)
# --------------------------------------------------------------------------------------------

def _model_text(path: Path) -> str:
    from vproto.model.text_file import read_text_file

    return read_text_file(path, "model file", "a readable TOML file")


def _sha(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def case_machine(model: str | Path, changes: Mapping[str, Any], fields_: Sequence[Mapping[str, Any]],
                 text: str | None = None) -> Any:
    """The machine of one case: the model file with ``changes`` applied, built by the normal loader."""
    from vproto.model.files import machine_from_doc, parse_toml

    path = Path(model)
    text = _model_text(path) if text is None else text
    doc = parse_toml(text, str(path))
    for f in fields_:
        _set(doc, f["table"], f["index"], f["key"], changes[f["field"]])
    return machine_from_doc(doc, base_dir=path.parent, file=str(path))


def study_case(model: str, sha256: str, fields: list, changes: dict, objectives: list,
               rpm: list | None = None, inputs: dict | None = None) -> dict:
    """One case of a study: ``{"results": {objective: value}}``. Top-level, JSON in and out, for
    :func:`vproto.studies.doe.run_cases`; a bad value raises the loader's :class:`ModelError`, and so does
    a model file or one of its ``inputs`` (pressure tables, by SHA-256) changed since the study was planned."""
    with _one_blas_thread():
        return _study_case(model, sha256, fields, changes, objectives, rpm, inputs or {})


def _one_blas_thread():
    """One BLAS thread while a case runs (threadpoolctl; restored after). A lumped twin's matrices are small:
    several BLAS threads per case only contend, most of all with one case per core (measured on 2 cores:
    a compressor case 0.06 s with one thread, 0.11 s with two)."""
    import contextlib

    import importlib

    try:
        importlib.import_module("scipy.linalg")  # load scipy's BLAS too before limiting
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency; without it nothing is limited
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _study_case(model: str, sha256: str, fields: list, changes: dict, objectives: list, rpm: list | None,
                inputs: dict) -> dict:
    path = Path(model)
    text = _model_text(path)
    if _sha(text) != sha256:
        raise ModelError(file=str(path), element="model file", field=None,
                         allowed="the model file the study was planned on (its SHA-256 changed since: start the "
                                 "study again)", given=f"<sha256 {_sha(text)[:12]}>")
    machine = case_machine(path, changes, fields, text)
    now = _input_files(machine)
    changed = sorted(f for f in set(now) | set(inputs) if now.get(f) != inputs.get(f))
    if changed:
        raise ModelError(file=changed[0], element="input file", field=None,
                         allowed="the file the study was planned on (its SHA-256 changed since: start the study "
                                 "again)", given=f"<sha256 {(now.get(changed[0]) or 'missing')[:12]}>")
    bound = [resolve_objective(name, machine) for name in objectives]
    ev = _Evaluation(machine, bound, None if rpm is None else np.asarray(rpm, dtype=float))
    out = {}
    for o in bound:
        v = ev.value(o)
        if not math.isfinite(v):
            raise ModelError(file=str(path), element="study", field=o.name, allowed="a finite result",
                             given=v)
        out[o.name] = v
    return {"results": out}


# --------------------------------------------------------------------------------------------
# the plan
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class StudyPlan:
    """A checked study: model, factors, design, the cases' model-file values, objectives."""

    model: Path
    sha256: str
    machine_name: str
    factors: tuple[Factor, ...]
    design: str
    seed: int
    objectives: tuple[str, ...]
    maximize: bool
    rpm: tuple[float, ...] | None
    cases: tuple[dict, ...]  #: per case ``{field: file value}``
    reference: dict = field(default_factory=dict)  #: Den Hartog optimum of each tuned damper of the base model
    inputs: dict = field(default_factory=dict)  #: the other files the model reads (pressure tables) -> SHA-256
    fixed: tuple[Factor, ...] = ()  #: values set in every case (``--set FIELD=VALUE``: one level each)
    analysis: GreyRelational | None = None  #: the analysis step run on the finished cases

    def params(self) -> list[dict]:
        """The runner's parameters of every case (what its id hashes)."""
        every = (*self.fixed, *self.factors)
        fields_ = [{"field": f.field, "table": f.table, "index": f.index, "key": f.key} for f in every]
        held = {f.field: f.levels[0] for f in self.fixed}
        rpm = None if self.rpm is None else list(self.rpm)
        return [{"model": str(self.model), "sha256": self.sha256, "inputs": dict(self.inputs), "fields": fields_,
                 "changes": held | dict(c), "objectives": list(self.objectives), "rpm": rpm} for c in self.cases]

    def si_values(self, changes: Mapping[str, Any], factors: Sequence[Factor] | None = None) -> dict[str, Any]:
        return {f.field: _si(changes[f.field], f.kind) for f in (self.factors if factors is None else factors)}


def _design_points(factors: Sequence[Factor], design: str, n: int | None, seed: int) -> list[dict]:
    if design == "full":
        total = math.prod(len(f.levels) for f in factors)
        if total > MAX_CASES:
            raise OptionError("--vary", f"a full factorial of at most {MAX_CASES} cases (fewer levels, or "
                              "--design lhs N)", f"<{total} cases>")
        return [{f.field: v for f, v in zip(factors, combo)}
                for combo in itertools.product(*(f.levels for f in factors))]
    if design == "taguchi":
        from vproto.studies.doe import design as oa_design

        for f in factors:
            if len(f.levels) < 2:
                raise OptionError("--vary", "at least 2 levels per factor with --design taguchi", f.field)
        try:
            return oa_design({f.field: list(f.levels) for f in factors})
        except DesignError:
            return oa_design({f.field: list(f.levels) for f in factors}, dummy_levels=True)
    if n is None or n < 1 or n > MAX_CASES:
        raise OptionError("--design", f"{design} N with N cases from 1 to {MAX_CASES}", n)
    if design == "lhs":
        from pyDOE3 import lhs

        unit = np.asarray(lhs(len(factors), samples=n, criterion="maximin", seed=seed), dtype=float)
    else:
        unit = np.random.default_rng(seed).random((n, len(factors)))
    rows = []
    for u in unit:
        row = {}
        for f, x in zip(factors, u):
            if f.numeric and _uniform_unit(f):
                nums = [_level_number(v) for v in f.levels]
                lo, hi = min(nums), max(nums)
                row[f.field] = f.file_value(lo + float(x) * (hi - lo))
            elif f.numeric and all(s is not None for s in f.si):
                lo, hi = f.range_si
                row[f.field] = int(round(lo + x * (hi - lo))) if f.kind == "int" else float(lo + x * (hi - lo))
            else:
                row[f.field] = f.levels[min(int(x * len(f.levels)), len(f.levels) - 1)]
        rows.append(row)
    return rows


def _level_number(v: Any) -> float:
    if isinstance(v, str):
        return float(_NUM_UNIT_RE.match(v).group(1))
    return float(v)


def _uniform_unit(f: Factor) -> bool:
    """Every level in the one unit ``f.unit`` (or every level a bare SI number)."""
    if f.unit is None:
        return all(not isinstance(v, str) for v in f.levels)
    return all(isinstance(v, str) and v.endswith(" " + f.unit) for v in f.levels)


def den_hartog(machine: Any) -> list[dict]:
    """The classic Den Hartog optimum of each tuned damper of ``machine`` (J. P. Den Hartog,
    *Mechanical Vibrations*, 4th ed., 1956, §3.3): the mass ratio ``μ = J_ring / J_eff`` with
    ``J_eff = φᵀ M φ / φ_hub²`` the modal inertia of the first flexible mode of the train without
    its dampers at the hub, the optimum tuning ``f_opt = 1 / (1 + μ)`` (ring frequency over that
    mode's), the optimum damping ratio ``ζ_opt = sqrt(3μ / (8 (1 + μ)³))`` and the dynamic
    magnifier of a rubber whose loss factor ``1/M`` gives that damping at the tuning, ``M ≈ 1 / (2 ζ_opt)``."""
    from vproto.lumped.twin import LumpedTwin

    if not machine.tuned_dampers:
        return []
    base = machine.without_tuned_dampers()
    twin = LumpedTwin.from_machine(base)
    res = twin.modes()
    if not res.modes:
        return []
    mode = res.modes[0]
    phi = np.array([mode.shape.get(n, 0.0) for n in twin.node_names], dtype=float)
    out = []
    for td in machine.tuned_dampers:
        hub = phi[twin.node_names.index(td.at)]
        if hub == 0.0:
            continue
        j_eff = float(phi @ twin.M @ phi) / float(hub) ** 2
        mu = float(td.ring_inertia / j_eff)
        zeta = math.sqrt(3 * mu / (8 * (1 + mu) ** 3))
        out.append({"damper": td.name, "at": td.at, "first_mode_hz": float(mode.frequency_hz),
                    "modal_inertia_kg_m2": j_eff, "ring_inertia_kg_m2": td.ring_inertia, "mass_ratio": mu,
                    "den_hartog_tuning_ratio": 1.0 / (1.0 + mu), "den_hartog_damping_ratio": zeta,
                    "equivalent_dynamic_magnifier": 1.0 / (2.0 * zeta)})
    return out


def _dry_run(machine: Any, bound: Sequence[Objective], rpm: tuple[float, ...] | None) -> None:
    """Evaluate the frequency-domain objectives on the base model (a tenth of a second), so that an objective
    the model cannot give (no excitation to sweep, fewer modes) stops the study before any case runs."""
    quick = [o for o in bound if o.needs not in ("scenario", "air_engine")]
    if not quick:
        return
    ev = _Evaluation(machine, quick, None if rpm is None else np.asarray(rpm))
    for o in quick:
        try:
            ev.value(o)
        except (ModelError, UnknownNameError) as exc:
            raise OptionError("--objective", "an objective the model gives (evaluated on the model as it is)",
                              o.name, str(exc)) from None


def _input_files(model: Any) -> dict:
    return {} if _is_engine(model) else model.input_files()


def plan_study(model: str | Path, vary: Sequence[str], *, design: str = "full", cases: int | None = None,
               objectives: Sequence[str] = ("first_mode_hz",), seed: int = 0, maximize: bool = False,
               rpm: str | Sequence[float] | None = None, fixed: Sequence[str] = (),
               analysis: GreyRelational | None = None) -> StudyPlan:
    """Check everything (model, factors, objectives, design) and list the cases; no case is run.

    ``fixed``: ``FIELD=VALUE`` set in every case (``--set``); ``analysis``: a step run on the finished
    cases (:mod:`vproto.studies.analysis`, ``--analysis grey_relational``)."""
    from vproto.assets import model_path as _model_path
    from vproto.model.files import parse_toml

    path = _model_path(str(model)).resolve() if not isinstance(model, Path) else model.resolve()
    if design not in DESIGNS:
        raise OptionError("--design", f"one of {', '.join(DESIGNS)}", design)
    if design in ("full", "taguchi") and cases is not None:
        raise OptionError("--design", f"no N with {design} (its cases follow from the levels)", f"{design} {cases}")
    if not vary:
        raise OptionError("--vary", "at least one FIELD=LEVELS", "none")
    if not objectives:
        raise OptionError("--objective", "at least one objective", "none")
    if len(set(objectives)) != len(objectives):
        raise OptionError("--objective", "each objective once", list(objectives))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**32:
        raise OptionError("--seed", "a whole number from 0 to 2^32 - 1", seed)
    text = _model_text(path)
    doc = parse_toml(text, str(path))
    machine = case_machine(path, {}, [], text)  # the base model must load: its errors come first
    factors = tuple(parse_factor(doc, v) for v in vary)
    held = tuple(parse_factor(doc, v, option="--set") for v in fixed)
    for f in held:
        if len(f.levels) != 1:
            raise OptionError("--set", "FIELD=VALUE with one value (the levels of a varied field go to --vary)",
                              f.field)
    seen = [f.field for f in (*held, *factors)]
    dup = sorted({x for x in seen if seen.count(x) > 1})
    if dup:
        raise OptionError("--vary", "each FIELD once", dup)
    same = [(f.table, f.index, f.key) for f in (*held, *factors)]
    if len(set(same)) != len(same):
        raise OptionError("--vary", "each model-file value once (two addresses name the same element's field)", seen)
    bound = [resolve_objective(o, machine) for o in objectives]
    if analysis is not None:
        analysis.check(objectives)
    rpm_t = None
    if rpm is not None:
        from vproto.lumped.sweep import parse_rpm_range

        rpm_t = tuple(float(x) for x in (parse_rpm_range(rpm, field="--rpm") if isinstance(rpm, str) else rpm))
    _dry_run(machine, bound, rpm_t)
    points = _design_points(factors, design, cases, int(seed))
    return StudyPlan(model=path, sha256=_sha(text), machine_name=machine.name, factors=factors, design=design,
                     seed=int(seed), objectives=tuple(objectives), maximize=bool(maximize), rpm=rpm_t,
                     cases=tuple(points),
                     reference={} if _is_engine(machine) else {"tuned_dampers": den_hartog(machine)},
                     inputs=_input_files(machine), fixed=held, analysis=analysis)


# --------------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------------

def _message(error: str | None) -> str:
    """The one-line message of a failed case (the exception's text, without the traceback)."""
    lines = [ln for ln in (error or "").strip().splitlines() if ln.strip()]
    if not lines:
        return "unknown error"
    last = lines[-1]
    m = re.match(r"^([A-Za-z_][\w.]*(?:Error|Exception|Exit|Interrupt)): (.*)$", last)
    return m.group(2) if m else last


def stale_cases(params: Sequence[Mapping[str, Any]], cases_dir: Path) -> dict[int, list[str]]:
    """The cases of ``params`` that have no record of their own in ``cases_dir`` but a finished record of
    the same case computed from other inputs (an edited model file or pressure table): case index -> the
    files that changed.  Such a case is run again (its id hashes its inputs); this says why."""
    import json

    if not cases_dir.is_dir():
        return {}
    from vproto.studies.doe import case_id

    def same_case(p: Mapping[str, Any]) -> str:
        return json.dumps({k: v for k, v in p.items() if k not in ("sha256", "inputs")}, sort_keys=True)

    ids = [case_id(p) for p in params]
    current = set(ids)
    old: dict[str, Mapping[str, Any]] = {}
    for rec in cases_dir.glob("*.json"):
        if rec.stem in current:  # a record of a planned case: resumed as it is, nothing to compare
            continue
        try:
            data = json.loads(rec.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(data, dict) and data.get("status") == "ok" and isinstance(data.get("params"), dict):
            old.setdefault(same_case(data["params"]), data["params"])
    out: dict[int, list[str]] = {}
    for i, (p, cid) in enumerate(zip(params, ids)):
        if (cases_dir / f"{cid}.json").is_file():
            continue
        before = old.get(same_case(p))
        if before is None:
            continue
        was, now = dict(before.get("inputs") or {}), dict(p.get("inputs") or {})
        changed = sorted(f for f in set(was) | set(now) if was.get(f) != now.get(f))
        if before.get("sha256") != p.get("sha256"):
            changed.insert(0, str(p.get("model")))
        out[i] = changed or [str(p.get("model"))]
    return out


def run_plan(plan: StudyPlan, out: str | Path, *, executor: str = "serial", workers: int | None = None,
             client: Any = None, progress: bool = True, resume: bool = True,
             plots: bool = True) -> ParamStudyResult:
    """Run the plan's cases (records in ``out/cases``), write ``results.csv``, ``results.json``, the
    plots (``main_effects.png``; ``response_surface.png`` for two numeric factors) and
    ``manifest.json``; return the :class:`ParamStudyResult`."""
    from vproto.io import ReportManifest, output_folder
    from vproto.studies.doe import run_cases

    folder = output_folder(out, "--out")
    manifest = ReportManifest(folder, command="vproto study", inputs={
        "model": str(plan.model), "model_sha256": plan.sha256, "input_files": dict(plan.inputs),
        "design": plan.design, "seed": plan.seed,
        "factors": [f.field for f in plan.factors], "objectives": list(plan.objectives),
        **({"set": {f.field: f.levels[0] for f in plan.fixed}} if plan.fixed else {}),
        **({"analysis": plan.analysis.to_dict()} if plan.analysis is not None else {})}).start()
    params = plan.params()
    stale = stale_cases(params, folder / "cases") if resume else {}
    if stale:
        files = sorted({f for changed in stale.values() for f in changed})
        shown = ", ".join(files[:3]) + (f" and {len(files) - 3} more" if len(files) > 3 else "")
        print(f"vproto study: {len(stale)} finished case{'s' if len(stale) > 1 else ''} run again: "
              f"{'their' if len(stale) > 1 else 'its'} inputs changed since ({shown})", file=sys.stderr, flush=True)
    records = run_cases(study_case, params, folder / "cases", executor=executor, workers=workers, client=client,
                        progress=progress, resume=resume)
    manifest.use(r.path for r in records if r.cached and r.path is not None)
    rows = []
    for changes, rec in zip(plan.cases, records):
        row = {"id": rec.id, "values": plan.si_values(changes), "results": {}, "status": "ok" if rec.ok else "failed"}
        if rec.ok:
            row["results"] = {k: float(v) for k, v in (rec.result or {}).get("results", {}).items()}
        else:
            row["message"] = _message(rec.error)
        rows.append(row)
    result = ParamStudyResult(
        model=plan.machine_name, model_file=str(plan.model), design=plan.design, seed=plan.seed,
        factors=tuple({"field": f.field, "element": f.element, "key": f.key, "kind": f.kind, "unit": f.si_unit,
                       "levels": list(f.si), "levels_as_given": list(f.levels), "given_unit": f.unit}
                      for f in plan.factors),
        objectives=tuple({"name": o, "unit": OBJECTIVES[o.split(".")[0]].unit,
                          "doc": OBJECTIVES[o.split(".")[0]].doc} for o in plan.objectives),
        cases=rows, maximize=plan.maximize, reference=dict(plan.reference),
        held={f.field: plan.si_values({f.field: f.levels[0]}, (f,))[f.field] for f in plan.fixed},
        analysis={} if plan.analysis is None else
        plan.analysis.run([f.field for f in plan.factors], rows, list(plan.objectives), plan.maximize,
                          effects=plan.design in ("full", "taguchi")),
        meta={"model": plan.machine_name, "executor": executor, "rpm": None if plan.rpm is None else list(plan.rpm)},
    )
    result.to_json(folder / "results.json")
    result.to_csv(folder / "results.csv")
    if plots:
        result.save_plots(folder)
    manifest.finish()
    return result


def parameter_study(model: str | Path, vary: Sequence[str], out: str | Path, *, design: str = "full",
                    cases: int | None = None, objectives: Sequence[str] = ("first_mode_hz",), seed: int = 0,
                    maximize: bool = False, rpm: str | Sequence[float] | None = None, fixed: Sequence[str] = (),
                    analysis: GreyRelational | None = None, executor: str = "serial",
                    workers: int | None = None, client: Any = None, progress: bool = True, resume: bool = True,
                    plots: bool = True) -> ParamStudyResult:
    """:func:`plan_study` then :func:`run_plan`: the Python form of ``vproto study``.

    >>> r = parameter_study("i4_crank_damper", ["tuned_damper.damper_ring.tuning_ratio=0.8:1.0:5",
    ...                     "tuned_damper.damper_ring.dynamic_magnifier=2:5:4"], "study-out",
    ...                     objectives=["max_twist_deg.6"])                        # doctest: +SKIP
    >>> r.best["values"]                                                            # doctest: +SKIP
    """
    plan = plan_study(model, vary, design=design, cases=cases, objectives=objectives, seed=seed,
                      maximize=maximize, rpm=rpm, fixed=fixed, analysis=analysis)
    return run_plan(plan, out, executor=executor, workers=workers, client=client, progress=progress,
                    resume=resume, plots=plots)


def format_table(result: ParamStudyResult, *, limit: int = 40) -> str:
    """The cases as a text table (factors in SI, objectives), the best case and the Den Hartog reference."""
    fields_ = [f["field"] for f in result.factors]
    objs = [o["name"] for o in result.objectives]
    heads = ["case"] + [f"{f} [{u}]" if u and u != "1" else f for f, u in
                        zip(fields_, [f["unit"] for f in result.factors])] + \
            [f"{o} [{u}]" if u and u != "1" else o for o, u in zip(objs, [o["unit"] for o in result.objectives])]
    widths = [max(6, len(h)) for h in heads]
    lines = ["  ".join(h.rjust(w) for h, w in zip(heads, widths))]
    shown = result.cases if len(result.cases) <= limit else result.cases[:limit]
    for i, c in enumerate(shown):
        cells = [str(i + 1)] + [_cell(c["values"].get(f)) for f in fields_]
        if c["status"] == "ok":
            cells += [_cell(c["results"].get(o)) for o in objs]
        else:
            cells += ["failed"] + [""] * (len(objs) - 1)
        lines.append("  ".join(x.rjust(w) for x, w in zip(cells, widths)))
    if len(result.cases) > limit:
        lines.append(f"({len(result.cases) - limit} more cases: results.csv, results.json or --json)")
    failed = [c for c in result.cases if c["status"] != "ok"]
    for c in failed[:5]:
        lines.append(f"failed {c['id']}: {c.get('message', '')}")
    if len(failed) > 5:
        lines.append(f"({len(failed) - 5} more failed cases in results.json)")
    return "\n".join(lines)


def _cell(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)
