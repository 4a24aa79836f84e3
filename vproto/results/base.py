"""The one result protocol of every run and study: ``to_dict``/``to_json``, ``save``/``load``, ``meta``, ``plot``.

Every result class (:class:`~vproto.results.sim.SimResult`,
:class:`~vproto.results.modal.ModalResult`, :class:`~vproto.results.sweep.SweepResult`,
:class:`~vproto.results.orders.OrderResult`, :class:`~vproto.results.scenario.ScenarioResult`,
:class:`~vproto.results.air_engine.AirEngineResult`, the crank and air-engine studies'
results) is a frozen dataclass that mixes in :class:`Result`:

* ``to_dict()``: the JSON contract of the result (plain ``dict``/``list``/``str``/
  finite ``float``); ``to_json(path=None)``: that dict as JSON text, written
  atomically when ``path`` is given; a non-finite number raises
  :class:`~vproto.errors.SimulationError` naming where it is
  (:func:`vproto.io.json_text`), so no ``NaN`` ever reaches a file;
* ``save(path)``: one ``.npz`` file, written atomically (:func:`vproto.io.write_atomic`),
  holding every array field as an entry and everything else in one JSON entry
  ``__result__`` (``{"format", "kind", "class", "saved_by", "fields"}``);
  ``Class.load(path)`` reads it back exactly (arrays bit for bit, tuples as
  tuples, nested results and descriptions rebuilt);
* ``meta``: a dict of provenance (``vproto_version``, ``numpy_version``, the
  model's name, the producer's settings), filled by the producer and stamped
  with the versions on construction;
* ``plot(...)``: a :class:`matplotlib.figure.Figure` built by the plotting layer
  (``vproto.output``, imported only when called).

This module imports nothing of vproto but :mod:`vproto.errors` and :mod:`vproto.io`
(the results layer sits below every producer).
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

import numpy as np

from vproto.errors import UsageError
from vproto.io import json_text, write_atomic, write_text_atomic

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["Result", "FORMAT", "HEADER", "versions", "read_header", "load_result", "json_ready"]

FORMAT = 1  # version of the .npz layout written by Result.save
HEADER = "__result__"  # the npz entry holding the JSON description of the result

R = TypeVar("R", bound="Result")
_SAFE_KEY = re.compile(r"[^A-Za-z0-9._-]")


def versions() -> dict[str, str]:
    """The versions a result is stamped with: ``vproto_version`` and ``numpy_version``."""
    from vproto.version import __version__

    return {"vproto_version": str(__version__), "numpy_version": np.__version__}


class Result:
    """Mixin of every result: see the module docstring.

    A subclass is a dataclass and sets ``KIND`` (a short name written to the
    file) and ``PLOT`` (``"module:function"`` of the plotting layer, called as
    ``function(result, *args, **kwargs)``); it implements :meth:`to_dict`.
    """

    KIND: ClassVar[str] = "result"
    PLOT: ClassVar[str] = ""

    # ----- provenance
    def _stamp(self) -> None:
        """Add the versions to ``meta`` unless the producer (or the file) already set them."""
        meta = getattr(self, "meta", None)
        if isinstance(meta, dict):
            for k, v in versions().items():
                meta.setdefault(k, v)

    def __post_init__(self) -> None:
        self._stamp()

    # ----- JSON
    def to_dict(self) -> dict:
        """The JSON contract of the result (finite numbers only)."""
        raise NotImplementedError(f"{type(self).__name__}.to_dict")

    def to_json(self, path: str | Path | None = None, *, indent: int | None = 2) -> str:
        """:meth:`to_dict` as JSON text (no ``NaN``/``Infinity``: those raise); written atomically to ``path``."""
        text = json_text(self.to_dict(), indent=indent)
        if path is not None:
            write_text_atomic(path, text + "\n")
        return text

    # ----- persistence
    def save(self, path: str | Path) -> Path:
        """Write the whole result to one ``.npz`` file (atomically); :meth:`load` reads it back exactly."""
        arrays: dict[str, np.ndarray] = {}
        tree = {f.name: _pack(getattr(self, f.name), arrays, f.name) for f in _fields(self)}
        head = {"format": FORMAT, "kind": self.KIND, "class": _qualname(type(self)), "saved_by": versions(),
                "fields": tree}
        if HEADER in arrays:  # pragma: no cover - a field named like the header
            raise UsageError(f"{type(self).__name__}: a field may not be named {HEADER!r}")
        head_text = json.dumps(head, allow_nan=True)

        def writer(p: Path) -> None:
            with open(p, "wb") as fh:
                np.savez_compressed(fh, **{HEADER: np.array(head_text)}, **arrays)

        return write_atomic(path, writer)

    @classmethod
    def load(cls: type[R], path: str | Path) -> R:
        """The result :meth:`save` wrote to ``path``."""
        with np.load(path, allow_pickle=False) as z:
            if HEADER not in z.files:
                return cls._load_legacy(path, z)
            head = json.loads(str(z[HEADER]))
            if head.get("format") != FORMAT:
                raise UsageError(f"{path}: result file format {head.get('format')!r}, this vproto reads {FORMAT}")
            if head.get("kind") != cls.KIND:
                raise UsageError(f"{path}: holds a {head.get('kind')!r} result, not a {cls.KIND!r} "
                                 f"({cls.__name__}); load it with the class of that kind")
            kwargs = {k: _unpack(v, z) for k, v in head["fields"].items()}
        return cls(**kwargs)

    @classmethod
    def _load_legacy(cls, path, z):  # pragma: no cover - overridden where an older layout exists
        raise UsageError(f"{path}: not a vproto result file (no {HEADER!r} entry)")

    # ----- figures
    def plot(self, *args: Any, **kwargs: Any) -> "Figure":
        """A :class:`matplotlib.figure.Figure` of the result, built by the plotting layer (``vproto.output``)."""
        if not self.PLOT:
            raise UsageError(f"{type(self).__name__} has no plot")
        return self._hand_off(self.PLOT, *args, **kwargs)

    def _hand_off(self, target: str, *args: Any, **kwargs: Any) -> Any:
        """Call ``"module:function"`` of the plotting layer with this result, importing it at call time: the
        results layer sits below ``vproto.output``, which names it by a string, never by an import."""
        module, _, name = target.partition(":")
        return getattr(importlib.import_module(module), name)(self, *args, **kwargs)


def load_result(path: str | Path) -> Result:
    """The result saved at ``path``, of whatever kind (its class is named in the file)."""
    head = read_header(path)
    cls = _resolve(head["class"])
    if not (isinstance(cls, type) and issubclass(cls, Result)):
        raise UsageError(f"{path}: names {head['class']!r}, which is not a result class")
    return cls.load(path)


def json_ready(obj: Any) -> Any:
    """``obj`` with tuples as lists, dataclasses as dicts, numpy scalars and arrays as numbers and lists,
    dict keys as text, and every non-finite
    number as ``None`` ("not computed": a start-up that never reached its speed), ready for JSON."""
    if isinstance(obj, dict):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_ready(obj.tolist())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return json_ready({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)})
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def read_header(path: str | Path) -> dict:
    """The JSON header of a saved result (``kind``, ``class``, ``saved_by``, ``fields``) without building it."""
    with np.load(path, allow_pickle=False) as z:
        if HEADER not in z.files:
            raise UsageError(f"{path}: not a vproto result file (no {HEADER!r} entry)")
        return json.loads(str(z[HEADER]))


# --------------------------------------------------------------------------------------------
# packing: any dataclass tree -> JSON + named arrays
# --------------------------------------------------------------------------------------------

def _fields(obj: Any) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(obj) if f.init]


def _qualname(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _pack(v: Any, arrays: dict[str, np.ndarray], key: str) -> Any:
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, (complex, np.complexfloating)):
        return {"__complex__": [float(v.real), float(v.imag)]}
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.ndarray):
        if v.dtype.hasobject:
            raise UsageError(f"cannot save field {key!r}: an array of Python objects")
        name = _SAFE_KEY.sub("_", key)
        while name in arrays or name == HEADER:
            name += "_"
        arrays[name] = v
        return {"__array__": name}
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {"__dataclass__": _qualname(type(v)),
                "fields": {f.name: _pack(getattr(v, f.name), arrays, f"{key}.{f.name}") for f in _fields(v)}}
    if isinstance(v, tuple):
        return {"__tuple__": [_pack(x, arrays, f"{key}.{i}") for i, x in enumerate(v)]}
    if isinstance(v, list):
        return [_pack(x, arrays, f"{key}.{i}") for i, x in enumerate(v)]
    if isinstance(v, dict):
        if all(isinstance(k, str) and not k.startswith("__") for k in v):
            return {k: _pack(x, arrays, f"{key}.{k}") for k, x in v.items()}
        return {"__items__": [[_pack(k, arrays, f"{key}.k{i}"), _pack(x, arrays, f"{key}.{i}")]
                              for i, (k, x) in enumerate(v.items())]}
    raise UsageError(f"cannot save field {key!r}: a {type(v).__name__}")


def _unpack(v: Any, z) -> Any:
    if isinstance(v, list):
        return [_unpack(x, z) for x in v]
    if not isinstance(v, dict):
        return v
    if "__array__" in v:
        return np.asarray(z[v["__array__"]])
    if "__tuple__" in v:
        return tuple(_unpack(x, z) for x in v["__tuple__"])
    if "__complex__" in v:
        re, im = v["__complex__"]
        return complex(re, im)
    if "__items__" in v:
        return {_hashable(_unpack(k, z)): _unpack(x, z) for k, x in v["__items__"]}
    if "__dataclass__" in v:
        cls = _resolve(v["__dataclass__"])
        return cls(**{k: _unpack(x, z) for k, x in v["fields"].items()})
    return {k: _unpack(x, z) for k, x in v.items()}


def _hashable(k: Any) -> Any:
    return tuple(_hashable(x) for x in k) if isinstance(k, list) else k


def _resolve(name: str) -> type:
    """A dataclass of vproto named ``module:qualname`` (nothing outside vproto is ever imported)."""
    module, _, qual = name.partition(":")
    if not (module == "vproto" or module.startswith("vproto.")):
        raise UsageError(f"result file names the class {name!r}: only vproto's classes are rebuilt")
    obj: Any = importlib.import_module(module)
    for part in qual.split("."):
        obj = getattr(obj, part)
    if not (isinstance(obj, type) and dataclasses.is_dataclass(obj)):
        raise UsageError(f"result file names {name!r}, which is not a vproto dataclass")
    return obj
