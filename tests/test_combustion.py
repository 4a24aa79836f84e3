"""Single-zone cylinder-pressure model (vproto.model.combustion) and the shipped tables.

Tolerances:

* Closed-cycle invariants, 1e-7 relative. DOP853 runs at rtol 1e-10 per step.
  Over the 50-60 steps from IVC to EVO the global error stays near 1e-8
  (2e-9 measured), and the 7th-order dense output adds less. That leaves a
  margin of 50 and is still 5 decades below the signal of a wrong equation:
  an exponent off by 0.01 moves p V^k by 2 % over the stroke.
* Energy balance, 1e-7 of Qtot. The integrator contributes ~1e-8 relative.
  Simpson's rule on 20001 points (0.013 deg) adds ~1e-11, and 3e-11 of Qtot
  is measured.
* Shipped tables, to the printed resolution (one unit in the last digit,
  1e-5 bar). The files round to that resolution, so a last-ulp difference
  between platforms may flip one digit. Anything larger is a changed
  generator.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import simpson

from vproto.model.combustion import (REGENERATE, EngineCombustion, main, pressure_trace,
                               simulate_cycle, summary_table, write_tables)
from vproto.model.pressure import BAR, load_pressure_tables

ROOT = Path(__file__).resolve().parents[1]
TABLES = ROOT / "examples" / "pressure"
RPMS = [750 + 250 * i for i in range(24)]
BASE = EngineCombustion()

INVARIANT_RTOL = 1e-7
ENERGY_RTOL = 1e-7


def _closed_samples(res, n: int = 20001) -> dict[str, np.ndarray]:
    return res.closed_state(np.linspace(res.ivc, res.evo, n))


@pytest.mark.analytic
def test_volume_is_the_exact_slider_crank():
    from vproto.model.slider_crank import dx_dtheta, piston_position

    th = np.linspace(0.0, 4.0 * np.pi, 2001)
    r, l, A = BASE.crank_radius, BASE.rod_length, BASE.piston_area
    V, dV = BASE.volume(th)
    assert np.allclose(V, BASE.clearance_volume + A * (r + l - piston_position(th, r, l)), rtol=1e-13)
    assert np.allclose(dV, -A * dx_dtheta(th, r, l), rtol=0.0, atol=1e-15)
    assert V.max() / V.min() == pytest.approx(BASE.compression_ratio, rel=1e-12)
    scalar = np.array([BASE._volume1(t) for t in th[::97]])  # the ODEs' fast scalar path
    assert np.allclose(scalar, np.column_stack([V[::97], dV[::97]]), rtol=1e-13, atol=1e-18)


# -- (a) adiabatic closed cycle without heat release follows the isentrope ------------------
@pytest.mark.analytic
@pytest.mark.parametrize("rpm", [750, 6500])
def test_motored_closed_cycle_constant_k_follows_pV_k(rpm):
    k = 1.35
    pe = dataclasses.replace(BASE, combustion_efficiency=0.0, woschni_scale=0.0,
                             gamma_0=k, gamma_1=0.0)
    s = _closed_samples(simulate_cycle(pe, rpm))
    assert s["V"].max() / s["V"].min() > 8.0  # the samples span the compression and expansion
    inv = s["p"] * s["V"] ** k
    assert np.ptp(inv) / inv[0] < INVARIANT_RTOL
    wrong = s["p"] * s["V"] ** (k + 0.01)  # the check can see a 0.01 error in the exponent
    assert np.ptp(wrong) / wrong[0] > 1e-2


@pytest.mark.analytic
@pytest.mark.parametrize("rpm", [750, 6500])
def test_motored_closed_cycle_variable_k_follows_isentrope(rpm):
    # ds = cv(T) dT/T + R dV/V = 0 with cv = R/(a − bT) integrates to T/(a − bT) V^a = const
    pe = dataclasses.replace(BASE, combustion_efficiency=0.0, woschni_scale=0.0)
    s = _closed_samples(simulate_cycle(pe, rpm))
    a, b = pe.gamma_0 - 1.0, pe.gamma_1
    inv = s["T"] / (a - b * s["T"]) * s["V"] ** a
    assert np.ptp(inv) / inv[0] < INVARIANT_RTOL


# -- (b) first law over the closed part --------------------------------------------------------
@pytest.mark.analytic
@pytest.mark.parametrize("woschni", [0.0, 1.0], ids=["adiabatic", "woschni"])
@pytest.mark.parametrize("rpm", [750, 6500])
def test_closed_cycle_energy_balance(rpm, woschni):
    pe = dataclasses.replace(BASE, woschni_scale=woschni)
    res = simulate_cycle(pe, rpm)
    s = _closed_samples(res)
    work = simpson(s["p"], x=s["V"])                                  # ∫p dV, IVC → EVO [J]
    du = res.mass * (pe.internal_energy(s["T"][-1]) - pe.internal_energy(s["T"][0]))
    released, lost = s["Qc"][-1], s["Qw"][-1]
    assert released > 0.99 * res.q_total                              # burn complete by EVO
    assert (lost > 0.05 * released) == bool(woschni)
    assert abs(work - (released - lost - du)) < ENERGY_RTOL * res.q_total, (
        f"W = {work:.6f} J, Qc - Qw - dU = {released - lost - du:.6f} J")


# -- (c) the shipped tables are what the generator writes now -------------------------------
_NUM = re.compile(r"[-+]?\d+(?:\.(\d+))?(?:[eE][-+]?\d+)?")


def _same_to_print_resolution(a: str, b: str) -> bool:
    if a == b:
        return True
    if _NUM.sub("#", a) != _NUM.sub("#", b):
        return False
    for x, y in zip(_NUM.finditer(a), _NUM.finditer(b)):
        if "e" in x.group(0).lower():
            return False  # parameters in e-notation are written from the same floats
        unit = 10.0 ** -len(x.group(1) or "")
        if abs(float(x.group(0)) - float(y.group(0))) > 1.01 * unit:
            return False
    return True


@pytest.mark.analytic
def test_shipped_tables_match_generator(tmp_path):
    shipped = sorted(p.name for p in TABLES.glob("cylpress.*"))
    expected = sorted(f"cylpress.{n}" for n in RPMS)
    hint = f"regenerate with: {REGENERATE} --summary (then paste the table into {TABLES / 'README.md'})"
    assert shipped == expected, f"shipped tables {shipped} != {expected}; {hint}"
    for path in write_tables(tmp_path / "cylpress", RPMS, BASE):
        new = path.read_text().splitlines()
        old = (TABLES / path.name).read_text().splitlines()
        assert len(new) == len(old), f"{path.name}: {len(old)} lines shipped, {len(new)} generated; {hint}"
        for no, (a, b) in enumerate(zip(old, new), start=1):
            assert _same_to_print_resolution(a, b), (
                f"{path.name} line {no}: shipped {a!r}, generated {b!r}; {hint}")


@pytest.mark.analytic
def test_readme_summary_matches_generator():
    text = (TABLES / "README.md").read_text()
    block = text.split("<!-- summary:begin -->\n", 1)[1].split("<!-- summary:end -->", 1)[0]
    assert block.strip() == summary_table(RPMS, BASE), (
        f"examples/pressure/README.md results are stale; regenerate with: {REGENERATE} --summary")


# -- (d) the tables read back and look like a full-load NA gasoline engine ----------------------
@pytest.mark.analytic
def test_tables_read_back_and_are_physical():
    tables = load_pressure_tables("cylpress", TABLES, model_file=None, element="examples/pressure")
    assert tables.speeds_rpm == tuple(float(n) for n in RPMS)
    deg = np.arange(720.0)
    for t in tables.tables:
        p = t.at(np.radians(deg)) / BAR
        j = int(np.argmax(p))
        assert 50.0 <= p[j] <= 75.0, f"{t.rpm} rev/min: peak {p[j]:.1f} bar"
        assert 10.0 <= deg[j] <= 20.0, f"{t.rpm} rev/min: peak at {deg[j]:g} deg ATDC"
        assert 15.0 < p[0] < p[j]                      # compression + early burn at firing TDC
        assert p.min() > 0.5                           # no vacuum at full load
        assert p[400:520].mean() < 1.0 < p[240:330].mean()  # intake below, exhaust above ambient
        assert np.all(np.abs(np.diff(p[150:600])) < 0.2)  # gas exchange has no jumps
        assert abs(p[0] - p[-1]) < 3.0                  # periodic: 719 -> 0 deg is one step
    # the public trace function gives the shipped numbers
    assert np.allclose(pressure_trace(BASE, 3000.0), tables.tables[RPMS.index(3000)].pressure / BAR,
                       rtol=0.0, atol=1.01e-5)


@pytest.mark.cli
def test_cli_writes_tables(tmp_path, capsys):
    assert main([str(tmp_path / "cp"), "--rpm", "1000:2000:1000"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cp.1000", "cp.2000"]
    assert "cp.2000" in capsys.readouterr().out
    tables = load_pressure_tables("cp", tmp_path, model_file=None, element="cli")
    assert tables.speeds_rpm == (1000.0, 2000.0)
