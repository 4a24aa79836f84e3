"""Model files: the documented subset parses as written; every bad input gives one clear error."""

from __future__ import annotations

import math
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vproto.errors import ModelError
from vproto.model.files import load_machine, loads_machine

pytestmark = pytest.mark.validation

GOOD = """
name = "two"

[[inertia]]
name = "a"
inertia = "1200 kg*mm^2"

[[inertia]]
name = "b"
inertia = 0.5

[[shaft]]
name = "s"
between = ["a", "b"]
stiffness = "3e5 N*m/rad"
damping = "2 N*m*s/rad"

[[damper]]
at = "a"
damping = 1.5

[[excitation]]
at = "a"
order = 2
amplitude = "10 N*m"
phase = "90 deg"
"""


def write(tmp_path: Path, text: str, name: str = "m.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_subset_parses_with_units(tmp_path):
    m = load_machine(write(tmp_path, GOOD))
    assert m.name == "two"
    assert_allclose(m.inertias[0].inertia, 1.2e-3, rtol=1e-15)
    assert_allclose(m.shafts[0].stiffness, 3e5, rtol=1e-15)
    assert_allclose(m.shafts[0].damping, 2.0, rtol=1e-15)
    assert_allclose(m.of_kind("excitation")[0].phase, math.pi / 2, rtol=1e-15)
    assert m.shafts[0].between == ("a", "b")


def test_i4_example_parses_as_written(i4, i4_damper):
    assert [i.name for i in i4.inertias] == ["nose", "throw1", "throw2", "throw3", "throw4", "flywheel"]
    assert_allclose([c.tdc_angle for c in i4.cylinders], np.radians([0, 540, 180, 360]), rtol=1e-15)
    assert_allclose(i4.cylinders[0].bore, 0.08, rtol=1e-15)
    assert i4.cylinders[0].pressure is not None and len(i4.cylinders[0].pressure.tables) >= 2
    assert i4_damper.tuned_dampers[0].tuning_ratio == 0.9


def expect(tmp_path, text, *fragments, name="m.toml", file=None):
    """Loading must fail with one ModelError whose message has every fragment and the file."""
    p = write(tmp_path, text, name)
    with pytest.raises(ModelError) as info:
        load_machine(p)
    msg = str(info.value)
    assert msg.startswith(str(file or p) + ": "), msg
    for f in fragments:
        assert f in msg, f"{f!r} not in {msg!r}"
    assert "\n" not in msg
    return msg


def test_unknown_key(tmp_path):
    expect(tmp_path, GOOD.replace('name = "s"', 'name = "s"\nstifness = 1'),
           "[[shaft]] 's'", "field 'stifness'", "one of the fields", "'stiffness'")


def test_unknown_top_level_key(tmp_path):
    expect(tmp_path, "shafts = 1\n" + GOOD, "field 'shafts'", "one of the keys")


def test_missing_field(tmp_path):
    expect(tmp_path, GOOD.replace('stiffness = "3e5 N*m/rad"\n', ""),
           "[[shaft]] 's'", "field 'stiffness'", "required field 'stiffness' is missing")


def test_missing_name(tmp_path):
    expect(tmp_path, GOOD.replace('name = "two"\n', ""), "model file", "field 'name'", "non-empty string")


def test_wrong_unit_dimension(tmp_path):
    expect(tmp_path, GOOD.replace('inertia = "1200 kg*mm^2"', 'inertia = "1200 kg*mm"'),
           "[[inertia]] 'a'", "field 'inertia'", "kg*m^2", "'1200 kg*mm'")


def test_unparsable_unit(tmp_path):
    expect(tmp_path, GOOD.replace('"3e5 N*m/rad"', '"3e5 Nm per rad"'),
           "[[shaft]] 's'", "field 'stiffness'", "N*m/rad", "'3e5 Nm per rad'")


def test_angle_with_length_unit(tmp_path):
    expect(tmp_path, GOOD.replace('"90 deg"', '"90 mm"'), "[[excitation]]", "field 'phase'", "angle", "'90 mm'")


def test_negative_inertia(tmp_path):
    expect(tmp_path, GOOD.replace("inertia = 0.5", 'inertia = "-0.5 kg*m^2"'),
           "[[inertia]] 'b'", "field 'inertia'", "positive inertia", "'-0.5 kg*m^2'")


def test_negative_damping(tmp_path):
    expect(tmp_path, GOOD.replace("damping = 1.5", "damping = -1.5"),
           "[[damper]]", "field 'damping'", ">= 0", "-1.5")


def test_unknown_node(tmp_path):
    expect(tmp_path, GOOD.replace('between = ["a", "b"]', 'between = ["a", "c"]'),
           "[[shaft]] 's'", "field 'between'", "one of the nodes ['a', 'b']", "'c'")


def test_unknown_node_in_excitation(tmp_path):
    expect(tmp_path, GOOD.replace('at = "a"\norder', 'at = "z"\norder'),
           "[[excitation]] at 'z'", "field 'at'", "'z'")


def test_disconnected_train(tmp_path):
    text = GOOD + '\n[[inertia]]\nname = "lonely"\ninertia = 1.0\n'
    expect(tmp_path, text, "machine", "one connected train", "not connected: lonely")


def test_duplicate_node(tmp_path):
    text = GOOD + '\n[[inertia]]\nname = "a"\ninertia = 1.0\n'
    expect(tmp_path, text, "[[inertia]] 'a'", "field 'name'", "not already used")


def test_between_wrong_shape(tmp_path):
    expect(tmp_path, GOOD.replace('between = ["a", "b"]', 'between = "a-b"'),
           "[[shaft]] 's'", "field 'between'", "two node names", "'a-b'")


def test_not_toml(tmp_path):
    expect(tmp_path, "name = \n", "model file", "valid TOML")


def test_missing_file(tmp_path):
    with pytest.raises(ModelError, match=r"nope\.toml: model file: expected a readable TOML file"):
        load_machine(tmp_path / "nope.toml")


CYL = GOOD + """
[[cylinder]]
name = "c1"
at = "a"
bore = "80 mm"
throw = "40 mm"
rod_length = "130 mm"
reciprocating_mass = "0.4 kg"
tdc_angle = "0 deg"
pressure = "p/cyl"
"""


def table(folder: Path, rpm: int, body: str | None = None) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    if body is None:
        a = np.arange(0, 720, 10.0)
        body = "\n".join(f"{x:g} {1 + 40 * math.exp(-((x - 15) / 30) ** 2):.4f}" for x in a)
    (folder / f"cyl.{rpm}").write_text(body + "\n")


def test_cylinder_with_tables(tmp_path):
    table(tmp_path / "p", 1000)
    table(tmp_path / "p", 3000)
    m = load_machine(write(tmp_path, CYL))
    assert m.cylinders[0].pressure.speeds_rpm == (1000.0, 3000.0)


def test_rod_shorter_than_throw(tmp_path):
    table(tmp_path / "p", 1000)
    expect(tmp_path, CYL.replace('"130 mm"', '"30 mm"'),
           "[[cylinder]] 'c1'", "field 'rod_length'", "rod longer than throw", "'30 mm'")


def test_rod_with_offset_too_short(tmp_path):
    table(tmp_path / "p", 1000)
    expect(tmp_path, CYL.replace('rod_length = "130 mm"', 'rod_length = "45 mm"\noffset = "10 mm"'),
           "field 'rod_length'", "0.05 m")


def test_missing_pressure_tables(tmp_path):
    expect(tmp_path, CYL, "[[cylinder]] 'c1'", "field 'pressure'", "cyl.<rpm>", "'p/cyl'")


@pytest.mark.parametrize("body, fragment", [
    ("0 1.0 3.0\n" + "\n".join(f"{x} 1.0" for x in range(10, 720, 10)), "two columns"),
    ("0 abc\n" + "\n".join(f"{x} 1.0" for x in range(10, 720, 10)), "two numbers"),
    ("\n".join(f"{x} 1.0" for x in range(0, 720, 10)) + "\n100 1.0", "strictly increasing"),
    ("\n".join(f"{x} -1.0" for x in range(0, 720, 10)), "pressure >= 0"),
    ("0 1\n10 1\n20 1", "at least 8 points"),
    ("\n".join(f"{x} 1.0" for x in range(0, 300, 10)), "covering the whole 720 deg cycle"),
])
def test_malformed_table(tmp_path, body, fragment):
    table(tmp_path / "p", 2000, body)
    expect(tmp_path, CYL, "pressure table", fragment, file=tmp_path / "p" / "cyl.2000")


def test_tuned_damper_needs_exactly_one_of_ratio_or_stiffness(tmp_path):
    text = GOOD + '\n[[tuned_damper]]\nat = "a"\nring_inertia = 0.003\ndynamic_magnifier = 3.5\n'
    expect(tmp_path, text, "[[tuned_damper]]", "exactly one of 'tuning_ratio' and 'stiffness'", "neither")
    text2 = text + "tuning_ratio = 0.9\nstiffness = 1e4\n"
    expect(tmp_path, text2, "exactly one of", "both")


def test_gear_zero_ratio_and_inconsistent_loop(tmp_path):
    text = GOOD + '\n[[gear]]\nbetween = ["a", "b"]\nratio = 0\n'
    expect(tmp_path, text, "[[gear]]", "field 'ratio'", "non-zero")
    loop = GOOD + ('\n[[inertia]]\nname = "c"\ninertia = 1.0\n[[gear]]\nbetween = ["a", "c"]\nratio = 2\n'
                   '[[gear]]\nbetween = ["c", "b"]\nratio = 2\n[[gear]]\nbetween = ["a", "b"]\nratio = 3\n')
    expect(tmp_path, loop, "[[gear]]", "field 'ratio'", "consistent with the shafts and gears of its loop")


def test_analysis_section_errors(tmp_path):
    expect(tmp_path, GOOD + '\n[analysis]\nnose = "q"\n', "[analysis]", "field 'nose'", "'q'")
    expect(tmp_path, GOOD + '\n[analysis]\nsweep_rpm = [100, 50, 10]\n', "[analysis]", "field 'sweep_rpm'")
    expect(tmp_path, GOOD + '\n[analysis]\nstrokes = 3\n', "[analysis]", "field 'strokes'", "2 or 4")


def test_python_api_errors_without_file():
    from vproto.model.machine import Inertia

    with pytest.raises(ModelError, match=re.escape("[[inertia]] 'x': field 'inertia': expected a positive inertia")):
        Inertia(name="x", inertia=-1.0)


def test_loads_machine_from_string():
    m = loads_machine(GOOD)
    assert m.source is None and m.name == "two"
