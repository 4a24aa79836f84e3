"""The top-level API: one function per job, keyword-only options, every machine kind."""

from __future__ import annotations

import inspect

import pytest

import vproto


def test_the_jobs_are_functions_with_keyword_only_options():
    for name in ("load", "modes", "sweep", "simulate", "run"):
        fn = getattr(vproto, name)
        assert inspect.isfunction(fn), name
        params = list(inspect.signature(fn).parameters.values())
        positional = [p.name for p in params if p.kind is p.POSITIONAL_OR_KEYWORD]
        assert len(positional) <= 2, (name, positional)  # the machine (and its speeds/config/out) only


def test_modes_of_every_machine_kind():
    for model in ("i4_crank", "compressor_startup", "air_engine"):
        result = vproto.modes(vproto.load(model))
        assert isinstance(result, vproto.ModalResult)
        assert len(result.frequencies_hz) > 0


def test_run_takes_one_air_engine_per_report(tmp_path):
    with pytest.raises(vproto.ModelError, match="one air-engine model per report"):
        vproto.run(["air_engine", "i4_crank"], tmp_path / "r")
    assert not (tmp_path / "r").exists()  # refused before any work
