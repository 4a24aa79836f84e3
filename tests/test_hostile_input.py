"""Hostile and absurd input to the crank-train and compressor side: every case ends in one error line
naming the file, element and field with exit status 2, or in a correct, finite result; nothing is
written outside ``--out``; no size is allocated before it is checked.

The cases are the kinds of failure a reliability tester found (wrong answers with exit 0, unbounded
work, tracebacks, misleading messages), each with more than the one file that showed it.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

import vproto
from vproto.cli import main
from vproto.errors import ModelError, SimulationError
from vproto.io import json_text
from vproto.model.files import load_machine

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
pytestmark = pytest.mark.validation


@pytest.fixture(scope="module")
def i4_text() -> str:
    return (EXAMPLES / "i4_crank.toml").read_text()


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _one_error(code: int, err: str, *parts: str) -> str:
    """Exit 2 with exactly one stderr line, ``vproto: error: ...``, containing every part."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("vproto: error: "), err
    for p in parts:
        assert p in lines[0], (p, lines[0])
    return lines[0]


def _model(tmp_path: Path, text: str, name: str = "m.toml") -> Path:
    """A model file beside a copy of the shipped pressure tables."""
    if not (tmp_path / "pressure").exists():
        shutil.copytree(EXAMPLES / "pressure", tmp_path / "pressure")
    path = tmp_path / name
    path.write_text(text)
    return path


# ------------------------------------------------------------------ absurd values: refused, named

I4_CASES = [  # (old text, new text, element, field, phrase of the allowed range)
    ('inertia = "1200 kg*mm^2"', "inertia = 1e300", "[[inertia]] 'nose'", "inertia", "at most 1e+09"),
    ('inertia = "120000 kg*mm^2"', 'inertia = "5 kg*m"', "[[inertia]] 'flywheel'", "inertia", "dimension"),
    ('stiffness = "483500 N*m/rad"', "stiffness = 1e300", "[[shaft]] 'K0'", "stiffness", "at most 1e+16"),
    ('stiffness = "322300 N*m/rad"', "stiffness = -3", "[[shaft]] 'K1'", "stiffness", "positive"),
    ('bore = "80 mm"', 'bore = "80 km"', "[[cylinder]] 'cyl1'", "bore", "at most 1000 m"),
    ('bore = "80 mm"', 'bore = "5 m"', "[[cylinder]] 'cyl1'", "bore", "<= 2 m"),
    ('reciprocating_mass = "0.4 kg"', 'reciprocating_mass = "4000 kg"', "[[cylinder]] 'cyl1'",
     "reciprocating_mass", "80 mm bore"),
    ('tdc_angle = "0 deg"', "tdc_angle = 1e20", "[[cylinder]] 'cyl1'", "tdc_angle", "at most"),
    ('tdc_angle = "540 deg"', 'tdc_angle = "5000 deg"', "[[cylinder]] 'cyl2'", "tdc_angle", "720 deg"),
    ('frequency = "1 Hz"', 'frequency = "-1 Hz"', "[governor]", "frequency", "positive"),
    ('damping_ratio = 0.5', "damping_ratio = -0.5", "[governor]", "damping_ratio", "0 to 10"),
    ('twist = ["nose", "flywheel"]', 'twist = ["nose", "nose"]', "[analysis]", "twist", "two different"),
    ("max_order = 12 ", "max_order = 0.1 ", "[analysis]", "max_order", "from 0.5"),
    ("max_order = 12 ", "max_order = 1e6 ", "[analysis]", "max_order", "to 200"),
    ("max_order = 12 ", "max_order = 12\nharmonics_points = 2000000000\n", "[analysis]", "harmonics_points",
     "to 262144"),
    ("max_order = 12 ", "max_order = 40\nharmonics_points = 100\n", "[analysis]", "harmonics_points", "from 320"),
    ("max_order = 12 ", "max_order = 12\nsweep_rpm = [750, 6500, 1e-6]\n", "[analysis]", "sweep_rpm",
     "at most 20000 speeds"),
    ("max_order = 12 ", "max_order = 12\nsweep_rpm = [750, inf, 250]\n", "[analysis]", "sweep_rpm", "<= 1e+06"),
]


@pytest.mark.parametrize("old,new,element,field,phrase", I4_CASES, ids=[c[1][:30] for c in I4_CASES])
def test_absurd_values_are_refused_naming_file_element_field(tmp_path, capsys, i4_text, old, new, element, field,
                                                             phrase):
    assert old in i4_text
    path = _model(tmp_path, i4_text.replace(old, new, 1))
    code, out, err = _run(["modes", path, "--json"], capsys)
    _one_error(code, err, str(path), element, f"field '{field}'", phrase)
    assert out == ""


@pytest.mark.parametrize("extra,element,field,phrase", [
    ('[[excitation]]\nat = "nose"\norder = 2\namplitude = 1e308\n', "[[excitation]] #1", "amplitude", "1e+10"),
    ('[[excitation]]\nat = "nose"\norder = 2\namplitude = 1\nphase = 1e20\n', "[[excitation]]", "phase", "at most"),
    ('[[excitation]]\nat = "nose"\norder = 1e5\namplitude = 1\n', "[[excitation]]", "order", "<= 200"),
    ('[[inertia]]\nname = "out"\ninertia = 1\n[[gear]]\nbetween = ["flywheel", "out"]\nratio = 1e200\n',
     "[[gear]]", "ratio", "at most 1e+06"),
    ('[[inertia]]\nname = "out"\ninertia = 1\n[[gear]]\nbetween = ["flywheel", "out"]\nratio = 1e4\n',
     "[[gear]]", "ratio", "<= 1000"),
    ('[[gear]]\nbetween = ["nose", "flywheel"]\nratio = 2\n', "[[gear]]", "ratio", "cannot turn"),
])
def test_absurd_elements_are_refused(tmp_path, capsys, i4_text, extra, element, field, phrase):
    path = _model(tmp_path, i4_text + "\n" + extra)
    code, _, err = _run(["modes", path], capsys)
    _one_error(code, err, str(path), element, f"field '{field}'", phrase)


@pytest.mark.parametrize("old,new,field,phrase", [
    ('duration = "4 s"', 'duration = "590 s"\ntimestep = "1e-7 s"', "duration", "at most 2e+07 steps"),
    ('duration = "4 s"', 'duration = "1e6 s"', "duration", "<= 600 s"),
])
def test_scenario_sizes_are_checked_at_load(tmp_path, capsys, old, new, field, phrase):
    path = tmp_path / "c.toml"
    path.write_text((EXAMPLES / "compressor_startup.toml").read_text().replace(old, new, 1))
    code, _, err = _run(["modes", path], capsys)
    _one_error(code, err, str(path), "[[scenario]] 'start_unloaded'", f"field '{field}'", phrase)


def test_duplicate_scenario_names_are_refused(tmp_path, capsys):
    text = (EXAMPLES / "compressor_startup.toml").read_text()
    text = text.replace('name = "start_loaded"', 'name = "start_unloaded"', 1)
    path = tmp_path / "c.toml"
    path.write_text(text)
    code, _, err = _run(["modes", path], capsys)
    _one_error(code, err, str(path), "[[scenario]] 'start_unloaded'", "field 'name'", "not already used")


def test_an_air_engine_file_under_sweep_says_what_it_is(tmp_path, capsys):
    code, _, err = _run(["sweep", "air_engine", "--rpm", "300"], capsys)
    _one_error(code, err, "air_engine.toml is an air engine's model file ([air_engine_runs])", "`vproto run ",
               "sweep takes machines with a periodic excitation")
    assert _run(["modes", "air_engine"], capsys)[0] == 0  # modes takes it: the lumped twin at an operating point


# ------------------------------------------------------------------ pressure tables


def _tables(tmp_path: Path, i4_text: str, transform) -> Path:
    folder = tmp_path / "pressure"
    shutil.copytree(EXAMPLES / "pressure", folder)
    for f in folder.glob("cylpress.*"):
        f.write_bytes(transform(f.read_text()))
    return _model(tmp_path, i4_text)


def _rows(text: str, fn) -> str:
    out = []
    for line in text.splitlines():
        cols = line.split("#")[0].split()
        if len(cols) == 2:
            row = fn(float(cols[0]), float(cols[1]))
            if row is not None:
                out.append(row)
        else:
            out.append(line)
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("name,transform,phrase", [
    ("pascal", lambda t: _rows(t, lambda a, p: f"{a} {p * 1e5}").encode(), "look like Pa"),
    ("one_point_1e300", lambda t: _rows(t, lambda a, p: f"{a} {1e300 if a == 10 else p}").encode(),
     "up to 3000 bar"),
    ("half_cycle", lambda t: _rows(t, lambda a, p: f"{a} {p}" if a <= 400 else None).encode(),
     "whole 720 deg cycle"),
    ("utf16", lambda t: t.encode("utf-16"), "UTF-16"),
    ("binary", lambda t: bytes(range(256)) * 8, "UTF-8"),
])
def test_bad_pressure_tables_are_refused_naming_the_table(tmp_path, capsys, i4_text, name, transform, phrase):
    path = _tables(tmp_path, i4_text, transform)
    code, _, err = _run(["sweep", path, "--rpm", "3000"], capsys)
    _one_error(code, err, str(tmp_path / "pressure" / "cylpress."), "pressure table", phrase)


# ------------------------------------------------------------------ unreadable model files


@pytest.mark.parametrize("name,data,phrase", [
    ("utf16", None, "UTF-16"),
    ("binary", bytes(range(256)) * 20, "not UTF-8"),
    ("deep", ("name = 'x'\na = " + "[" * 5000 + "]" * 5000 + "\n").encode(), "nested too deeply"),
    ("folder", b"", "folder"),
])
def test_unreadable_model_files_give_one_line(tmp_path, capsys, i4_text, name, data, phrase):
    path = tmp_path / f"{name}.toml"
    if name == "folder":
        path.mkdir()
    else:
        path.write_bytes(data if data is not None else i4_text.encode("utf-16"))
    code, _, err = _run(["modes", path], capsys)
    _one_error(code, err, str(path), "model file", phrase)


def test_a_mistyped_example_name_lists_the_examples(capsys):
    code, _, err = _run(["modes", "i4_crankk"], capsys)
    _one_error(code, err, "i4_crank_damper", "compressor_startup", "did you mean 'i4_crank'")


# ------------------------------------------------------------------ command lines


@pytest.mark.parametrize("orders,phrase", [
    ("0.25", "multiple of 0.5"), ("0.3", "multiple of 0.5"), ("1e6", "up to 200"), ("190", "harmonics_points"),
    ("-2", "positive"), ("nan", "positive"),
])
def test_orders_that_are_not_excited_are_refused(capsys, orders, phrase):
    code, out, err = _run(["sweep", "i4_crank", "--rpm", "3000", "--orders", orders], capsys)
    _one_error(code, err, "field 'orders'", phrase)


def test_an_order_above_max_order_is_computed_not_zero(i4_text, tmp_path):
    """``--orders 13`` on the I4 (max_order 12): the gas torque has order 13; it is computed exactly as
    with ``max_order = 13``."""
    base = load_machine(_model(tmp_path, i4_text))
    wide = load_machine(_model(tmp_path, i4_text.replace("max_order = 12 ", "max_order = 13 "), "w.toml"))
    rpm = [1500.0, 3000.0, 4500.0]
    picked = vproto.sweep(base, rpm, orders=[13]).amplitude_deg("nose", 13)
    assert np.all(picked > 1e-5)
    assert_allclose(picked, vproto.sweep(wide, rpm).amplitude_deg("nose", 13), rtol=1e-12)


@pytest.mark.parametrize("rpm,phrase", [
    ("750:6500:1e-4", "at most 20000 speeds"), ("750:inf:250", "START:STOP:STEP"), ("750:nan:250", "START"),
    ("1e300", "comma list"), ("0:100:10", "0.001 <= START"), ("3000,-1", "from 0.001"), ("1e-300", "from 0.001"),
])
def test_speed_ranges_are_checked_before_allocation(capsys, rpm, phrase):
    code, _, err = _run(["sweep", "i4_crank", "--rpm", rpm], capsys)
    _one_error(code, err, "--rpm", phrase)


@pytest.mark.parametrize("args,phrase", [
    (["--rpm", "1e300", "--cycles", "1"], "from 0.001 to 1e+06 rev/min"),
    (["--rpm", "1e-300", "--cycles", "1"], "0 (a start from rest)"),
    (["--rpm", "3000", "--cycles", "1e9"], "at most 2e+08 steps"),
    (["--rpm", "3000", "--cycles", "2", "--dt", "1e-12"], "from 1e-9 s"),
    (["--rpm", "3000", "--cycles", "-1"], "positive"),
])
def test_simulation_sizes_are_checked_before_allocation(capsys, args, phrase):
    code, _, err = _run(["simulate", "i4_crank", *args], capsys)
    _one_error(code, err, phrase)


def test_output_options_on_files_and_folders_give_one_line(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("keep me")
    cases = [
        (["sweep", "i4_crank", "--rpm", "3000", "--csv", tmp_path], "--csv", "(a folder)"),
        (["sweep", "i4_crank", "--rpm", "3000", "--csv", a_file / "x.csv"], "--csv", "below the file"),
        (["sweep", "i4_crank", "--rpm", "3000", "--csv", "/proc/nope.csv"], "/proc/nope.csv", "cannot write"),
        (["simulate", "i4_crank", "--rpm", "3000", "--cycles", "1", "--out", a_file], "--out", "(a file)"),
        (["simulate", "i4_crank", "--rpm", "3000", "--cycles", "1", "--rerun", a_file / "r.rrd"], "--rerun",
         "below the file"),
        (["export-mjcf", "i4_crank", "--out", a_file], "--out", "(a file)"),
        (["export-mjcf", "i4_crank", "--out", a_file / "sub"], "--out", "below the file"),
    ]
    for argv, *parts in cases:
        code, _, err = _run(argv, capsys)
        line = _one_error(code, err, *parts)
        assert ".tmp" not in line and "/." not in line  # the user's path, never a temporary file
    assert a_file.read_text() == "keep me"


def test_a_closed_pipe_is_not_a_traceback():
    """``vproto sweep ... --json | head -c 10``: the reader leaves early; no BrokenPipeError traceback."""
    cmd = (f"{sys.executable} -m vproto sweep i4_crank --rpm 750:6500:10 --json | head -c 10; "
           "exit ${PIPESTATUS[0]}")
    run = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, timeout=120)
    assert run.stdout == '{"rpm": [7'
    assert "Traceback" not in run.stderr and "BrokenPipe" not in run.stderr, run.stderr
    assert run.returncode == 0


def test_a_governor_that_clamps_the_train_is_named_not_halve_dt(tmp_path, capsys, i4_text):
    """A 5000 Hz governor (or one above half the first mode): refused naming [governor], with the
    frequency it should have; it is not a time-step problem."""
    for f in ("5000 Hz", "300 Hz"):
        path = _model(tmp_path, i4_text.replace('frequency = "1 Hz"', f'frequency = "{f}"'), f"g{f[:3]}.toml")
        code, _, err = _run(["simulate", path, "--rpm", "3000", "--cycles", "2"], capsys)
        line = _one_error(code, err, str(path), "[governor] at 'flywheel'", "first flexible mode (496 Hz)",
                          "at most 49.6 Hz")
        assert "--dt" not in line


# ------------------------------------------------------------------ output names and JSON


@pytest.mark.parametrize("name", ["../../escaped", "x" * 300, "a/b\\c:d*?"])
def test_model_names_never_steer_or_break_export_paths(tmp_path, capsys, i4_text, name):
    path = _model(tmp_path, i4_text.replace('name = "i4_crank"', f"name = {json.dumps(name)}"))
    out = tmp_path / "deep" / "out"
    code, _, err = _run(["export-mjcf", path, "--out", out], capsys)
    assert code == 0, err
    written = [p for p in tmp_path.rglob("*") if p.is_file() and p.stat().st_mtime_ns > 0]
    outside = [p for p in written if out not in p.parents and p.parent != tmp_path
               and (tmp_path / "pressure") not in p.parents]
    assert outside == []
    assert all(len(p.name) <= 90 for p in out.rglob("*"))
    import mujoco

    assert mujoco.MjModel.from_xml_path(str(out / "scene.xml")).nbody > 6


def test_json_never_holds_nan_or_infinity():
    with pytest.raises(SimulationError, match=r"at \$\.amplitude_deg\.nose\[1\]"):
        json_text({"rpm": [1.0], "amplitude_deg": {"nose": [0.5, math.nan]}})
    with pytest.raises(SimulationError, match=r"\$\.a"):
        json_text({"a": math.inf})
    assert json.loads(json_text({"a": [1.0, 2]})) == {"a": [1.0, 2]}


def test_every_shipped_example_passes_the_plausibility_bounds():
    for path in sorted(EXAMPLES.glob("*.toml")):
        if "air_engine" in path.name:
            continue
        machine = load_machine(path)
        assert vproto.modes(machine).frequencies_hz[0] > 0


def test_python_api_gets_the_same_bounds_as_files():
    from vproto.model.machine import Cylinder, Inertia

    with pytest.raises(ModelError, match="at most 1e\\+09"):
        Inertia(name="x", inertia=1e300)
    with pytest.raises(ModelError, match="reciprocating_mass"):
        Cylinder(name="c", at="x", bore=0.08, throw=0.04, rod_length=0.13, reciprocating_mass=4000.0,
                 tdc_angle=0.0)


def test_export_mjcf_takes_every_machine_kind(tmp_path, capsys):
    import mujoco

    for model in ("i4_crank", "compressor_startup", "air_engine"):
        out = tmp_path / model
        code, stdout, err = _run(["export-mjcf", model, "--out", out], capsys)
        assert code == 0, err
        assert mujoco.MjModel.from_xml_path(str(out / "scene.xml")).nbody > 5


def test_a_tuned_governor_is_tuned_on_its_own_node(tmp_path, i4_text):
    """frequency/damping_ratio give the rigid train, referred to the governor's node, that frequency:
    k = J_at (2π f)²; at the nose of the ungeared I4 J_at is the whole train's inertia too."""
    from vproto.lumped.governor import rigid_inertia

    at_nose = load_machine(_model(tmp_path, i4_text.replace('at = "flywheel"\nfrequency', 'at = "nose"\nfrequency')))
    assert at_nose.governor.at == "nose"
    assert_allclose(at_nose.governor.stiffness, rigid_inertia(at_nose, "nose") * (2 * math.pi) ** 2, rtol=1e-12)


def test_a_stray_air_engine_key_is_not_an_air_engine(tmp_path, capsys, i4_text):
    path = _model(tmp_path, "air_engine = 1\n" + i4_text)
    code, _, err = _run(["modes", path], capsys)
    _one_error(code, err, str(path), "field 'air_engine'", "one of the keys")


_TWO = """
name = "dup"
[[inertia]]
name = "a"
inertia = 1.0
[[inertia]]
name = "b"
inertia = 2.0
[[shaft]]
name = "k"
between = ["a", "b"]
stiffness = 1e5
"""


@pytest.mark.parametrize("extra, words", [
    ('[[excitation]]\nname = "e"\nat = "a"\norder = 1\namplitude = 10\n'
     '[[excitation]]\nname = "e"\nat = "b"\norder = 2\namplitude = 10\n', ["'e'", "[[excitation]] at 'a' order 1"]),
    ('[[mount]]\nname = "k"\nat = "b"\nstiffness = 100\n', ["'k'", "a [[shaft]]"]),
    ('[[mount]]\nname = "a"\nat = "b"\nstiffness = 100\n', ["'a'", "a node"]),
])
def test_two_elements_of_one_name_are_refused(extra, words, tmp_path, capsys):
    """One name, one element: probes, kernel records and MJCF bodies are named by it (a second excitation
    named like the first, a mount named like a shaft or a node, were taken and their outputs mixed)."""
    model = tmp_path / "dup.toml"
    model.write_text(_TWO + extra)
    assert main(["modes", str(model)]) == 2
    err = capsys.readouterr().err
    assert "field 'name'" in err and "no other element" in err and all(w in err for w in words), err
