"""Where the shipped data lives: examples, MJCF folders, meshes, controllers.

In an installed wheel they sit in ``vproto/_assets``; in a source checkout at
the repository root.
"""

from __future__ import annotations

from pathlib import Path
from vproto.errors import MissingFileError, ModelError

__all__ = ["asset_root", "examples_dir", "mjcf_dir", "meshes_dir", "example_model", "model_path", "DEFAULT_MODELS"]

_PKG = Path(__file__).resolve().parent

DEFAULT_MODELS = ("i4_crank.toml", "i4_crank_damper.toml")


def asset_root() -> Path:
    installed = _PKG / "_assets"
    if (installed / "examples").is_dir():
        return installed
    return _PKG.parent


def examples_dir() -> Path:
    return asset_root() / "examples"


def mjcf_dir() -> Path:
    return asset_root() / "mjcf"


def meshes_dir() -> Path:
    return asset_root() / "meshes"


def example_model(name: str) -> Path:
    """Path of a shipped example model file (``"i4_crank"`` or ``"i4_crank.toml"``)."""
    fname = name if name.endswith(".toml") else name + ".toml"
    p = examples_dir() / fname
    if not p.is_file():
        available = sorted(x.name for x in examples_dir().glob("*.toml"))
        raise MissingFileError(f"no shipped example {fname!r}; available: {available}")
    return p


def model_path(text: str) -> Path:
    """``text`` as a path, or the shipped example of that name; a ModelError lists the examples."""
    import difflib

    p = Path(text)
    if p.exists() or p.suffix == ".toml" or "/" in text:
        return p
    try:
        return example_model(text)
    except FileNotFoundError:
        names = sorted(x.stem for x in examples_dir().glob("*.toml"))
        close = difflib.get_close_matches(text, names, n=1)
        raise ModelError(file=None, element="command line", field="MODEL",
                         allowed=("a model file or a shipped example: " + ", ".join(names)
                                  + (f" (did you mean '{close[0]}'?)" if close else "")), given=text) from None
