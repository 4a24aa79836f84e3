"""The machine of a model file of any layout: the one place above both readers (crank trains, compressors
and drivelines in :mod:`vproto.model.files`; the air engine's own tables in :mod:`vproto.model.air_engine`,
whose description becomes its machine of element kinds, :mod:`vproto.model.air_engine_machine`)."""

from __future__ import annotations

from pathlib import Path

from vproto.model.files import machine_from_doc
from vproto.model.kind import is_air_engine
from vproto.model.text_file import parse_toml, read_text_file

__all__ = ["load_model"]


def load_model(path: str | Path):
    """The :class:`~vproto.model.machine.Machine` of a model file of any layout, the file read and parsed once
    (an air engine's with its runs, ``Machine.air_engine``)."""
    path = Path(path)
    text = read_text_file(path, "model file", "a readable TOML file")
    doc = parse_toml(text, str(path))
    if is_air_engine(doc):
        from vproto.model.air_engine import loads_air_engine  # only for an air engine (a crank train needs none)
        from vproto.model.air_engine_machine import air_engine_machine

        return air_engine_machine(loads_air_engine(text, file=str(path)))
    return machine_from_doc(doc, base_dir=path.parent, file=str(path))
