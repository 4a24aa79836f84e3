"""The machine of a model file of any kind: the one place above both loaders (crank trains, compressors
and drivelines in :mod:`vproto.model.files`, the air engine in :mod:`vproto.model.air_engine`)."""

from __future__ import annotations

from pathlib import Path

from vproto.model.files import machine_from_doc
from vproto.model.kind import is_air_engine
from vproto.model.text_file import parse_toml, read_text_file

__all__ = ["load_model"]


def load_model(path: str | Path):
    """The machine of a model file of any kind, the file read and parsed once."""
    path = Path(path)
    text = read_text_file(path, "model file", "a readable TOML file")
    doc = parse_toml(text, str(path))
    if is_air_engine(doc):
        from vproto.model.air_engine import loads_air_engine  # only for an air engine (a crank train needs none)

        return loads_air_engine(text, file=str(path))
    return machine_from_doc(doc, base_dir=path.parent, file=str(path))
