"""The wheel carries controllers/, mjcf/, meshes/, the examples and py.typed, and works outside the checkout."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytestmark = pytest.mark.packaging

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent("""
    import json, pathlib, sys
    import vproto
    from vproto.assets import asset_root, example_model, mjcf_dir
    import vproto.controllers.gas_pressure as gp
    here = pathlib.Path(vproto.__file__).resolve()
    assert str(here).startswith(sys.argv[1]), (here, sys.argv[1])
    assert asset_root() == here.parent / "_assets", asset_root()
    assert (here.parent / "py.typed").is_file()  # PEP 561: the package ships its type hints
    # vproto/controllers is a symlink to controllers/ in the checkout; the wheel holds the files
    assert (here.parent / "controllers" / "gas_pressure.py").is_file()
    assert not (here.parent / "controllers").is_symlink()
    m = vproto.load_machine(example_model("i4_crank"))
    f1 = vproto.modes(m).frequencies_hz[0]
    scenes = sorted(p.parent.name for p in mjcf_dir().glob("*/scene.xml"))
    import mujoco
    for s in mjcf_dir().glob("*/scene.xml"):
        mujoco.MjModel.from_xml_path(str(s))
    meshes = sorted(p.name for p in (asset_root() / "meshes").rglob("*.stl"))
    print(json.dumps({"f1": f1, "scenes": scenes, "meshes": len(meshes), "gp": gp.__name__}))
""")


def test_wheel_installs_and_runs_outside_checkout(tmp_path):
    wheel_dir = tmp_path / "wheel"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(wheel_dir), str(ROOT)], check=True)
    wheel = next(wheel_dir.glob("vproto-*.whl"))
    # install the wheel alone into a target folder; its dependencies come from this environment
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                   check=True)
    env = {**os.environ, "PYTHONPATH": str(site)}
    run = tmp_path / "elsewhere"
    run.mkdir()
    out = subprocess.run([sys.executable, "-c", SCRIPT, str(site)], cwd=run, env=env, check=True,
                         capture_output=True, text=True)
    import json

    info = json.loads(out.stdout.strip().splitlines()[-1])
    assert abs(info["f1"] - 496.0) < 5.0
    assert {"i4_crank", "i4_crank_damper"} <= set(info["scenes"])
    assert info["meshes"] > 0
    assert info["gp"] == "vproto.controllers.gas_pressure"
    cli = subprocess.run([sys.executable, "-m", "vproto", "modes", "i4_crank", "--json"], cwd=run, env=env,
                         check=True, capture_output=True, text=True)
    assert json.loads(cli.stdout)["engine"] == "lumped"
