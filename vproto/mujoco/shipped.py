"""Regenerate the shipped MJCF folders and meshes from the example model files.

    python -m vproto.mujoco.shipped [ROOT]

writes ``ROOT/mjcf/<machine>/`` (menagerie-style, self-contained) and
``ROOT/meshes/<machine>/*.stl`` (the one copy of each mesh, referred to by the MJCF) for every
shipped example; ROOT defaults to
the source checkout.  ``tests/test_shipped_assets.py`` checks that the
committed files equal what this produces.
"""

from __future__ import annotations

import sys
from pathlib import Path

from vproto.assets import DEFAULT_MODELS, example_model
from vproto.model.files import load_machine
from vproto.mujoco.build import export_mjcf

__all__ = ["regenerate", "SHIPPED"]

SHIPPED = (*DEFAULT_MODELS, "geared_compressor.toml")  # crank trains and the geared set (wheels on bearing slides)


def regenerate(root: str | Path) -> list[Path]:
    """Write the shipped assets under ``root``; returns the folders written."""
    root = Path(root)
    written = []
    for name in SHIPPED:
        machine = load_machine(example_model(name))
        meshes = root / "meshes" / machine.name
        written.append(export_mjcf(machine, root / "mjcf" / machine.name, meshdir=meshes).parent)
        written.append(meshes)
    from vproto.model.load import load_air_engine
    from vproto.model.air_engine_machine import air_engine_machine

    machine = air_engine_machine(load_air_engine(example_model("air_engine")))  # its machine of kinds
    meshes = root / "meshes" / machine.name
    written.append(export_mjcf(machine, root / "mjcf" / machine.name, meshdir=meshes).parent)
    written.append(meshes)
    return written


if __name__ == "__main__":  # pragma: no cover
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[2]
    for folder in regenerate(target):
        print(folder)
