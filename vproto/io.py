"""File output: atomic writes, safe file names, output folders and report manifests.

* :func:`write_atomic`, :func:`write_text_atomic`: nothing half-written is ever left behind;
* :func:`safe_name`: a model, scenario or case name made into a file-name part;
* :func:`output_folder`: a ``--out`` folder checked and created (one clear error otherwise);
* :class:`ReportManifest`, :func:`verify_report`: ``manifest.json``, written first as
  incomplete and last as complete, tells a finished report from a half-rewritten one.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import stat
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Callable

__all__ = ["write_text_atomic", "write_atomic", "special_file", "links_leaving", "model_inputs", "json_text", "safe_name", "output_folder", "ReportManifest", "verify_report",
           "file_sha256", "MANIFEST"]


def special_file(path: str | Path) -> str | None:
    """What ``path`` is when it exists and is not a regular file ("a symbolic link to '/x'", "a character
    device", "a FIFO", ...; a folder: "a folder"), else None (a regular file, or nothing there)."""
    try:
        st = os.lstat(path)
    except OSError:
        return None
    if stat.S_ISREG(st.st_mode):
        return None
    if stat.S_ISLNK(st.st_mode):
        return f"a symbolic link to '{os.readlink(path)}'"
    if stat.S_ISDIR(st.st_mode):
        return "a folder"
    return {stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device", stat.S_IFIFO: "a FIFO (named pipe)",
            stat.S_IFSOCK: "a socket"}.get(stat.S_IFMT(st.st_mode), "not a regular file")


def write_atomic(path: str | Path, writer: Callable[[Path], None]) -> Path:
    """Call ``writer(tmp_path)`` then rename the temporary file onto ``path``.

    Only a regular file (or nothing) is ever replaced: a device (``/dev/null``), a FIFO, a socket, a
    folder or a symbolic link at ``path`` raises :class:`~vproto.errors.OutputError` before anything is
    written, so an atomic write never turns a special file into a regular one nor a link into a copy."""
    path = Path(path)
    try:
        what = special_file(path)
        if what is not None:
            raise OSError(21, f"it is {what}; only a regular file is replaced")
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:40]}.", suffix=path.suffix[:16] or ".tmp", dir=path.parent)
    except OSError as exc:  # name the user's path, not the temporary file
        from vproto.errors import OutputError

        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    os.close(fd)
    try:
        writer(Path(tmp))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual permissions
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        from vproto.errors import OutputError, VprotoError

        if isinstance(exc, VprotoError):
            raise
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    return write_atomic(path, lambda p: p.write_text(text))


# --------------------------------------------------------------------------------------------
# names that become paths, output folders
# --------------------------------------------------------------------------------------------

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")
SAFE_NAME_MAX = 80


def safe_name(name: str, max_len: int = SAFE_NAME_MAX) -> str:
    """A file-name part made from a model, scenario or case name: never a path, never too long.

    Keeps ``[A-Za-z0-9._-]``, replaces every other character with ``_`` and
    strips leading dots (no hidden files, no ``..``); when that changes the
    name, or the name is longer than ``max_len``, it is cut and ``-`` and the
    first 8 hex digits of the SHA-256 of the full name are appended, so two
    different names never share a file: ``safe_name("i4_crank") == "i4_crank"``,
    ``safe_name("../../x")`` is ``"_.._x-<hash>"``, the result has at most
    ``max_len`` characters.
    """
    name = str(name)
    s = _UNSAFE.sub("_", name).lstrip(".")
    if s == name and 0 < len(s) <= max_len:
        return s
    digest = hashlib.sha256(name.encode("utf-8", "surrogatepass")).hexdigest()[:8]
    return f"{s[:max(max_len - 9, 0)]}-{digest}" if s else f"_{digest}"


def links_leaving(folder: str | Path, limit: int = 100_000) -> list[tuple[Path, str]]:
    """The symbolic links below ``folder`` (not followed) that resolve outside it: ``(link, target)``.

    A report written through one (``out/<model> -> /elsewhere``) would put its files outside its
    folder.  At most ``limit`` entries are looked at (a report folder holds far fewer)."""
    folder = Path(folder)
    root = folder.resolve()
    out: list[tuple[Path, str]] = []
    seen = 0
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in (*dirnames, *filenames):
            seen += 1
            p = Path(dirpath, name)
            if p.is_symlink():
                target = p.resolve()
                if target != root and root not in target.parents:
                    out.append((p, os.readlink(p)))
        if seen > limit:
            break
    return out


def output_folder(path: str | os.PathLike, option: str = "--out", *, whole: bool = True) -> Path:
    """Check that ``path`` is a usable output folder, create it (and its parents), return it.

    Raises :class:`~vproto.errors.OptionError` naming ``option`` when the path
    is empty, is a file, lies below a file, cannot be created or is not
    writable, or (``whole``: the folder is the command's, not one file's) holds a symbolic link
    that leads outside it::

        --out: expected a folder (existing or to be created), got 'x.txt' (a file)
    """
    from vproto.errors import OptionError

    allowed = "a folder (existing or to be created)"
    text = os.fspath(path)
    if not str(text).strip():
        raise OptionError(option, allowed, str(text), "an empty path")
    p = Path(text)
    if p.exists() and not p.is_dir():
        raise OptionError(option, allowed, str(text), "a file")
    for parent in p.parents:
        if parent.exists() and not parent.is_dir():
            raise OptionError(option, allowed, str(text), f"below the file '{parent}'")
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".vproto-write-test.", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise OptionError(option, allowed, str(text), f"cannot write there: {why}") from None
    leaving = links_leaving(p) if whole else []
    if leaving:
        link, target = leaving[0]
        more = f" (and {len(leaving) - 1} more)" if len(leaving) > 1 else ""
        raise OptionError(option, allowed + " with no symbolic link leading outside it", str(text),
                          f"it holds '{link}' -> '{target}', outside the folder{more}: remove the link or "
                          "choose another folder")
    return p


# --------------------------------------------------------------------------------------------
# report manifest: a finished, consistent report folder
# --------------------------------------------------------------------------------------------

MANIFEST = "manifest.json"


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _tree(folder: Path) -> dict[str, tuple[int, int, int]]:
    """Every regular file below ``folder`` (no hidden files: temporaries) -> (inode, mtime_ns, size)."""
    out: dict[str, tuple[int, int, int]] = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        dirnames[:] = [d for d in dirnames if not d.startswith(".")]
        for fn in filenames:
            if fn.startswith("."):
                continue
            p = Path(dirpath, fn)
            try:
                st = p.stat()
            except OSError:
                continue
            out[p.relative_to(folder).as_posix()] = (st.st_ino, st.st_mtime_ns, st.st_size)
    return out


class ReportManifest:
    """``manifest.json`` of a report folder: which files one finished run wrote, from which inputs.

    :meth:`start`, the first write of a run, replaces the manifest with
    ``{"complete": false, ...}``; :meth:`finish`, the last write, lists every
    file the run wrote (or used, :meth:`use`) with its size and SHA-256 and sets
    ``"complete": true``. A report folder is consistent when its manifest says
    ``"complete": true`` and every listed file still has its size and hash
    (:func:`verify_report`); files not listed are left over from other runs.
    An interrupted run leaves ``"complete": false``.
    """

    def __init__(self, folder: str | Path, *, command: str, inputs: dict[str, Any]) -> None:
        self.folder = Path(folder)
        self.command = command
        self.inputs = inputs
        self._before: dict[str, tuple[int, int, int]] = {}
        self._used: set[str] = set()
        self._head: dict[str, Any] = {}

    def start(self) -> ReportManifest:
        from vproto.version import __version__

        self._before = _tree(self.folder)
        self._head = {"complete": False, "command": self.command, "vproto_version": __version__,
                      "started": _now(), "inputs": self.inputs}
        write_text_atomic(self.folder / MANIFEST, json.dumps(self._head, indent=1) + "\n")
        self._before.pop(MANIFEST, None)
        return self

    def use(self, paths: Iterable[str | Path]) -> None:
        """Files the run read instead of writing (resumed case records): listed too if present."""
        for p in paths:
            p = Path(p)
            try:
                self._used.add(p.resolve().relative_to(self.folder.resolve()).as_posix())
            except ValueError:
                continue  # outside the folder: not part of the report

    def finish(self) -> dict[str, Any]:
        now = _tree(self.folder)
        now.pop(MANIFEST, None)
        files = {}
        for rel, stat in sorted(now.items()):
            if self._before.get(rel) != stat or rel in self._used:
                files[rel] = {"size": stat[2], "sha256": file_sha256(self.folder / rel)}
        data = {**self._head, "complete": True, "finished": _now(), "files": files}
        write_text_atomic(self.folder / MANIFEST, json.dumps(data, indent=1) + "\n")
        return data


def model_inputs(machine: Any, path: str | Path | None = None, **extra: Any) -> dict[str, Any]:
    """A model's entry in a manifest's ``inputs``: its name, file and the file's SHA-256, and every other
    file it read (``machine.input_files()``: pressure tables) with its SHA-256."""
    path = path if path is not None else getattr(machine, "source", None)
    files = machine.input_files() if hasattr(machine, "input_files") else {}
    return {"name": machine.name, "file": None if path is None else str(path),
            "sha256": file_sha256(path) if path else None, **extra, "input_files": files}


def verify_report(folder: str | Path) -> list[str]:
    """What makes ``folder`` not a consistent finished report (empty list: consistent)."""
    folder = Path(folder)
    try:
        data = json.loads((folder / MANIFEST).read_text())
    except OSError:
        return [f"{folder}: no {MANIFEST} (not a finished report)"]
    except ValueError:
        return [f"{folder / MANIFEST}: not valid JSON"]
    if not isinstance(data, dict) or data.get("complete") is not True:
        return [f"{folder / MANIFEST}: \"complete\" is not true (the run was interrupted or failed)"]
    problems = [f"{link}: a symbolic link to '{target}', outside the report folder"
                for link, target in links_leaving(folder)]
    root = folder.resolve()
    for rel, info in data.get("files", {}).items():
        p = folder / rel
        if not isinstance(rel, str) or Path(rel).is_absolute() or ".." in Path(rel).parts or (
                p.exists() and root not in p.resolve().parents):
            problems.append(f"{p}: listed in {MANIFEST} but outside the report folder")
        elif not p.is_file():
            problems.append(f"{p}: listed in {MANIFEST} but missing")
        elif p.stat().st_size != info.get("size") or file_sha256(p) != info.get("sha256"):
            problems.append(f"{p}: changed after the run that wrote {MANIFEST}")
    return problems


def _now() -> str:
    from datetime import datetime, timezone

    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


# --------------------------------------------------------------------------------------------
# JSON without NaN or Infinity
# --------------------------------------------------------------------------------------------

def json_text(obj: Any, *, indent: int | None = None) -> str:
    """``json.dumps`` that never writes ``NaN`` or ``Infinity`` (not JSON; most readers choke on them).

    A non-finite number raises :class:`~vproto.errors.SimulationError` naming where it is
    (``$.amplitude_deg.nose.2[3]``): a result that cannot be computed is an error, never a file.
    """
    try:
        return json.dumps(obj, indent=indent, allow_nan=False)
    except ValueError:
        from vproto.errors import SimulationError

        raise SimulationError("the result holds a non-finite number (NaN or infinity) at "
                              f"{_first_nonfinite(obj) or '?'}: the model's values are beyond what the analysis can "
                              "carry; check amplitudes, stiffnesses and inertias against their units") from None


def _first_nonfinite(obj: Any, where: str = "$") -> str:
    if isinstance(obj, float) and not math.isfinite(obj):
        return where
    if isinstance(obj, dict):
        items = ((f"{where}.{k}", v) for k, v in obj.items())
    elif isinstance(obj, (list, tuple)):
        items = ((f"{where}[{i}]", v) for i, v in enumerate(obj))
    else:
        return ""
    for path, v in items:
        found = _first_nonfinite(v, path)
        if found:
            return found
    return ""
