"""Reading a user's text files: a model file or a table, read once, checked as a regular file of a bounded
size and as UTF-8 (:func:`read_text_file`), and TOML parsed with every failure a one-line ModelError
(:func:`parse_toml`).  A leaf of the model layer: the loaders of every machine kind and the pressure
tables import it; it imports none of them."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from vproto.errors import ModelError

__all__ = ["MAX_FILE_BYTES", "MAX_KEY_PARTS", "read_text_file", "read_text_with_sha256", "parse_toml"]

MAX_FILE_BYTES = 16 * 2**20  # a model file or pressure table larger than this is not one


def read_text_file(path: Path, element: str, allowed: str) -> str:
    """The UTF-8 text of a user's file, or a ModelError naming it (missing, a folder, binary, too large)."""
    return read_text_with_sha256(path, element, allowed)[0]


def read_text_with_sha256(path: Path, element: str, allowed: str) -> tuple[str, str]:
    """:func:`read_text_file` and the SHA-256 of the bytes it read (one read: what a manifest records)."""
    import hashlib
    import stat

    try:
        st = path.stat()  # a link is followed: its target must be a regular file
        if stat.S_ISDIR(st.st_mode):
            raise IsADirectoryError(21, "is a folder")
        if not stat.S_ISREG(st.st_mode):  # /dev/zero, a FIFO, a socket: never read (endless or blocking)
            from vproto.io import special_file

            what = special_file(path.resolve()) or "not a regular file"
            raise ModelError(file=str(path), element=element, field=None, allowed=f"{allowed} (a regular file)",
                             given=f"<{what}>")
        too_large = ModelError(file=str(path), element=element, field=None,
                               allowed=f"{allowed} of at most {MAX_FILE_BYTES // 2**20} MiB",
                               given=f"<{st.st_size} bytes>")
        if st.st_size > MAX_FILE_BYTES:
            raise too_large
        with open(path, "rb") as f:  # at most the limit, whatever the size said (a file still growing)
            data = f.read(MAX_FILE_BYTES + 1)
        if len(data) > MAX_FILE_BYTES:
            raise too_large
    except OSError as exc:
        raise ModelError(file=str(path), element=element, field=None, allowed=allowed,
                         given=f"<{exc.strerror or exc}>") from None
    try:
        return data.decode("utf-8-sig"), hashlib.sha256(data).hexdigest()
    except UnicodeDecodeError as exc:
        utf16 = data[:2] in (b"\xff\xfe", b"\xfe\xff")
        raise ModelError(file=str(path), element=element, field=None,
                         allowed="UTF-8 text" + (" (this file is UTF-16: save it as UTF-8)" if utf16 else ""),
                         given=f"<byte {data[exc.start]:#04x} at offset {exc.start}"
                               + (">" if utf16 else ", not UTF-8: a binary file?>")) from None


MAX_KEY_PARTS = 64  # parts of one dotted key (tomllib takes quadratic time in them: 50000 parts, minutes)
_DOTTED = re.compile(r"""(?:\.[ \t]*(?:[A-Za-z0-9_-]+|"[^"\n]*"|'[^'\n]*')[ \t]*)+""")


def parse_toml(text: str, file: str | None) -> dict:
    """``tomllib.loads`` with every failure a ModelError naming the file (syntax, nesting, sizes)."""
    for m in _DOTTED.finditer(text):
        if m.group().count(".") >= MAX_KEY_PARTS:
            raise ModelError(file=file, element="model file", field=None,
                             allowed=f"valid TOML with dotted keys of at most {MAX_KEY_PARTS} parts",
                             given=f"<a dotted key of {m.group().count('.') + 1} or more parts>")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(file=file, element="model file", field=None, allowed="valid TOML",
                         given=f"<{exc}>") from None
    except RecursionError:
        raise ModelError(file=file, element="model file", field=None, allowed="TOML nested to a sane depth",
                         given="<arrays or tables nested too deeply to read>") from None
    except ValueError as exc:  # an integer of more than 4300 digits
        raise ModelError(file=file, element="model file", field=None, allowed="valid TOML with numbers a "
                         "double can hold", given=f"<{str(exc).split(':')[0]}>") from None
