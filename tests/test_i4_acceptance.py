"""The I4 example against the VALDYN tutorial (DESIGN §3.1) and the main job's report."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

import vproto
from vproto.output.report import run_report

ROOT = Path(__file__).resolve().parents[1]
RPM = vproto.parse_rpm_range("750:6500:250")


@pytest.mark.literature
def test_first_mode_is_the_tutorials_496_hz(i4):
    # the tutorial reports 496 Hz (3 significant figures); issue acceptance: ± 1 %
    assert_allclose(vproto.modes(i4).frequencies_hz[0], 496.0, rtol=0.01)


@pytest.mark.analytic
def test_damper_splits_the_first_mode(i4, i4_damper):
    f1 = vproto.modes(i4).frequencies_hz[0]
    f = vproto.modes(i4_damper).frequencies_hz
    assert f[0] < f1 < f[1]
    # undamped values of the DESIGN parameter set, to the 3 figures DESIGN quotes
    assert_allclose(f[:2], [363.0, 597.0], atol=0.5)
    # the ring is tuned to 0.9 f1 by construction: k = (2π·0.9·f1)²·I_ring
    td = i4_damper.tuned_dampers[0]
    k = vproto.lumped.twin.tuned_damper_stiffness(i4_damper)[td.name]
    assert_allclose(np.sqrt(k / td.ring_inertia) / (2 * np.pi), 0.9 * f1, rtol=1e-12)


@pytest.mark.analytic
def test_damper_halves_order_6_and_8_twist(i4, i4_damper):
    base = vproto.sweep(i4, RPM)
    damped = vproto.sweep(i4_damper, RPM)
    for order in (6, 8):
        assert damped.twist_deg(order).max() <= 0.5 * base.twist_deg(order).max()


@pytest.mark.cli
def test_run_writes_the_report(tmp_path):
    out = run_report(None, tmp_path / "report", progress=False)
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["models"]) == {"i4_crank", "i4_crank_damper"}
    for name, s in summary["models"].items():
        sw = vproto.sweep(vproto.load_machine(vproto.example_model(name)), RPM)
        amp = sw.amplitude_deg("nose")
        expected = [f"{o:.10g}"
                    for k, o in enumerate(sw.orders) if amp[:, k].max() > 0.15]
        assert s["orders_above_nose_limit"] == expected
        assert_allclose(s["mujoco_frequencies_hz"][:2], s["frequencies_hz"][:2], rtol=2e-3)
        for png in ("nose_motion", "crank_twist", "flywheel_speed", "campbell", "mode_shapes", "sweep_summary"):
            p = out / name / f"{png}.png"
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", p
        assert (out / name / "sweep.csv").read_text().startswith("rpm,order,quantity,element,value,unit")
    ratio = summary["comparison"][0]["max_twist_by_order"]
    assert ratio["6"]["ratio"] <= 0.5 and ratio["8"]["ratio"] <= 0.5
    assert (out / "comparison_twist.png").is_file()


@pytest.mark.cli
@pytest.mark.parametrize("script", ["i4_sweep.py", "geared_train.py", "i4_time_domain.py"])
def test_example_scripts_run(tmp_path, script):
    p = subprocess.run([sys.executable, str(ROOT / "examples" / script), str(tmp_path)], cwd=tmp_path,
                       capture_output=True, text=True, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert p.returncode == 0, p.stderr
    assert "Hz" in p.stdout
