"""Units read by their meaning (issue 23, item 1): angles, angular speeds, frequencies and plain numbers
are distinct kinds.  pint takes the radian as dimensionless, so "10 Hz" would be 10 rad/s and "3 deg"
a ratio of 0.052; vproto converts rev, cycle, rpm, Hz and rad/s by what they mean (2π where it belongs)
and refuses an angle where a plain number is meant.

Every field of every kind of every model file is read with each wrong-but-convertible unit of its kind
and checked against the value by hand or the refusal (one line naming the field and the text given)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from numpy.testing import assert_allclose

from vproto.errors import ModelError, UnitError
from vproto.model import fields, files
from vproto.model.cvt_runs import ThrottlePoint
from vproto.model.driveline import EngagementPoint, EngineHarmonic, EngineMapRow, RatioPoint
from vproto.model.shaft_geometry import ShaftSection
from vproto.units import DIMENSIONS, to_si

ROOT = Path(__file__).resolve().parents[1]
TAU = 2.0 * math.pi
REFUSED = None
# a few ulps: the parser rounds the exact rational part once and multiplies by π (and 2π) in doubles
ULPS = 8e-16

# kind -> [(text, value in the kind's SI unit, or REFUSED)]: each unit a user may write for the kind, by its
# meaning, and the units of a neighbouring kind that pint alone would take (the radian dimensionless)
PROBES: dict[str, list[tuple[str, float | None]]] = {
    "speed": [("10 Hz", 10 * TAU), ("60 rpm", TAU), ("1 rev/s", TAU), ("1 revolution/s", TAU),
              ("360 deg/s", TAU), ("1 cycle/s", TAU), ("1 turn/min", TAU / 60), ("3 rad/s", 3.0),
              ("0.5 kHz", 500 * TAU),
              ("3", REFUSED), ("100 1/s", REFUSED), ("100 1/min", REFUSED), ("3 rad", REFUSED), ("3 rad^2/s", REFUSED),
              ("3 m/s", REFUSED)],
    "frequency": [("60 rpm", 1.0), ("60 cycle/min", 1.0), ("1 rev/s", 1.0), ("360 deg/s", 1.0),
                  ("10 Hz", 10.0), ("2 kHz", 2000.0), ("10 1/s", 10.0), ("600 1/min", 10.0),
                  (f"{TAU!r} rad/s", 1.0),
                  ("7", REFUSED), ("1 rev", REFUSED), ("1 Hz*rad", REFUSED), ("1 rad/s^2", REFUSED)],
    "angle": [("180 deg", math.pi), ("0.5 rev", math.pi), ("1 cycle", TAU), ("1 turn", TAU), ("2 rad", 2.0),
              ("3", 3.0), ("0.25 revolution", math.pi / 2),
              ("50 %", REFUSED), ("50 percent", REFUSED), ("3 rad^2", REFUSED), ("1 rad/s", REFUSED),
              ("1 Hz", REFUSED)],
    "ratio": [("50 %", 0.5), ("2.5", 2.5), ("250 percent", 2.5),
              ("3 deg", REFUSED), ("1 rad", REFUSED), ("1 rev", REFUSED), ("1 cycle", REFUSED),
              ("1 Hz", REFUSED), ("1 rpm", REFUSED)],
    "stiffness": [("1 N*m/rad", 1.0), ("1 N*m/deg", 180 / math.pi), ("1 N*m/rev", 1 / TAU),
                  ("1 kN*m/rad", 1e3), ("1 N*m", 1.0), ("1 J", 1.0),
                  ("1 N*m/rad^2", REFUSED), ("1 N*m*rad", REFUSED), ("1 N*m/Hz", REFUSED), ("1 N", REFUSED)],
    "damping": [("1 N*m*s/rad", 1.0), ("1 N*m*s/deg", 180 / math.pi), ("1 N*m/rpm", 60 / TAU),
                ("1 N*m/Hz", 1 / TAU), ("1 N*m/(rev/s)", 1 / TAU), ("1 N*m*s", 1.0),
                ("1 N*m*s/rad^2", REFUSED), ("1 N*m*s*rad", REFUSED), ("1 N*m", REFUSED)],
    "quadratic_damping": [("1 N*m*s^2/rad^2", 1.0), ("1 N*m/rpm^2", (60 / TAU) ** 2), ("1 N*m/Hz^2", TAU ** -2),
                          ("1 N*m*s^2", 1.0),
                          ("1 N*m*s^2/rad", REFUSED), ("1 N*m/rpm", REFUSED)],
    "torque": [("1 N*m", 1.0), ("1 kN*m", 1e3), ("1 J", 1.0),
               ("1 N*m/rad", REFUSED), ("1 N*m/deg", REFUSED), ("1 N*m*rad", REFUSED)],
    "time": [("1 ms", 1e-3), ("1 min", 60.0), ("1 s/rev", REFUSED), ("1 s*rad", REFUSED), ("1 1/Hz", REFUSED)],
    "inertia": [("1 kg*m^2", 1.0), ("1 kg*m^2*rad", REFUSED), ("1 kg*m^2/rad^2", REFUSED)],
    "length": [("1 mm", 1e-3), ("1 m*rad", REFUSED), ("1 m/rev", REFUSED)],
    "power": [("1 kW", 1e3), ("1 N*m/s", 1.0), ("1 N*m*Hz", REFUSED)],
    "linear_stiffness": [("1 N/mm", 1e3), ("1 N/mm/deg", REFUSED)],
    "velocity": [("36 km/h", 10.0), ("1 m*rad/s", REFUSED), ("1 m*Hz", REFUSED)],
    "mass": [("1 g", 1e-3), ("1 kg*rad", REFUSED)],
}
#: a kind without its own probes: its SI unit and that unit with an angle (refused)
for _kind, (_dim, _si) in DIMENSIONS.items():
    if _kind not in PROBES and _kind != "temperature":
        PROBES[_kind] = [(f"1.5 {_si}", 1.5), (f"1.5 {_si}*deg", REFUSED), (f"1.5 {_si}/rev", REFUSED)]
PROBES["temperature"] = [("300 K", 300.0), ("26.85 degC", 300.0), ("300 K*rad", REFUSED)]


def _all_fields() -> list[tuple[str, str, fields.Spec]]:
    """(table, field, spec) of every field of every model-file table (crank trains, compressors, drivelines,
    the air engine's kinds and runs) and of every record inside one."""
    tables = {f"[{k}]": fields.keys(*v) for k, v in files.TABLES.items()}
    for record in (ShaftSection, ThrottlePoint, EngagementPoint, EngineHarmonic, EngineMapRow, RatioPoint):
        tables[record.__name__] = fields.keys(record)
    return [(t, name, s) for t, d in tables.items() for name, s in d.items()]


FIELDS = [(t, n, s) for t, n, s in _all_fields() if s.kind in DIMENSIONS or s.of in DIMENSIONS]


def test_every_unit_field_is_probed():
    assert len(FIELDS) > 200  # the tables above are all there
    assert {s.kind if s.kind in DIMENSIONS else s.of for _, _, s in FIELDS} <= set(PROBES)


@pytest.mark.parametrize("kind", sorted(PROBES))
def test_to_si_by_meaning(kind):
    for text, want in PROBES[kind]:
        if want is REFUSED:
            with pytest.raises(UnitError) as err:
                to_si(text, kind)
            assert repr(text.strip()) in str(err.value) or "dimension" in str(err.value), (text, str(err.value))
        else:
            assert_allclose(to_si(text, kind), want, rtol=ULPS, atol=0, err_msg=text)


@pytest.mark.parametrize("kind", ["speed", "frequency", "angle", "ratio", "stiffness", "damping"])
def test_pint_and_the_parser_agree_by_meaning(kind, monkeypatch):
    """The same answers when pint reads every text (the parser refusing all): one meaning, two readers."""
    from vproto import unit_parser

    monkeypatch.setattr(unit_parser, "parse", lambda text: None)
    test_to_si_by_meaning(kind)


@pytest.mark.parametrize("table,name,spec", FIELDS, ids=[f"{t}.{n}" for t, n, _ in FIELDS])
def test_every_field_reads_units_by_meaning(table, name, spec):
    """Each field through the loader's own conversion: the value of each probe of its kind, or one
    ModelError naming the file, the element, the field and the text given."""
    kind = spec.kind if spec.kind in DIMENSIONS else spec.of
    for text, want in PROBES[kind]:
        raw = [text] if spec.kind == "list" else text
        if want is REFUSED:
            with pytest.raises(ModelError) as err:
                fields._convert(spec, raw, table, name, "m.toml")
            msg = str(err.value)
            assert msg.startswith("m.toml: ") and f"'{name}'" in msg and text in msg, msg
            assert "\n" not in msg
        else:
            got = fields._convert(spec, raw, table, name, "m.toml")
            assert_allclose(got[0] if spec.kind == "list" else got, want, rtol=ULPS, atol=0, err_msg=text)


def _load(text: str):
    return files.loads_machine(text, base_dir=ROOT / "examples", file="m.toml")


def test_geared_set_speed_in_hz_is_the_motor_speed():
    """The issue's case: [gear_set] speed = "29.6667 Hz" is 1780 rev/min, not 283."""
    base = (ROOT / "examples/geared_compressor.toml").read_text()
    head = "\n[gear_set]"
    assert base.count(head) == 1
    hz = _load(base.replace(head, head + '\nspeed = "29.6667 Hz"  #', 1))
    rpm = _load(base.replace(head, head + '\nspeed = "1780.002 rpm"  #', 1))
    assert_allclose(hz.gear_set.speed, 29.6667 * TAU, rtol=ULPS)
    assert_allclose(hz.gear_set.speed, rpm.gear_set.speed, rtol=ULPS)


def test_governor_and_coupling_frequencies_in_rpm():
    """[governor] frequency = "60 rpm" is the spring of "1 Hz"; a coupling's reference_frequency "600 rpm"
    the damping of "10 Hz" (each was 2π off)."""
    base = (ROOT / "examples/i4_crank.toml").read_text()
    assert 'frequency = "1 Hz"' in base
    a, b = _load(base.replace('frequency = "1 Hz"', 'frequency = "60 rpm"', 1)), _load(base)
    assert a.governor == b.governor
    coupling = ('\n[[coupling]]\nname = "c"\nbetween = ["flywheel", "load_hub"]\nstiffness = "2e4 N*m/rad"\n'
                'relative_damping = 1.0\nallowable_torque = "1 kN*m"\nreference_frequency = "{}"\n')
    pulley = '\n[[inertia]]\nname = "load_hub"\ninertia = "0.5 kg*m^2"\n'
    c10 = _load(base + pulley + coupling.format("10 Hz")).couplings[0]
    c600 = _load(base + pulley + coupling.format("600 rpm")).couplings[0]
    assert c10 == c600
    assert_allclose(c10.reference_frequency, 10.0, rtol=ULPS)
