"""The small unit parser (vproto.unit_parser) against pint, the reference it stands in for.

Every unit and prefix it knows, and random products and quotients of them with integer powers, must
give pint's dimension and pint's value to within rounding: the parser rounds the rational part of
a conversion once (half an ulp), pint's chain of float products a few times, so rtol = 8 ulp
(1.8e-15).  Text outside the parser's grammar returns None (pint reads it).
"""

from __future__ import annotations

import random

import pytest
from numpy.testing import assert_allclose

from vproto import unit_parser
from vproto.units import DIMENSIONS, registry, to_si

ULPS = 8 * 2.0**-52
PINT_DIMS = tuple(f"[{d}]" for d in unit_parser.DIMS)


def _pint(text: str):
    q = registry().Quantity(text)
    if isinstance(q, (int, float)):
        return float(q), (0,) * len(PINT_DIMS)
    base = q.to_base_units()
    dims = q.dimensionality
    assert set(dims) <= set(PINT_DIMS), dims
    return float(base.magnitude), tuple(int(dims.get(d, 0)) for d in PINT_DIMS)


def _units() -> list[str]:
    names = list(unit_parser.BASE_UNITS) + list(unit_parser.OTHER_UNITS)
    names += [p + s for p in unit_parser.PREFIXES for s in unit_parser.PREFIXABLE]
    return [n for n in names if n not in unit_parser.PINT_NAMES]


def test_a_prefixed_name_pint_reads_otherwise_is_left_to_pint():
    assert unit_parser.parse("1 hbar") is None


@pytest.mark.parametrize("unit", _units())
def test_every_unit_and_prefix_as_pint(unit):
    got = unit_parser.parse(f"1.37 {unit}")
    assert got is not None, unit
    value, dims = _pint(f"1.37 {unit}")
    assert got[1] == dims
    assert_allclose(got[0], value, rtol=ULPS, atol=0)


def test_random_products_quotients_and_powers_as_pint():
    rng = random.Random(20261224)
    units = [u for u in _units() if u not in ("%", "percent")]
    for _ in range(400):
        parts = []
        for k in range(rng.randint(1, 4)):
            u = rng.choice(units)
            if rng.random() < 0.4:
                u += rng.choice(["^", "**"]) + str(rng.choice([-3, -2, -1, 2, 3]))
            if rng.random() < 0.15:
                u = f"({u} * {rng.choice(units)})"
            parts.append(u)
        text = f"{rng.uniform(-1e4, 1e4):.6g} " + parts[0]
        for u in parts[1:]:
            text += rng.choice([" * ", "/", "*", " "]) + u
        got = unit_parser.parse(text)
        assert got is not None, text
        value, dims = _pint(text)
        assert got[1] == dims, text
        assert_allclose(got[0], value, rtol=ULPS, atol=0, err_msg=text)


@pytest.mark.parametrize("text", ["2000 kg * (0.37 m)^2", "25.5e6 N*m/rad / 32.174", "1e-4 N*m*s^2", "60 mph",
                                  "100 km/h", "50 %", "287 J/(kg*K)", "30 W/(m^2*K)", "0.9 deg", "3000 rpm",
                                  ".5 bar", "-3 N*m", "+7e2 mm"])
def test_the_forms_the_shipped_models_write(text):
    got = unit_parser.parse(text)
    value, dims = _pint(text)
    assert got[1] == dims
    assert_allclose(got[0], value, rtol=ULPS, atol=0)


@pytest.mark.parametrize("text", ["20 degC", "3 furlong", "1 kg**m", "2 m^", "5 (m", "5 m)", "1 m^2.5", "x m", "",
                                  "1 m^123", "5 mm!"])
def test_text_outside_the_grammar_is_left_to_pint(text):
    assert unit_parser.parse(text) is None


@pytest.mark.parametrize("kind", sorted(DIMENSIONS))
def test_to_si_of_every_kind_as_pint(kind):
    """to_si of a value in each kind's SI unit and in a prefixed or other unit of it: pint's value."""
    si = DIMENSIONS[kind][1]
    other = {"inertia": "kg*mm^2", "stiffness": "kN*m/rad", "damping": "N*m*s/deg", "torque": "lbf*ft",
             "length": "inch", "mass": "lb", "angle": "deg", "ratio": "percent", "speed": "rpm", "pressure": "bar",
             "force": "kN", "linear_stiffness": "N/mm", "linear_damping": "lbf*s/ft", "time": "ms", "frequency": "kHz",
             "power": "MW", "voltage": "kV", "resistance": "mohm", "inductance": "mH", "volume": "L",
             "temperature": "K", "specific_gas_constant": "kJ/(kg*K)", "heat_transfer_coefficient": "W/(cm^2*K)",
             "quadratic_damping": "N*m*s^2/rad^2", "modulus": "GPa", "density": "g/cm^3", "velocity": "km/h",
             "area": "cm^2"}[kind]
    for unit in (si, other):
        text = f"1.7 {unit}" if unit != "1" else "1.7"
        want = registry().Quantity(text)
        want = float(want) if isinstance(want, (int, float)) else float(want.to(si if si != "1" else "").magnitude)
        assert_allclose(to_si(text, kind), want, rtol=ULPS, atol=0, err_msg=text)


def test_loading_the_i4_imports_no_pint():
    import subprocess
    import sys

    code = "import sys, vproto; vproto.load('i4_crank'); print('pint' in sys.modules)"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "False"
