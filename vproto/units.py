"""Units at the edges: SI and radians inside.

Model files give numbers in SI (radians for angles) or strings with units
(``"1200 kg*mm^2"``, ``"0.9 deg"``); :func:`to_si` turns either into a float in
SI after checking the physical dimension.  The pint registry is created on
first use, not on import.
"""

from __future__ import annotations

import math
import re
from functools import cache
from typing import Any

__all__ = ["DIMENSIONS", "registry", "to_si", "rpm_to_rad_s", "rad_s_to_rpm", "RAD2DEG"]

RAD2DEG = 180.0 / math.pi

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
}


@cache
def registry() -> Any:
    """The shared pint ``UnitRegistry`` (created lazily)."""
    import pint

    ureg = pint.UnitRegistry()
    ureg.define("rev_per_min = revolution / minute = rpm")
    return ureg


def to_si(value: Any, kind: str) -> float:
    """Convert ``value`` (number in SI, or a string with a unit) to a float in SI.

    Raises ``ValueError`` with a short reason (the caller adds file/element
    context) if the string does not parse, or its dimension is not ``kind``.
    """
    dim, si_unit = DIMENSIONS[kind]
    if isinstance(value, bool):
        raise ValueError(f"a number in {si_unit} or a string with a unit of {kind}")
    if isinstance(value, (int, float)):
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"a finite {kind} [{si_unit}]")
        return v
    if not isinstance(value, str):
        raise ValueError(f"a number in {si_unit} or a string with a unit of {kind}")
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
        raise ValueError(f"{_article(kind)} {kind} with a unit, such as '{_example(kind)}'") from None
    if isinstance(q, (int, float)):
        q = ureg.Quantity(float(q), "")
    want = ureg.Quantity(1.0, si_unit if si_unit != "1" else "").dimensionality
    if q.dimensionality != want:
        raise ValueError(f"{_article(kind)} {kind} [{si_unit}], but '{value}' has dimension "
                         f"{q.dimensionality or 'dimensionless'}")
    if kind == "temperature":
        v = float(q.to("kelvin").magnitude)
    elif kind == "angle" or kind == "ratio":
        v = float(q.to("radian").magnitude) if kind == "angle" else float(q.to("").magnitude)
    else:
        v = float(q.to(si_unit).magnitude)
    if not math.isfinite(v):
        raise ValueError(f"a finite {kind} [{si_unit}]")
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
    }[kind]


def rpm_to_rad_s(rpm: float) -> float:
    """Revolutions per minute to rad/s."""
    return rpm * 2.0 * math.pi / 60.0


def rad_s_to_rpm(w: float) -> float:
    """rad/s to revolutions per minute."""
    return w * 60.0 / (2.0 * math.pi)
