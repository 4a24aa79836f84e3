"""The README's generated field tables: every model-file table of the crank trains, compressors and
drivelines (:func:`vproto.model.files.field_tables`) and of the air engine
(:func:`vproto.model.air_engine.field_tables`), written between the markers by
``python -m vproto.model.field_tables README.md``.  Above both loaders, so that :mod:`vproto.model.fields`
(which every record imports) imports neither."""

from __future__ import annotations

__all__ = ["BEGIN", "END", "readme_blocks", "update_readme"]

BEGIN, END = "<!-- fields: {} (generated: python -m vproto.model.field_tables README.md) -->", "<!-- end fields -->"


def readme_blocks() -> dict[str, str]:
    """The generated blocks of the README: model-file tables of the crank trains and of the air engine."""
    from vproto.model import air_engine, files

    return {"crank": files.field_tables(), "air_engine": air_engine.field_tables()}


def update_readme(path: str) -> None:
    """Rewrite the generated blocks of the README at ``path``."""
    from pathlib import Path

    text = Path(path).read_text()
    for name, body in readme_blocks().items():
        head = BEGIN.format(name)
        a = text.index(head) + len(head)
        b = text.index(END, a)
        text = text[:a] + "\n" + body + "\n" + text[b:]
    Path(path).write_text(text)


if __name__ == "__main__":  # pragma: no cover
    import sys

    update_readme(sys.argv[1] if len(sys.argv) > 1 else "README.md")
