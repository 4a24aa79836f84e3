"""Which layout of tables a model file is in, told without loading the readers' modules.

A file with an ``[air_engine]`` table is in the air engine's own layout (:mod:`vproto.model.air_engine`
reads it; :mod:`vproto.model.air_engine_machine` makes its machine of element kinds); any other is a
machine file (:mod:`vproto.model.files`).  A leaf of the model layer (the loaders import it);
:func:`vproto.model.load.load_model` reads and parses a file once and hands the parsed table to the reader
of its layout, and gives a :class:`~vproto.model.machine.Machine` either way.
"""

from __future__ import annotations

from pathlib import Path

from vproto.errors import ModelError

__all__ = ["is_air_engine", "is_air_engine_file", "air_engine_hint"]


def is_air_engine(doc: dict) -> bool:
    """A parsed model file with an ``[air_engine]`` table (not a stray key)."""
    return isinstance(doc.get("air_engine"), dict)


def is_air_engine_file(path: str | Path) -> bool:
    from vproto.model.text_file import parse_toml, read_text_file

    try:
        return is_air_engine(parse_toml(read_text_file(Path(path), "model file", "a readable TOML file"), str(path)))
    except ModelError:  # missing, a folder, binary, not TOML: not an air-engine file
        return False


def air_engine_hint(path, file: str | None = None) -> str | None:
    """For commands that take crank-train and compressor models: what to say when given an air engine.

    ``path`` is a model file, or its parsed TOML table (then ``file`` names it
    in the message).  Returns ``None`` unless it describes an air engine (has
    an ``[air_engine]`` table), else the sentence::

        X is an air-engine model file: `vproto run X` and `vproto doe X` analyse it;
        sweep takes crank-train and compressor models (modes, simulate and export-mjcf take both)
    """
    if isinstance(path, dict):
        doc_is_air = is_air_engine(path)
        name = file if file is not None else "this model"
    else:
        doc_is_air = is_air_engine_file(path)
        name = file if file is not None else str(path)
    if not doc_is_air:
        return None
    return (f"{name} is an air-engine model file: `vproto run {name}` and `vproto doe {name}` analyse it; "
            "sweep takes crank-train and compressor models (modes, simulate and export-mjcf take both)")
