"""Motor-driven compressor scenarios: what the source reports, qualitatively, and the report."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

import vproto
from vproto.assets import example_model
from vproto.studies.scenarios import Scenario, run_scenario

pytestmark = pytest.mark.mujoco


@pytest.fixture(scope="module")
def compressor():
    return vproto.load_machine(example_model("compressor_startup"))


@pytest.fixture(scope="module")
def starts(compressor):
    flex = run_scenario(compressor, Scenario(name="flex", kind="start", loaded=True, duration=1.5))
    stiff = run_scenario(compressor, Scenario(name="stiff", kind="start", loaded=True, duration=1.5,
                                              coupling_stiffness=2.9e7))
    return flex, stiff


def test_flexible_coupling_torque_is_the_trains_own_frequency_not_line(starts):
    """Source: with the highly flexible coupling the coupling torque's dynamic content is the train's
    natural frequency; the 50 Hz air-gap oscillation of the switch-on is filtered out."""
    flex, _ = starts
    e = flex.band_energy("coupling")
    assert e["natural_frequency"] > 3 * e["line_frequency"]


def test_stiff_coupling_gives_higher_torques_with_line_frequency(starts):
    flex, stiff = starts
    for shaft in ("coupling", "motor_shaft", "K1"):
        assert stiff.peaks[shaft]["peak_nm"] > 1.4 * flex.peaks[shaft]["peak_nm"]
    assert stiff.band_energy("coupling")["line_frequency"] > 10 * flex.band_energy("coupling")["line_frequency"]


def test_start_up_time_and_peak_table(starts, compressor):
    flex, _ = starts
    assert 0.1 < flex.start_up_time_s < 1.5
    for shaft, p in flex.peaks.items():
        assert p["allowable_nm"] is not None and p["pass"] == (p["peak_nm"] <= p["allowable_nm"])
    # the motor ends near its rated slip under the compressor's mean torque
    w = flex.result[f"node/{compressor.motor.at}/speed"][-1]
    assert 0.97 * compressor.motor.params.synchronous_speed < w < compressor.motor.params.synchronous_speed


def test_shutdown_coasts_down_and_stops_the_run(compressor):
    r = run_scenario(compressor, Scenario(name="cut", kind="shutdown", loaded=True, duration=3.0, event_time=0.3))
    assert r.coast_down_time_s is not None and r.result.time[-1] < 3.0
    assert all(p["pass"] for p in r.peaks.values())


def test_scenario_errors(compressor):
    with pytest.raises(vproto.ModelError, match="field 'kind': expected one of"):
        Scenario(name="x", kind="explode")
    with pytest.raises(vproto.ModelError, match="field 'motor'"):
        run_scenario(replace(compressor, motor=None, scenarios=()), Scenario(name="x"))


def test_summary_is_json(starts):
    json.dumps(starts[0].summary())


@pytest.mark.validation
@pytest.mark.parametrize("edit, fragments", [
    (("poles = 16", "poles = 15"), ["[motor] at 'motor'", "field 'poles'", "even number"]),
    (("rated_power = \"2.4 MW\"\n", ""), ["[motor] at 'motor'", "field 'rated_power'", "<missing>"]),
    (("rated_power = \"2.4 MW\"", "rated_power = \"2.4 MN\""), ["field 'rated_power'", "power [W]"]),
    (("starting_current_ratio = 6.5", "starting_current_ratio = 1.2"), ["[motor] at 'motor'",
                                                                        "nameplate data an equivalent circuit"]),
    (("voltage = \"6 kV\"", "voltage = \"6 kV\"\ntorque_constant = 3"), ["field 'torque_constant'", "one of the fields"]),
    (("kind = \"shutdown\"       # supply cut", "kind = \"explode\"       # supply cut"),
     ["[[scenario]] 'shutdown_loaded'", "field 'kind'", "one of"]),
])
def test_motor_and_scenario_input_errors(tmp_path, edit, fragments):
    import shutil

    src = example_model("compressor_startup")
    text = src.read_text()
    assert edit[0] in text
    p = tmp_path / "c.toml"
    p.write_text(text.replace(edit[0], edit[1], 1))
    for extra in src.parent.iterdir():  # nothing else is needed beside the file, but keep the folder shape
        if extra.is_dir() and extra.name == "pressure":
            shutil.copytree(extra, tmp_path / "pressure")
    with pytest.raises(vproto.ModelError) as info:
        vproto.load_machine(p)
    msg = str(info.value)
    assert msg.startswith(str(p) + ": ") and "\n" not in msg
    for f in fragments:
        assert f in msg, (f, msg)
