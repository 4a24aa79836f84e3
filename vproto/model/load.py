"""The machine of a model file (:mod:`vproto.model.files` reads it), and an air engine's description from its
model file (:func:`load_air_engine`: the machine's :func:`~vproto.model.air_engine_machine.air_engine_of`)."""

from __future__ import annotations

from pathlib import Path

from vproto.model.files import load_machine

__all__ = ["load_model", "load_air_engine"]


def load_model(path: str | Path):
    """The :class:`~vproto.model.machine.Machine` of a model file, the file read and parsed once (an air
    engine's with its runs, ``Machine.air_engine``)."""
    return load_machine(path)


def load_air_engine(path: str | Path):
    """The :class:`~vproto.model.air_engine.AirEngine` description of an air engine's model file (one with
    ``[air_engine_runs]``): what its studies vary."""
    from vproto.model.air_engine_machine import air_engine_of

    return air_engine_of(load_model(path))
