"""An air engine's description from its model file: :func:`load_air_engine` (the machine
:func:`vproto.model.files.load_machine` reads, :func:`~vproto.model.air_engine_machine.air_engine_of`)."""

from __future__ import annotations

from pathlib import Path

from vproto.model.files import load_machine

__all__ = ["load_air_engine"]


def load_air_engine(path: str | Path):
    """The :class:`~vproto.model.air_engine.AirEngine` description of an air engine's model file (one with
    ``[air_engine_runs]``): what its studies vary."""
    from vproto.model.air_engine_machine import air_engine_of

    return air_engine_of(load_machine(path))
