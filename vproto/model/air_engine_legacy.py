"""The air engine's own layout of model-file tables (vproto 0.x), read only to write it in the machine layout:
``vproto upgrade OLD.toml`` (:func:`upgrade`).

The old layout had the tables ``[air_engine]`` (name, description), ``[geometry]``, ``[gas]``, ``[supply]``,
``[exhaust]``, ``[valve.intake]``, ``[valve.exhaust]``, ``[load]``, ``[friction]``, ``[start]``,
``[simulation]`` and ``[study]``.  The machine layout (``examples/air_engine.toml``) gives the same engine as
element kinds: the ``crank``, ``flywheel`` and ``camshaft`` ``[[inertia]]`` nodes, their ``[[gear]]`` tables, an
``[[air_cylinder]]``, an ``[[air_valve]]`` per side, the ``[[crank_load]]``, the ``[[starter]]`` and
``[air_engine_runs]`` (:mod:`vproto.model.air_engine_machine`).  :func:`upgrade` writes every field of the
engine, SI numbers (radians for angles) that read back to the bit.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from vproto.errors import ModelError, ModelFileError
from vproto.model import fields as _fields
from vproto.model.air_engine import (
    TIMING_FIELDS, AirEngine, Friction, Gas, Geometry, LoadLaw, Reservoir, Settings, Start, Studies, Valve,
)

__all__ = ["engine_from_doc", "loads_air_engine", "load_air_engine", "machine_text", "upgrade"]

# ---------------------------------------------------------------------------------------------
# the old layout
# ---------------------------------------------------------------------------------------------

_SECTIONS: dict[str, tuple[str, type]] = {
    "geometry": ("geometry", Geometry), "gas": ("gas", Gas), "supply": ("supply", Reservoir),
    "exhaust": ("exhaust", Reservoir), "load": ("load", LoadLaw), "friction": ("friction", Friction),
    "start": ("start", Start), "simulation": ("settings", Settings), "study": ("studies", Studies),
}
_TOP = {"air_engine", "valve", *_SECTIONS}
#: tables an air-engine model file must have: the defaults of the others (air, no load, ...) are generic,
#: these describe the engine
REQUIRED_TABLES = ("geometry", "supply", "exhaust", "valve.intake", "valve.exhaust")


def load_air_engine(path: str | Path) -> AirEngine:
    from vproto.model.text_file import read_text_file  # UTF-8 (or a ModelError: missing, a folder, binary, too large)

    path = Path(path)
    return loads_air_engine(read_text_file(path, "model file", "a readable TOML file"), file=str(path))


def loads_air_engine(text: str, *, file: str | None = None) -> AirEngine:
    from vproto.model.text_file import parse_toml  # syntax, nesting and size errors as ModelError

    return engine_from_doc(parse_toml(text, file), file=file)


def engine_from_doc(doc: dict, *, file: str | None = None) -> AirEngine:
    """The engine of a parsed model file (errors name ``file``)."""
    return _Loader(file).engine(doc)


class _Loader:
    def __init__(self, file: str | None) -> None:
        self.file = file

    def err(self, element: str, fld: str | None, allowed: str, given: Any) -> ModelError:
        return ModelError(file=self.file, element=element, field=fld, allowed=allowed, given=given)

    def engine(self, doc: dict) -> AirEngine:
        head = doc.get("air_engine")
        if not isinstance(head, dict):
            what = ("a crank-train or compressor model file? those go to vproto modes, sweep, simulate, run"
                    if "name" in doc or "inertia" in doc else "no [air_engine] table")
            raise self.err("model file", "air_engine", "an air-engine model file of the old layout: a table "
                           "[air_engine] with a name", f"<{what}>" if head is None else head)
        for key in doc:
            if key not in _TOP:
                raise self.err("model file", key, f"one of the tables {sorted(_TOP)}", key)
        for key in head:
            if key not in ("name", "description"):
                raise self.err("[air_engine]", key, "one of the fields ['description', 'name']", key)
        name = head.get("name", "air_engine")
        if not isinstance(name, str) or not name.strip() or not name.isprintable():
            raise self.err("[air_engine]", "name", "a non-empty string of printable characters (no newlines, tabs "
                           "or other control characters)", name)
        description = head.get("description", "")
        if not isinstance(description, str):
            raise self.err("[air_engine]", "description", "a string", description)
        kw: dict[str, Any] = {"name": name, "description": description, "source": self.file}
        defaults = AirEngine()
        for sec, (attr, cls) in _SECTIONS.items():
            if sec in doc:
                kw[attr] = self.section(doc[sec], f"[{sec}]", cls, getattr(defaults, attr))
        valves = doc.get("valve", {})
        if not isinstance(valves, dict):
            raise self.err("model file", "valve", "tables [valve.intake] and [valve.exhaust]", valves)
        for key, table in valves.items():
            if key not in ("intake", "exhaust"):
                raise self.err("[valve]", key, "'intake' or 'exhaust'", key)
            attr = f"{key}_valve"
            kw[attr] = self.section(table, f"[valve.{key}]", Valve, getattr(defaults, attr))
        self.required(doc)
        for key in ("intake", "exhaust"):
            v = kw[f"{key}_valve"]
            if v.max_valve_lift <= 0.0:
                raise self.err(f"[valve.{key}]", "lash",
                               f"a lash below the lift at the valve, rocker_ratio * cam_lift = "
                               f"{v.rocker_ratio * v.cam_lift * 1e3:g} mm (the valve would never open) [m]",
                               valves[key].get("lash", v.lash))
        try:
            return AirEngine(**kw)
        except ModelError as exc:  # cross-table checks (supply above exhaust): the value as the file gives it
            table = doc.get(exc.element.strip("[]"))
            given = table.get(exc.field, exc.given) if isinstance(table, dict) else exc.given
            raise self.err(exc.element, exc.field, exc.allowed, given) from None

    def required(self, doc: dict) -> None:
        for name in REQUIRED_TABLES:
            sec, _, sub = name.partition(".")
            if sec not in doc or (sub and sub not in doc[sec]):
                need = ", ".join(f"[{t}]" for t in REQUIRED_TABLES)
                raise ModelFileError(
                    f"{self.file or '<text>'}: required table [{name}] is missing (an air-engine model file "
                    f"needs {need}; see examples/air_engine.toml)",
                    file=self.file, element=f"[{name}]", allowed="a table", given=None)

    def section(self, table: Any, element: str, cls: type, default: Any) -> Any:
        if not isinstance(table, dict):
            raise self.err("model file", element, "a table", table)
        extra = TIMING_FIELDS if cls is Studies else None
        values = _fields.read(cls, table, element, file=self.file, extra=extra)
        levels = {k: self.levels(values.pop(k), element, k, table[k]) for k in TIMING_FIELDS if k in values}
        if levels:
            values["timing_levels"] = tuple((dict(default.levels) | levels).items())
        if cls is Studies and "weights" in values and (len(values["weights"]) != 3
                                                       or abs(sum(values["weights"]) - 1.0) > 1e-9):
            raise self.err(element, "weights", "three weights (power, efficiency, mean temperature) summing to 1",
                           list(values["weights"]))
        try:
            return replace(default, **values)
        except ModelError as exc:
            raise self.err(element, exc.field, exc.allowed, table.get(exc.field, exc.given)) from None

    def levels(self, vals: tuple[float, ...], element: str, key: str, raw: Any) -> tuple[float, ...]:
        if len(vals) < 2 or len(set(vals)) != len(vals):
            raise self.err(element, key, "at least two distinct levels", raw)
        return vals


def machine_text(machine) -> str:
    """A model file of ``machine`` in the machine layout: every field of its nodes, gears, elements and
    ``[air_engine_runs]``, SI numbers (radians for angles) that read back to the bit."""
    from vproto.model.fields import specs

    def value(v: Any) -> str:
        if isinstance(v, str):
            return _toml_string(v)
        if isinstance(v, tuple):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    out = [f"name = {_toml_string(machine.name)}"]
    runs = machine.air_engine
    if runs is not None and runs.description:
        out.append(f"description = {_toml_string(runs.description)}")
    out.append("# written by `vproto upgrade`: SI units, angles in radians (examples/air_engine.toml documents "
               "every table)\n")
    a = machine.analysis
    out.append(f"[analysis]\nstrokes = {a.strokes}\nflywheel = {_toml_string(a.flywheel)}\n")
    for node in machine.inertias:
        out.append(f"[[inertia]]\nname = {_toml_string(node.name)}\ninertia = {node.inertia!r}\n")
    for g in machine.gears:
        out.append(f"[[gear]]\nbetween = [{_toml_string(g.between[0])}, {_toml_string(g.between[1])}]\n"
                   f"ratio = {g.ratio!r}\n")
    for el in machine.elements:
        out.append("\n".join([f"[[{el.table}]]", *(f"{k} = {value(getattr(el, k))}" for k, s in specs(type(el)).items()
                                                     if s.in_file)]) + "\n")
    if runs is not None:
        out.append("\n".join(["[air_engine_runs]", *(f"{k} = {value(getattr(runs, k))}"
                                                      for k, s in specs(type(runs)).items() if s.in_file)]) + "\n")
    return "\n".join(out)


def _toml_string(s: str) -> str:
    import json

    return json.dumps(s, ensure_ascii=False)  # a TOML basic string (JSON's escapes are TOML's)


def upgrade(path: str | Path) -> str:
    """The model file ``path`` in the air engine's old layout, as a model file of the machine layout (a file
    in another layout is refused, saying what it is)."""
    from vproto.model.air_engine_machine import air_engine_machine
    from vproto.model.kind import is_old_air_engine
    from vproto.model.text_file import parse_toml, read_text_file

    path = Path(path)
    doc = parse_toml(read_text_file(path, "model file", "a readable TOML file"), str(path))
    if not is_old_air_engine(doc):
        raise ModelFileError(
            f"{path}: model file: no [air_engine] table, so not the air engine's old layout; it is a machine file "
            "already (`vproto upgrade` rewrites only the old layout: [air_engine], [geometry], [valve.intake], ...)",
            file=str(path), element="model file", field="air_engine", allowed="the old layout", given="a machine file")
    return machine_text(air_engine_machine(engine_from_doc(doc, file=str(path))))
