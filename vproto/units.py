"""Units at the edges: SI and radians inside.

Model files give numbers in SI (radians for angles) or strings with units
(``"1200 kg*mm^2"``, ``"0.9 deg"``); :func:`to_si` turns either into a float in
SI after checking the physical dimension.  The common unit strings are read by
the small exact parser of :mod:`vproto.unit_parser` (no pint import: a model
file loads in a fraction of a second); anything else, and every error, by pint,
whose registry is created on first use (from pint's cache folder), not on import.
"""

from __future__ import annotations

import math
import re
from functools import cache
from typing import Any
from vproto.errors import UnitError

__all__ = ["DIMENSIONS", "LIMITS", "registry", "to_si", "limit_text", "within_limit", "rpm_to_rad_s", "rad_s_to_rpm",
           "RAD2DEG", "RPM_PER_RAD_S"]

RAD2DEG = 180.0 / math.pi
RPM_PER_RAD_S = 30.0 / math.pi  # rev/min per rad/s

# name -> (pint dimensionality string, SI unit shown in messages)
DIMENSIONS: dict[str, tuple[str, str]] = {
    "inertia": ("[mass] * [length] ** 2", "kg*m^2"),
    "stiffness": ("[mass] * [length] ** 2 / [time] ** 2", "N*m/rad"),
    "damping": ("[mass] * [length] ** 2 / [time]", "N*m*s/rad"),
    "torque": ("[mass] * [length] ** 2 / [time] ** 2", "N*m"),
    "length": ("[length]", "m"),
    "mass": ("[mass]", "kg"),
    "angle": ("", "rad"),
    "ratio": ("", "1"),
    "speed": ("1 / [time]", "rad/s"),
    "pressure": ("[mass] / [length] / [time] ** 2", "Pa"),
    "force": ("[mass] * [length] / [time] ** 2", "N"),
    "linear_stiffness": ("[mass] / [time] ** 2", "N/m"),
    "linear_damping": ("[mass] / [time]", "N*s/m"),
    "time": ("[time]", "s"),
    "frequency": ("1 / [time]", "Hz"),
    "power": ("[mass] * [length] ** 2 / [time] ** 3", "W"),
    "voltage": ("[mass] * [length] ** 2 / [time] ** 3 / [current]", "V"),
    "resistance": ("[mass] * [length] ** 2 / [time] ** 3 / [current] ** 2", "ohm"),
    "inductance": ("[mass] * [length] ** 2 / [time] ** 2 / [current] ** 2", "H"),
    "volume": ("[length] ** 3", "m^3"),
    "temperature": ("[temperature]", "K"),
    "specific_gas_constant": ("[length] ** 2 / [time] ** 2 / [temperature]", "J/(kg*K)"),
    "heat_transfer_coefficient": ("[mass] / [time] ** 3 / [temperature]", "W/(m^2*K)"),
    "quadratic_damping": ("[mass] * [length] ** 2", "N*m*s^2/rad^2"),
    "modulus": ("[mass] / [length] / [time] ** 2", "Pa"),  # elastic moduli (shear modulus G): above any pressure
    "density": ("[mass] / [length] ** 3", "kg/m^3"),
    "velocity": ("[length] / [time]", "m/s"),  # vehicle speed ("100 km/h", "60 mph")
    "area": ("[length] ** 2", "m^2"),
}

# Largest magnitude accepted per kind, SI.  Generous: one to three decades beyond the largest
# machines (a 100 MW marine line has inertias near 1e6 kg m^2, shaft stiffnesses near 1e10 N m/rad,
# torques near 1e7 N m).  A value beyond is a unit mistake or a number a double cannot carry through
# the analysis (squares of frequencies, products of stiffness and angle), so it is refused.
LIMITS: dict[str, float] = {
    "inertia": 1e9, "stiffness": 1e16, "damping": 1e12, "torque": 1e10, "length": 1e3, "mass": 1e7,
    "angle": 1e4, "ratio": 1e6, "speed": 1e6, "pressure": 1e10, "force": 1e12, "linear_stiffness": 1e16,
    "linear_damping": 1e12, "time": 1e7, "frequency": 1e7, "power": 1e10, "voltage": 1e7, "resistance": 1e6,
    "inductance": 1e4, "volume": 1e3, "temperature": 1e5, "specific_gas_constant": 1e6,
    "heat_transfer_coefficient": 1e7, "quadratic_damping": 1e9, "modulus": 1e13, "density": 1e5,
    "velocity": 1e4, "area": 1e4,
}
# Smallest magnitude of a value that is not zero, per kind of the train's geometry and masses, SI.  Derived
# from double precision, not from practice (the plausibility warnings speak of practice): a length of at
# least 1 nm keeps a shaft's D⁴ >= 1e-36 m⁴, so G·Ip/L and ρ·Ip·L are normal doubles far from underflow (a
# diameter of "1e-300 mm" has D⁴ = 0); an inertia of at least 1e-20 kg m² and a mass of at least 1e-15 kg
# keep the largest stiffness over it (LIMITS: 1e16) at most 1e36 rad²/s², so ω², its square and the
# eigen-solver's products stay finite (and the modes' conditioning check, not an overflow, speaks).
SMALLEST: dict[str, float] = {"length": 1e-9, "mass": 1e-15, "inertia": 1e-20, "area": 1e-18, "volume": 1e-27}
_KIND_OF_UNIT = {unit: kind for kind, (_, unit) in DIMENSIONS.items() if kind not in ("ratio", "angle", "modulus")}
_KIND_OF_UNIT.update({"1": "ratio", "rad": "angle"})


def within_limit(value: float, kind_or_unit: str) -> bool:
    """``|value|`` is finite, at most the :data:`LIMITS` of the kind (or of its SI unit string) and, unless
    zero, at least its :data:`SMALLEST`."""
    kind = kind_or_unit if kind_or_unit in LIMITS else _KIND_OF_UNIT.get(kind_or_unit)
    if not math.isfinite(value):
        return False
    if kind is None:
        return True
    return abs(value) <= LIMITS[kind] and (value == 0 or abs(value) >= SMALLEST.get(kind, 0.0))


def limit_text(kind_or_unit: str) -> str:
    """``"at most 1e+09 kg*m^2 in magnitude"``: the bound of :func:`within_limit` for messages."""
    kind = kind_or_unit if kind_or_unit in LIMITS else _KIND_OF_UNIT.get(kind_or_unit)
    if kind is None:
        return "a finite value"
    unit = DIMENSIONS[kind][1]
    unit = "" if unit == "1" else " " + unit
    low = f" and, unless zero, at least {SMALLEST[kind]:g}{unit}" if kind in SMALLEST else ""
    return f"at most {LIMITS[kind]:g}{unit} in magnitude{low}"


@cache
def registry() -> Any:
    """The shared pint ``UnitRegistry`` (created lazily)."""
    import pint

    try:
        ureg = pint.UnitRegistry(cache_folder=":auto:")  # parsed definitions kept in the user's cache
    except Exception:  # noqa: BLE001 - a cache folder that cannot be written: parse the definitions
        ureg = pint.UnitRegistry()
    ureg.define("rev_per_min = revolution / minute = rpm")
    ureg.define("rev = revolution")
    return ureg


def to_si(value: Any, kind: str) -> float:
    """Convert ``value`` (number in SI, or a string with a unit) to a float in SI.

    Raises ``ValueError`` with a short reason (the caller adds file/element
    context) if the string does not parse, or its dimension is not ``kind``.
    """
    dim, si_unit = DIMENSIONS[kind]
    if isinstance(value, bool):
        raise UnitError(f"a number in {si_unit} or a string with a unit of {kind}")
    if isinstance(value, (int, float)):
        try:
            v = float(value)
        except OverflowError:  # an integer beyond any double (TOML integers are unbounded)
            v = math.inf
        return _checked(v, kind)
    if not isinstance(value, str):
        raise UnitError(f"a number in {si_unit} or a string with a unit of {kind}")
    if len(value) > MAX_TEXT or not _bounded_powers(value):  # pint evaluates integer powers exactly
        raise UnitError(f"{_article(kind)} {kind} with a unit, such as '{_example(kind)}' (at most {MAX_TEXT} "
                         "characters, powers with exponents of at most two digits)")
    got = _fast(value, kind)
    if got is None:
        got = _by_pint(value, kind)
    magnitude, angle, cycles = got
    return _checked(_by_meaning(value, kind, magnitude, angle, cycles), kind)


# The radian in each kind's SI unit: its power, and what one of the unit's angles is in radians (the
# hertz is a cycle per second: 2π rad/s).  pint, like SI, takes the radian as dimensionless; vproto
# reads angles by their meaning: "10 Hz" as a speed is 62.8 rad/s, "60 rpm" as a frequency 1 Hz,
# "3 deg" no ratio, "50 %" no angle.
ANGLE_POWER = {"angle": 1, "speed": 1, "frequency": 1, "stiffness": -1, "damping": -1, "quadratic_damping": -2}
_CYCLE_KINDS = ("frequency",)  # kinds whose SI unit counts cycles (Hz), not radians
_ANGLE_WORDS = {"angle": "an angle (deg, rad, rev)", "speed": "an angular speed (rpm, rad/s, rev/s, Hz, deg/s)",
                "frequency": "a frequency (Hz, cycle/min, rpm, rad/s)"}


def _by_meaning(text: str, kind: str, magnitude: float, angle: int, cycles: int) -> float:
    """The value of ``text`` in ``kind``'s SI unit from its magnitude with the radian dimensionless, the power
    of its angle units and of its hertz: converted where the angles agree with the kind's, refused where
    they do not.  A kind per radian (a stiffness) takes a unit without one ("N*m") as per radian; a
    frequency takes 1/s as cycles per second; an angular speed or an angle needs an angle unit."""
    want = ANGLE_POWER.get(kind, 0)
    have = angle + cycles
    if have == want:  # cycles to radians, radians to the kind's angle (one product: "10 Hz" stays 10 Hz)
        turns = cycles - (want if kind in _CYCLE_KINDS else 0)
        return magnitude * (2.0 * math.pi) ** turns if turns else magnitude
    value = magnitude * (2.0 * math.pi) ** cycles if cycles else magnitude
    bare = _BARE_NUMBER.fullmatch(text) is not None
    if have == 0 and (bare or kind in ("stiffness", "damping", "quadratic_damping", "frequency")):
        return value  # a plain number, or no angle unit where the kind's own is implied (rad, cycle)
    si = DIMENSIONS[kind][1]
    if kind in _ANGLE_WORDS:
        expected = f"{_ANGLE_WORDS[kind]} [{si}]"
    else:
        expected = f"{_article(kind)} {kind} [{si}]" + (" (a plain number or %)" if kind == "ratio" else "")
    if have == 0:
        what = "has no angle unit" + (" (write rpm for rev/min)" if kind == "speed" else "")
    else:
        what = f"has angle units{'' if have == 1 else f' to the power {have}'}"
    raise UnitError(f"{expected}, but {text.strip()!r} {what}")


_BARE_NUMBER = re.compile(r"\s*[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?\s*")


def _by_pint(value: str, kind: str) -> tuple[float, int, int]:
    """``(magnitude with the radian dimensionless, angle power, hertz power)`` of ``value`` by pint."""
    dim, si_unit = DIMENSIONS[kind]
    ureg = registry()
    try:
        if kind == "temperature":  # offset units (degC) cannot be multiplied: number and unit apart
            m = re.match(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$", value)
            if m is None:
                raise ValueError(value)
            q = ureg.Quantity(float(m.group(1)), m.group(2) or "K")
        else:
            q = ureg.Quantity(value.strip())
    except Exception:  # pint raises many types (PintError, TokenError, AttributeError, ...)
        raise UnitError(f"{_article(kind)} {kind} with a unit, such as '{_example(kind)}'") from None
    if isinstance(q, (int, float)):
        q = ureg.Quantity(float(q), "")
    want = ureg.Quantity(1.0, si_unit if si_unit != "1" else "").dimensionality
    if q.dimensionality != want:
        raise UnitError(f"{_article(kind)} {kind} [{si_unit}], but {value!r} has dimension "
                         f"{q.dimensionality or 'dimensionless'}")
    try:
        angle = int(dict(q.to_root_units().unit_items()).get("radian", 0))
        cycles = int(sum(e for name, e in q.unit_items() if name.endswith("hertz")))
    except Exception:  # noqa: BLE001 - a unit pint cannot reduce to its roots: no angle units
        angle = cycles = 0
    try:
        if kind == "temperature":
            v = float(q.to("kelvin").magnitude)
        elif kind in ("angle", "ratio", "speed", "frequency", "stiffness", "damping", "quadratic_damping"):
            # the radian dimensionless, as the parser's magnitude: SI base units without it
            v = float(q.to_base_units().magnitude)
        else:
            v = float(q.to(si_unit).magnitude)
    except (OverflowError, ArithmeticError):  # '10**400 mm': an integer magnitude beyond any double
        v = math.inf
    return v, angle, cycles


def _fast(text: str, kind: str) -> tuple[float, int, int] | None:
    """``(magnitude, angle power, hertz power)`` of ``text`` by :mod:`vproto.unit_parser` when it reads it
    and the dimension is ``kind``'s, else None (pint then reads it, and words any error)."""
    from vproto import unit_parser

    if kind == "temperature" and not re.fullmatch(r"\s*\S+\s*K\s*", text):  # offset units (degC): pint
        return None
    got = unit_parser.parse(text)
    if got is None or got[1] != _kind_dims(kind):
        return None
    return got[0], got[2], got[3]


@cache
def _kind_dims(kind: str) -> tuple:
    from vproto import unit_parser

    unit = DIMENSIONS[kind][1]
    return (0,) * len(unit_parser.DIMS) if unit == "1" else unit_parser.parse("1 " + unit)[1]


MAX_TEXT = 200  # characters of a value with a unit
_POWER = re.compile(r"\*\*|\^")
_EXPONENT = re.compile(r"\s*(\(\s*)?[-+]?\d{1,2}(?:\.\d*)?(?(1)\s*\))")


def _bounded_powers(text: str) -> bool:
    """Every power in ``text`` has a literal exponent of at most two digits and is not raised again:
    pint evaluates powers of integers exactly, so ``'9**9**9 mm'`` would run for hours."""
    for m in _POWER.finditer(text):
        e = _EXPONENT.match(text, m.end())
        if e is None or _POWER.match(text[e.end():].lstrip()):
            return False
    return True


def _checked(v: float, kind: str) -> float:
    if not math.isfinite(v):
        raise UnitError(f"a finite {kind} [{DIMENSIONS[kind][1]}]")
    if not within_limit(v, kind):
        small = v != 0 and abs(v) < SMALLEST.get(kind, 0.0)
        raise UnitError(f"{_article(kind)} {kind} {limit_text(kind)} (a {'smaller' if small else 'larger'} value is "
                        f"beyond any machine and what double precision carries through the analysis: check the unit)")
    return v


def _article(word: str) -> str:
    return "an" if word[0] in "aeiou" else "a"


def _example(kind: str) -> str:
    return {
        "inertia": "1200 kg*mm^2",
        "stiffness": "322300 N*m/rad",
        "damping": "1.5 N*m*s/rad",
        "torque": "100 N*m",
        "length": "80 mm",
        "mass": "0.4 kg",
        "angle": "540 deg",
        "ratio": "2.5",
        "speed": "3000 rpm",
        "pressure": "50 bar",
        "force": "10 kN",
        "linear_stiffness": "5e8 N/m",
        "linear_damping": "5000 N*s/m",
        "time": "0.1 s",
        "frequency": "2 Hz",
        "power": "2.4 MW",
        "voltage": "6 kV",
        "resistance": "0.1 ohm",
        "inductance": "2.8 mH",
        "volume": "12 cm^3",
        "temperature": "293.15 K",
        "specific_gas_constant": "287 J/(kg*K)",
        "heat_transfer_coefficient": "30 W/(m^2*K)",
        "quadratic_damping": "1e-4 N*m*s^2",
        "modulus": "79.3 GPa",
        "density": "7850 kg/m^3",
    }[kind]


def rpm_to_rad_s(rpm: float) -> float:
    """Revolutions per minute to rad/s."""
    return rpm * 2.0 * math.pi / 60.0


def rad_s_to_rpm(w: float) -> float:
    """rad/s to revolutions per minute."""
    return w * 60.0 / (2.0 * math.pi)
