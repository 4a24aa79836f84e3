"""Property-based fuzzing of the model-file loaders and the CLI with hostile and absurd input.

Generated model files are mutated copies of the shipped examples (``i4_crank`` and ``i4_crank_damper``
with their pressure tables, ``compressor_startup``, ``air_engine``; see ``tests/_fuzz_models.py``):
numeric fields replaced by 0, negatives, nan/inf, 1e300, 1e-300, 2**63, wrong types and absurd units;
fields deleted or unknown ones added; names duplicated; node references to missing nodes or the same
node twice; element kinds removed or multiplied; absent optional fields, tables and element kinds
added; encodings (UTF-16, Latin-1, binary garbage), deep nesting, huge numbers; spoilt pressure tables.

The property: every file ends either in a :class:`vproto.errors.ModelError` whose one-line message
starts with the file and names the element (and field), or in a machine whose modes (finite, positive,
ascending frequencies; finite damping ratios and shapes) and sweep at 1000 and 3000 rev/min (finite
amplitudes and torques) are finite.  Air-engine files: a ModelError or an engine whose every value is
finite.  The CLI (``modes``, ``sweep``, ``simulate`` in-process on generated command lines): exit 2 with
exactly one ``vproto: error: `` line on stderr (argparse usage errors: SystemExit 2), or exit 0 with
finite JSON.  ``simulate`` never runs: its argument checks run, then the MuJoCo build (crank trains) or
the run itself (air engine, checked to be finite and at most the model file's 3600 s) is stubbed.

Each example has a budget: at most ``EXAMPLE_SECONDS`` of wall time (hard stop at ``HARD_SECONDS``
with a traceback of where it hung) and ``EXAMPLE_MB`` of growth of the process's peak RSS.

Run length: by default every property runs a fixed, derandomized set of examples (reproducible in CI;
the whole file takes well under a minute on two cores).  ``VPROTO_FUZZ_EXAMPLES=N`` runs N random
examples per property instead, e.g. ``VPROTO_FUZZ_EXAMPLES=500 python -m pytest -q tests/test_fuzz.py``.
The files of a failing example are kept in ``VPROTO_FUZZ_KEEP`` (default ``<tmp>/vproto-fuzz-failures``);
the failure message names the folder.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import resource
import shutil
import signal
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.errors import UnsatisfiedAssumption

import vproto
from vproto.model.load import load_air_engine
from vproto.cli import main
from vproto.errors import ModelError
from vproto.model.files import load_machine

from _fuzz_models import (
    CRANK, DRIVELINES, EXAMPLES, PROTOCOL, Case, air_engine_cases, dumps, example_doc, model_cases, pressure_cases, text_cases,
)

pytestmark = pytest.mark.validation

EXAMPLE_SECONDS = 10.0
HARD_SECONDS = 60.0
EXAMPLE_MB = 300.0
SWEEP_RPM = [1000.0, 3000.0]

_N = int(os.environ.get("VPROTO_FUZZ_EXAMPLES", "0") or 0)
settings.register_profile("vproto-fuzz", deadline=None, derandomize=not _N, database=None, print_blob=True,
                          suppress_health_check=list(HealthCheck), max_examples=_N or 30)
FUZZ = settings.get_profile("vproto-fuzz")


def _examples(default: int) -> settings:
    return settings(FUZZ, max_examples=_N or default)


KEEP = Path(os.environ.get("VPROTO_FUZZ_KEEP") or Path(tempfile.gettempdir()) / "vproto-fuzz-failures")


# ------------------------------------------------------------------------------------------ budget

class FuzzTimeout(BaseException):  # not an Exception: no `except Exception` in the code under test swallows it
    pass


def _max_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@contextlib.contextmanager
def budget(what: str):
    """Wall time and peak-memory budget of one example; a hard stop (with a traceback) if it hangs."""
    def on_alarm(signum, frame):
        raise FuzzTimeout(f"over {HARD_SECONDS:g} s: {what}")

    rss0 = _max_rss_mb()
    t0 = time.perf_counter()
    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, HARD_SECONDS)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    elapsed = time.perf_counter() - t0
    grown = _max_rss_mb() - rss0
    assert elapsed < EXAMPLE_SECONDS, f"{elapsed:.1f} s (budget {EXAMPLE_SECONDS:g} s): {what}"
    assert grown < EXAMPLE_MB, f"peak RSS grew by {grown:.0f} MB (budget {EXAMPLE_MB:g} MB): {what}"


@contextlib.contextmanager
def case_folder(what: str):
    """A fresh folder for one example; kept (and named in the failure) when the example fails."""
    folder = Path(tempfile.mkdtemp(prefix="vproto-fuzz-"))
    try:
        yield folder
    except UnsatisfiedAssumption:
        raise
    except BaseException as exc:
        KEEP.mkdir(parents=True, exist_ok=True)
        dest = Path(tempfile.mkdtemp(prefix="case-", dir=KEEP))
        shutil.copytree(folder, dest, symlinks=True, dirs_exist_ok=True)
        (dest / "CASE.txt").write_text(what + "\n")
        exc.add_note(f"files of this example kept in {dest}")
        raise
    finally:
        shutil.rmtree(folder, ignore_errors=True)


# ------------------------------------------------------------------------------------------ checks

def check_error(exc: BaseException, folder: Path, model: Path | None = None) -> str:
    """A ModelError with one line: ``FILE: ELEMENT: field 'F': expected ..., got ...``, FILE in ``folder``."""
    assert isinstance(exc, ModelError), f"{type(exc).__name__} instead of ModelError: {exc}"
    msg = str(exc)
    assert msg and "\n" not in msg and "\r" not in msg, f"not one line: {msg!r}"
    assert exc.file, f"no file named: {msg}"
    assert exc.file.startswith(str(folder)), f"names {exc.file!r}, not a file of the model: {msg}"
    if type(exc) is ModelError:  # a ModelFileError tells it in a sentence of its own, naming the file
        assert msg.startswith(f"{exc.file}: "), f"does not start with the file: {msg}"
    assert exc.file in msg, f"does not name the file: {msg}"
    assert exc.element and str(exc.element) in msg, f"no element: {msg}"
    if type(exc) is ModelError:
        if exc.field:
            assert f"field '{exc.field}'" in msg, f"field not named: {msg}"
        assert ": expected " in msg and ", got " in msg, msg
    return msg


def _finite(x) -> bool:
    return bool(np.all(np.isfinite(np.asarray(x, dtype=complex if np.iscomplexobj(x) else float))))


def check_modes(r) -> None:
    f = r.frequencies_hz
    assert _finite(f) and np.all(f > 0) and np.all(np.diff(f) >= 0), f"frequencies {f}"
    assert _finite(r.damping_ratios), f"damping ratios {r.damping_ratios}"
    assert _finite([m.damped_frequency_hz for m in r.modes])
    if len(r.modes):
        assert _finite(r.shapes()), "mode shapes"
    assert isinstance(r.rigid_body_modes, int) and r.rigid_body_modes >= 0
    json.dumps(r.to_dict(), allow_nan=False)


def check_sweep(s) -> None:
    assert _finite(s.response), "sweep response not finite"
    assert _finite(s.shaft_torque), "sweep shaft torques not finite"
    json.dumps(s.to_dict(), allow_nan=False)


def analyse_model(path: Path, folder: Path) -> str:
    """Load, then modes and a small sweep: a ModelError (checked) or finite, physical results."""
    try:
        machine = load_machine(path)
    except ModelError as exc:
        return "refused: " + check_error(exc, folder, path)
    try:
        check_modes(vproto.modes(machine))
        check_sweep(vproto.sweep(machine, SWEEP_RPM))
    except ModelError as exc:
        return "analysis refused: " + check_error(exc, folder, path)
    return "ok"


def run_model_case(case: Case) -> str:
    with case_folder(repr(case)) as folder, budget(repr(case)):
        path = case.write(folder)
        return analyse_model(path, folder)


def _walk_finite(obj, where: str = "engine") -> None:
    if is_dataclass(obj):
        for f in fields(obj):
            _walk_finite(getattr(obj, f.name), f"{where}.{f.name}")
    elif isinstance(obj, (tuple, list)):
        for i, v in enumerate(obj):
            _walk_finite(v, f"{where}[{i}]")
    elif isinstance(obj, float):
        assert math.isfinite(obj), f"{where} = {obj}"


def run_air_case(case: Case) -> str:
    with case_folder(repr(case)) as folder, budget(repr(case)):
        path = case.write(folder)
        try:
            engine = load_air_engine(path)
        except ModelError as exc:
            return "refused: " + check_error(exc, folder, path)
        _walk_finite(engine)
        g = engine.geometry
        for v in (g.rod_length, g.swept_volume, g.crank_train_inertia, g.piston_mass,
                  engine.intake_valve.max_valve_lift, engine.exhaust_valve.port_area):
            assert math.isfinite(v), engine
        assert engine.supply.pressure > engine.exhaust.pressure
        assert g.piston_mass > 0 and g.rod_length > g.crank_radius
        return "ok"


# ------------------------------------------------------------------------------------------ model properties

@pytest.mark.parametrize("name", [*CRANK, *DRIVELINES, *PROTOCOL, "air_engine"])
def test_the_toml_writer_round_trips_the_examples(name):
    import tomllib

    doc = example_doc(name)
    assert tomllib.loads(dumps(doc)) == doc


@_examples(40)
@given(case=model_cases())
def test_crank_and_compressor_model_files(case):
    run_model_case(case)


@_examples(40)
@given(case=model_cases(DRIVELINES))
def test_geared_driveline_and_geometry_model_files(case):
    """The newer kinds (meshes, bearings, gear set, motor; variators, clutches, planetaries, vehicle, engine map,
    CVT runs; geometry shafts, a catalogue coupling), mutated as the crank trains are."""
    run_model_case(case)


@_examples(25)
@given(case=model_cases(PROTOCOL))
def test_pendulum_absorber_and_valve_train_model_files(case):
    """The element protocol's new kinds (a pendulum absorber; valve trains on a belt-driven camshaft), mutated
    as the crank trains are."""
    run_model_case(case)


@_examples(25)
@given(case=pressure_cases())
def test_pressure_tables(case):
    run_model_case(case)


@_examples(25)
@given(case=text_cases())
def test_encodings_garbage_and_nesting(case):
    if case.example == "air_engine":
        run_air_case(case)
    else:
        run_model_case(case)


@_examples(40)
@given(case=air_engine_cases())
def test_air_engine_model_files(case):
    run_air_case(case)


# ------------------------------------------------------------------------------------------ CLI property

class WouldRun(Exception):
    """Raised by the stubbed MuJoCo build: the simulate arguments passed every check."""


def _air_engine_run_stub(engine, *, duration=None, **kw):
    """Stands in for vproto.sim.air_engine.simulate: what the CLI's checks let through must be a sane run."""
    d = engine.settings.duration if duration is None else duration
    assert isinstance(d, float) and math.isfinite(d) and 0 < d <= 3600.0, \
        f"an air-engine run of {d!r} s got past the checks (the model file allows up to 3600 s)"
    raise WouldRun("air engine")


@dataclass
class CliCase:
    argv: list[str]  # "{model}" and "{tmp}" are filled in
    model: str  # example | compressor | example_path | generated | missing | folder | binary | air
    case: Case | None = None

    def __repr__(self) -> str:
        return f"CliCase({self.argv!r}, model={self.model!r}" + (f", case={self.case!r})" if self.case else ")")

    def _repr_pretty_(self, p, cycle) -> None:
        p.text(repr(self))


NUMBERS = ["0", "-1", "1e-300", "1", "0.5", "750", "1000", "3000", "6500", "1e6", "1e7", "1e300", "inf", "-inf",
           "nan", "1e-9", "250", "x", "", "1_000", "0x10", " 100 "]
ORDERS = ["0.25", "0.3", "13", "1e6", "-1", "nan", "x", "inf", "0", "1e-300", "2,4", "", "0.5", "1", "2", "4",
          "12", "200", "201", "2 4", "0.5,,1"]
TARGETS = ["{tmp}/out.csv", "{tmp}/existing.txt", "{tmp}/existing.txt/x.csv", "{tmp}", "{tmp}/adir", "",
           "{tmp}/new/deep/x.csv", " ", "{tmp}/adir/"]


GOOD_RPM = ["750", "1000", "3000", "6500", "250", "1", "1e5", "999999"]


def _mostly(good: list[str], bad: list[str]) -> st.SearchStrategy:
    return st.one_of(st.sampled_from(good), st.sampled_from(bad))


@st.composite
def rpm_texts(draw) -> str:
    form = draw(st.sampled_from(["range", "range", "list", "raw"]))
    if form == "range":
        return ":".join(draw(_mostly(GOOD_RPM, NUMBERS)) for _ in range(3))
    if form == "list":
        return ",".join(draw(st.lists(_mostly(GOOD_RPM, NUMBERS), min_size=1, max_size=4)))
    return draw(st.sampled_from([":", "::", "1000:2000", "1000:2000:250:5", "1e3", "abc", "-1000", "1000,nan",
                                 "1000,,2000", "1e3:1e3:0", "1000:1000:1", "1000:3000:1e-300", "1:1e6:1e-3",
                                 "3000:1000:250", "1000:1e300:1", "nan:nan:nan", "1000;2000"]))


@st.composite
def cli_cases(draw) -> CliCase:
    command = draw(st.sampled_from(["modes", "sweep", "sweep", "simulate", "simulate"]))
    model = draw(st.sampled_from(["example", "example", "compressor", "example_path", "generated", "generated",
                                  "missing", "folder", "binary", "air"]))
    case = draw(model_cases(max_ops=2, pressure=False)) if model == "generated" else None
    argv = [command, "{model}"]
    if command == "modes":
        if draw(st.booleans()):
            argv.append("--json")
        if draw(st.booleans()):
            argv += ["--engine", "lumped"]
    elif command == "sweep":
        argv += ["--rpm", draw(rpm_texts())]
        if draw(st.booleans()):
            argv += ["--orders", *draw(st.lists(_mostly(["0.5", "1", "2", "4", "6", "12"], ORDERS), min_size=1,
                                                max_size=3))]
        if draw(st.integers(0, 3)):
            argv.append("--json")
        if draw(st.integers(0, 3)) == 0:
            argv += ["--csv", draw(st.sampled_from(TARGETS))]
    else:
        argv += ["--rpm", draw(_mostly(["375", "1000", "3000", "6500", "1"], NUMBERS))]
        if draw(st.booleans()):
            argv += ["--cycles", draw(_mostly(["1", "2", "12", "0.5"], ["0", "-1", "1e12", "nan", "inf", "1e-300",
                                                                        "x", "1e7"]))]
        else:
            argv += ["--duration", draw(_mostly(["0.001", "0.1", "1"], ["0", "-1", "nan", "1e9", "1e-300", "inf"]))]
        if draw(st.booleans()):
            argv += ["--dt", draw(_mostly(["8e-5", "1e-5", "1e-4"], ["0", "-1", "nan", "1e-12", "1e-9", "1", "0.01",
                                                                    "1e-3", "inf"]))]
        if draw(st.integers(0, 3)) == 0:
            argv += ["--rpm-end", draw(st.sampled_from(["0", "-5", "nan", "1e7", "3000"])),
                     "--ramp-time", draw(st.sampled_from(["0", "-1", "nan", "inf", "1e9", "1"]))]
        if draw(st.integers(0, 3)) == 0:
            argv += ["--misfire", *draw(st.sampled_from([["cyl2"], ["nope"], ["cyl1", "cyl1"], [""]]))]
        if draw(st.integers(0, 3)) == 0:
            argv += ["--integrator", draw(st.sampled_from(["RK4", "implicitfast", "Euler", "implicit", "bogus"]))]
        if draw(st.integers(0, 3)) == 0:
            argv += [draw(st.sampled_from(["--out", "--rerun"])), draw(st.sampled_from(TARGETS))]
        argv += draw(st.sampled_from([["--json"], ["--json", "--quiet"], ["--quiet"]]))
    return CliCase(argv, model, case)


def _no_constants(text: str):
    raise ValueError(f"non-finite number {text} in the JSON output")


def _check_numbers(obj, where: str = "$") -> None:
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_numbers(v, f"{where}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _check_numbers(v, f"{where}[{i}]")
    elif isinstance(obj, float):
        assert math.isfinite(obj), where


def _show_on_stderr(message, category, filename, lineno, file=None, line=None) -> None:
    sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def _model_argument(cc: CliCase, folder: Path) -> str:
    if cc.model == "example":
        return "i4_crank"
    if cc.model == "compressor":
        return "compressor_startup"
    if cc.model == "example_path":
        return str(EXAMPLES / "i4_crank_damper.toml")
    if cc.model == "generated":
        return str(cc.case.write(folder))
    if cc.model == "missing":
        return str(folder / "missing.toml")
    if cc.model == "folder":
        return str(folder / "adir")
    if cc.model == "binary":
        (folder / "garbage.toml").write_bytes(bytes(range(256)) * 4)
        return str(folder / "garbage.toml")
    return "air_engine"


def run_cli_case(cc: CliCase) -> str:
    with case_folder(repr(cc)) as folder:
        (folder / "existing.txt").write_text("keep me\n")
        (folder / "adir").mkdir()
        model = _model_argument(cc, folder)
        argv = [a.replace("{model}", model).replace("{tmp}", str(folder)) for a in cc.argv]
        if argv[0] == "sweep":  # a valid but long sweep is not what this property is about
            from vproto.lumped.sweep import parse_rpm_range

            try:
                if parse_rpm_range(argv[argv.index("--rpm") + 1]).size > 400:
                    assume(False)
            except ModelError:
                pass
        out, err = io.StringIO(), io.StringIO()
        with budget(repr(cc)):
            with mock.patch("vproto.mujoco.build.build_spec", side_effect=WouldRun("stub")), \
                    mock.patch("vproto.sim.air_engine.simulate", _air_engine_run_stub), \
                    contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), warnings.catch_warnings():
                warnings.simplefilter("default")  # as a real process shows them: on stderr, not to pytest
                warnings.showwarning = _show_on_stderr
                try:
                    code = main(argv)
                except SystemExit as exc:  # argparse: usage and error on stderr
                    assert exc.code == 2, (exc.code, err.getvalue())
                    return "usage error"
                except WouldRun:
                    return "valid simulate arguments (not run)"
        stderr = err.getvalue()
        lines = [line for line in stderr.splitlines() if line.strip()]
        assert "Traceback" not in stderr, stderr
        if code == 2:
            assert len(lines) == 1 and lines[0].startswith("vproto: error: "), f"stderr: {stderr!r}"
            if cc.model in ("generated", "missing", "folder", "binary"):  # a bad model file: its error, named
                try:
                    load_machine(model)
                except ModelError as exc:
                    assert str(exc) in lines[0] or any(k in lines[0] for k in ("--", "command line", "simulation")), \
                        (lines[0], str(exc))
            return lines[0]
        assert code == 0, f"exit status {code}, stderr: {stderr!r}"
        if "--quiet" in argv or argv[0] != "simulate":  # else a progress bar may be there too
            assert all(line.startswith("vproto: warning: ") for line in lines), stderr
        if "--json" in argv:
            data = json.loads(out.getvalue(), parse_constant=_no_constants)
            _check_numbers(data)
            if argv[0] == "modes":
                f = np.asarray(data["frequencies_hz"], dtype=float)
                assert np.all(f > 0) and np.all(np.diff(f) >= 0), f
        return "ok"


@_examples(40)
@given(cc=cli_cases())
def test_cli_command_lines(cc):
    run_cli_case(cc)


# ------------------------------------------------------------------------------------------ regressions
# Inputs the fuzzer found that once gave a traceback, a hang or a multi-line message (fixed since).

def _set(path, value):
    def mutate(doc: dict) -> bytes:
        from _fuzz_models import put

        put(doc, path, value)
        return dumps(doc).encode()
    return mutate


def _text(fn):
    return lambda doc: fn(dumps(doc).encode())


REGRESSIONS = [
    # units.to_si: pint evaluates integer powers exactly (hours), or overflows a double (OverflowError)
    pytest.param("i4_crank", _set(("cylinder", 0, "bore"), "9**9**9 mm"), id="power-tower-hangs"),
    pytest.param("i4_crank", _set(("inertia", 0, "inertia"), "10**400 kg*m^2"), id="pint-int-overflow"),
    pytest.param("compressor_startup", _set(("shaft", 0, "stiffness"), 10**400), id="toml-int-overflow"),
    pytest.param("air_engine", _set(("air_cylinder", 0, "bore"), -(10**400)), id="air-toml-int-overflow"),
    pytest.param("i4_crank", _set(("inertia", 0, "inertia"), "x" * 10**5), id="long-unit-string"),
    # units.to_si: the value as written inside the message (a newline broke the one-line error)
    pytest.param("air_engine", _set(("air_engine_runs", "timing_intake_advances", 1), "1\nkg"),
                 id="newline-in-message"),
    pytest.param("i4_crank", _set(("cylinder", 1, "throw"), "1\r\nkg"), id="crlf-in-message"),
    # modelfile.parse_toml: tomllib's ValueError (integers of more than 4300 digits), dotted keys (quadratic)
    pytest.param("i4_crank", _text(lambda b: b.replace(b"max_order = 12", b"max_order = " + b"9" * 5000)),
                 id="int-digits-limit"),
    pytest.param("compressor_startup", _text(lambda b: b"deep" + b".a" * 50000 + b" = 1\n" + b), id="dotted-key"),
    pytest.param("air_engine", _text(lambda b: b"deep" + b'."a"' * 50000 + b" = 1\n" + b), id="air-dotted-key"),
    # the air engine's file (then in a layout of its own): read as UTF-8 with ModelError, nesting and number limits
    pytest.param("air_engine", _text(lambda b: b.decode().encode("utf-16")), id="air-utf16"),
    pytest.param("air_engine", _text(lambda b: b"# gr\xf6\xdfe\n" + b), id="air-latin1"),
    pytest.param("air_engine", _text(lambda b: bytes(range(256))), id="air-binary"),
    pytest.param("air_engine", _text(lambda b: b"deep = " + b"[" * 5000 + b"]" * 5000 + b"\n" + b), id="air-deep"),
    pytest.param("air_engine", _text(lambda b: b + b"x = " + b"9" * 5000 + b"\n"), id="air-int-digits-limit"),
    # machine.Inertia: 1.2e-303 kg m^2 passed and overflowed scipy's eigh (LinAlgError): MIN_INERTIA
    pytest.param("i4_crank", _set(("inertia", 0, "inertia"), 1.2e-303), id="tiny-inertia"),
    pytest.param("i4_crank_damper", _set(("tuned_damper", 0, "ring_inertia"), "3e-300 kg*mm^2"),
                 id="tiny-ring-inertia"),
    # the air engine's old loader took the internal Studies.timing_levels as a file field (KeyError); the runs'
    # description is the file's, not a field of [air_engine_runs]
    pytest.param("air_engine", _set(("air_engine_runs", "description"), 1e16), id="air-internal-field"),
    # model.air_engine.Geometry: a subnormal stroke loaded, its rod length underflowed to 0
    pytest.param("air_engine", _set(("air_cylinder", 0, "stroke"), 5e-324), id="air-subnormal-stroke"),
    # modelfile._Loader.governor: frequency/damping_ratio on a train held by a [[mount]] (NaN, RuntimeWarning)
    pytest.param("i4_crank", lambda doc: dumps({**doc, "mount": [{"at": "nose", "stiffness": "1e6 N*m/rad"}]})
                 .encode(), id="tuned-governor-on-mounted-train"),
    # motor.MotorSpec: circuit values were not checked (ValueError from InductionMotorParams)
    pytest.param("compressor_startup", lambda doc: dumps({**doc, "motor": {
        "at": "motor", "poles": 16, "frequency": "50 Hz", "voltage": "6 kV", "stator_resistance": "0.1 ohm",
        "rotor_resistance": "0.1 ohm", "stator_leakage_inductance": "-1 mH", "rotor_leakage_inductance": "1 mH",
        "magnetizing_inductance": "30 mH"}}).encode(), id="motor-circuit-negative-inductance"),
    # modelfile._Loader.label/value: a newline in a name or prefix broke the one-line error (and the CLI's)
    pytest.param("i4_crank", _set(("cylinder", 0, "pressure"), "pressure/\U0010e941\n"), id="newline-in-prefix"),
    pytest.param("i4_crank", lambda doc: (doc["inertia"][0].update(name="a\nb", inertia=-1.0), dumps(doc))[1]
                 .encode(), id="newline-in-name"),
    pytest.param("i4_crank", _set(("name",), "two\nlines"), id="newline-in-model-name"),
    # modelfile: a description that is not a string was accepted silently
    pytest.param("i4_crank", _set(("description",), 750.0), id="description-not-a-string"),
]


@pytest.mark.parametrize("example,mutate", REGRESSIONS)
def test_regressions(example, mutate):
    case = Case(example, ["regression"], mutate(example_doc(example)), uses_pressure=example in
                ("i4_crank", "i4_crank_damper"))
    run = run_air_case if example == "air_engine" else run_model_case
    assert run(case).startswith("refused")


@pytest.mark.parametrize("argv,data", [
    (["modes", "{file}", "--json"], bytes(range(256)) * 8),
    (["sweep", "{file}", "--rpm", "1000:3000:1000", "--json"], b"deep" + b".a" * 50000 + b" = 1\n"),
    (["simulate", "{file}", "--rpm", "3000", "--cycles", "1"], "name = 'x'\n".encode("utf-16")),
], ids=["binary", "dotted-key", "utf16"])
def test_a_real_process_prints_one_line_and_no_traceback(tmp_path, argv, data):
    """The same contract outside pytest's capture (warnings and tracebacks would reach the terminal)."""
    import subprocess

    (tmp_path / "m.toml").write_bytes(data)
    with budget(repr(argv)):
        r = subprocess.run([sys.executable, "-m", "vproto", *(a.replace("{file}", str(tmp_path / "m.toml"))
                                                              for a in argv)],
                           capture_output=True, text=True, timeout=HARD_SECONDS, cwd=tmp_path)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("vproto: error: "), r.stderr
    assert str(tmp_path / "m.toml") in lines[0] and not r.stdout


def test_a_tiny_simulate_speed_is_refused_not_an_overflow():
    """Was an OverflowError: 1e7 cycles at 1e-300 rev/min last longer than a double can count."""
    outcome = run_cli_case(CliCase(["simulate", "{model}", "--rpm", "1e-300", "--cycles", "1e7", "--json"], "example"))
    assert outcome.startswith("vproto: error: ") and "rpm" in outcome, outcome


def test_a_tiny_order_is_refused_not_a_math_error():
    """Was a ValueError (log2(0)): order 1e-300 rounded to harmonic 0 of the cycle and passed."""
    outcome = run_cli_case(CliCase(["sweep", "{model}", "--rpm", "1000", "--orders", "1e-300", "--json"], "example"))
    assert outcome.startswith("vproto: error: ") and "multiple of 0.5" in outcome, outcome


def test_a_nan_air_engine_duration_is_refused():
    """Was a ValueError deep in the air-engine run: a NaN --duration passed the held run's check."""
    outcome = run_cli_case(CliCase(["simulate", "{model}", "--rpm", "375", "--duration", "nan", "--json"], "air"))
    assert outcome.startswith("vproto: error: ") and "duration" in outcome, outcome


def test_an_endless_air_engine_run_is_refused():
    """Was a MemoryError: --cycles 1e7 at 3000 rev/min asked for 2e5 s of records."""
    outcome = run_cli_case(CliCase(["simulate", "{model}", "--rpm", "3000", "--cycles", "1e7", "--json", "--quiet"],
                                   "air"))
    assert outcome.startswith("vproto: error: ") and "at most 3600 s" in outcome, outcome
