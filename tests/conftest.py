"""Shared fixtures: the shipped example models."""

from __future__ import annotations

import pytest

from vproto.assets import example_model
from vproto.model.files import load_machine


@pytest.fixture(scope="session")
def i4():
    return load_machine(example_model("i4_crank"))


@pytest.fixture(scope="session")
def i4_damper():
    return load_machine(example_model("i4_crank_damper"))
