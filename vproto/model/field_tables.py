"""The generated field tables of the model-file reference (``docs/model-files/*.md``): one page per family
of tables (:func:`vproto.model.files.field_blocks`), written between the markers by
``python -m vproto.model.field_tables``.  Above the loader, so that :mod:`vproto.model.fields` (which
every record imports) does not import it.

A kind of the element protocol names its page with :data:`vproto.model.element.Element.family`; the
tables that are not kinds are placed by :data:`PLACED`.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["BEGIN", "END", "FAMILIES", "PLACED", "DOCS", "doc_blocks", "update_docs"]

BEGIN, END = "<!-- fields: {} (generated: python -m vproto.model.field_tables) -->", "<!-- end fields -->"

#: the model-file reference's pages: family -> its title
FAMILIES: dict[str, str] = {
    "shafting": "Inertias, shafts, couplings, gears, bearings and mounts",
    "dampers": "Dampers and absorbers",
    "excitation": "Cylinders, excitation, valve trains, loads, motors and governors",
    "drivelines": "Drivelines: variators, clutches, planetary sets, the vehicle and the engine map",
    "analysis": "Analysis settings, scenarios, studies' sets and class limits",
    "air-engine": "The air engine's tables",
}
#: the family of each table that is not a kind of the element protocol
PLACED: dict[str, str] = {
    "inertia": "shafting", "shaft": "shafting", "coupling": "shafting", "gear": "shafting", "mesh": "shafting",
    "bearing": "shafting", "viscous_damper": "dampers", "tuned_damper": "dampers", "cylinder": "excitation",
    "motor": "excitation", "governor": "excitation", "variator": "drivelines", "clutch": "drivelines",
    "planetary": "drivelines", "vehicle": "drivelines", "engine_map": "drivelines", "cvt_runs": "drivelines",
    "air_engine_runs": "air-engine",
    "scenario": "analysis", "gear_set": "analysis", "analysis": "analysis",
}
#: where the pages are, from the repository's top
DOCS = Path("docs") / "model-files"


def _family(table: str) -> str:
    from vproto.model.kinds import kinds

    kind = kinds().get(table)
    family = kind.family if kind is not None else PLACED.get(table, "")
    if family not in FAMILIES:  # a kind that names no page, or a table placed nowhere
        raise KeyError(f"[[{table}]]: its family {family!r} is none of the reference's pages {sorted(FAMILIES)} "
                       "(a kind sets Element.family; other tables are placed in vproto.model.field_tables.PLACED)")
    return family


def doc_blocks() -> dict[str, str]:
    """``{family: markdown}``: the generated block of each page, its tables in the loader's order."""
    from vproto.model import files

    out: dict[str, list[str]] = {family: [] for family in FAMILIES}
    for table, blocks in files.field_blocks().items():
        out[_family(table)].extend(blocks)
    return {family: "\n\n".join(blocks) for family, blocks in out.items()}


def update_docs(root: str | Path = ".") -> list[Path]:
    """Rewrite the generated block of each page under ``root / DOCS``; returns the pages written."""
    written = []
    for family, body in doc_blocks().items():
        path = Path(root) / DOCS / f"{family}.md"
        text = path.read_text()
        head = BEGIN.format(family)
        a = text.index(head) + len(head)
        b = text.index(END, a)
        path.write_text(text[:a] + "\n" + body + "\n" + text[b:])
        written.append(path)
    return written


if __name__ == "__main__":  # pragma: no cover
    import sys

    for page in update_docs(sys.argv[1] if len(sys.argv) > 1 else "."):
        print(page)
