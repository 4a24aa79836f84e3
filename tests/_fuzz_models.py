"""Hostile model files for tests/test_fuzz.py: a small TOML writer, the shipped examples as dicts, and
hypothesis strategies that mutate them (values, fields, references, element counts, encodings, pressure
tables).  A drawn :class:`Case` is plain data; :meth:`Case.write` puts it in a folder.
"""

from __future__ import annotations

import copy
import math
import os
import re
import shutil
import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Callable

from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
CRANK = ("i4_crank", "i4_crank_damper", "compressor_startup")
#: the newer kinds: meshes, bearings, the gear set and its motor; variators, clutches, planetaries, the vehicle,
#: the engine map and the CVT runs; geometry shafts with their own mass and a catalogue coupling
DRIVELINES = ("geared_compressor", "cvt_powertrain", "propulsion_line")
#: the element protocol's new kinds on the I4: a centrifugal pendulum absorber, a belt-driven valve train
PROTOCOL = ("i4_crank_absorber", "i4_valve_train")
PRESSURE_USERS = ("i4_crank", "i4_crank_damper", "propulsion_line", *PROTOCOL)


# ------------------------------------------------------------------------------------------ TOML writer

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _str(s: str) -> str:
    out = ['"']
    for ch in s:
        o = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif o < 0x20 or o == 0x7F:
            out.append(f"\\u{o:04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _key(k: str) -> str:
    return k if _BARE.match(k) else _str(k)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(str(k))} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML for {type(v).__name__}")


def _is_aot(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def dumps(doc: dict) -> str:
    """TOML text of ``doc`` (tables as [headers], arrays of tables as [[headers]], nan/inf as TOML floats)."""
    lines: list[str] = []

    def table(path: list[str], d: dict) -> None:
        for k, v in d.items():
            if not isinstance(v, dict) and not _is_aot(v):
                lines.append(f"{_key(str(k))} = {_value(v)}")
        for k, v in d.items():
            sub = [*path, _key(str(k))]
            if isinstance(v, dict):
                lines.append("")
                lines.append(f"[{'.'.join(sub)}]")
                table(sub, v)
            elif _is_aot(v):
                for t in v:
                    lines.append("")
                    lines.append(f"[[{'.'.join(sub)}]]")
                    table(sub, t)

    table([], doc)
    return "\n".join(lines) + "\n"


@cache
def _parsed(name: str) -> dict:
    return tomllib.loads((EXAMPLES / f"{name}.toml").read_text(encoding="utf-8"))


def example_doc(name: str) -> dict:
    """A fresh, mutable copy of a shipped example as parsed by tomllib."""
    return copy.deepcopy(_parsed(name))


# ------------------------------------------------------------------------------------------ hostile values

NAN, INF = math.nan, math.inf
HOSTILE_NUMBERS = [0, 0.0, -0.0, -1, -1.0, -1e-9, NAN, INF, -INF, 1e300, -1e300, 1e-300, 5e-324, 1e16, 1e-16,
                   2**63, -(2**63) - 1, 2**64, 10**400, 7]
WRONG_TYPES = [True, False, [], [1.0], [[1.0]], [1, "a"], {}, {"value": 1}, "", " ", "abc", "nan", "inf", "1e3x",
               "true", "0x10"]
ABSURD_UNITS = ["3 parsec", "80 km", "1e400 kg", "5 kg*m", "1e300 kg*m^2", "-5 mm", "0 mm", "1 deg/s", "5 rpm",
                "50 %", "2 N", "nan kg", "-inf N*m", "1e-300 kg*mm^2", "10**400 mm", "9**9**9 mm", "(((", "1 mm mm",
                "1e5 bar", "3000 rpm", "1 Hz", "1 s", "1 m/s", "1 N*m/rad", "1 N*m*s/rad", "0 deg", "1e400 deg",
                "-1 kg*m^2", "1 kg*m^2", "1 K", "-300 degC", "1 W", "1 V", "1 ohm", "1 H", "1 MPa", "1 cm^3",
                "1 / 0", "0 / 0 mm", "1e-320 m", "100000000000000000000 m", "kg", "1 rpm / s", "1;2", "1\nkg"]
HOSTILE_STRINGS = ["", " ", "\t", "a\nb", "名前", "x" * 5000, "../../etc", "$(true)", "\u0000", "nowhere", "'", '"',
                   "cyl1", "nose", "flywheel", "motor", "compressor", "spring", "pi", "dq", "kloss", "single",
                   "start", "shutdown", "short_circuit", "pressure/cylpress", "pressure/motored", "/", ".", ".."]
FACTORS = [0.0, -1.0, 1e-300, 1e-12, 1e-6, 1e-3, 0.5, 0.999, 1.001, 2.0, 1e3, 1e6, 1e12, 1e300]
_NUM_UNIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*)$")


def scaled(v: Any, f: float) -> Any:
    """``v`` times ``f``: a number, or a ``"NUMBER UNIT"`` string with the same unit."""
    if isinstance(v, bool):
        return v
    if isinstance(v, (int, float)):
        try:
            return v * f
        except OverflowError:  # an int beyond any double
            return v
    if isinstance(v, str):
        m = _NUM_UNIT.match(v)
        if m:
            return f"{float(m.group(1)) * f!r} {m.group(2)}".strip()
    return v


def hostile_value(original: Any = None) -> st.SearchStrategy:
    strategies = [st.sampled_from(HOSTILE_NUMBERS), st.sampled_from(WRONG_TYPES), st.sampled_from(ABSURD_UNITS),
                  st.sampled_from(HOSTILE_STRINGS),
                  st.floats(allow_nan=True, allow_infinity=True), st.integers(min_value=-(2**70), max_value=2**70),
                  st.text(max_size=12)]
    if original is not None:
        strategies.append(st.sampled_from(FACTORS).map(lambda f: scaled(original, f)))
        strategies.append(st.sampled_from(FACTORS).map(lambda f: scaled(original, f)))
    return st.one_of(*strategies).map(copy.deepcopy)  # never the shared lists and tables above


# ------------------------------------------------------------------------------------------ doc helpers

def leaves(doc: Any, path: tuple = ()) -> list[tuple]:
    """Paths of every scalar or list-of-scalars value (list items too)."""
    out: list[tuple] = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += leaves(v, (*path, k))
    elif _is_aot(doc):
        for i, t in enumerate(doc):
            out += leaves(t, (*path, i))
    else:
        out.append(path)
        if isinstance(doc, list):
            out += [(*path, i) for i in range(len(doc))]
    return out


def tables(doc: Any, path: tuple = ()) -> list[tuple]:
    """Paths of every table (top level included) and array-of-tables element."""
    out: list[tuple] = [path] if isinstance(doc, dict) else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            if isinstance(v, dict) or _is_aot(v):
                out += tables(v, (*path, k))
    elif _is_aot(doc):
        for i, t in enumerate(doc):
            out += tables(t, (*path, i))
    return out


def get(doc: Any, path: tuple) -> Any:
    for p in path:
        doc = doc[p]
    return doc


def put(doc: Any, path: tuple, value: Any) -> None:
    get(doc, path[:-1])[path[-1]] = value


def delete(doc: Any, path: tuple) -> None:
    del get(doc, path[:-1])[path[-1]]


def nodes(doc: dict) -> list[str]:
    out = []
    for kind in ("inertia", "tuned_damper", "viscous_damper"):
        v = doc.get(kind)
        if isinstance(v, list):
            out += [t["name"] for t in v if isinstance(t, dict) and isinstance(t.get("name"), str)]
    return out or ["nose"]


def _schema_fields(doc: dict, path: tuple) -> list[str]:
    """Field names the loader knows for the table at ``path`` (so absent optional fields get fuzzed too)."""
    from vproto.model import files as modelfile
    head = path[0] if path else None
    if not path:
        return sorted(modelfile.TOP_LEVEL)
    if len(path) == 2 and head in modelfile.SCHEMA:
        return sorted(modelfile.SCHEMA[head])
    from vproto.model.fields import keys

    return sorted({"analysis": modelfile.ANALYSIS, "governor": modelfile.GOVERNOR, "motor": modelfile.MOTOR,
                   "air_engine_runs": keys(*modelfile.TABLES["air_engine_runs"])}.get(head, {}))


# ------------------------------------------------------------------------------------------ doc mutations
# Each takes (draw, doc), mutates doc in place and returns a short description.

def op_set_value(draw, doc: dict) -> str:
    """Replace a field (present or not yet) with a hostile value."""
    paths = leaves(doc)
    if draw(st.integers(0, 3)) == 0:  # a field the loader knows, present or not
        tabs = [t for t in tables(doc) if _schema_fields(doc, t)]
        t = draw(st.sampled_from(tabs))
        path = (*t, draw(st.sampled_from(_schema_fields(doc, t))))
        original = get(doc, path) if path[-1] in get(doc, t) else None
    else:
        path = draw(st.sampled_from(paths))
        original = get(doc, path)
    value = draw(hostile_value(original))
    put(doc, path, value)
    return f"set {path} = {value!r}"[:300]


def op_delete_field(draw, doc: dict) -> str:
    paths = leaves(doc)
    if not paths:
        return "nothing to delete"
    path = draw(st.sampled_from(paths))
    parent = get(doc, path[:-1])
    if isinstance(parent, list):
        parent.pop(path[-1])
    else:
        delete(doc, path)
    return f"delete {path}"


def op_unknown_field(draw, doc: dict) -> str:
    t = draw(st.sampled_from(tables(doc)))
    key = draw(st.sampled_from(["colour", "Inertia", "stiffnes", "at ", "", "name2", "air_engine", "valve",
                                "x.y", "ü"]))
    value = draw(st.sampled_from([1, "1 kg", True, [1], {"a": 1}]))
    get(doc, t)[key] = value
    return f"add unknown {t}.{key!r} = {value!r}"


def op_duplicate(draw, doc: dict) -> str:
    """Duplicate an element (same name), or give one element another's name."""
    kinds = [k for k, v in doc.items() if _is_aot(v)]
    if not kinds:
        return "no arrays to duplicate"
    kind = draw(st.sampled_from(kinds))
    arr = doc[kind]
    i = draw(st.integers(0, len(arr) - 1))
    if draw(st.booleans()) or len(arr) < 2:
        arr.append(copy.deepcopy(arr[i]))
        return f"duplicate {kind}[{i}]"
    j = draw(st.integers(0, len(arr) - 1))
    if "name" in arr[j]:
        arr[i]["name"] = arr[j]["name"]
    return f"rename {kind}[{i}] to the name of {kind}[{j}]"


REF_KEYS = ("at", "between", "twist", "nose", "flywheel", "stator")


def op_bad_ref(draw, doc: dict) -> str:
    """Point a node reference to a missing node, the same node twice, a ring node, a cylinder name ..."""
    refs = [p for p in leaves(doc) if isinstance(p[-1], str) and p[-1] in REF_KEYS]
    if not refs:
        return "no references"
    path = draw(st.sampled_from(refs))
    ns = nodes(doc)
    old = get(doc, path)
    if isinstance(old, list):
        a = draw(st.sampled_from(ns))
        new = draw(st.sampled_from([[a, a], [a, "nowhere"], ["nowhere", a], [a], [a, a, a], [], [a, 1],
                                    "".join(ns[:1]), [a, "cyl1"]]))
    else:
        new = draw(st.sampled_from(["nowhere", "", "cyl1", "K1", "coupling", "damper_ring", "nose_damper_ring",
                                    ns[0], ns[-1], "Nose", " nose", 0, ["nose"]]))
    put(doc, path, new)
    return f"ref {path} = {new!r}"


def op_remove_kind(draw, doc: dict) -> str:
    keys = list(doc)
    if not keys:
        return "nothing to remove"
    key = draw(st.sampled_from(keys))
    how = draw(st.sampled_from(["delete", "empty", "scalar", "table", "list-of-scalars"]))
    if how == "delete":
        del doc[key]
    else:
        doc[key] = {"delete": None, "empty": [], "scalar": 3, "table": {"name": "x"}, "list-of-scalars": [1, 2]}[how]
    return f"{how} {key}"


def _chain(doc: dict, n: int) -> None:
    last = nodes(doc)[-1] if doc.get("inertia") else None
    doc.setdefault("inertia", [])
    doc.setdefault("shaft", [])
    if not isinstance(doc["inertia"], list) or not isinstance(doc["shaft"], list):
        return
    for k in range(n):
        name = f"extra{k}"
        doc["inertia"].append({"name": name, "inertia": "0.01 kg*m^2"})
        if last is not None:
            doc["shaft"].append({"name": f"Kx{k}", "between": [last, name], "stiffness": "1e5 N*m/rad"})
        last = name


def op_many(draw, doc: dict) -> str:
    """Many elements: a long chain of inertias and shafts, or many copies of one element.

    At most 50 more nodes: the damped-mode pairing of vproto.lumped.modes is O(n^4) in Python (200 nodes take
    2-20 s; see the report of the fuzz campaign), elements that add no node up to 500 copies."""
    n = draw(st.sampled_from([2, 10, 50]))
    kinds = [k for k, v in doc.items() if _is_aot(v)]
    if draw(st.booleans()) or not kinds:
        _chain(doc, n)
        return f"chain of {n} more inertias"
    kind = draw(st.sampled_from(kinds))
    if kind in ("excitation", "damper", "load", "mount", "scenario", "shaft"):
        n = draw(st.sampled_from([n, 500]))
    if kind == "cylinder":
        n = min(n, 12)  # each reads its pressure tables
    proto = doc[kind][-1]
    for k in range(n):
        t = copy.deepcopy(proto)
        if "name" in t:
            t["name"] = f"{t['name']}_{k}"
        doc[kind].append(t)
    return f"{n} more {kind}"


def _element_catalogue(doc: dict, draw) -> dict[str, Callable[[], Any]]:
    ns = nodes(doc)
    a = draw(st.sampled_from(ns))
    b = draw(st.sampled_from(ns))
    return {
        "inertia": lambda: {"name": "new_node", "inertia": "1 kg*m^2"},
        "shaft": lambda: {"name": "new_shaft", "between": [a, b], "stiffness": "1e6 N*m/rad", "damping": 1.0,
                          "allowable_torque": "1 kN*m"},
        "coupling": lambda: {"name": "new_coupling", "between": [a, b], "stiffness": "5e5 N*m/rad",
                             "relative_damping": 0.8, "allowable_torque": "300 kN*m",
                             "allowable_fault_torque": "400 kN*m", "reference_frequency": "10 Hz"},
        "viscous_damper": lambda: {"name": "new_ring", "at": a, "ring_inertia": "0.01 kg*m^2",
                                   "damping": "20 N*m*s/rad", "stiffness": 0},
        "mount": lambda: {"at": a, "stiffness": "1e6 N*m/rad", "damping": 1.0},
        "load": lambda: {"at": a, "constant": "10 N*m", "linear": "1 N*m*s/rad", "quadratic": "0.001 N*m*s^2"},
        "damper": lambda: {"at": a, "damping": "1.5 N*m*s/rad"},
        "gear": lambda: {"between": [a, b], "ratio": 2.5},
        "excitation": lambda: {"at": a, "order": 2, "amplitude": "100 N*m", "phase": "30 deg"},
        "tuned_damper": lambda: {"name": "new_td", "at": a, "ring_inertia": "3000 kg*mm^2", "tuning_ratio": 0.9,
                                 "dynamic_magnifier": 3.5},
    }


def op_add_element(draw, doc: dict) -> str:
    """Add an element of any kind (possibly one the example lacks), then maybe spoil one of its fields."""
    cat = _element_catalogue(doc, draw)
    kind = draw(st.sampled_from(sorted(cat) + ["governor", "motor", "motor_circuit", "scenario", "analysis"]))
    if kind in cat:
        t = cat[kind]()
        if kind == "gear":  # a geared branch to a new node (a gear between connected nodes closes a loop)
            if draw(st.booleans()):
                t["between"] = [t["between"][0], "geared"]
                doc.setdefault("inertia", [])
                if isinstance(doc["inertia"], list):
                    doc["inertia"].append({"name": "geared", "inertia": "0.5 kg*m^2"})
        if kind == "inertia" and isinstance(doc.get("shaft", []), list):
            doc.setdefault("shaft", []).append({"name": "new_node_shaft", "between": [nodes(doc)[-1], "new_node"],
                                                "stiffness": "1e5 N*m/rad"})
        arr = doc.setdefault(kind, [])
        if not isinstance(arr, list):
            return f"{kind} is not an array"
        arr.append(t)
        target = (kind, len(arr) - 1)
    else:
        at = draw(st.sampled_from(nodes(doc)))
        if kind == "governor":
            t = draw(st.sampled_from([{"at": at, "frequency": "1 Hz", "damping_ratio": 0.5},
                                      {"at": at, "stiffness": "100 N*m/rad", "damping": "10 N*m*s/rad"},
                                      {"at": at, "type": "pi", "kp": "10 N*m*s/rad", "ki": "100 N*m/rad"}]))
            doc["governor"] = t
        elif kind == "motor":
            t = copy.deepcopy(_parsed("compressor_startup")["motor"])
            t["at"] = at
            doc["motor"] = t
        elif kind == "motor_circuit":
            t = {"at": at, "poles": 4, "frequency": "50 Hz", "voltage": "400 V", "stator_resistance": "0.1 ohm",
                 "rotor_resistance": "0.1 ohm", "stator_leakage_inductance": "1 mH",
                 "rotor_leakage_inductance": "1 mH", "magnetizing_inductance": "30 mH"}
            doc["motor"] = t
            kind = "motor"
        elif kind == "scenario":
            t = {"name": "new_scenario", "kind": "start", "loaded": False, "duration": "0.1 s",
                 "timestep": "1e-4 s", "event_time": "0.05 s", "coupling_stiffness": "1e6 N*m/rad"}
            arr = doc.setdefault("scenario", [])
            if not isinstance(arr, list):
                return "scenario is not an array"
            arr.append(t)
            target = ("scenario", len(arr) - 1)
        else:
            t = {"max_order": 12, "harmonics_points": 720, "nose": at, "flywheel": at, "twist": [at, nodes(doc)[0]],
                 "nose_limit": "0.15 deg", "strokes": 4, "sweep_rpm": [750, 6500, 250], "time_domain": False}
            doc["analysis"] = t
        if kind != "scenario":
            target = (kind,)
    desc = f"add {kind}"
    if draw(st.booleans()):
        t = get(doc, target)
        key = draw(st.sampled_from(sorted(t)))
        value = draw(hostile_value(t[key]))
        t[key] = value
        desc += f" with {key} = {value!r}"[:200]
    return desc


def op_scale(draw, doc: dict) -> str:
    """Scale a numeric field (number or "NUMBER UNIT") by 1e-300 .. 1e300: extreme but often valid."""
    paths = [p for p in leaves(doc) if isinstance(get(doc, p), (int, float, str)) and not isinstance(get(doc, p), bool)
             and scaled(get(doc, p), 2.0) != get(doc, p)]
    if not paths:
        return "nothing to scale"
    path = draw(st.sampled_from(paths))
    f = draw(st.sampled_from(FACTORS[1:] + [0.9, 1.1, 10.0, 0.1, 100.0, 0.01]))
    put(doc, path, scaled(get(doc, path), f))
    return f"scale {path} by {f:g}"


def op_section(draw, doc: dict) -> str:
    """A field of [analysis], [governor], [motor] or [[scenario]] (the table added first if missing)."""
    from vproto.model import files as modelfile
    sec = draw(st.sampled_from(["analysis", "governor", "motor", "scenario"]))
    schema = {"analysis": modelfile.ANALYSIS, "governor": modelfile.GOVERNOR, "motor": modelfile.MOTOR,
              "scenario": modelfile.SCENARIO}[sec]
    at = draw(st.sampled_from(nodes(doc)))
    if sec == "scenario":
        if not isinstance(doc.get("motor"), dict):
            doc["motor"] = copy.deepcopy(_parsed("compressor_startup")["motor"])
            doc["motor"]["at"] = at
        arr = doc.setdefault("scenario", [])
        if not _is_aot(arr):
            arr = doc["scenario"] = [{"name": "s1", "kind": "start", "duration": "0.1 s"}]
        t = draw(st.sampled_from(arr))
    else:
        if not isinstance(doc.get(sec), dict):
            doc[sec] = {"analysis": {"max_order": 12}, "governor": {"at": at, "frequency": "1 Hz"},
                        "motor": copy.deepcopy(_parsed("compressor_startup")["motor"])}[sec]
            if sec == "motor":
                doc[sec]["at"] = at
        t = doc[sec]
    key = draw(st.sampled_from(sorted(schema)))
    value = draw(hostile_value(t.get(key)))
    t[key] = value
    return f"[{sec}] {key} = {value!r}"[:300]


def op_scale_kind(draw, doc: dict) -> str:
    """Scale one field in every element of a kind (all inertias x 1e-9, all stiffnesses x 1e9, ...)."""
    kinds = [k for k, v in doc.items() if _is_aot(v)]
    if not kinds:
        return "no arrays"
    kind = draw(st.sampled_from(kinds))
    keys = sorted({k for t in doc[kind] for k, v in t.items() if scaled(v, 2.0) != v})
    if not keys:
        return f"nothing to scale in {kind}"
    key = draw(st.sampled_from(keys))
    f = draw(st.sampled_from([1e-12, 1e-9, 1e-6, 1e-3, 1e3, 1e6, 1e9, 1e12]))
    for t in doc[kind]:
        if key in t:
            t[key] = scaled(t[key], f)
    return f"scale every {kind}.{key} by {f:g}"


DOC_OPS = (op_scale_kind, op_scale_kind, op_section, op_section, op_set_value, op_set_value, op_set_value, op_scale, op_scale, op_scale, op_delete_field, op_unknown_field,
           op_duplicate, op_bad_ref, op_remove_kind, op_many, op_many, op_add_element, op_add_element, op_add_element)


# ------------------------------------------------------------------------------------------ text mutations
# Each maps the file's bytes to new bytes.

TEXT_OPS = ("garbage", "utf16", "utf16le", "latin1", "nul", "truncate", "deep_array", "deep_table", "bom", "crlf",
            "huge_string", "empty", "duplicate_key", "huge_int", "many_digits", "dotted_deep", "only_comment")


def text_mutation(draw, data: bytes) -> tuple[bytes, str]:
    kind = draw(st.sampled_from(TEXT_OPS))
    text = data.decode("utf-8")
    if kind == "garbage":
        out = draw(st.binary(min_size=1, max_size=400))
    elif kind == "utf16":
        out = text.encode("utf-16")
    elif kind == "utf16le":
        out = text.encode("utf-16-le")
    elif kind == "latin1":
        out = text.replace("\n", "\n# größe \n", 1).encode("latin-1", errors="replace")
    elif kind == "nul":
        k = draw(st.integers(0, len(data)))
        out = data[:k] + b"\x00" + data[k:]
    elif kind == "truncate":
        out = data[:draw(st.integers(0, len(data)))]
    elif kind in ("deep_array", "deep_table", "dotted_deep"):
        n = draw(st.sampled_from([50, 500, 5000, 50000]))
        extra = {"deep_array": "deep = " + "[" * n + "]" * n,
                 "deep_table": "deep = " + "{a = " * n + "1" + "}" * n,
                 "dotted_deep": "deep" + ".a" * n + " = 1"}[kind]
        out = (extra + "\n").encode() + data
    elif kind == "bom":
        out = b"\xef\xbb\xbf" + data
    elif kind == "crlf":
        out = data.replace(b"\n", b"\r\n")
    elif kind == "huge_string":
        out = ('description2 = "' + "x" * draw(st.sampled_from([10**4, 10**6])) + '"\n').encode() + data
    elif kind == "empty":
        out = b""
    elif kind == "duplicate_key":
        out = data + b"\nname = \"again\"\n"
    elif kind == "huge_int":
        out = re.sub(rb"= (\d+(?:\.\d+)?)\s*(#.*)?$", lambda m: b"= " + b"9" * 400, data, count=3, flags=re.M)
    elif kind == "many_digits":
        out = re.sub(rb"= (\d+(?:\.\d+)?)\s*(#.*)?$", lambda m: b"= " + b"9" * 5000, data, count=1, flags=re.M)
    else:  # only_comment
        out = b"# nothing here\n"
    return out, f"text:{kind}"


# ------------------------------------------------------------------------------------------ pressure tables

PRESSURE_OPS = ("pa", "partial", "nan_row", "inf_row", "nonmono", "binary", "utf16", "empty", "comments_only",
                "three_cols", "negative", "radians", "duplicate_rpm", "weird_suffix", "delete_all", "dir_entry",
                "huge_values", "few_points", "decimal_comma", "angles_1440", "tiny", "duplicate_angle", "zero_rpm",
                "sparse", "one_file", "offset_angles", "zeros", "max_bar", "spike", "constant", "step")


def pressure_mutation(draw) -> tuple:
    kind = draw(st.sampled_from(PRESSURE_OPS))
    prefix = draw(st.sampled_from(["cylpress", "motored"]))
    rpm = draw(st.sampled_from(["750", "1000", "3000", "6500"]))
    seed = draw(st.integers(0, 2**16))
    return (kind, prefix, rpm, seed)


def _rows(text: str) -> tuple[list[str], list[tuple[float, float]]]:
    head, rows = [], []
    for line in text.splitlines():
        if line.startswith("#") or not line.strip():
            head.append(line)
        else:
            a, p = line.split()
            rows.append((float(a), float(p)))
    return head, rows


def _fmt(head: list[str], rows) -> str:
    return "\n".join(head + [f"{a} {p}" for a, p in rows]) + "\n"


def apply_pressure(folder: Path, mutation: tuple) -> None:
    import random

    kind, prefix, rpm, seed = mutation
    rnd = random.Random(seed)
    f = folder / f"{prefix}.{rpm}"
    head, rows = _rows(f.read_text())
    n = len(rows)
    if kind == "pa":
        f.write_text(_fmt(head, [(a, p * 1e5) for a, p in rows]))
    elif kind == "partial":
        cut = rnd.choice([90.0, 360.0, 600.0, 700.0])
        f.write_text(_fmt(head, [r for r in rows if r[0] < cut]))
    elif kind in ("nan_row", "inf_row"):
        k = rnd.randrange(n)
        bad = "nan" if kind == "nan_row" else rnd.choice(["inf", "-inf", "1e400"])
        rows2 = [f"{a} {p}" for a, p in rows]
        rows2[k] = rnd.choice([f"{rows[k][0]} {bad}", f"{bad} {rows[k][1]}"])
        f.write_text("\n".join(head + rows2) + "\n")
    elif kind == "nonmono":
        k = rnd.randrange(n - 1)
        rows[k], rows[k + 1] = rows[k + 1], rows[k]
        f.write_text(_fmt(head, rows))
    elif kind == "binary":
        f.write_bytes(bytes(rnd.randrange(256) for _ in range(rnd.choice([1, 100, 5000]))))
    elif kind == "utf16":
        f.write_bytes(f.read_text().encode("utf-16"))
    elif kind == "empty":
        f.write_text("")
    elif kind == "comments_only":
        f.write_text("\n".join(head) + "\n")
    elif kind == "three_cols":
        f.write_text("\n".join(head + [f"{a} {p} 1.0" for a, p in rows]) + "\n")
    elif kind == "negative":
        k = rnd.randrange(n)
        rows[k] = (rows[k][0], -abs(rows[k][1]) - 1.0)
        f.write_text(_fmt(head, rows))
    elif kind == "radians":
        f.write_text(_fmt(head, [(math.radians(a), p) for a, p in rows]))
    elif kind == "duplicate_rpm":
        shutil.copy(f, folder / f"{prefix}.{rpm}.0")
    elif kind == "weird_suffix":
        name = rnd.choice(["abc", "-100", "1e3", "0", "00", "99999999999999999999999", "1000.5", " 1000", "1000 ",
                           "1,000", "inf", "nan", "1000.txt", "0.0000001"])
        shutil.copy(f, folder / f"{prefix}.{name}")
    elif kind == "delete_all":
        for g in folder.glob(f"{prefix}.*"):
            g.unlink()
    elif kind == "dir_entry":
        f.unlink()
        f.mkdir()
    elif kind == "huge_values":
        f.write_text(_fmt(head, [(a, p * 1e300) for a, p in rows]))
    elif kind == "few_points":
        f.write_text(_fmt(head, rows[:: max(1, n // rnd.choice([3, 7, 8, 9]))]))
    elif kind == "decimal_comma":
        f.write_text("\n".join(head + [f"{a:.1f} {p:.3f}".replace(".", ",") for a, p in rows]) + "\n")
    elif kind == "angles_1440":
        f.write_text(_fmt(head, [(2 * a, p) for a, p in rows]))
    elif kind == "tiny":
        f.write_text(_fmt(head, [(a, p * 1e-300) for a, p in rows]))
    elif kind == "duplicate_angle":
        k = rnd.randrange(1, n)
        rows[k] = (rows[k - 1][0], rows[k][1])
        f.write_text(_fmt(head, rows))
    elif kind == "zero_rpm":
        shutil.copy(f, folder / f"{prefix}.0")
        shutil.copy(f, folder / f"{prefix}.1000000000")
    elif kind == "sparse":
        f.write_text(_fmt(head, rows[::90]))
    elif kind == "one_file":
        for g in folder.glob(f"{prefix}.*"):
            if g != f:
                g.unlink()
    elif kind == "zeros":  # valid but odd: no pressure at all
        f.write_text(_fmt(head, [(a, 0.0) for a, p in rows]))
    elif kind == "max_bar":  # 3000 bar everywhere: the largest accepted
        f.write_text(_fmt(head, [(a, 3000.0) for a, p in rows]))
    elif kind == "spike":
        k = rnd.randrange(n)
        rows[k] = (rows[k][0], 2999.0)
        f.write_text(_fmt(head, rows))
    elif kind == "constant":
        f.write_text(_fmt(head, [(a, 1.0) for a, p in rows]))
    elif kind == "step":  # a jump from 0 to 3000 bar between two samples
        f.write_text(_fmt(head, [(a, 3000.0 if a < 360 else 0.0) for a, p in rows]))
    else:  # offset_angles: -360..359
        f.write_text(_fmt(head, [(a - 360.0, p) for a, p in rows]))


# ------------------------------------------------------------------------------------------ cases

@dataclass
class Case:
    """One generated model file: the example it came from, what was done to it, the bytes to write."""

    example: str
    ops: list[str]
    data: bytes
    pressure: tuple | None = None
    filename: str = "model.toml"
    uses_pressure: bool = False

    def __repr__(self) -> str:
        extra = f", pressure={self.pressure!r}" if self.pressure else ""
        return f"Case({self.example!r}, ops={self.ops!r}{extra}, {len(self.data)} bytes)"

    def _repr_pretty_(self, p, cycle) -> None:  # hypothesis prints this, not the bytes
        p.text(repr(self))

    def write(self, folder: Path) -> Path:
        path = folder / self.filename
        path.write_bytes(self.data)
        if self.uses_pressure:
            if self.pressure is None:
                os.symlink(EXAMPLES / "pressure", folder / "pressure")
            else:
                shutil.copytree(EXAMPLES / "pressure", folder / "pressure")
                apply_pressure(folder / "pressure", self.pressure)
        return path


@st.composite
def model_cases(draw, examples=CRANK, *, max_ops: int = 3, text_ops: bool = True, pressure: bool = True) -> Case:
    """A shipped example with 1..max_ops dict mutations, sometimes a text mutation or a spoilt pressure table."""
    name = draw(st.sampled_from(examples))
    doc = example_doc(name)
    ops = [draw(st.sampled_from(DOC_OPS))(draw, doc) for _ in range(draw(st.integers(1, max_ops)))]
    data = dumps(doc).encode("utf-8")
    if text_ops and draw(st.integers(0, 7)) == 0:
        data, desc = text_mutation(draw, data)
        ops.append(desc)
    mut = None
    if pressure and name in PRESSURE_USERS and draw(st.integers(0, 3)) == 0:
        mut = pressure_mutation(draw)
    filename = draw(st.sampled_from(["model.toml"] * 6 + ["my model ü.toml", "m.TOML", "model"]))
    return Case(name, ops, data, mut, filename, uses_pressure=name in PRESSURE_USERS)


@st.composite
def text_cases(draw, examples=(*CRANK, "air_engine")) -> Case:
    """A shipped example with a text-level mutation only (encodings, garbage, nesting, sizes)."""
    name = draw(st.sampled_from(examples))
    data = (EXAMPLES / f"{name}.toml").read_bytes()
    data, desc = text_mutation(draw, data)
    return Case(name, [desc], data, None, "model.toml", uses_pressure=name in PRESSURE_USERS)


@st.composite
def pressure_cases(draw) -> Case:
    """An unchanged I4 example with one spoilt pressure table."""
    name = draw(st.sampled_from(PRESSURE_USERS))
    data = (EXAMPLES / f"{name}.toml").read_bytes()
    return Case(name, [], data, pressure_mutation(draw), "model.toml", uses_pressure=True)


@st.composite
def air_engine_cases(draw, *, max_ops: int = 3) -> Case:
    doc = example_doc("air_engine")
    ops = [draw(st.sampled_from(AIR_OPS))(draw, doc) for _ in range(draw(st.integers(1, max_ops)))]
    data = dumps(doc).encode("utf-8")
    if draw(st.integers(0, 7)) == 0:
        data, desc = text_mutation(draw, data)
        ops.append(desc)
    return Case("air_engine", ops, data)


def op_air_lists(draw, doc: dict) -> str:
    """[air_engine_runs] lists: empty, one level, duplicates, hostile items, not a list."""
    study = doc.setdefault("air_engine_runs", {})
    if not isinstance(study, dict):
        return "air_engine_runs is not a table"
    key = draw(st.sampled_from(["flywheel_inertias", "weights", "preloads", "rise_angles", "timing_supply_pressures",
                                "timing_intake_advances", "timing_intake_durations", "timing_exhaust_advances",
                                "timing_exhaust_durations"]))
    old = study.get(key)
    if not isinstance(old, list) or not old:
        old = ["1 kg*m^2", "2 kg*m^2"]
    how = draw(st.sampled_from(["empty", "one", "dupes", "item", "scalar", "many", "nested"]))
    if how == "empty":
        new = []
    elif how == "one":
        new = old[:1]
    elif how == "dupes":
        new = [old[0]] * 3
    elif how == "item":
        new = list(old)
        new[draw(st.integers(0, len(new) - 1))] = draw(hostile_value(old[0]))
    elif how == "scalar":
        new = old[0] if old else 1
    elif how == "many":
        new = [scaled(old[0], 1.0 + k * 1e-3) for k in range(draw(st.sampled_from([10, 1000])))]
    else:
        new = [old]
    study[key] = new
    return f"air_engine_runs.{key} {how}"[:200]


def op_air_valve(draw, doc: dict) -> str:
    """The [[air_valve]]s: not an array of tables, an unknown side, the intake missing, two intakes."""
    how = draw(st.sampled_from(["scalar", "unknown", "delete_intake", "table", "swap"]))
    v = doc.get("air_valve")
    if how == "scalar":
        doc["air_valve"] = 3
    elif how == "table":
        doc["air_valve"] = {"lash": 1}
    elif not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
        return "air_valve is not an array of tables"
    elif how == "unknown":
        v[0]["side"] = "middle"
    elif how == "delete_intake":
        doc["air_valve"] = [x for x in v if x.get("side") != "intake"]
    else:
        for x in v:
            x["side"] = "intake"
    return f"air_valve {how}"


AIR_OPS = (op_set_value, op_set_value, op_set_value, op_scale, op_scale, op_scale, op_delete_field, op_unknown_field,
           op_remove_kind, op_air_lists, op_air_valve)
