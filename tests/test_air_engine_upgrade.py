"""The air engine's old layout of tables ([air_engine], [geometry], [valve.*], [study], ...): refused by every
loader with the command that rewrites it, and ``vproto upgrade`` writing it as a machine file of element
kinds that loads into the same machine, to the bit (``tests/data/air_engine_old_layout.toml`` is the shipped
example as it was in the old layout)."""

from __future__ import annotations

import math
import random
from dataclasses import replace
from pathlib import Path

import pytest

import vproto
from vproto.cli import main
from vproto.errors import ModelError
from vproto.model.air_engine_legacy import load_air_engine as load_old
from vproto.model.air_engine_machine import air_engine_machine, air_engine_of
from vproto.model.load import load_air_engine

OLD = Path(__file__).parent / "data" / "air_engine_old_layout.toml"


def _same_machine(a, b) -> None:
    assert (a.name, a.inertias, a.gears, a.elements, a.analysis, a.air_engine) == \
        (b.name, b.inertias, b.gears, b.elements, b.analysis, b.air_engine)


def test_the_old_layout_is_refused_naming_the_upgrade(capsys):
    with pytest.raises(ModelError, match=r"old layout of tables.*`vproto upgrade .*air_engine_old_layout.toml`"):
        vproto.load(OLD)
    assert main(["modes", str(OLD)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "vproto upgrade" in err and "examples/air_engine.toml" in err


def test_upgrade_writes_the_shipped_example_machine(tmp_path, capsys):
    out = tmp_path / "new" / "engine.toml"
    assert main(["upgrade", str(OLD), "--out", str(out)]) == 0
    assert "machine layout written to" in capsys.readouterr().out
    _same_machine(vproto.load(out), vproto.load("air_engine"))  # the example, rewritten by hand, is the same engine
    assert load_air_engine(out) == replace(load_old(OLD), source=str(out))


def test_upgrade_refuses_an_existing_file_and_a_bad_old_file_writes_nothing(tmp_path, capsys):
    out = tmp_path / "engine.toml"
    out.write_text("keep me\n")
    assert main(["upgrade", str(OLD), "--out", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err and out.read_text() == "keep me\n"
    bad = tmp_path / "bad.toml"
    bad.write_text(OLD.read_text().replace('bore = "52 mm"', 'bore = "-52 mm"'))
    assert main(["upgrade", str(bad), "--out", str(tmp_path / "new.toml")]) == 2
    err = capsys.readouterr().err
    assert "[geometry]: field 'bore'" in err and "'-52 mm'" in err and not (tmp_path / "new.toml").exists()
    assert main(["upgrade", str(OLD), "--out", str(out), "--overwrite"]) == 0
    _same_machine(vproto.load(out), vproto.load("air_engine"))


#: (table line, field, unit, low, high) of old-layout values the generated engines vary
_VARIED = [("[geometry]", "bore", "mm", 30.0, 80.0), ("[geometry]", "flywheel_inertia", "kg*m^2", 0.01, 0.5),
           ("[supply]", "pressure", "MPa", 0.2, 1.2), ("[valve.intake]", "advance", "deg", -20.0, 20.0),
           ("[valve.exhaust]", "duration", "deg", 100.0, 160.0), ("[valve.intake]", "lash", "mm", 0.0, 0.5),
           ("[load]", "linear", "N*m*s/rad", 0.0, 0.2), ("[start]", "angle", "deg", -170.0, 170.0),
           ("[study]", "timing_load", "N*m*s/rad", 0.01, 0.2), ("[simulation]", "linear_ratio", "", 0.9, 0.995)]


def _with(text: str, table: str, field: str, literal: str) -> str:
    lines, sec = text.splitlines(), ""
    for i, line in enumerate(lines):
        if line.startswith("["):
            sec = line.split("#")[0].strip()
        elif sec == table and line.split("=")[0].strip() == field:
            lines[i] = f"{field} = {literal}"
            return "\n".join(lines) + "\n"
    i = lines.index(next(x for x in lines if x.startswith(table)))
    lines.insert(i + 1, f"{field} = {literal}")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("seed", range(6))
def test_generated_old_files_upgrade_to_the_same_engine_to_the_bit(tmp_path, seed):
    """Random values (with units, and bare SI numbers) in the old layout: the upgraded file's description
    equals the old reader's to the last bit, and its machine is the description's."""
    rng = random.Random(seed)
    text = OLD.read_text()
    for table, field, unit, lo, hi in rng.sample(_VARIED, 5):
        v = rng.uniform(lo, hi)
        text = _with(text, table, field, f'"{v!r} {unit}"' if unit else repr(v))
    old = tmp_path / "old.toml"
    old.write_text(text)
    out = tmp_path / "new.toml"
    assert main(["upgrade", str(old), "--out", str(out)]) == 0
    a, b = load_air_engine(out), load_old(old)
    assert a == replace(b, source=str(out))
    _same_machine(vproto.load(out), air_engine_machine(b))
    assert air_engine_of(vproto.load(out)).geometry.bore == b.geometry.bore
    assert math.isfinite(a.geometry.swept_volume)


def test_upgrade_refuses_a_machine_file_saying_what_it_is(tmp_path, capsys):
    from vproto.assets import example_model

    out = tmp_path / "new.toml"
    for model in (example_model("air_engine"), example_model("i4_crank")):
        assert main(["upgrade", str(model), "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "not the air engine's old layout" in err and "machine file already" in err
        assert not out.exists()
