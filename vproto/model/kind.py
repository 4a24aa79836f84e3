"""The air engine's old layout of tables, told apart from a machine file without loading its reader.

A file with an ``[air_engine]`` table is in the air engine's own layout of vproto 0.x
(:mod:`vproto.model.air_engine_legacy` reads it); every model file is now a machine file
(:mod:`vproto.model.files`), the air engine's with ``[air_engine_runs]``.  :func:`old_air_engine_layout`
refuses the old layout with the command that rewrites it.  A leaf of the model layer.
"""

from __future__ import annotations

from vproto.errors import ModelFileError

__all__ = ["is_old_air_engine", "old_air_engine_layout"]


def is_old_air_engine(doc: dict) -> bool:
    """A parsed model file with an ``[air_engine]`` table (the old layout; not a stray key)."""
    return isinstance(doc.get("air_engine"), dict)


def old_air_engine_layout(doc: dict, file: str | None) -> None:
    """Refuse a parsed model file in the air engine's old layout, naming ``vproto upgrade``."""
    if not is_old_air_engine(doc):
        return
    name = file if file is not None else "this model"
    raise ModelFileError(
        f"{name}: model file: an [air_engine] table is the air engine's old layout of tables ([air_engine], "
        "[geometry], [valve.intake], ...); an air engine is now a machine file of element kinds ([[air_cylinder]], "
        "[[air_valve]], [[crank_load]], [[starter]], [air_engine_runs]; see examples/air_engine.toml): "
        f"`vproto upgrade {name}` writes it in that layout",
        file=file, element="model file", field="air_engine", allowed="a machine file", given="[air_engine]")
