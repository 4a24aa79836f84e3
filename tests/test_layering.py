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
BASE = ("vproto.errors", "vproto.units", "vproto.unit_parser", "vproto.io", "vproto.assets", "vproto.progress",
        "vproto.version")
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


# ---------------------------------------------------------------------------------------------- the static graph
# Every import a module's source holds (top-level, function-local and TYPE_CHECKING ones alike), read with
# ast: a cycle through a function-local import is a cycle, however lazily it is taken.  The order of the
# layers, low to high: the physics cores, then LAYERS above, then the package's API, then the CLI.
ORDER = [("cores", ("vproto.controllers",))] + [(name, prefixes) for name, prefixes, _ in LAYERS if name != "cli"] \
    + [("api", ("vproto",)), ("cli", ("vproto.cli", "vproto.__main__"))]
#: imports of a later layer still to cut (none left; a later one goes here with the issue that cuts it)
KNOWN_LATER: set[tuple[str, str]] = set()


def source_modules(root: Path = ROOT, package: str = "vproto") -> dict[str, Path]:
    """Module name -> source file of ``package`` under ``root`` (the cores through their real folder)."""
    out = {}
    for path in sorted((root / package).rglob("*.py")):
        if "controllers" in path.relative_to(root / package).parts:
            continue
        out[".".join(path.relative_to(root).with_suffix("").parts).removesuffix(".__init__")] = path
    cores = root / "controllers"
    for path in sorted(cores.glob("*.py")) if cores.is_dir() else ():
        out[f"{package}.controllers" + ("" if path.stem == "__init__" else f".{path.stem}")] = path
    return out


def import_graph(mods: dict[str, Path], package: str = "vproto") -> dict[str, set[str]]:
    """Module -> the package's modules it imports anywhere in its source (``from pkg import name`` is
    ``pkg.name`` where that is a module)."""
    graph = {}
    for name, path in mods.items():
        pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = pkg.split(".")[:len(pkg.split(".")) - node.level + 1]
                    base = ".".join(parts + ([node.module] if node.module else []))
                found = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            else:
                continue
            for t in found:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != name and (t == package or t.startswith(package + ".")):
                    targets.add(t)
        graph[name] = targets
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in graph:
                    continue
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def layer_of(module: str) -> int:
    best = max(((i, len(p)) for i, (_, prefixes) in enumerate(ORDER) for p in prefixes
                if module == p or module.startswith(p + ".")), key=lambda x: x[1])
    return best[0]


GRAPH = import_graph(source_modules())


def test_no_import_cycle_between_modules():
    graph = {m: {t for t in ts if (m, t) not in KNOWN_LATER} for m, ts in GRAPH.items()}
    assert cycles(graph) == []


def test_no_module_imports_a_later_layer():
    later = sorted((m, t) for m, ts in GRAPH.items() for t in ts if layer_of(t) > layer_of(m))
    assert [e for e in later if e not in KNOWN_LATER] == [], "an import of a later layer (ORDER)"
    assert set(later) == KNOWN_LATER, "a known import was cut: take it out of KNOWN_LATER"


def test_the_static_test_sees_a_function_local_cycle(tmp_path):
    """A test of the test: a planted cycle through a function-local and a TYPE_CHECKING import is found."""
    pkg = tmp_path / "plant"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from plant.sub import b\n")
    (pkg / "sub" / "b.py").write_text("def f():\n    from ..c import g\n    return g\n")
    (pkg / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import plant.a\ndef g():\n    pass\n")
    (pkg / "d.py").write_text("import plant.a\n")
    mods = {".".join(p.relative_to(tmp_path).with_suffix("").parts).removesuffix(".__init__"): p
            for p in sorted(pkg.rglob("*.py"))}
    graph = import_graph(mods, "plant")
    assert graph["plant.sub.b"] == {"plant.c"} and graph["plant.c"] == {"plant.a"}
    assert cycles(graph) == [["plant.a", "plant.c", "plant.sub.b"]]
    (pkg / "c.py").write_text("def g():\n    pass\n")
    assert cycles(import_graph(mods, "plant")) == []


def test_the_version_is_the_projects():
    import tomllib

    from vproto.version import __version__

    assert tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"] == __version__


def test_every_module_belongs_to_a_layer():
    named = {m for _, prefixes, _ in LAYERS for m in _modules(prefixes)} | {"vproto"}
    every = {m for m in _modules(("vproto",))}
    assert every - named == set(), "put the module in a layer (and in docs/developer/architecture.md's picture)"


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
    assert kind == "Machine"  # the air engine too: its machine of element kinds
    assert heavy == []


def test_load_names_the_examples_when_the_name_is_wrong():
    import vproto

    with pytest.raises(vproto.ModelError, match="did you mean 'air_engine'"):
        vproto.load("air_engin")


@pytest.mark.parametrize("case", ["i4_crank", "i4_crank_damper", "compressor_startup", "geared_compressor",
                                  "cvt_powertrain", "propulsion_line", "geared_train", "meshed_train"])
def test_the_model_layers_rigid_inertia_is_the_twins(case):
    """The tuned governor's inertia, now computed in the model layer (no twin on load): Σ Jᵢ uᵢ² over the
    twin's own diagonal and rigid motion, to the bit, on the examples and on generated geared and meshed
    trains (gear signs and ratios, bearings)."""
    import numpy as np

    import vproto
    from vproto.lumped.twin import LumpedTwin
    from vproto.model.rigid_motion import rigid_inertia

    sys.path.insert(0, str(ROOT / "tests"))
    import _trains

    machines = ([getattr(_trains, case)(seed) for seed in range(4)] if case.endswith("_train")
                else [vproto.load(case)])
    for m in machines:
        twin = LumpedTwin.cached(m)
        for at in (m.flywheel, m.node_names[0]):
            u = twin.rigid_motion
            if u[twin.node_names.index(at)] == 0:
                continue
            u = u / u[twin.node_names.index(at)]
            assert rigid_inertia(m, at) == float(np.sum(twin.J * u**2)), (m.name, at)
