"""Shared fixtures: the shipped example models; the test session's bytecode cache.

The suite starts many fresh interpreters (the CLI end to end, the kernel cache's warm processes, each
layer imported alone).  A host that sets ``PYTHONDONTWRITEBYTECODE`` (this project's CI machine does)
makes each of them compile every vproto module from source again: in a fresh clone about a tenth of the
suite's time.  The session writes the bytecode once, outside the checkout (``PYTHONPYCACHEPREFIX``, a
folder of the temporary directory), and every process of the session reads it.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
os.environ.setdefault("PYTHONPYCACHEPREFIX", str(Path(tempfile.gettempdir()) / "vproto-test-pycache"))
sys.dont_write_bytecode = False
sys.pycache_prefix = os.environ["PYTHONPYCACHEPREFIX"]

import pytest  # noqa: E402 - after the bytecode settings, which the imports below use

from vproto.assets import example_model  # noqa: E402
from vproto.model.files import load_machine  # noqa: E402


@pytest.fixture(scope="session")
def i4():
    return load_machine(example_model("i4_crank"))


@pytest.fixture(scope="session")
def i4_damper():
    return load_machine(example_model("i4_crank_damper"))
