"""A small exact parser for the common unit strings of model files, so that loading one needs no pint.

``parse("1200 kg*mm^2")`` → ``(magnitude in SI, dimension vector, angle, cycles)`` or ``None`` when the text uses a
unit, a syntax or a number form outside this small grammar (the caller then asks pint, which stays
the reference: :func:`vproto.units.to_si`).  The grammar: a decimal number, then units and numbers
joined by ``*``, ``/``, spaces and parentheses, each with an optional integer power (``^2``,
``**-1``), left to right as in Python (``"2000 kg * (0.37 m)^2"``, ``"25.5e6 N*m/rad / 32.174"``).  The units are the SI ones with their prefixes and a few others of drive trains
(``deg``, ``revolution``, ``rev``, ``cycle``, ``rpm``, ``min``, ``h``, ``bar``, ``%``, ``L``, ``ft``, ``inch``,
``lb``, ``lbf``, ``mph``, ``slug``), each defined as pint defines it; the magnitude and the dimension
vector take the radian as dimensionless, as pint does.  Beside them the parser counts what pint
forgets: ``angle``, the power of the angle units (rad, deg, rev, cycle, rpm: 1), and ``cycles``, the
power of the hertz, a cycle per second that pint takes as 1/s.  :func:`vproto.units.to_si` reads a
value by its meaning from them (``"10 Hz"`` as a speed is 62.8 rad/s; ``"3 deg"`` is no ratio).

The rational part of a conversion is exact (``fractions.Fraction``) and rounded once, so
``"1200 kg*mm^2"`` is the double nearest to 0.0012; units with π (the degree, the revolution) add
one rounding of ``math.pi`` powers.  Tests compare every unit and random products with pint.
"""

from __future__ import annotations

import math
import re
from fractions import Fraction

__all__ = ["parse", "DIMS"]

DIMS = ("mass", "length", "time", "current", "temperature")
_F = Fraction


def _u(factor, mass=0, length=0, time=0, current=0, temperature=0, pi=0, angle=0, cycles=0):
    return (_F(factor), (mass, length, time, current, temperature, angle, cycles), pi)


_LB = _F("0.45359237")  # kg, exact by definition
_FT = _F("0.3048")  # m
_G0 = _F("9.80665")  # m/s^2
BASE_UNITS = {  # name -> (factor to SI, dimension exponents, power of pi); pint's definitions
    "g": _u(_F(1, 1000), mass=1), "gram": _u(_F(1, 1000), mass=1),
    "m": _u(1, length=1), "meter": _u(1, length=1), "metre": _u(1, length=1),
    "s": _u(1, time=1), "second": _u(1, time=1), "sec": _u(1, time=1),
    "A": _u(1, current=1), "ampere": _u(1, current=1),
    "K": _u(1, temperature=1), "kelvin": _u(1, temperature=1),
    "N": _u(1, mass=1, length=1, time=-2), "newton": _u(1, mass=1, length=1, time=-2),
    "Pa": _u(1, mass=1, length=-1, time=-2), "pascal": _u(1, mass=1, length=-1, time=-2),
    "J": _u(1, mass=1, length=2, time=-2), "joule": _u(1, mass=1, length=2, time=-2),
    "W": _u(1, mass=1, length=2, time=-3), "watt": _u(1, mass=1, length=2, time=-3),
    "V": _u(1, mass=1, length=2, time=-3, current=-1), "volt": _u(1, mass=1, length=2, time=-3, current=-1),
    "ohm": _u(1, mass=1, length=2, time=-3, current=-2), "Ω": _u(1, mass=1, length=2, time=-3, current=-2),
    "H": _u(1, mass=1, length=2, time=-2, current=-2), "henry": _u(1, mass=1, length=2, time=-2, current=-2),
    "Hz": _u(1, time=-1, cycles=1), "hertz": _u(1, time=-1, cycles=1),
    "bar": _u(100000, mass=1, length=-1, time=-2),
    "L": _u(_F(1, 1000), length=3), "l": _u(_F(1, 1000), length=3), "liter": _u(_F(1, 1000), length=3),
    "litre": _u(_F(1, 1000), length=3),
}
PREFIXES = {"Y": _F(10) ** 24, "Z": _F(10) ** 21, "E": _F(10) ** 18, "P": _F(10) ** 15, "T": _F(10) ** 12,
             "G": _F(10) ** 9, "M": _F(10) ** 6, "k": _F(10) ** 3, "h": _F(100), "da": _F(10), "d": _F(1, 10),
             "c": _F(1, 100), "m": _F(1, 1000), "u": _F(1, 10**6), "µ": _F(1, 10**6), "μ": _F(1, 10**6),
             "n": _F(1, 10**9), "p": _F(1, 10**12), "f": _F(1, 10**15)}
PREFIXABLE = ("g", "m", "s", "A", "K", "N", "Pa", "J", "W", "V", "ohm", "Ω", "H", "Hz", "bar", "L")
OTHER_UNITS = {  # no prefixes
    "rad": _u(1, angle=1), "radian": _u(1, angle=1),
    "deg": _u(_F(1, 180), pi=1, angle=1), "degree": _u(_F(1, 180), pi=1, angle=1),
    "revolution": _u(2, pi=1, angle=1), "turn": _u(2, pi=1, angle=1), "rev": _u(2, pi=1, angle=1),
    "cycle": _u(2, pi=1, angle=1),
    "rpm": _u(_F(2, 60), time=-1, pi=1, angle=1),
    "min": _u(60, time=1), "minute": _u(60, time=1),
    "h": _u(3600, time=1), "hr": _u(3600, time=1), "hour": _u(3600, time=1),
    "percent": _u(_F(1, 100)), "%": _u(_F(1, 100)),
    "ft": _u(_FT, length=1), "foot": _u(_FT, length=1), "feet": _u(_FT, length=1),
    "inch": _u(_FT / 12, length=1),
    "lb": _u(_LB, mass=1), "pound": _u(_LB, mass=1),
    "lbf": _u(_LB * _G0, mass=1, length=1, time=-2),
    "mph": _u(_F(1609344, 1000) / 3600, length=1, time=-1),
    "slug": _u(_LB * _G0 / _FT, mass=1),
}

_NUMBER = re.compile(r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)")
_TOKEN = re.compile(r"\s*(\*\*|\^|\*|/|\(|\)|[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[A-Za-zµμΩ%_]+)")
_LITERAL = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


PINT_NAMES = {"hbar"}  # prefix + symbol that pint reads as another unit (the reduced Planck constant)


def _unit(name: str):
    if name in PINT_NAMES:
        return None
    if name in OTHER_UNITS:
        return OTHER_UNITS[name]
    if name in BASE_UNITS:
        return BASE_UNITS[name]
    for p, f in PREFIXES.items():  # a prefix and an SI symbol ("mm", "kN", "MPa", "mH", "kHz")
        if name.startswith(p) and name[len(p):] in PREFIXABLE:
            base = BASE_UNITS[name[len(p):]]
            return (base[0] * f, base[1], base[2])
    return None


def _mul(a, b, sign=1):
    return (a[0] * b[0] ** sign, tuple(x + sign * y for x, y in zip(a[1], b[1])), a[2] + sign * b[2])


def _pow(a, n: int):
    return (a[0] ** n, tuple(x * n for x in a[1]), a[2] * n)


def _parse_units(tokens: list[str]):
    pos = 0

    def factor():
        nonlocal pos
        if pos >= len(tokens):
            raise ValueError
        tok = tokens[pos]
        pos += 1
        if tok == "(":
            val = expr()
            if pos >= len(tokens) or tokens[pos] != ")":
                raise ValueError
            pos += 1
        elif _LITERAL.fullmatch(tok):  # a number in the expression: "(0.37 m)^2", "N*m/rad / 32.174"
            val = (_F(tok), (0,) * (len(DIMS) + 2), 0)
        else:
            val = _unit(tok)
            if val is None:
                raise ValueError
        if pos < len(tokens) and tokens[pos] in ("^", "**"):
            if pos + 1 >= len(tokens) or not re.fullmatch(r"[-+]?\d{1,2}", tokens[pos + 1]):
                raise ValueError
            val = _pow(val, int(tokens[pos + 1]))
            pos += 2
        return val

    def expr():
        nonlocal pos
        val = factor()
        while pos < len(tokens) and tokens[pos] != ")":
            op = tokens[pos]
            if op in ("*", "/"):
                pos += 1
                val = _mul(val, factor(), -1 if op == "/" else 1)
            else:  # juxtaposition multiplies ("N m")
                val = _mul(val, factor())
        return val

    val = expr()
    if pos != len(tokens):
        raise ValueError
    return val


def _float(x: Fraction) -> float:
    """``x`` as the nearest double, ±inf beyond the largest (the caller's range check then refuses it)."""
    try:
        return float(x)
    except OverflowError:  # '1e400 kg': float(Fraction) and copysign(inf, Fraction) both overflow
        return math.inf if x > 0 else -math.inf


def parse(text: str):
    """``(SI magnitude, dimension exponents over DIMS, angle, cycles)`` of a number with units, or None
    (the radian dimensionless in the first two, as in pint; ``angle`` and ``cycles`` the powers of the
    angle units and of the hertz)."""
    m = _NUMBER.match(text)
    if m is None:
        return None
    rest = text[m.end():]
    tokens, pos = [], 0
    while pos < len(rest):
        if rest[pos:].isspace():
            break
        t = _TOKEN.match(rest, pos)
        if t is None:
            return None
        tokens.append(t.group(1))
        pos = t.end()
    try:
        magnitude = _F(m.group(1))
    except (ValueError, ZeroDivisionError):
        return None
    if not tokens:
        return _float(magnitude), (0,) * len(DIMS), 0, 0
    try:
        factor, dims, pi = _parse_units(tokens)
    except (ValueError, ZeroDivisionError, OverflowError):  # outside the grammar
        return None
    value = _float(magnitude * factor)
    if pi:
        value *= math.pi ** pi
    return value, dims[:len(DIMS)], dims[len(DIMS)], dims[len(DIMS) + 1]
