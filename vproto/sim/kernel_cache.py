"""The kernel cache without numba: its folder, its file names, symbol binding and the machine code.

A warm process never imports numba.  numba keeps a compiled function's object code in its own cache,
but reading it back goes through numba: its import and its target context cost a third of a second,
three times the load itself.  So beside each generated kernel module (:mod:`vproto.sim.native`)
the cache keeps the object code of the module's ``cfunc`` callbacks, written when they are compiled:
``<name>.<function>.o`` (ELF, as LLVM emitted it for this CPU) and ``<name>.json`` (the functions'
symbols, the symbols the objects leave undefined, and the target they were compiled for).
:func:`load_machine_code` maps them into an llvmlite MCJIT engine, with the symbols numba's runtime
provides (from numba's C extensions, loaded by path without the package) and the context blocks bound
with :func:`bind_symbol`, and returns the callbacks' addresses.  Where any undefined symbol cannot be
resolved, the target differs or a file is missing or damaged it returns ``None``, and the caller
imports the module through numba (which then compiles or loads its own cache, as before).

The cache folder (:func:`cache_dir`) is ``$VPROTO_CACHE_DIR``, else ``$NUMBA_CACHE_DIR/vproto``,
else the user's cache folder (``platformdirs.user_cache_dir("vproto")``), in a sub-folder keyed by
vproto's, numba's and Python's versions (an upgrade never loads a stale kernel).  A file is named by
the hash of its source and of the sources it compiles (:func:`module_name`).
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
import sys
from functools import cache
from pathlib import Path

__all__ = ["cache_dir", "sources_hash", "module_name", "is_compiled", "bind_symbol", "save_machine_code",
           "load_machine_code", "undefined_symbols", "write_atomic", "kind_lines", "numba_version", "mujoco_callbacks", "MUJOCO_CALLBACKS"]

PACKAGE = Path(__file__).resolve().parents[1]  # the vproto package folder
LOADED: set[str] = set()  # generated modules whose code this process has loaded (by numba or from machine code)
_BOUND: dict[str, int] = {}
_ENGINES: list = []  # llvmlite engines holding loaded machine code: kept for the process's life


def numba_version() -> str:
    """numba's version without importing numba: the name of its installed ``.dist-info`` folder (what
    ``importlib.metadata`` reads, without its e-mail parser), else the metadata."""
    numba = sys.modules.get("numba")
    if numba is not None:
        return numba.__version__
    import importlib.util

    spec = importlib.util.find_spec("numba")
    if spec is not None and spec.origin:
        found = sorted(Path(spec.origin).parents[1].glob("numba-*.dist-info"))
        if len(found) == 1:
            return found[0].name[len("numba-"):-len(".dist-info")]
    from importlib.metadata import version

    return version("numba")


def _version_key() -> str:
    from vproto.version import __version__

    return f"vproto{__version__}-numba{numba_version()}-py{sys.version_info[0]}{sys.version_info[1]}"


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
    and the kernel cache's modules (a changed core or force law makes new kernel files; numba itself
    does not see a change in a function that a cached one calls)."""
    h = hashlib.sha256()
    files = sorted([*(PACKAGE / "sim" / "elements").glob("*.py"), *(PACKAGE / "controllers").glob("*.py"),
                    *(PACKAGE / "sim").glob("*kernel*.py"), PACKAGE / "sim" / "native.py"])
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def module_name(stem: str, source: str) -> str:
    """The name of the generated module of ``source`` (its files in :func:`cache_dir` carry it)."""
    return f"{stem}_{hashlib.sha256((sources_hash() + source).encode()).hexdigest()[:20]}"


def is_compiled(stem: str, source: str) -> bool:
    """Whether the module of ``source`` is loaded in this process or was compiled and cached before
    (loading it then maps machine code, no compile)."""
    name = module_name(stem, source)
    return name in LOADED or (cache_dir() / f"{name}.done").is_file()


def context_dtype(names, n_kinds: int):
    """A kernel's context block as a typed record: the int64 fields ``names`` (the addresses and sizes of
    the run's arrays), then ``kinds``, per element kind of the kernel's ``KINDS`` its records' address and
    count and its bulk data's address and size.  The compiled code reads it by field name
    (``c.qpos``, ``c.kinds[k, 0]``); Python fills it by field name."""
    import numpy as np

    return np.dtype([(n, np.int64) for n in names] + [("kinds", np.int64, (max(n_kinds, 1), 4))])


def kind_lines(kinds) -> dict[str, str]:
    """The generated source's lines for the element kinds ``kinds``, pairs ``(k, module)`` of the kind's
    index in its kernel's ``KINDS`` and its module: ``imports`` (the modules), ``adapters`` (each kind's
    ``apply`` inlined into the kernel: one function to type and lower) and ``calls`` (each kind on its
    records and data, found in the context record ``c`` at ``c.kinds[k]``: records address, count, data
    address, size; then the state ``s``)."""
    imports, adapters, calls = [], [], []
    for k, kind in kinds:
        imports.append(f"from vproto.sim.elements import {kind.__name__.rsplit('.', 1)[1]} as kind{k}")
        adapters.append(f"apply{k} = numba.njit(nogil=True, inline=\"always\")(kind{k}.apply.py_func)")
        calls.append(f"    apply{k}(carray(voidptr(c.kinds[{k}, 0]), (c.kinds[{k}, 1],), dtype=kind{k}.DTYPE), "
                     f"carray(voidptr(c.kinds[{k}, 2]), (c.kinds[{k}, 3],), dtype=np.float64), s)  # {kind.NAME}")
    return {"imports": "\n".join(imports), "adapters": "\n".join(adapters), "calls": "\n".join(calls)}


def clear_context(ctx) -> None:
    """Every field of a context record array zero (no run's arrays)."""
    ctx.view(f"({ctx.dtype.itemsize // 8},)i8")[...] = 0


def bind_symbol(symbol: str, address: int) -> None:
    """Bind ``symbol`` to ``address`` for the code of this process (once: a kernel's context block
    lives as long as the process)."""
    if _BOUND.get(symbol) == address:
        return
    if symbol in _BOUND:
        raise RuntimeError(f"symbol {symbol} is bound already")
    from llvmlite import binding as llvm

    llvm.add_symbol(symbol, address)
    _BOUND[symbol] = address


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write ``path`` through a temporary file and a rename (a reader never sees half a file)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    if isinstance(data, bytes):
        tmp.write_bytes(data)
    else:
        tmp.write_text(data)
    os.replace(tmp, path)


def undefined_symbols(obj: bytes) -> list[str] | None:
    """The undefined symbols of a relocatable ELF-64 little-endian object; ``None`` for another format."""
    if obj[:4] != b"\x7fELF" or obj[4] != 2 or obj[5] != 1:
        return None
    (shoff,) = struct.unpack_from("<Q", obj, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", obj, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", obj, shoff + i * shentsize) for i in range(shnum)]
    names = []
    for _, kind, _, _, offset, size, link, _, _, entsize in sections:
        if kind != 2:  # SHT_SYMTAB
            continue
        strings = sections[link][4]
        for k in range(1, size // entsize):
            st_name, _, _, st_shndx, _, _ = struct.unpack_from("<IBBHQQ", obj, offset + k * entsize)
            if st_shndx == 0 and st_name:  # SHN_UNDEF, named
                start = strings + st_name
                names.append(obj[start:obj.index(b"\0", start)].decode())
    return names


def _target() -> dict:
    from llvmlite import binding as llvm

    return {"triple": llvm.get_process_triple(), "cpu": llvm.get_host_cpu_name(),
            "features": llvm.get_host_cpu_features().flatten()}


def save_machine_code(name: str, functions: dict) -> bool:
    """Keep the object code of the compiled ``cfunc`` s ``functions`` (``{label: cfunc}``) of module
    ``name``; ``False`` where numba holds none (a function it loaded from its own cache) or the format
    is not ELF (the module is then loaded through numba)."""
    objects, symbols, undefined = {}, {}, set()
    for label, fn in functions.items():
        try:
            obj = bytes(fn._library._get_compiled_object())
        except (AttributeError, RuntimeError, ValueError):
            return False
        missing = undefined_symbols(obj)
        if missing is None:
            return False
        objects[label], symbols[label] = obj, fn._wrapper_name
        undefined.update(missing)
    folder = cache_dir()
    for label, obj in objects.items():
        write_atomic(folder / f"{name}.{label}.o", obj)
    write_atomic(folder / f"{name}.json", json.dumps({"functions": symbols, "undefined": sorted(undefined),
                                                      "target": _target()}, indent=1))
    return True


def load_machine_code(name: str) -> dict[str, int] | None:
    """The addresses of module ``name``'s callbacks, ``{label: address}``, mapped from the machine code
    kept by :func:`save_machine_code`; ``None`` where it cannot be (see the module's docstring).  Bind
    the context blocks' symbols first."""
    folder = cache_dir()
    try:
        meta = json.loads((folder / f"{name}.json").read_text())
        objects = {label: (folder / f"{name}.{label}.o").read_bytes() for label in meta["functions"]}
    except (OSError, ValueError, KeyError, TypeError):
        return None
    from llvmlite import binding as llvm

    try:
        _runtime_symbols()
    except (ImportError, OSError, AttributeError):  # numba's extensions not where they were: through numba
        return None
    if meta.get("target") != _target():
        return None
    target = llvm.Target.from_triple(llvm.get_process_triple())
    addresses, engines = {}, []
    for label, obj in objects.items():
        undefined = undefined_symbols(obj)
        if undefined is None:
            return None
        # as numba's JIT target machine for x86 (numba.core.codegen.JITCPUCodegen): the code was emitted for it
        tm = target.create_target_machine(cpu=llvm.get_host_cpu_name(), features=llvm.get_host_cpu_features().flatten(),
                                          reloc="static", codemodel="jitdefault", jit=True)
        module = llvm.parse_assembly("")
        module.triple = llvm.get_process_triple()
        engine = llvm.create_mcjit_compiler(module, tm)  # from here LLVM also finds the process's own symbols
        if any(llvm.address_of_symbol(s) is None for s in undefined):  # LLVM would abort the process on one
            return None
        engine.add_object_file(llvm.ObjectFileRef.from_data(obj))
        engine.finalize_object()
        address = engine.get_function_address(meta["functions"][label])
        if not address:
            return None
        engines.append(engine)
        addresses[label] = address
    _ENGINES.extend(engines)
    LOADED.add(name)
    return addresses


MUJOCO_CALLBACKS = {"callback": (None, "c_void_p", "c_void_p"),  # mjcb_control: void(const mjModel*, mjData*)
                    "act_dyn": ("c_double", "c_void_p", "c_void_p", "c_int")}  # mjcb_act_dyn: mjtNum(..., int)


def mujoco_callbacks(stem: str, source: str, compiled) -> dict:
    """The generated module's MuJoCo callbacks (:data:`MUJOCO_CALLBACKS`) as ctypes function pointers:
    mapped from the machine code when the cache holds it, else ``compiled()``'s (the module imported
    through numba, which keeps their machine code for the next process).  Bind the context first."""
    import ctypes

    addresses = load_machine_code(module_name(stem, source))
    if addresses is None:
        module = compiled()
        return {label: getattr(module, label).ctypes for label in MUJOCO_CALLBACKS}
    out = {}
    for label, (restype, *argtypes) in MUJOCO_CALLBACKS.items():
        proto = ctypes.CFUNCTYPE(restype and getattr(ctypes, restype), *(getattr(ctypes, a) for a in argtypes))
        out[label] = proto(addresses[label])
    return out


@cache
def _runtime_symbols() -> None:
    """Bind what numba's generated code calls: its helpers (``numba_*``, from ``numba._helperlib`` and
    ``numba._dynfunc``), its runtime (``NRT_*``, from ``numba.core.runtime._nrt_python``, whose import
    initialises the runtime's memory system), ``_Py_NoneStruct`` and the built-in exceptions, as
    numba's ``_load_global_helpers`` and ``rtsys.initialize`` do.  The C extensions are loaded by
    path, without importing the numba package (a later ``import numba`` gets the same modules)."""
    from llvmlite import binding as llvm

    llvm.initialize_native_target()
    llvm.initialize_native_asmprinter()
    helper, dynfunc, nrt = (_extension(n) for n in ("numba._helperlib", "numba._dynfunc",
                                                     "numba.core.runtime._nrt_python"))
    for helpers in (helper.c_helpers, dynfunc.c_helpers):
        for py_name, address in helpers.items():
            llvm.add_symbol("numba_" + py_name, address)
    for py_name, address in nrt.c_helpers.items():
        llvm.add_symbol(py_name if py_name.startswith("_") else "NRT_" + py_name, address)
    llvm.add_symbol("_Py_NoneStruct", id(None))
    import builtins

    for obj in builtins.__dict__.values():
        if isinstance(obj, type) and issubclass(obj, BaseException):
            llvm.add_symbol(f"PyExc_{obj.__name__}", id(obj))


def _extension(qualified: str):
    """numba's C extension ``qualified``: the imported one, else loaded from numba's folder by path."""
    if qualified in sys.modules:
        return sys.modules[qualified]
    import importlib.machinery
    import importlib.util

    numba = importlib.util.find_spec("numba")
    folder = Path(numba.submodule_search_locations[0], *qualified.split(".")[1:-1])
    stem = qualified.rsplit(".", 1)[1]
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = folder / f"{stem}{suffix}"
        if path.is_file():
            loader = importlib.machinery.ExtensionFileLoader(qualified, str(path))
            spec = importlib.util.spec_from_file_location(qualified, path, loader=loader)
            module = importlib.util.module_from_spec(spec)
            loader.exec_module(module)
            return module
    raise ImportError(f"numba's extension {qualified} not found in {folder}")
