"""The numba side of the compiled kernels: intrinsics, the kernel cache and generated modules.

A kernel is compiled once per machine and kept: its source is generated for the element kinds a
run uses (:func:`generated_module` writes it to a file of the kernel cache, named by the hash of
its text and of the sources it compiles), every jitted function of it is ``cache=True``, and the
run's context block is found through a named symbol (:func:`global_address`) that each process
binds to its own block with ``llvmlite.binding.add_symbol``: no address is compiled into the code,
so the machine code is valid in every process.

The cache folder (:func:`cache_dir`) is ``$VPROTO_CACHE_DIR``, else ``$NUMBA_CACHE_DIR/vproto``,
else the user's cache folder (``platformdirs.user_cache_dir("vproto")``), in a sub-folder keyed by
vproto's, numba's and Python's versions (an upgrade never loads a stale kernel).  numba keeps its
own cache files of vproto's functions (the kernels and the controller cores) there too
(:class:`VprotoCacheLocator`).  Importing this module imports numba.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import threading
from functools import cache
from pathlib import Path

import numba
from llvmlite import binding as llvm
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core import caching
from numba.core.caching import UserProvidedCacheLocator
from numba.extending import intrinsic

__all__ = ["voidptr", "global_address", "bind_symbol", "cache_dir", "generated_module", "sources_hash",
           "enable_cache", "is_compiled", "module_name", "kind_lines"]

PACKAGE = Path(__file__).resolve().parents[1]  # the vproto package folder


@intrinsic
def voidptr(typingctx, src):
    """An address (int64) as a ``void*``, for ``numba.carray``."""
    sig = types.voidptr(src)

    def codegen(cgctx, builder, sig, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)

    return sig, codegen


@cache
def global_address(symbol: str):
    """An intrinsic ``f() -> int64``: the address bound to ``symbol`` (:func:`bind_symbol`) in this process.

    The compiled code refers to the symbol by name (an external global of the LLVM module), so the
    address is resolved when the code is loaded, not when it is compiled: cached code stays valid."""

    @intrinsic
    def address(typingctx):
        sig = types.int64()

        def codegen(cgctx, builder, sig, args):
            gv = builder.module.globals.get(symbol)
            if gv is None:
                gv = ir.GlobalVariable(builder.module, ir.IntType(64), name=symbol)
                gv.linkage = "external"
            return builder.ptrtoint(gv, ir.IntType(64))

        return sig, codegen

    address.__name__ = f"address_of_{symbol}"
    return address


_BOUND: dict[str, int] = {}


def bind_symbol(symbol: str, address: int) -> None:
    """Bind ``symbol`` to ``address`` for the code of this process (once: a kernel's context block
    lives as long as the process)."""
    if _BOUND.get(symbol) == address:
        return
    if symbol in _BOUND:
        raise RuntimeError(f"symbol {symbol} is bound already")
    llvm.add_symbol(symbol, address)
    _BOUND[symbol] = address


def _version_key() -> str:
    from vproto import __version__

    return f"vproto{__version__}-numba{numba.__version__}-py{sys.version_info[0]}{sys.version_info[1]}"


@cache
def cache_dir() -> Path:
    """The kernel cache folder of this vproto, numba and Python (created on first use)."""
    root = os.environ.get("VPROTO_CACHE_DIR")
    if root:
        base = Path(root)
    elif os.environ.get("NUMBA_CACHE_DIR"):
        base = Path(os.environ["NUMBA_CACHE_DIR"]) / "vproto"
    else:
        import platformdirs

        base = Path(platformdirs.user_cache_dir("vproto", appauthor=False))
    path = base / _version_key()
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".write-test.{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:  # a read-only home: a folder of this user's in the temporary folder, and say so
        import tempfile
        import warnings

        fallback = Path(tempfile.gettempdir()) / f"vproto-cache-{os.getuid()}" / _version_key()
        fallback.mkdir(parents=True, exist_ok=True)
        warnings.warn(f"vproto: the kernel cache {path} cannot be written ({exc.strerror or exc}); using {fallback} "
                      "(set VPROTO_CACHE_DIR to choose another)", RuntimeWarning, stacklevel=2)
        return fallback
    return path


@cache
def sources_hash() -> str:
    """SHA-256 of the sources a kernel compiles: the element kinds, the controller cores, the kernels
    and this module (a changed core or force law makes new kernel files; numba itself does not see a
    change in a function that a cached one calls)."""
    h = hashlib.sha256()
    files = sorted([*(PACKAGE / "sim" / "elements").glob("*.py"), *(PACKAGE / "controllers").glob("*.py"),
                    *(PACKAGE / "sim").glob("*kernel*.py"), PACKAGE / "sim" / "native.py"])
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


class VprotoCacheLocator(UserProvidedCacheLocator):
    """numba's cache files of vproto's own functions (the package and its generated kernels) in
    :func:`cache_dir` (``NUMBA_CACHE_DIR``, when set, takes precedence through numba's own locator)."""

    def __init__(self, py_func, py_file):
        super().__init__(py_func, py_file)
        self._cache_path = str(cache_dir() / "numba" / self.get_suitable_cache_subpath(py_file))

    @classmethod
    def from_function(cls, py_func, py_file):
        from numba.core import config

        if config.CACHE_DIR:
            return None
        path = Path(py_file).resolve()
        if not (path.is_relative_to(PACKAGE) or path.is_relative_to(cache_dir().resolve())):
            return None
        return super(UserProvidedCacheLocator, cls).from_function(py_func, py_file)


_LOCK = threading.Lock()


@cache
def enable_cache() -> None:
    """Let numba keep vproto's compiled functions in :func:`cache_dir` (once per process)."""
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # numba >= 0.61 | older
    impl._locator_classes.insert(0, VprotoCacheLocator)


def kind_lines(kinds, first_slot: int) -> dict[str, str]:
    """The generated source's lines for the element kinds ``kinds``, pairs ``(k, module)`` of the kind's
    index in its kernel's ``KINDS`` and its module: ``imports`` (the modules), ``adapters`` (each kind's
    ``apply`` inlined into the kernel: one function to type and lower) and ``calls`` (each kind on its
    records and data, found in the context block ``c`` at ``first_slot + 4k``: records address, count,
    data address, size; then the state ``s``)."""
    imports, adapters, calls = [], [], []
    for k, kind in kinds:
        at = first_slot + 4 * k
        imports.append(f"from vproto.sim.elements import {kind.__name__.rsplit('.', 1)[1]} as kind{k}")
        adapters.append(f"apply{k} = numba.njit(nogil=True, inline=\"always\")(kind{k}.apply.py_func)")
        calls.append(f"    apply{k}(carray(voidptr(c[{at}]), (c[{at + 1}],), dtype=kind{k}.DTYPE), "
                     f"carray(voidptr(c[{at + 2}]), (c[{at + 3}],), dtype=np.float64), s)  # {kind.NAME}")
    return {"imports": "\n".join(imports), "adapters": "\n".join(adapters), "calls": "\n".join(calls)}


_MODULES: dict[str, object] = {}


def module_name(stem: str, source: str) -> str:
    return f"{stem}_{hashlib.sha256((sources_hash() + source).encode()).hexdigest()[:20]}"


def is_compiled(stem: str, source: str) -> bool:
    """Whether the module of ``source`` is imported in this process or was compiled and cached before
    (importing it then loads machine code, no compile)."""
    name = module_name(stem, source)
    return name in _MODULES or (cache_dir() / f"{name}.done").is_file()


def generated_module(stem: str, source: str):
    """Import the generated ``source`` as a module kept in the kernel cache (``<stem>_<hash>.py``,
    written atomically once; numba's cache files of its functions sit beside it).  Importing it
    compiles its ``cfunc`` callbacks, or loads them from numba's cache."""
    enable_cache()
    name = module_name(stem, source)
    with _LOCK:
        if name in _MODULES:
            return _MODULES[name]
        path = cache_dir() / f"{name}.py"
        if not path.is_file() or path.read_text() != source:
            _write(path, source)
        qualified = f"_vproto_{name}"  # in sys.modules: numba's cached code finds its globals by name
        spec = importlib.util.spec_from_file_location(qualified, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[qualified] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[qualified]
            raise
        _MODULES[name] = module
        done = path.with_suffix(".done")
        if not done.is_file():
            _write(done, "")
        return module


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
