"""The layers of the package and what each may import.

Data flow: model file → description (``model``) → lumped twin (``lumped``) | MuJoCo build
(``mujoco``) → runtime (``sim``) → results → studies → outputs (``output``: plots, rerun,
reports) → command line.  ``results`` sits low: producers build result objects, and a result's
``plot()`` hands off to ``output`` lazily, at call time.

Each layer imported alone (in a fresh interpreter) pulls in nothing from a later layer and none
of the heavy engines it does not need; loading a description (``vproto.load``) pulls in none of
MuJoCo, numba, matplotlib or rerun (each costs a second or more to import).  The physics cores in
``controllers/`` take plain numbers and arrays: they import nothing of vproto.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "vproto"
HEAVY = ("mujoco", "numba", "matplotlib", "rerun")

# (layer, its modules' prefix(es), the heavy engines it may import when imported alone)
BASE = ("vproto.errors", "vproto.units", "vproto.unit_parser", "vproto.io", "vproto.assets", "vproto.progress")
LAYERS = [
    ("base", BASE, ()),
    ("model", ("vproto.model",), ()),
    ("results", ("vproto.results",), ()),
    ("lumped", ("vproto.lumped",), ()),
    ("mujoco", ("vproto.mujoco",), ("mujoco",)),
    ("sim", ("vproto.sim",), ("mujoco", "numba")),
    ("studies", ("vproto.studies",), ("mujoco", "numba")),
    ("output", ("vproto.output",), HEAVY),
    ("cli", ("vproto.cli", "vproto.__main__"), HEAVY),
]


def _modules(prefixes) -> list[str]:
    out = []
    for path in sorted(PKG.rglob("*.py")):
        if "controllers" in path.relative_to(PKG).parts:
            continue
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        if any(name == p or name.startswith(p + ".") for p in prefixes) and name != "vproto.__main__":
            out.append(name)
    return out


def _later(i: int) -> list[str]:
    return [p for _, prefixes, _ in LAYERS[i + 1:] for p in prefixes]


def test_every_module_belongs_to_a_layer():
    named = {m for _, prefixes, _ in LAYERS for m in _modules(prefixes)} | {"vproto"}
    every = {m for m in _modules(("vproto",))}
    assert every - named == set(), "put the module in a layer (and in the README's picture)"


@pytest.mark.parametrize("i", range(len(LAYERS)), ids=[name for name, _, _ in LAYERS])
def test_a_layer_imported_alone_pulls_in_nothing_from_a_later_layer(i):
    name, prefixes, heavy_ok = LAYERS[i]
    mods = _modules(prefixes)
    assert mods, name
    code = (
        "import importlib, json, sys\n"
        f"for m in {mods!r}: importlib.import_module(m)\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    loaded = json.loads(run.stdout.strip().splitlines()[-1])
    later = _later(i)
    pulled = sorted(m for m in loaded if any(m == p or m.startswith(p + ".") for p in later))
    assert pulled == [], f"layer {name} imports later layers at import time: {pulled}"
    heavy = sorted({m.split(".")[0] for m in loaded} & set(HEAVY) - set(heavy_ok))
    assert heavy == [], f"layer {name} imports {heavy}"


def test_controllers_import_nothing_of_vproto():
    bad = []
    for path in sorted((ROOT / "controllers").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0 else [])
            bad += [f"{path.name}: {n}" for n in names
                    if n.startswith("vproto") and not n.startswith("vproto.controllers")]
    assert bad == []


def test_every_error_class_lives_in_errors_py():
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        if path.name == "errors.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and any(
                    (isinstance(b, ast.Name) and (b.id.endswith("Error") or b.id == "Exception"))
                    or (isinstance(b, ast.Attribute) and b.attr.endswith("Error")) for b in node.bases):
                bad.append(f"{path.relative_to(ROOT)}: {node.name}")
    assert bad == []


def test_tests_and_benchmarks_use_no_private_helpers():
    """``from vproto.x import _y`` or ``vproto.x._y`` from a test or benchmark ties it to an internal."""
    bad = []
    for folder in ("tests", "benchmarks"):
        for path in sorted((ROOT / folder).glob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("vproto"):
                    bad += [f"{folder}/{path.name}: {node.module}.{a.name}" for a in node.names
                            if a.name.startswith("_") and not a.name.startswith("__")]
    assert bad == []


@pytest.mark.parametrize("model", ["i4_crank", "i4_crank_damper", "compressor_startup", "air_engine"])
def test_loading_a_model_imports_no_engine_or_plotting(model):
    code = (
        "import json, sys, vproto\n"
        f"m = vproto.load({model!r})\n"
        f"print(json.dumps([type(m).__name__, sorted({{k.split('.')[0] for k in sys.modules}} & set({HEAVY!r}))]))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    kind, heavy = json.loads(run.stdout.strip().splitlines()[-1])
    assert kind == ("AirEngine" if model == "air_engine" else "Machine")
    assert heavy == []


def test_load_names_the_examples_when_the_name_is_wrong():
    import vproto

    with pytest.raises(vproto.ModelError, match="did you mean 'air_engine'"):
        vproto.load("air_engin")
