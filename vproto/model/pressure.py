"""Cylinder pressure tables: ``PREFIX.<rpm>`` files, one per engine speed.

Each file has two whitespace-separated columns: crank angle [deg] over a
720 deg cycle with 0 = firing TDC, and cylinder pressure [bar].  Lines that
are empty or start with ``#`` are skipped.  Between table speeds the pressure
is interpolated linearly, pointwise in angle; outside the table speeds the
nearest table is used.  Within a table, angles are interpolated linearly and
periodically over the cycle.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from vproto.errors import ModelError

# "Cylinder" in the annotations is vproto.model.machine.Cylinder, named, not imported: machine imports this module
__all__ = ["PressureTable", "PressureTables", "load_pressure_tables", "write_pressure_table",
           "pressure_angle", "piston_gas_force", "resample_tables"]

BAR = 1.0e5
MAX_TABLE_POINTS = 100_000  # points of one pressure table (a 0.01-deg trace of a 720-deg cycle has 72,001)
MAX_PRESSURE_BAR = 3000.0  # highest peak cylinder pressure accepted (large diesels fire at about 250 bar)
CYCLE = 4.0 * math.pi


@dataclass(frozen=True, eq=False)
class PressureTable:
    """One speed's pressure trace, SI: angle [rad] in [0, 4π), pressure [Pa]."""

    rpm: float
    angle: np.ndarray
    pressure: np.ndarray
    source: str | None = None
    sha256: str | None = None  # of the file's bytes as read: what a study's case and a report's manifest key on

    def at(self, angle: np.ndarray | float) -> np.ndarray:
        """Pressure [Pa] at crank angles [rad] (any value; wrapped to the cycle)."""
        a = np.mod(np.asarray(angle, dtype=float), CYCLE)
        return np.interp(a, self.angle, self.pressure, period=CYCLE)


@dataclass(frozen=True, eq=False)
class PressureTables:
    """The set of tables of one cylinder, sorted by speed."""

    prefix: str
    tables: tuple[PressureTable, ...]

    @cached_property
    def files(self) -> dict[str, str]:
        """Each table's file and the SHA-256 of its bytes."""
        return {t.source: t.sha256 for t in self.tables if t.source is not None and t.sha256 is not None}

    @cached_property
    def speeds_rpm(self) -> tuple[float, ...]:
        return tuple(t.rpm for t in self.tables)

    def at(self, rpm: float, angle: np.ndarray | float) -> np.ndarray:
        """Pressure [Pa] at engine speed ``rpm`` and crank angles ``angle`` [rad]."""
        speeds = self.speeds_rpm
        if rpm <= speeds[0]:
            return self.tables[0].at(angle)
        if rpm >= speeds[-1]:
            return self.tables[-1].at(angle)
        j = int(np.searchsorted(speeds, rpm, side="right"))
        lo, hi = self.tables[j - 1], self.tables[j]
        w = (rpm - lo.rpm) / (hi.rpm - lo.rpm)
        return (1.0 - w) * lo.at(angle) + w * hi.at(angle)


def _table_error(path: Path, line: int | None, allowed: str, given: object) -> ModelError:
    where = f"line {line}" if line is not None else "table"
    return ModelError(file=str(path), element=f"pressure table ({where})", field=None,
                      allowed=allowed, given=given)


def read_pressure_table(path: Path, rpm: float) -> PressureTable:
    """Read and check one table file (read once: its SHA-256 from the same bytes)."""
    from vproto.model.text_file import read_text_with_sha256

    text, sha256 = read_text_with_sha256(path, "pressure table", "a readable two-column text file")
    points = sum(1 for raw in text.splitlines() if raw.split("#", 1)[0].strip())
    if points > MAX_TABLE_POINTS:
        raise _table_error(path, None, f"at most {MAX_TABLE_POINTS} points", f"{points} points")
    table = parse_at_once(text)
    if table is None:  # a table with a fault: line by line, to name the line
        table = parse_by_line(path, text)
    return replace(_checked_table(path, rpm, table[:, 0], table[:, 1]), sha256=sha256)


def parse_at_once(text: str) -> np.ndarray | None:
    """The ``(n, 2)`` table of a text whose every line passes the line checks of :func:`parse_by_line`
    (numpy converts the numbers; a quarter of the time), else None."""
    rows = [r for r in (raw.split("#", 1)[0].replace(",", " ").split() for raw in text.splitlines()) if r]
    try:
        table = np.array(rows, dtype=float)
    except ValueError:
        return None
    if (table.ndim == 2 and table.shape[1] == 2 and np.isfinite(table).all() and (table[:, 1] >= 0.0).all()
            and (table[:, 1] <= MAX_PRESSURE_BAR).all() and (np.diff(table[:, 0]) > 0.0).all()):
        return table
    return None


def parse_by_line(path: Path, text: str) -> np.ndarray:
    """The ``(n, 2)`` table of angles [deg] and pressures [bar], each line checked (the error names it)."""
    angles: list[float] = []
    bars: list[float] = []
    for no, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cols = line.replace(",", " ").split()
        if len(cols) != 2:
            raise _table_error(path, no, "two columns: angle [deg] and pressure [bar]", raw.strip())
        try:
            a, p = float(cols[0]), float(cols[1])
        except ValueError:
            raise _table_error(path, no, "two numbers: angle [deg] and pressure [bar]", raw.strip()) from None
        if not (math.isfinite(a) and math.isfinite(p)):
            raise _table_error(path, no, "finite numbers", raw.strip())
        if p < 0.0:
            raise _table_error(path, no, "an absolute pressure >= 0 bar", raw.strip())
        if angles and a <= angles[-1]:
            raise _table_error(path, no, f"strictly increasing angles (previous {angles[-1]:g} deg)", raw.strip())
        if p > MAX_PRESSURE_BAR:
            hint = " (the values look like Pa: the table is in bar)" if 1e4 < p <= 1e9 else ""
            raise _table_error(path, no, f"pressures up to {MAX_PRESSURE_BAR:g} bar{hint}", raw.strip())
        angles.append(a)
        bars.append(p)
    return np.column_stack([np.asarray(angles, float), np.asarray(bars, float)]) if angles else np.zeros((0, 2))


def _checked_table(path: Path, rpm: float, a: np.ndarray, bars: np.ndarray) -> PressureTable:
    """The table of angles [deg] and pressures [bar] whose lines passed their checks: the cycle's checks."""
    if len(a) < 8:
        raise _table_error(path, None, "at least 8 points covering the 720 deg cycle", f"{len(a)} points")
    span = a[-1] - a[0]
    steps = np.diff(a)
    gap = 720.0 - span  # from the last point round to the first of the next cycle
    if a[0] < -720.0 or a[-1] > 1440.0 or span > 720.0 + 1e-9 or gap > max(2.0 * float(np.median(steps)), 1.0):
        raise _table_error(path, None, "angles covering the whole 720 deg cycle (e.g. 0..719 or -360..359; the gap "
                           f"from the last angle round to the first at most twice the median step, "
                           f"{max(2.0 * float(np.median(steps)), 1.0):g} deg here)", f"{a[0]:g}..{a[-1]:g} deg")

    rad = np.mod(np.radians(a), CYCLE)
    order = np.argsort(rad, kind="stable")
    rad, p = rad[order], bars[order] * BAR
    keep = np.concatenate([[True], np.diff(rad) > 1e-12])  # 0 and 720 deg are one point
    return PressureTable(rpm=rpm, angle=rad[keep], pressure=p[keep], source=str(path))


_SUFFIX = re.compile(r"^(?P<rpm>\d+(?:\.\d+)?)$")


_READ: dict[tuple, PressureTables] = {}  # (prefix, folder, files with their mtime and size) -> tables
_READ_MAX = 64


def load_pressure_tables(prefix: str, directory: Path, *, model_file: str | None,
                         element: str, field: str = "pressure") -> PressureTables:
    """Find and read every ``PREFIX.<rpm>`` file in ``directory``.

    Read once: a prefix shared by several cylinders (or loaded again) returns the same tables while
    none of its files changed (keyed by path, modification time and size); their arrays are read-only."""
    base = Path(prefix)
    folder = (directory / base.parent) if not base.is_absolute() else base.parent
    stem = base.name
    found: list[tuple[Path, float, tuple]] = []
    if folder.is_dir():
        for path in sorted(folder.iterdir()):
            if not path.name.startswith(stem + "."):
                continue
            m = _SUFFIX.match(path.name[len(stem) + 1:])
            if m and path.is_file():
                st = path.stat()
                found.append((path, float(m.group("rpm")), (path.name, st.st_mtime_ns, st.st_size)))
    key = (prefix, str(folder.resolve()) if found else None, tuple(f[2] for f in found))
    if found and key in _READ:
        return _READ[key]
    tables: list[PressureTable] = []
    for path, rpm, _ in found:
        # the resolved path: the cache serves every folder that resolves to this one (a link to it)
        t = replace(read_pressure_table(path, rpm), source=str(path.resolve()))
        t.angle.flags.writeable = False
        t.pressure.flags.writeable = False
        tables.append(t)
    if not tables:
        raise ModelError(file=model_file, element=element, field=field,
                         allowed=f"a prefix with files '{stem}.<rpm>' in {folder}",
                         given=prefix)
    tables.sort(key=lambda t: t.rpm)
    out = PressureTables(prefix=prefix, tables=tuple(tables))
    if len(_READ) >= _READ_MAX:
        _READ.pop(next(iter(_READ)))
    _READ[key] = out
    return out


def write_pressure_table(path: Path, angle_deg: np.ndarray, pressure_bar: np.ndarray,
                         header: str = "") -> None:
    """Write one table (atomically) in the two-column format."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    lines += [f"{a:8.2f} {p:12.5f}" for a, p in zip(angle_deg, pressure_bar)]
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)


# --- a cylinder's gas force from its tables (used by the sweep's excitation and the kernel)

def pressure_angle(cyl: "Cylinder", theta) -> np.ndarray:
    """Pressure-table angle ψ [rad] (0 = geometric firing TDC) at crank angle θ [rad]."""
    tc = np.asarray(theta, dtype=float) - cyl.tdc_angle
    from vproto.model import slider_crank

    return tc - slider_crank.tdc_angle_offset(cyl.throw, cyl.rod_length, cyl.eccentricity)


def piston_gas_force(cyl: "Cylinder", theta, rpm: float) -> np.ndarray:
    """Gas force [N] pushing the piston towards the crank: ``p(ψ, rpm) · A``."""
    if cyl.pressure is None:
        return np.zeros_like(np.asarray(theta, dtype=float))
    return cyl.pressure.at(rpm, pressure_angle(cyl, theta)) * cyl.piston_area


def resample_tables(tables, n_angles: int) -> tuple[np.ndarray, np.ndarray]:
    """Tables on a uniform angle grid (n_angles over 720 deg): (speeds [rev/min], p [Pa] (n_speeds, n_angles)).

    Linear interpolation of linear interpolants on a grid that contains the
    table's own 1-deg points (``n_angles`` a multiple of 720) is exact.
    """
    grid = np.arange(n_angles) * (4 * np.pi / n_angles)
    return np.array(tables.speeds_rpm, float), np.stack([t.at(grid) for t in tables.tables])
