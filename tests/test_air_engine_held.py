"""The air engine held at a mean speed as on a dynamometer (``vproto simulate air_engine --rpm N``)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

import vproto
from vproto.sim.dyno import DISCARDED_CYCLES, held_run
from vproto.cli import main
from vproto.assets import example_model
from vproto.model.load import load_air_engine

pytestmark = pytest.mark.mujoco
ENGINE = load_air_engine(example_model("air_engine"))  # the description the held run and the studies take


@pytest.fixture(scope="module")
def held():
    return held_run(ENGINE, 200.0, cycles=10)


def test_the_speed_is_held_and_the_torques_balance(held):
    """Over whole revolutions the gas's work per radian (indicated torque) goes to the dynamometer
    (output torque), the friction and the valve train; the speed stays at the set speed."""
    block, r = held
    assert block["speed_deviation"] < 2e-4
    assert_allclose(block["mean_rpm"], 200.0, rtol=2e-4)
    bounds = r.cycle_bounds()[DISCARDED_CYCLES:]
    losses = []
    for i0, i1 in bounds:
        sl = slice(i0, i1)
        span = r.t[i1 - 1] - r.t[i0]
        friction = -np.trapezoid(r.signal("friction_torque")[sl], r.t[sl]) / span
        cam = np.trapezoid(r.signal("cam_torque")[sl], r.t[sl]) / span
        losses.append(friction + cam)
    # each cycle's means are trapezoid sums over the recorded samples (every 0.2 ms, 1500 per revolution)
    assert_allclose(block["loss_torque_nm"], np.mean(losses), rtol=5e-3)
    assert 0 < block["output_torque_nm"] < block["indicated_torque_nm"]
    assert_allclose(block["output_power_w"], block["output_torque_nm"] * 200.0 * np.pi / 30.0, rtol=2e-4)


def test_the_cli_prints_the_held_run_as_json(capsys, tmp_path):
    assert main(["simulate", "air_engine", "--rpm", "200", "--cycles", "10", "--json", "--quiet",
                 "--out", str(tmp_path / "out")]) == 0
    block = json.loads(capsys.readouterr().out)
    for key in ("rpm", "mean_rpm", "indicated_torque_nm", "output_torque_nm", "indicated_power_w", "output_power_w",
                "efficiency", "cycles"):
        assert np.isfinite(block[key]), key
    assert block["cycles"] >= 8
    assert (tmp_path / "out" / "held.json").is_file() and (tmp_path / "out" / "simulation.npz").is_file()


@pytest.mark.validation
@pytest.mark.parametrize("argv,phrase", [
    (["--rpm", "200", "--cycles", "1"], "at least 3 revolutions"),
    (["--rpm", "1e5", "--cycles", "10"], "from 1 to 6000"),
    (["--rpm", "200", "--cycles", "1e9"], "at most 3600 s"),
    (["--rpm", "200", "--cycles", "10", "--dt", "1e-5"], "--dt"),
])
def test_bad_held_runs_give_one_line(capsys, argv, phrase):
    code = main(["simulate", "air_engine", *argv, "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("vproto: error: ") and phrase in err[0], err


def test_vproto_simulate_takes_the_air_engine_as_the_cli_does(held):
    """``vproto.simulate(vproto.load("air_engine"), SimConfig(rpm=200, cycles=10))``: the held run of the
    CLI, to the bit, with the acceptance figure (indicated 2.198 N m at 200 rev/min, printed to 4 digits)."""
    block, r = held
    res = vproto.simulate(vproto.load("air_engine"), vproto.SimConfig(rpm=200.0, cycles=10))
    assert type(res).__name__ == "AirEngineResult"
    assert res.summary()["mean_torque_nm"] == r.summary()["mean_torque_nm"]
    assert_allclose(block["indicated_torque_nm"], 2.198, atol=5e-4)
    with pytest.raises(vproto.UsageError, match="probes is not taken"):
        vproto.simulate(vproto.load("air_engine"), vproto.SimConfig(rpm=200.0, cycles=10), probes=["node/*"])
    with pytest.raises(vproto.ModelError, match="field 'excitation'.*at least one .*to drive the sweep"):
        vproto.sweep(vproto.load("air_engine"), [200.0])  # its machine: no periodic excitation


def test_a_user_callback_drives_the_air_engine_as_any_train():
    """The air engine runs on the common runtime (its machine of kinds), so a user's torque callback acts on
    its crank as on any train's node.  A callback of 1.5 N m while t < 0.3 s, beside the 3 N m starter, is the
    same law as a 4.5 N m starter: the two start-ups agree to rounding (1e-12 of the speed; the callback is
    evaluated at the RK4 stages' times as the starter is)."""
    from vproto.sim.air_engine import simulate

    engine = ENGINE
    boost = 1.5

    def push(t, angle, speed):
        return {"crank": boost if t < engine.start.duration else 0.0}

    a = simulate(engine, duration=0.5, progress=False, callbacks=[push])
    b = simulate(engine.replace(**{"start.torque": engine.start.torque + boost}), duration=0.5, progress=False)
    assert a.speed.max() > 5.0  # it started
    assert_allclose(a.speed, b.speed, rtol=0, atol=1e-12 * np.abs(b.speed).max())
    assert_allclose(a.signal("pressure"), b.signal("pressure"), rtol=1e-12)
