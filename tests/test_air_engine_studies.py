"""Air-engine studies: case descriptions, flywheel trend, DOE on local processes / Dask with resume, CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

import vproto
from vproto.model.air_engine import AirEngine
from vproto.model.load import load_air_engine
from vproto.sim.air_engine import simulate
from vproto.studies.air_engine import (
    case_engine,
    engine_case,
    fit_power_law,
    flatten,
    run_study,
    timing_cases,
    timing_design,
)
from vproto.assets import example_model
from vproto.errors import ModelError

EXAMPLE = example_model("air_engine")


@pytest.fixture(scope="module")
def engine() -> AirEngine:
    return load_air_engine(EXAMPLE)


def test_case_description_round_trip(engine):
    flat = flatten(engine)
    json.dumps(flat)  # JSON-able: the case record stores it
    back = case_engine(flat)
    for sec in ("geometry", "gas", "supply", "exhaust", "intake_valve", "exhaust_valve", "load", "friction",
                "start", "settings"):
        assert getattr(back, sec) == getattr(engine, sec), sec


def test_power_law_fit_recovers_exponent():
    x = np.array([0.05, 0.1, 0.15, 0.2, 0.25])
    fit = fit_power_law(x, 3.0 * x**-0.97)
    assert_allclose(fit["exponent"], -0.97, rtol=1e-12)
    assert_allclose(math.exp(fit["log_a"]), 3.0, rtol=1e-12)
    assert_allclose(fit["r2"], 1.0, rtol=1e-12)


def test_speed_fluctuation_falls_as_one_over_inertia(engine):
    """Steady running at about 200 rev/min: Δω ≈ ΔE / (J_tot ω̄) with J_tot = I + J0.

    First-order theory gives d ln Δω / d ln I = −I / (I + J0), −0.96 … −0.99 for the other rotating
    inertia J0 ≈ 2.3e-3 kg m² of this engine; the gas torque's own dependence on the speed ripple is a
    second-order effect, so the fitted exponent must lie within ±0.05 of −1.
    """
    amps = []
    inertias = (0.05, 0.1, 0.2)
    for I in inertias:
        # 50 µs: within RK4's limit (checked before the run); the fluctuation's exponent is no step's
        e = engine.replace(**{"geometry.flywheel_inertia": I, "load.linear": 0.1016, "start.torque": 0.0,
                              "start.speed": 200 * math.pi / 30, "settings.timestep": 5e-5})
        r = simulate(e, duration=1.6, progress=False)
        amps.append(r.steady(2).speed_fluctuation_rpm)
    fit = fit_power_law(inertias, amps)
    assert_allclose(fit["exponent"], -1.0, atol=0.05)
    assert np.all(np.diff(amps) < 0)


def test_startup_time_rises_with_inertia(engine):
    times = []
    for I in (0.05, 0.15):
        e = engine.replace(**{"geometry.flywheel_inertia": I, "load.linear": 0.1016, "settings.timestep": 5e-5})
        r = simulate(e, duration=4.5, progress=False)
        times.append(r.startup_time())
    assert np.all(np.isfinite(times))
    # a heavier flywheel starts more slowly: the mechanical time constant grows with J
    assert times[1] > 1.5 * times[0]


def _short_cases(engine, n=4, duration=0.25):
    cases = timing_cases(engine)[:n]
    for c in cases:
        c["duration"] = duration
        c["until_steady"] = False
    return cases


def test_doe_local_and_dask_agree_and_resume(engine, tmp_path):
    pytest.importorskip("dask.distributed")
    from dask.distributed import Client, LocalCluster

    from vproto.studies.doe import load_results

    cases = _short_cases(engine, n=3)
    serial = run_study(cases, tmp_path / "serial", executor="serial", progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        dask_res = run_study(cases, tmp_path / "dask", executor="dask", client=client, progress=False)
    for a, b in zip(serial, dask_res):  # the same deterministic simulation on another process
        assert_allclose(b["ideal_power_w"], a["ideal_power_w"], rtol=1e-12)
        assert_allclose(b["efficiency"], a["efficiency"], rtol=1e-12)
    recs = load_results(tmp_path / "dask")
    assert len(recs) == 3 and all(r.ok for r in recs)
    # resume: one record removed, only that case runs again
    victim = recs[0].path
    victim.unlink()
    from vproto.studies.doe import run_cases

    again = run_cases(engine_case, cases, tmp_path / "dask", executor="serial", progress=False)
    assert sum(not r.cached for r in again) == 1
    assert all(r.ok for r in again)


def test_failing_case_is_reported_with_its_parameters(engine, tmp_path):
    from vproto.studies.doe import run_cases

    cases = _short_cases(engine, n=2)
    cases[1]["engine"]["settings.timestep"] = 5e-4  # beyond the RK4 limit: refused by the run
    res = run_cases(engine_case, cases, tmp_path, executor="serial", progress=False)
    assert res[0].ok and not res[1].ok
    assert "timestep" in res[1].error
    rec = json.loads(res[1].path.read_text())
    assert rec["params"]["engine"]["settings.timestep"] == 5e-4


def test_timing_design_is_the_l25_over_the_file_levels(engine):
    rows = timing_design(engine)
    assert len(rows) == 25
    for name, levels in engine.studies.levels.items():
        counts = {v: sum(1 for r in rows if r[name] == v) for v in levels}
        assert set(counts.values()) == {5}, name


def test_study_weights_must_sum_to_one():
    text = EXAMPLE.read_text()
    assert text.count("weights = [0.31, 0.53, 0.16]") == 1
    with pytest.raises(ModelError) as exc:
        vproto.loads_machine(text.replace("weights = [0.31, 0.53, 0.16]", "weights = [0.5, 0.5, 0.5]"), file="m.toml")
    msg = str(exc.value)
    assert "m.toml" in msg and "[air_engine_runs]" in msg and "weights" in msg and "summing to 1" in msg


def test_cli_doe_runs_the_study_with_a_progress_bar(tmp_path):
    text = EXAMPLE.read_text()
    # two levels per factor (L8) and short runs: the command path, not the physics
    small = {"timing_supply_pressures": '["0.8 MPa", "1.0 MPa"]', "timing_intake_advances": '["0 deg", "5 deg"]',
             "timing_intake_durations": '["40 deg", "50 deg"]', "timing_exhaust_advances": '["10 deg", "20 deg"]',
             "timing_exhaust_durations": '["110 deg", "130 deg"]'}
    lines = []
    for line in text.splitlines():
        key = line.split("=")[0].strip()
        if key in small:
            line = f"{key} = {small[key]}"
        elif key == "timing_duration":
            line = 'timing_duration = "0.25 s"'
        elif key == "timestep":
            line = 'timestep = "50 us"'  # within RK4's limit (checked before the run), 2.5x fewer steps
        lines.append(line)
    model = tmp_path / "small.toml"
    model.write_text("\n".join(lines) + "\n")
    out = tmp_path / "doe"
    p = subprocess.run([sys.executable, "-m", "vproto", "doe", str(model), "--out", str(out), "--executor", "serial"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "8/8 cases" in p.stderr
    block = json.loads((out / "timing.json").read_text())
    assert block["array_runs"] == 8
    # the preset of `vproto study`: its study folder, the analysis in results.json
    assert len(list((out / "timing" / "cases").glob("*.json"))) == 8
    assert (out / "timing.png").stat().st_size > 10_000
    assert (out / "timing" / "grey_relational.png").stat().st_size > 10_000
    assert "best of 8 runs" in p.stdout
    study = json.loads((out / "timing" / "results.json").read_text())
    assert study["design"] == "taguchi" and study["analysis"]["name"] == "grey_relational"
    # the grades are the source's variant recomputed from the runs' indicators: D / D* with
    # D* = (expected power, best efficiency, warmest gas of the array), projected on the weights
    D = np.array([[r["ideal_power_w"], r["efficiency"], r["mean_gas_temperature_k"]] for r in block["runs"]])
    ref = np.array([1000.0, D[:, 1].max(), D[:, 2].max()])
    delta = np.abs(1.0 - D / ref)
    xi = (delta.min() + 0.5 * delta.max()) / (delta + 0.5 * delta.max())
    w = np.array([0.31, 0.53, 0.16])
    grades = xi @ (w**2 / np.sqrt(np.sum(w**2)))
    assert_allclose([r["grade"] for r in block["runs"]], grades, rtol=1e-13)
    assert block["best_run"] == int(np.argmax(grades)) + 1
    # a bad model file: one line naming the file, exit status 2
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('bore = "52 mm"', 'bore = "-52 mm"'))
    p = subprocess.run([sys.executable, "-m", "vproto", "doe", str(bad), "--out", str(out)], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2
    assert "bad.toml" in p.stderr and "[[air_cylinder]] 'cylinder'" in p.stderr and "bore" in p.stderr
    assert "Traceback" not in p.stderr
