"""Hostile input, round 3 (issue 23): the fuzz's tracebacks and internal messages made one-line errors,
files that are not regular files, bounded tables, negative option values, rounding reported as physics,
and results that never go stale (pressure tables in a study's case keys and a report's manifest)."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest

from vproto.cli import main
from vproto.errors import ModelError
from vproto.model.files import load_machine, loads_machine

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"


def _error(capsys, *argv) -> str:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert code == 2, (code, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vproto: error: "), err
    return lines[0]


def _edited(tmp_path: Path, example: str, old: str, new: str, count: int = 1) -> Path:
    text = (EX / example).read_text()
    assert old in text, old
    path = tmp_path / example
    path.write_text(text.replace(old, new, count))
    if (EX / "pressure").is_dir() and not (tmp_path / "pressure").exists():
        (tmp_path / "pressure").symlink_to(EX / "pressure")
    return path


# ---------------------------------------------------------------------------------------------- tracebacks

@pytest.mark.parametrize("example,old,new,fragments", [
    # a diameter whose fourth power underflows: the lower bound of a length, from double precision
    ("propulsion_line.toml", 'diameter = "', 'diameter = "1e-300 mm" #', ["'diameter'", "at least 1e-09 m", "1e-300 mm"]),
    ("air_engine.toml", 'stem_diameter = "5 mm"', "stem_diameter = 0", ["'stem_diameter'", "> 0", "got 0"]),
    ("air_engine.toml", 'valve_mass = "25 g"', 'valve_mass = "1e-300 g"', ["'valve_mass'", "at least 1e-15 kg"]),
    ("air_engine.toml", 'rocker_inertia = "15 kg*mm^2"', 'rocker_inertia = "1e-300 kg*mm^2"',
     ["'rocker_inertia'", "at least 1e-20 kg*m^2"]),
    ("compressor_startup.toml", 'rated_power = "2.4 MW"', 'rated_power = "1e-300 MW"', ["'rated_power'", ">= 1 W"]),
    ("compressor_startup.toml", "locked_rotor_torque_ratio = 1.5", "locked_rotor_torque_ratio = 1e-300",
     ["'locked_rotor_torque_ratio'", "from 0.05 to 10"]),
    ("compressor_startup.toml", "breakdown_torque_ratio = 2.5", "breakdown_torque_ratio = 0.9",
     ["'breakdown_torque_ratio'", "> 1"]),
])
def test_fuzz_tracebacks_are_one_line_errors_at_load(tmp_path, capsys, example, old, new, fragments):
    path = _edited(tmp_path, example, old, new)
    line = _error(capsys, "modes", path)
    assert line.startswith(f"vproto: error: {path}: "), line
    for f in fragments:
        assert f in line, line
    assert "Residuals" not in line and "NaN" not in line


def test_a_nameplate_no_circuit_meets_is_worded_for_a_user(tmp_path, capsys):
    path = _edited(tmp_path, "compressor_startup.toml", "locked_rotor_torque_ratio = 1.5",
                   "locked_rotor_torque_ratio = 9.5")
    line = _error(capsys, "modes", path)
    assert "nameplate data an equivalent circuit can meet" in line and "locked-rotor torque 9.5" in line, line
    assert "give the circuit" in line and "Residuals" not in line and "array" not in line, line


def test_a_train_held_by_its_clutches_is_named_before_any_solve(tmp_path, capsys):
    """Both range clutches of the CVT locked: the planetary turns as one and is braked, so the engine
    is held (was: ZeroDivisionError in simulate)."""
    path = _edited(tmp_path, "cvt_powertrain.toml", 'between = ["ring", "ground"]\ncapacity = "600 N*m"\nstate = "open"',
                   'between = ["ring", "ground"]\ncapacity = "600 N*m"\nstate = "locked"')
    line = _error(capsys, "simulate", path, "--rpm", "2000", "--duration", "0.2")
    assert "[[clutch]] 'clutch1': field 'state'" in line and "a train that turns" in line, line
    assert "clutch2" in line and "got 'locked'" in line, line


def test_a_gear_loop_says_the_ratio_it_needs_to_its_digits(capsys):
    base = ('name = "loop"\n[[inertia]]\nname = "a"\ninertia = 1.0\n[[inertia]]\nname = "b"\ninertia = 1.0\n'
            '[[shaft]]\nname = "s"\nbetween = ["a", "b"]\nstiffness = 1e4\n')
    loop = ('[[gear]]\nbetween = ["a", "c"]\nratio = 3.9\n[[inertia]]\nname = "c"\ninertia = 1.0\n'
            '[[gear]]\nbetween = ["c", "b"]\nratio = 0.25641026\n')
    with pytest.raises(ModelError) as err:
        loads_machine(base + loop, file="m.toml")
    msg = str(err.value)
    assert "0.25641025641" in msg and "to a relative 1e-09" in msg, msg


# ------------------------------------------------------------------------------------ files and sizes

def test_a_fifo_or_a_device_is_refused_not_read(tmp_path, capsys):
    fifo = tmp_path / "model.toml"
    os.mkfifo(fifo)
    done: list[str] = []
    t = threading.Thread(target=lambda: done.append(_error(capsys, "modes", fifo)), daemon=True)
    t.start()
    t.join(30)
    assert done, "vproto modes on a FIFO did not return (it waits for a writer)"
    assert "a regular file" in done[0] and "FIFO" in done[0], done[0]
    line = _error(capsys, "modes", "/dev/zero")
    assert "a regular file" in line and "character device" in line, line


def test_a_huge_ratio_map_is_refused_fast_and_a_large_one_loads_in_linear_time(tmp_path):
    import time

    text = (EX / "cvt_powertrain.toml").read_text()
    old = re.search(r"ratio_map = \[.*?\]\n", text, re.S).group(0)
    def with_points(n: int) -> str:
        pts = ",\n".join(f'  {{time = "{i * 0.002:.4f} s", ratio = {0.5 + 0.5 * i / n:.6f}}}' for i in range(n))
        return text.replace(old, f"ratio_map = [\n{pts}\n]\n")
    (tmp_path / "pressure").symlink_to(EX / "pressure")
    with pytest.raises(ModelError, match=r"'ratio_map': expected .* of at most 10000 entries, got <10001 entries>"):
        loads_machine(with_points(10_001), base_dir=EX, file="m.toml")
    t0 = time.process_time()
    m = loads_machine(with_points(8000), base_dir=EX, file="m.toml")
    assert len(m.variators[0].ratio_map) == 8000
    assert time.process_time() - t0 < 30.0  # was 6.2 s of quadratic message building at 8,000 (20 s here is linear)


@pytest.mark.parametrize("argv,fragment", [
    (["simulate", "i4_crank", "--rpm", "3000", "--dt", "-1e-5", "--cycles", "3"], "'timestep'"),
    (["sweep", "i4_crank", "--rpm", "-100:200:10"], "'--rpm'"),
])
def test_a_negative_value_reaches_its_own_check(capsys, argv, fragment):
    line = _error(capsys, *argv)
    assert fragment in line and "expected one argument" not in line, line


# ------------------------------------------------------------------------------------------- rounding

def test_undamped_modes_report_zero_damping_never_negative(tmp_path):
    """The propulsion line without its propeller damper: the shaft-line modes it damped are undamped to
    rounding (were "-2.8e-17"); the light but real ratios are kept."""
    from vproto.lumped.twin import LumpedTwin

    path = _edited(tmp_path, "propulsion_line.toml", 'damping = "2400 N*m*s/rad"', "damping = 0")
    zeta = np.array([m.damping_ratio for m in LumpedTwin.cached(load_machine(path)).modes().modes])
    assert np.all(zeta >= 0.0), zeta[zeta < 0]
    assert np.count_nonzero(zeta == 0.0) >= 5
    ref = np.array([m.damping_ratio for m in LumpedTwin.cached(load_machine(EX / "propulsion_line.toml")).modes().modes])
    assert np.all(ref >= 0.0) and np.all(zeta[:3] > 1e-3)


def test_rounding_tolerance_against_a_closed_form():
    """Two inertias, one shaft, a damper on one: ζ from the closed form; and an undamped pair: exactly 0."""
    from vproto.lumped.modes import modal_analysis

    J = np.diag([2.0, 3.0])
    K = 1e6 * np.array([[1.0, -1.0], [-1.0, 1.0]])
    for c in (0.0, 1e-3, 10.0):
        C = np.diag([c, 0.0])
        res = modal_analysis(J, K, C, np.eye(2), ("a", "b"), engine="lumped", rigid_modes=1)
        mode = res.modes[0]
        w = math.sqrt(1e6 * (1 / 2 + 1 / 3))
        phi = np.array([1.0, -2.0 / 3.0])  # J-weighted: 2 * 1 + 3 * (-2/3) = 0
        zeta = (phi @ C @ phi) / (2 * w * (phi @ J @ phi))
        np.testing.assert_allclose(mode.damping_ratio, zeta, rtol=2e-3 if c else 0, atol=0)
        assert mode.damping_ratio >= 0.0


# ----------------------------------------------------------------------------------------- staleness

def _i4_copy(tmp_path: Path) -> Path:
    model = tmp_path / "i4_crank.toml"
    shutil.copy(EX / "i4_crank.toml", model)
    shutil.copytree(EX / "pressure", tmp_path / "pressure")
    return model


def test_a_study_reruns_cases_whose_pressure_tables_changed_and_says_so(tmp_path, capsys):
    model = _i4_copy(tmp_path)
    out = tmp_path / "study"
    argv = ["study", model, "--vary", "shaft.K2.stiffness=3e5,4e5", "--objective", "max_twist_deg.6",
            "--out", out, "--json", "--quiet", "--executor", "serial"]
    assert main([str(a) for a in argv]) == 0
    first = json.loads(capsys.readouterr().out)
    manifest = json.loads((out / "manifest.json").read_text())
    tables = sorted(p for p in (tmp_path / "pressure").iterdir() if p.name.startswith(("cylpress.", "motored.")))
    assert sorted(manifest["inputs"]["input_files"]) == [str(p) for p in tables]
    for table in tables:  # every pressure doubled
        rows = [ln.split() for ln in table.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
        table.write_text("\n".join(f"{a} {2 * float(p):.6f}" for a, p in rows) + "\n")
    assert main([str(a) for a in argv]) == 0
    captured = capsys.readouterr()
    again = json.loads(captured.out)
    assert "2 finished cases run again: their inputs changed since" in captured.err, captured.err
    assert "cylpress" in captured.err
    a = [c["results"]["max_twist_deg.6"] for c in first["cases"]]
    b = [c["results"]["max_twist_deg.6"] for c in again["cases"]]
    assert all(y > 1.5 * x for x, y in zip(a, b)), (a, b)  # the doubled gas load, not the resumed record
    assert main([str(a) for a in argv]) == 0  # unchanged now: resumed, nothing said
    captured = capsys.readouterr()
    assert "run again" not in captured.err
    assert [c["results"]["max_twist_deg.6"] for c in json.loads(captured.out)["cases"]] == b


def test_a_case_refuses_tables_edited_after_the_plan(tmp_path):
    from vproto.studies.study import plan_study, study_case

    model = _i4_copy(tmp_path)
    plan = plan_study(model, vary=["shaft.K2.stiffness=3e5,4e5"], objectives=["max_twist_deg.6"])
    params = plan.params()[0]
    table = sorted((tmp_path / "pressure").iterdir())[3]
    table.write_text(table.read_text() + "\n")
    with pytest.raises(ModelError, match=r"the file the study was planned on"):
        study_case(**params)


def test_a_report_manifest_lists_the_pressure_tables(tmp_path):
    from vproto.io import model_inputs

    m = load_machine(EX / "i4_crank.toml")
    entry = model_inputs(m)
    files = entry["input_files"]
    c = m.cylinders[0]
    assert len(files) == len(c.pressure.tables) + len(c.motored_pressure.tables)
    assert all(len(h) == 64 for h in files.values())
    from vproto.io import file_sha256

    path, digest = next(iter(files.items()))
    assert file_sha256(path) == digest


# -------------------------------------------------------------------------------------- plausibility

def test_a_bare_coupling_stiffness_is_warned_of_and_strict_refuses_it(tmp_path, capsys):
    """``stiffness = 0.8`` on the propulsion line's coupling (meant as MN m/rad): a warning naming the slip;
    ``--strict`` makes it the error."""
    path = _edited(tmp_path, "propulsion_line.toml", 'stiffness = "1.5e5 N*m/rad"', "stiffness = 0.8")
    main(["sweep", str(path), "--rpm", "400:500:50"])
    err = capsys.readouterr().err.splitlines()
    warned = [ln for ln in err if ln.startswith("vproto: warning: ")]
    assert len(warned) == 1 and "[[coupling]] 'coupling': field 'stiffness': 0.8 N*m/rad" in warned[0], err
    assert '"0.8 MN*m/rad"' in warned[0]
    line = _error(capsys, "sweep", path, "--rpm", "400:500:50", "--strict")
    assert "--strict" in line and "got '0.8 N*m/rad'" in line, line


def test_plausible_models_say_nothing(capsys):
    from vproto.model.plausibility import check_machine, check_modes
    import vproto

    for name in ("i4_crank", "i4_crank_damper", "propulsion_line", "geared_compressor", "compressor_startup",
                 "cvt_powertrain"):
        m = load_machine(EX / f"{name}.toml")
        assert check_machine(m) == [], name
        assert check_modes(vproto.modes(m).modes, m) == [], name


def test_an_overdamped_mode_is_named(tmp_path, capsys):
    """Two discs on a shaft (ω = 141 rad/s) damped 1e5 N m s/rad (meant as 1e1): ζ = c/ω = 707, far above
    ten times critical, named; the same train with 1e1 (ζ = 7 %) says nothing."""
    text = ('name = "pair"\n[[inertia]]\nname = "a"\ninertia = "1 kg*m^2"\n[[inertia]]\nname = "b"\n'
            'inertia = "1 kg*m^2"\n[[shaft]]\nname = "s"\nbetween = ["a", "b"]\nstiffness = "1e4 N*m/rad"\n'
            'damping = "{} N*m*s/rad"\n')
    path = tmp_path / "pair.toml"
    path.write_text(text.format("1e1"))
    assert main(["modes", str(path)]) == 0
    assert "warning" not in capsys.readouterr().err
    path.write_text(text.format("1e5"))
    assert main(["modes", str(path)]) == 0
    err = capsys.readouterr().err
    assert re.search(r"vproto: warning: .*: mode \d+: field 'damping_ratio': 70,711 % is far outside", err), err


def test_a_diverging_run_says_what_mujoco_said_and_writes_no_log(tmp_path, monkeypatch):
    """MuJoCo's warning of the unstable step goes into vproto's error; no MUJOCO_LOG.TXT in the working
    folder (MuJoCo's default handler writes one there); the handler is restored after the run."""
    import mujoco

    from vproto.errors import SimulationError
    from vproto.sim.runtime import SimConfig, simulate

    monkeypatch.chdir(tmp_path)
    m = load_machine(EX / "i4_crank.toml")
    before = mujoco.get_mju_user_warning()
    with pytest.raises(SimulationError, match=r"diverged .*\(MuJoCo: Nan, Inf or huge value in QACC"):
        simulate(m, SimConfig(rpm=3000, cycles=6, timestep=5e-3, integrator="Euler", check_timestep=False))
    assert list(tmp_path.iterdir()) == []
    assert mujoco.get_mju_user_warning() is before


def test_a_cvt_window_outside_the_run_is_refused_before_any_run(tmp_path, capsys):
    import time

    path = _edited(tmp_path, "cvt_powertrain.toml", "[cvt_runs]", '[cvt_runs]\nwindow = "50 s"')
    t0 = time.perf_counter()
    line = _error(capsys, "run", path, "--out", tmp_path / "out", "--quiet")
    assert time.perf_counter() - t0 < 20.0  # was refused only after 23 s of runs
    assert "[cvt_runs]: field 'window'" in line and "got '50 s" in line, line


@pytest.mark.parametrize("old,new,field", [
    ('description = "single', 'description = 3\nx = "single', "description"),
    ('description = "single', 'description = {a = 1}\nx = "single', "description"),
    ('name = "air_engine"', 'name = "two\\nlines"', "name"),
])
def test_air_engine_name_and_description_are_checked(tmp_path, capsys, old, new, field):
    text = (EX / "air_engine.toml").read_text()
    assert old in text
    text = text.replace(old, new, 1)
    if new.startswith("description"):  # drop the rest of the old line
        text = re.sub(r'\nx = "single[^\n]*', "", text)
    path = tmp_path / "air_engine.toml"
    path.write_text(text)
    line = _error(capsys, "modes", path)
    assert f"model file: field '{field}'" in line, line


def test_ctrl_c_ends_a_local_study_at_once_keeping_its_records(tmp_path):
    """SIGINT to a `vproto study` on local workers: it ends at once (it waited for the running cases at the
    interpreter's exit: 19-22 s in the issue), exit 130, the finished case records kept, the manifest incomplete."""
    import signal
    import subprocess
    import sys
    import time

    from vproto.io import verify_report

    out = tmp_path / "study"
    # cases of about 3 s each (a motor start in the time domain): an interrupted one must not be waited for
    cmd = [sys.executable, "-m", "vproto", "study", "compressor_startup", "--vary",
           "shaft.motor_shaft.stiffness=2e6,2.5e6,3e6,3.5e6,4e6,4.5e6", "--objective",
           "peak_torque_nm.motor_shaft.start_unloaded", "--out", str(out), "--quiet", "--executor", "local",
           "--workers", "2"]
    # as from a terminal: SIGINT at its default even where this test runs with it ignored (a background job)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list((out / "cases").glob("[!.]*.json"))) >= 1:
            break
        time.sleep(0.05)
    if proc.poll() is not None:
        pytest.skip("the study finished before it could be interrupted")
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)
    took = time.monotonic() - t0
    assert proc.returncode == 130, proc.stderr.read()
    assert took < 2.0, took  # the running cases' remaining seconds are not waited for
    assert len(list((out / "cases").glob("[!.]*.json"))) >= 1
    assert verify_report(out) != []  # interrupted: never a finished report


def test_a_simulate_folder_has_a_manifest_of_its_model_tables_and_callbacks(tmp_path, capsys):
    from vproto.io import file_sha256, verify_report

    cb = tmp_path / "cb.py"
    cb.write_text("def f(t, a, w):\n    return {}\n")
    out = tmp_path / "out"
    assert main(["simulate", "i4_crank", "--rpm", "3000", "--cycles", "2", "--quiet", "--out", str(out),
                 "--callback", f"{cb}:f"]) == 0
    capsys.readouterr()
    assert verify_report(out) == []
    data = json.loads((out / "manifest.json").read_text())
    assert data["inputs"]["callbacks"] == {str(cb): file_sha256(cb)}
    assert len(data["inputs"]["models"][0]["input_files"]) == 48 and "simulation.npz" in data["files"]


def test_warnings_before_an_error_are_summed_up_in_its_one_line(tmp_path, capsys):
    """Every inertia of the I4 a million million times too small: the plausibility warnings (one per node)
    and then the modes' conditioning error: stderr holds the error's one line, the warnings counted in it."""
    text = (EX / "i4_crank.toml").read_text()
    path = tmp_path / "i4.toml"
    path.write_text(re.sub(r'inertia = "([0-9.e+-]+) kg\*mm\^2"', r'inertia = "\1e-12 kg*mm^2"', text))
    (tmp_path / "pressure").symlink_to(EX / "pressure")
    line = _error(capsys, "modes", path)
    assert re.search(r"\(\d+ warnings before it, the first: .*field 'inertia': .* is far outside", line), line
