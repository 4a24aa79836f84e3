"""The numba side of the compiled kernels: intrinsics, the kernel cache and generated modules.

A kernel is compiled once per machine and kept: its source is generated for the element kinds a
run uses (:func:`generated_module` writes it to a file of the kernel cache, named by the hash of
its text and of the sources it compiles), every jitted function of it is ``cache=True``, and the
run's context block is found through a named symbol (:func:`global_address`) that each process
binds to its own block with ``llvmlite.binding.add_symbol``: no address is compiled into the code,
so the machine code is valid in every process, and a warm process maps the callbacks' object code
without numba (:mod:`vproto.sim.kernel_cache`, which also holds the cache's folder and names).

numba keeps its own cache files of vproto's functions (the kernels and the controller cores) in
the kernel cache's folder too (:class:`VprotoCacheLocator`).  Importing this module imports numba.
"""

from __future__ import annotations

import importlib.util
import sys
import threading
from contextlib import contextmanager
from functools import cache
from pathlib import Path

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core import caching
from numba.core.caching import UserProvidedCacheLocator
from numba.extending import intrinsic

from vproto.sim.kernel_cache import (  # noqa: F401  (the numba-free half of the cache, named here too)
    LOADED, PACKAGE, bind_symbol, cache_dir, is_compiled, kind_lines, load_machine_code, module_name,
    save_machine_code, sources_hash, write_atomic,
)

__all__ = ["voidptr", "global_address", "bind_symbol", "cache_dir", "generated_module", "sources_hash",
           "enable_cache", "is_compiled", "module_name", "kind_lines"]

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


_MODULES: dict[str, object] = {}


def generated_module(stem: str, source: str, machine_code: tuple[str, ...] = ()):
    """Import the generated ``source`` as a module kept in the kernel cache (``<stem>_<hash>.py``,
    written atomically once; numba's cache files of its functions sit beside it).  Importing it
    compiles its ``cfunc`` callbacks, or loads them from numba's cache.  ``machine_code``: the
    callbacks whose object code to keep for :func:`~vproto.sim.kernel_cache.load_machine_code`
    when they are compiled here."""
    enable_cache()
    name = module_name(stem, source)
    with _LOCK:
        if name in _MODULES:
            return _MODULES[name]
        path = cache_dir() / f"{name}.py"
        if not path.is_file() or path.read_text() != source:
            write_atomic(path, source)
        qualified = f"_vproto_{name}"  # in sys.modules: numba's cached code finds its globals by name
        spec = importlib.util.spec_from_file_location(qualified, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[qualified] = module
        try:
            with _loading_without_refresh():
                spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[qualified]
            raise
        _MODULES[name] = module
        LOADED.add(name)
        if machine_code and not (cache_dir() / f"{name}.json").is_file():
            save_machine_code(name, {label: getattr(module, label) for label in machine_code})
        done = path.with_suffix(".done")
        if not done.is_file():
            write_atomic(done, "")
        return module


@contextmanager
def _loading_without_refresh():
    """numba's ``Cache.load_overload`` refreshes the target context before it reads a cached function:
    it imports and installs every lowering registry of numba (a quarter of a second, scipy.linalg
    among them), which rebuilding cached machine code never consults; it needs only the runtime's
    symbols (``rtsys.initialize``, the first step of the refresh).  While a generated module is
    imported its cached functions load without that refresh; a function not in the cache is then
    compiled by numba's pipeline, which refreshes the contexts itself (``CompilerBase.__init__``).
    Any other use of numba's cache meanwhile is still correct: only its refresh is deferred to its
    first compile."""
    cls = caching.Cache
    original = cls.load_overload

    def load_overload(self, sig, target_context):
        from numba.core.runtime import rtsys

        rtsys.initialize(target_context)  # the one part of the refresh loaded code needs (NRT's symbols)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)

    cls.load_overload = load_overload
    try:
        yield
    finally:
        cls.load_overload = original


