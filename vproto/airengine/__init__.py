"""Compressed-air engine virtual prototype (DESIGN §3.4; seed ``003_...``).

* :mod:`~vproto.airengine.model` — the frozen description and its TOML model file;
* :mod:`~vproto.airengine.build` — the MuJoCo mechanism (crank, rod, piston, flywheel,
  timing gears, camshaft, followers, rockers, balanced valves with springs);
* :mod:`~vproto.airengine.kernel` — the compiled control callback: cylinder gas,
  cam and valve-train contact forces, load, friction, starting torque;
* :mod:`~vproto.airengine.run` — :func:`simulate`, cycles and indicators;
* :mod:`~vproto.airengine.studies` — validation point, flywheel, valve timing (OA + GRA),
  preload / rise angle;
* :mod:`~vproto.airengine.report` — the ``vproto run`` report.

Nothing heavy is imported here.
"""

from __future__ import annotations

from vproto.errors import ModelFileError

__all__ = ["load_air_engine", "is_air_engine_file", "air_engine_hint", "ModelFileError"]


def load_air_engine(path):
    """Read an air-engine model file (see :mod:`vproto.airengine.model`)."""
    from vproto.airengine.model import load_air_engine as _load

    return _load(path)


def is_air_engine_file(path) -> bool:
    """True if the TOML file at ``path`` describes an air engine (has an ``[air_engine]`` table)."""
    from vproto.airengine.model import is_air_engine_file as _is

    return _is(path)


def air_engine_hint(path, file: str | None = None) -> str | None:
    """For commands that take crank-train and compressor models: what to say when given an air engine.

    ``path`` is a model file, or its parsed TOML table (then ``file`` names it
    in the message).  Returns ``None`` unless it describes an air engine (has
    an ``[air_engine]`` table), else the sentence::

        X is an air-engine model file: `vproto run X` and `vproto doe X` analyse it;
        modes and sweep take crank-train and compressor models (simulate and export-mjcf take both)
    """
    if isinstance(path, dict):
        doc_is_air = isinstance(path.get("air_engine"), dict)
        name = file if file is not None else "this model"
    else:
        doc_is_air = is_air_engine_file(path)
        name = file if file is not None else str(path)
    if not doc_is_air:
        return None
    return (f"{name} is an air-engine model file: `vproto run {name}` and `vproto doe {name}` analyse it; "
            "modes and sweep take crank-train and compressor models (simulate and export-mjcf take both)")
