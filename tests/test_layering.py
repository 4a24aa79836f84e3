"""What loading a model imports: a description is data, so ``vproto.load`` of every machine kind
pulls in none of MuJoCo, numba, matplotlib or rerun (each costs a second or more to import and is
needed only by the engines and outputs that use it)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("mujoco", "numba", "matplotlib", "rerun")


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
