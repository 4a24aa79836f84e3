"""The committed mjcf/ and meshes/ folders are exactly what the builder makes now."""

from __future__ import annotations

from pathlib import Path

import mujoco
import pytest

from vproto.mujoco.shipped import regenerate

pytestmark = pytest.mark.mujoco

ROOT = Path(__file__).resolve().parents[1]


def test_shipped_assets_are_up_to_date(tmp_path):
    regenerate(tmp_path)
    fresh = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    shipped = sorted(p.relative_to(ROOT) for sub in ("mjcf", "meshes") for p in (ROOT / sub).rglob("*")
                     if p.is_file())
    assert fresh == shipped, "regenerate with: python -m vproto.mujoco.shipped"
    for rel in fresh:
        assert (tmp_path / rel).read_bytes() == (ROOT / rel).read_bytes(), \
            f"{rel} is stale; regenerate with: python -m vproto.mujoco.shipped"


@pytest.mark.parametrize("scene", sorted(str(p.relative_to(ROOT)) for p in (ROOT / "mjcf").glob("*/scene.xml")))
def test_scene_loads_and_steps_without_warnings(scene):
    model = mujoco.MjModel.from_xml_path(str(ROOT / scene))
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=1000)
    assert not any(data.warning.number), [mujoco.mjtWarning(i).name for i, n in enumerate(data.warning.number) if n]
