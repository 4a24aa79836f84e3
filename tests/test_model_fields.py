"""Fields declared once (vproto.model.fields): the loader, the checks, the errors and the README tables
all come from each record's declarations, so they cannot drift apart."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from vproto.assets import example_model
from vproto.errors import ModelError
from vproto.model import field_tables, fields, files
from vproto.model.field_tables import BEGIN, END
from vproto.model.fields import PLAIN, Spec, check_value, specs
from vproto.model.files import loads_machine
from vproto.model.machine import Inertia, Shaft
from vproto.units import DIMENSIONS

ROOT = Path(__file__).resolve().parents[1]
AIR = example_model("air_engine").read_text()
#: the air engine's tables in its model file -> the label its errors carry
_AIR = {"[[air_cylinder]]": "[[air_cylinder]] 'cylinder'", "[[air_valve]]": "[[air_valve]] 'intake'",
        "[[crank_load]]": "[[crank_load]] 'crank_load'", "[[starter]]": "[[starter]] 'starter'",
        "[air_engine_runs]": "[air_engine_runs]"}


def test_the_reference_tables_are_the_generated_ones():
    for name, body in field_tables.doc_blocks().items():
        page = ROOT / field_tables.DOCS / f"{name}.md"
        text = page.read_text()
        head = BEGIN.format(name)
        assert head in text, f"{page} lacks the block {head}"
        a = text.index(head) + len(head)
        written = text[a:text.index(END, a)].strip("\n")
        assert written == body, f"{page} is stale: run `python -m vproto.model.field_tables`"


def test_every_table_is_on_one_reference_page():
    """Each model-file table (every kind's, by its family) is on exactly one page, and a kind that names no
    page is refused with the pages it may name."""
    pages = field_tables.doc_blocks()
    for table in files.TABLES:
        head = f"`[{table}]`" if table in files.SINGLE else f"`[[{table}]]`"
        on = [name for name, body in pages.items() if f"{head}\n\n| field" in body or f"{head}\n\n|" in body]
        assert len(on) == 1, (table, on)

    class Stray:
        family = "nowhere"

    import vproto.model.kinds as registry

    table = next(iter(registry.kinds()))
    real = registry.kinds()[table]
    registry.kinds()[table] = Stray
    try:
        with pytest.raises(KeyError, match="nowhere"):
            field_tables.doc_blocks()
    finally:
        registry.kinds()[table] = real


def _all_tables():
    for name, (cls, extra) in files.TABLES.items():
        yield name, fields.keys(cls, extra)


@pytest.mark.parametrize("name,decl", list(_all_tables()), ids=[n for n, _ in _all_tables()])
def test_every_key_has_a_known_kind_and_a_consistent_range(name, decl):
    assert decl, name
    for key, s in decl.items():
        assert isinstance(s, Spec), (name, key)
        assert s.kind in DIMENSIONS or s.kind in PLAIN, (name, key, s.kind)
        assert s.kind != "list" or s.of in DIMENSIONS, (name, key)
        assert s.lo <= s.hi, (name, key)
        if not s.required and s.default is not None and s.default is not fields.REQUIRED and not s.choices \
                and s.kind in DIMENSIONS:
            check_value(s, key, s.default, name)  # a default inside its own range
        assert s.allowed(key) and "\n" not in s.allowed(key)


def _set(text: str, table: str, key: str, value: str) -> str:
    """``text`` with ``key = value`` in ``[table]`` (replaced, or added after the header)."""
    lines, sec, done = text.splitlines(), "", False
    for i, line in enumerate(lines):
        if line.startswith("["):
            sec = line.split("#")[0].strip()
        elif sec == table and re.match(rf"{re.escape(key)}\s*=", line):
            lines[i], done = f"{key} = {value}", True
    if not done:
        i = lines.index(next(x for x in lines if x.startswith(table)))
        lines.insert(i + 1, f"{key} = {value}")
    return "\n".join(lines) + "\n"


def _outside(s: Spec) -> float:
    if math.isfinite(s.hi):
        return 2 * s.hi + 1
    return s.lo if s.open_lo else s.lo - max(1.0, abs(s.lo))


AIR_CASES = [(table, key) for table in _AIR for key, s in fields.keys(*files.TABLES[table.strip("[]")]).items()
             if s.kind in DIMENSIONS]


def _air_record(machine, table: str):
    name = table.strip("[]")
    return machine.air_engine if name == "air_engine_runs" else machine.of_kind(name)[0]


@pytest.mark.parametrize("table,key", AIR_CASES, ids=[f"{t}{k}" for t, k in AIR_CASES])
def test_each_air_engine_range_is_the_declared_one(table, key):
    """A value just outside a field's declared range is refused by the loader, naming the element, the
    field and the declared range, and so is the same value through the Python API."""
    from dataclasses import replace

    record = _air_record(loads_machine(AIR), table)
    s = specs(type(record))[key]
    bad = _outside(s)
    with pytest.raises(ModelError) as info:
        loads_machine(_set(AIR, table, key, repr(bad)), file="e.toml")
    exc = info.value
    assert (exc.file, exc.element, exc.field) == ("e.toml", _AIR[table], key), str(exc)
    assert exc.allowed.startswith(s.allowed(key)), (exc.allowed, s.allowed(key))
    assert exc.given == bad
    with pytest.raises(ModelError) as info:
        replace(record, **{key: bad})
    assert (info.value.field, info.value.allowed) == (key, exc.allowed)


GOOD = """
name = "two"
[[inertia]]
name = "a"
inertia = 1.0
[[inertia]]
name = "b"
inertia = 2.0
[[shaft]]
name = "s"
between = ["a", "b"]
stiffness = "3e5 N*m/rad"
"""


def test_file_and_python_give_one_message():
    with pytest.raises(ModelError) as in_file:
        loads_machine(GOOD.replace('"3e5 N*m/rad"', '"-3 N*m/rad"'), file="m.toml")
    with pytest.raises(ModelError) as in_python:
        Shaft(name="s", between=("a", "b"), stiffness=-3.0)
    assert in_file.value.allowed == in_python.value.allowed == specs(Shaft)["stiffness"].allowed("stiffness")
    assert str(in_file.value) == ("m.toml: [[shaft]] 's': field 'stiffness': expected a positive torsional "
                                  "stiffness [N*m/rad], got '-3 N*m/rad'")
    assert in_python.value.file is None


def test_allowed_texts():
    inertia = specs(Inertia)["inertia"]
    assert inertia.allowed("inertia") == "a positive inertia >= 1e-20 kg*m^2 (check the unit)"
    assert Spec("length", 0.0, 2.0, open_lo=True).allowed("bore") == "a bore > 0 and <= 2 m"
    assert Spec("angle", 0.0, 4 * math.pi, magnitude=True).allowed("phase") == "a phase within ±720 deg"
    assert Spec("ratio", 0.0, 10.0).allowed("damping_ratio") == "a damping ratio from 0 to 10"
    assert Spec("str", choices=("dq", "kloss")).allowed("model") == '"dq" or "kloss"'
    with pytest.raises(ModelError, match=r"at most 1e\+09 kg\*m\^2 in magnitude"):
        Inertia(name="x", inertia=1e300)


def test_unknown_and_missing_keys_name_the_declared_ones():
    with pytest.raises(ModelError) as info:
        loads_machine(GOOD + "colour = 1\n")
    assert info.value.allowed == f"one of the fields {sorted(files.SCHEMA['shaft'])}"
    with pytest.raises(ModelError, match="required field 'between' is missing"):
        loads_machine(GOOD.replace('between = ["a", "b"]\n', ""))
