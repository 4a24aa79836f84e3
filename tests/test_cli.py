"""The CLI contracts on the shipped model and on models the suite writes itself."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vproto.cli import main

pytestmark = pytest.mark.cli

UNSEEN = textwrap.dedent("""
    name = "three_mass"
    [[inertia]]
    name = "motor"
    inertia = "2.5 kg*m^2"
    [[inertia]]
    name = "hub"
    inertia = 0.4
    [[inertia]]
    name = "fan"
    inertia = "1.1 kg*m^2"
    [[shaft]]
    name = "s1"
    between = ["motor", "hub"]
    stiffness = "1.2e5 N*m/rad"
    damping = 4
    [[shaft]]
    name = "s2"
    between = ["hub", "fan"]
    stiffness = 6e4
    [[excitation]]
    at = "fan"
    order = 3
    amplitude = "25 N*m"
    [[excitation]]
    at = "motor"
    order = 1.5
    amplitude = 10
    phase = "45 deg"
""")


def run_json(capsys, *args) -> dict:
    assert main(list(args)) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture
def unseen(tmp_path) -> Path:
    p = tmp_path / "three.toml"
    p.write_text(UNSEEN)
    return p


def test_modes_json_contract(capsys, unseen):
    d = run_json(capsys, "modes", str(unseen), "--json")
    assert set(d) >= {"engine", "frequencies_hz", "modes", "rigid_body_modes"}
    assert d["engine"] == "lumped" and d["rigid_body_modes"] == 1
    f = d["frequencies_hz"]
    assert len(f) == 2 and f == sorted(f)
    # closed form of the free-free 3-mass chain: det(K − ω²J) = 0 → ω² roots of a quadratic
    J1, J2, J3, k1, k2 = 2.5, 0.4, 1.1, 1.2e5, 6e4
    a = J1 * J2 * J3
    b = -(k1 * J3 * (J1 + J2) + k2 * J1 * (J2 + J3))
    c = k1 * k2 * (J1 + J2 + J3)
    w2 = np.sort(np.roots([a, b, c]).real)
    assert_allclose(f, np.sqrt(w2) / (2 * np.pi), rtol=1e-12)
    for m in d["modes"]:
        assert set(m["shape"]) == {"motor", "hub", "fan"} and {"frequency_hz", "damping_ratio"} <= set(m)
    assert [m["frequency_hz"] for m in d["modes"]] == f


def test_modes_mujoco_engine_agrees(capsys, unseen):
    lum = run_json(capsys, "modes", str(unseen), "--json")
    mj = run_json(capsys, "modes", str(unseen), "--engine", "mujoco", "--json")
    assert mj["engine"] == "mujoco"
    assert_allclose(mj["frequencies_hz"], lum["frequencies_hz"], rtol=1e-6)


def test_sweep_json_contract(capsys, unseen):
    d = run_json(capsys, "sweep", str(unseen), "--rpm", "600:3000:200", "--json")
    assert d["rpm"] == list(np.arange(600.0, 3001.0, 200.0))
    assert d["orders"] == ["1.5", "3"]
    assert set(d["amplitude_deg"]) == {"motor", "hub", "fan"}
    assert set(d["amplitude_deg"]["fan"]) == {"1.5", "3"}
    assert len(d["amplitude_deg"]["fan"]["3"]) == len(d["rpm"])
    assert set(d["total_deg"]) == {"motor", "hub", "fan"}
    assert set(d["shaft_torque_nm"]) == {"s1", "s2"}
    # two orders: the synthesised half peak-to-peak lies between the largest and the sum
    amp = np.array([d["amplitude_deg"]["fan"][o] for o in d["orders"]])
    tot = np.array(d["total_deg"]["fan"])
    assert np.all(tot <= amp.sum(axis=0) * (1 + 1e-9)) and np.all(tot >= amp.max(axis=0) * (1 - 1e-3))


def test_sweep_orders_option(capsys, unseen):
    d = run_json(capsys, "sweep", str(unseen), "--rpm", "1000:1000:1", "--orders", "3", "--json")
    assert d["orders"] == ["3"] and d["rpm"] == [1000.0]
    d2 = run_json(capsys, "sweep", str(unseen), "--rpm", "1000:2000:500", "--orders", "1.5,3", "--json")
    assert d2["orders"] == ["1.5", "3"]


def test_i4_sweep_has_24_speeds_and_all_orders(capsys):
    d = run_json(capsys, "sweep", "i4_crank", "--rpm", "750:6500:250", "--json")
    assert len(d["rpm"]) == 24 and d["rpm"][0] == 750 and d["rpm"][-1] == 6500
    assert len(d["orders"]) == 24 and d["orders"][0] == "0.5" and d["orders"][-1] == "12"


def test_human_output(capsys, unseen):
    assert main(["modes", str(unseen)]) == 0
    out = capsys.readouterr().out
    assert "three_mass" in out and "f [Hz]" in out
    assert main(["sweep", str(unseen), "--rpm", "500:1500:500"]) == 0
    assert "rpm" in capsys.readouterr().out


@pytest.mark.parametrize("args, fragment", [
    (["sweep", "MODEL", "--rpm", "3000:1000:10"], "--rpm"),
    (["sweep", "MODEL", "--rpm", "1000:2000:100", "--orders", "x"], "--orders"),
    (["modes", "does_not_exist.toml"], "does_not_exist.toml"),
])
def test_bad_cli_input_is_one_line(capsys, unseen, args, fragment):
    args = [str(unseen) if a == "MODEL" else a for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("vproto: error: ") and fragment in err and err.count("\n") == 1


def test_bad_model_via_subprocess(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(UNSEEN.replace('inertia = 0.4', 'inertia = "-0.4 kg*m^2"'))
    p = subprocess.run([sys.executable, "-m", "vproto", "modes", str(bad)], capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert f"{bad}: [[inertia]] 'hub': field 'inertia': expected a positive inertia" in p.stderr
