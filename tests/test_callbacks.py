"""User torque callbacks (plain Python and numba) against the same torque declared as an excitation.

A callback that returns ``A cos(n Ω t + φ)`` at a node is the ``[[excitation]]`` of that order at
constant speed; the two runs integrate the same equations with the same steps, so they agree to
rounding (the periodic start includes the callback's harmonics on the rigid motion, so the two also
start from the same state).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vproto.assets import example_model
from vproto.sim.callbacks import load_callback, rigid_harmonics
from vproto.cli import main
from vproto.errors import SimulationError
from vproto.model.kinds.excitation import Excitation
from vproto.model.files import load_machine
from vproto.sim.runtime import SimConfig, simulate

ROOT = Path(__file__).resolve().parents[1]
CALLBACKS = ROOT / "examples" / "callbacks.py"
pytestmark = pytest.mark.mujoco


@pytest.fixture(scope="module")
def i4():
    return load_machine(example_model("i4_crank"))


@pytest.fixture(scope="module")
def declared(i4):
    """The I4 with the ripple of examples/callbacks.py declared as an [[excitation]], run for 6 cycles."""
    m = replace(i4, elements=i4.elements + (Excitation(at="nose", order=2.0, amplitude=15.0, phase=math.radians(30.0)),))
    return simulate(m, SimConfig(rpm=3000.0, cycles=6))


def _angles(result):
    return np.stack([result[f"node/{n}/angle"] for n in ("nose", "throw1", "throw4", "flywheel")], axis=1)


@pytest.mark.parametrize("name", ["alternator_ripple", "alternator_ripple_numba"])
def test_a_callback_equal_to_an_excitation_gives_the_same_run(i4, declared, name):
    run = simulate(i4, SimConfig(rpm=3000.0, cycles=6), callbacks=[load_callback(f"{CALLBACKS}:{name}")])
    a, b = _angles(run), _angles(declared)
    # same equations, same steps: differences are rounding (angles ~75 rad, vibration ~1e-3 rad)
    assert_allclose(a - a[:, :1], b - b[:, :1], rtol=0, atol=1e-11)
    assert_allclose(run["shaft/K0/torque"], declared["shaft/K0/torque"], rtol=0,
                    atol=1e-7 * np.abs(declared["shaft/K0/torque"]).max())


def test_the_rigid_harmonics_of_a_callback_are_its_excitation(i4):
    fn = load_callback(f"{CALLBACKS}:alternator_ripple")
    exc, mean = rigid_harmonics([fn], i4, 3000.0)
    assert len(exc) == 1 and exc[0].at == "nose"
    assert_allclose([exc[0].order, exc[0].amplitude, exc[0].phase], [2.0, 15.0, math.radians(30.0)], rtol=1e-12)
    assert_allclose(mean, 0.0, atol=1e-12)


def test_python_and_numba_callbacks_add(i4):
    """Two callbacks at once (one of each kind) give the sum of their torques: twice the ripple is
    the declared excitation of twice the amplitude."""
    py = load_callback(f"{CALLBACKS}:alternator_ripple")
    nb = load_callback(f"{CALLBACKS}:alternator_ripple_numba")
    both = simulate(i4, SimConfig(rpm=3000.0, cycles=3), callbacks=[py, nb])
    m = replace(i4, elements=i4.elements + (Excitation(at="nose", order=2.0, amplitude=30.0, phase=math.radians(30.0)),))
    ref = simulate(m, SimConfig(rpm=3000.0, cycles=3))
    assert_allclose(both["shaft/K0/torque"], ref["shaft/K0/torque"], rtol=0,
                    atol=1e-7 * np.abs(ref["shaft/K0/torque"]).max())


def test_a_state_dependent_callback_takes_power(i4):
    """``fan_drag`` = −k ω|ω| on the flywheel: the mean-speed hold (the I4 without its [governor])
    supplies its mean torque k ω² on top of the gas torque's, from the first cycle (its feed-forward
    includes the callbacks' mean on the rigid motion) to the last."""
    free = replace(i4, governor=None)
    run = simulate(free, SimConfig(rpm=3000.0, cycles=16), callbacks=[load_callback(f"{CALLBACKS}:fan_drag")])
    base = simulate(free, SimConfig(rpm=3000.0, cycles=16))
    w = 3000.0 * math.pi / 30.0
    hold = "governor/flywheel/torque"
    assert_allclose(run.meta["mean_speed_hold"]["feed_forward"] - base.meta["mean_speed_hold"]["feed_forward"],
                    2e-5 * w * w, rtol=1e-9)
    # the speed varies over the cycle (ω|ω| has a mean above Ω²): the hold's correction is small
    assert_allclose(run[hold][-1] - base[hold][-1], 2e-5 * w * w, rtol=1e-2)


def test_the_cli_runs_a_callback_like_a_declared_excitation(tmp_path, capsys):
    text = (ROOT / "examples" / "i4_crank.toml").read_text()
    declared = text + '\n[[excitation]]\nat = "nose"\norder = 2\namplitude = "15 N*m"\nphase = "30 deg"\n'
    (tmp_path / "pressure").symlink_to(ROOT / "examples" / "pressure")
    (tmp_path / "declared.toml").write_text(declared)
    args = ["--rpm", "3000", "--cycles", "20", "--json", "--quiet"]
    assert main(["simulate", str(tmp_path / "declared.toml"), *args]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert main(["simulate", "i4_crank", *args, "--callback", f"{CALLBACKS}:alternator_ripple"]) == 0
    got = json.loads(capsys.readouterr().out)
    # the two runs differ by rounding only: the kernel's cos(2 θ_ref + φ) against the callback's cos(2 Ω t + φ)
    # perturbs each step at ulp(θ) of the absolute angles (250 rad after 20 cycles: 3e-14 rad), which
    # accumulates over the 10⁴ steps to ~1e-12 rad (measured 0.8e-12 relative, 3.6e-12 absolute formulation,
    # whose shaft twists are differences of absolute angles); the README allows 1e-11 rad
    for node, amps in ref["amplitude_deg"].items():
        assert_allclose([got["amplitude_deg"][node][k] for k in amps], list(amps.values()), rtol=0,
                        atol=math.degrees(1e-11))


@pytest.mark.validation
@pytest.mark.parametrize("spec,phrase", [
    ("nofile.py:f", "existing Python file"), (f"{CALLBACKS}", "FILE.py:NAME"),
    (f"{CALLBACKS}:nothing", "alternator_ripple"),
])
def test_bad_callback_specs_give_one_line(capsys, spec, phrase):
    code = main(["simulate", "i4_crank", "--rpm", "3000", "--cycles", "1", "--callback", spec])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("vproto: error: ") and phrase in err[0], err


@pytest.mark.validation
def test_a_failing_callback_is_reported_not_a_crash(i4):
    def unknown_node(t, angle, speed):
        return {"crank": 1.0}

    def raises(t, angle, speed):
        if t > 1e-3:
            raise RuntimeError("sensor lost")
        return {}

    with pytest.raises(SimulationError, match="node 'crank'"):
        simulate(i4, SimConfig(rpm=3000.0, cycles=1), callbacks=[unknown_node])
    with pytest.raises(SimulationError, match="sensor lost"):
        simulate(i4, SimConfig(rpm=3000.0, cycles=1), callbacks=[raises])


def test_the_run_analyses_the_orders_a_callback_adds(tmp_path, capsys):
    """A train excited at order 2 only, with a callback at order 3: the time domain analyses every order of
    the cycle up to [analysis] max_order (issue 25), so order 3 shows, equal to the same torque declared as an
    [[excitation]] of order 3 (the same equations: rounding, within the 1e-11 rad of the test above)."""
    text = '''name = "three"
[analysis]
max_order = 6
[[inertia]]
name = "a"
inertia = "0.5 kg*m^2"
[[inertia]]
name = "b"
inertia = "0.2 kg*m^2"
[[inertia]]
name = "c"
inertia = "1.5 kg*m^2"
[[shaft]]
name = "ab"
between = ["a", "b"]
stiffness = "4e4 N*m/rad"
damping = "2 N*m*s/rad"
[[shaft]]
name = "bc"
between = ["b", "c"]
stiffness = "6e4 N*m/rad"
damping = "2 N*m*s/rad"
[[excitation]]
at = "a"
order = 2
amplitude = "20 N*m"
'''
    (tmp_path / "m.toml").write_text(text)
    (tmp_path / "m3.toml").write_text(text + '[[excitation]]\nat = "b"\norder = 3\namplitude = "8 N*m"\n')
    (tmp_path / "cb.py").write_text("import math\nW = 1200.0 * math.pi / 30.0\n\n\ndef third(t, angle, speed):\n"
                                    "    return {'b': 8.0 * math.cos(3.0 * W * t)}\n")
    args = ["--rpm", "1200", "--cycles", "12", "--json", "--quiet"]
    assert main(["simulate", str(tmp_path / "m3.toml"), *args]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert main(["simulate", str(tmp_path / "m.toml"), *args, "--callback", f"{tmp_path / 'cb.py'}:third"]) == 0
    got = json.loads(capsys.readouterr().out)
    # every order of the cycle (0.5 for the default 4-stroke analysis) up to max_order 6
    assert sorted(float(k) for k in got["amplitude_deg"]["b"]) == [0.5 * k for k in range(1, 13)]
    three = next(k for k in got["amplitude_deg"]["b"] if float(k) == 3.0)
    assert got["amplitude_deg"]["b"][three] > 100 * got["amplitude_deg"]["b"][next(
        k for k in got["amplitude_deg"]["b"] if float(k) == 4.0)]  # the callback's order stands out
    for node in ("a", "b", "c"):
        assert_allclose(got["amplitude_deg"][node][three], ref["amplitude_deg"][node][three],
                        rtol=0, atol=math.degrees(1e-11))
    # --orders picks them, any positive order (no excited-order check in the time domain)
    assert main(["simulate", str(tmp_path / "m.toml"), *args, "--orders", "2", "3",
                 "--callback", f"{tmp_path / 'cb.py'}:third"]) == 0
    picked = json.loads(capsys.readouterr().out)
    assert len(picked["amplitude_deg"]["b"]) == 2
