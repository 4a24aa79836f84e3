"""Published torsional cases with their published natural frequencies.

Source of the book cases: M. I. Friswell, J. E. T. Penny, S. D. Garvey and
A. W. Lees, *Dynamics of Rotating Machines*, Cambridge University Press, 2010,
chapter 9 worked examples.  The model data and the frequencies are taken as
transcribed in openTorsion 0.3.2, ``opentorsion/tests/tests.py`` (the test
named in each case below); that file gives the example number only through
the test name, and pins each frequency by rounding to the printed number of
digits.

Tolerance policy (style rule 9): a frequency printed with ``d`` decimals is
only known to ± half a unit of its last digit, so every comparison is
``assert_allclose(vproto, published, rtol=0, atol=0.5 * 10**-d)`` with the
``d`` of that source.  Closed-form cases (worked by hand here) use
``rtol=1e-12`` (eigen-solver round-off only).

vproto's shafts are massless springs and its gears rigid; the gear sign
convention is ``θb = ratio · θa``.  openTorsion's rigid ``Gear(node, I, R,
parent)`` imposes ``R_parent θ_parent + R_child θ_child = 0`` (its constraint
matrix ``E``), i.e. an external mesh ``θ_child = −(R_parent / R_child)
θ_parent``; so each openTorsion stage becomes ``Gear(between=(parent,
child), ratio=-R_parent / R_child)``.  Natural frequencies do not depend on
the sign of the ratio (checked below).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq

from vproto.lumped.twin import LumpedTwin
from vproto.model.machine import Gear, Inertia, Machine, Shaft
from vproto.model.files import loads_machine

pytestmark = pytest.mark.literature


def half_unit(decimals: int) -> float:
    """Rounding half-width of a number printed with ``decimals`` decimals."""
    return 0.5 * 10.0 ** (-decimals)


def frequencies(machine: Machine) -> np.ndarray:
    return LumpedTwin.from_machine(machine).modes().frequencies_hz


def chain(name: str, inertias: list[float], stiffnesses: list[float]) -> Machine:
    """Free-free chain n0 -k0- n1 -k1- ... (SI)."""
    nodes = tuple(Inertia(name=f"n{i}", inertia=j) for i, j in enumerate(inertias))
    shafts = tuple(Shaft(name=f"k{i}", between=(f"n{i}", f"n{i + 1}"), stiffness=k)
                   for i, k in enumerate(stiffnesses))
    return Machine(name=name, inertias=nodes, shafts=shafts)


# --------------------------------------------------------------------------- closed forms


def test_two_disk_free_free_formula():
    """ω² = k (J1 + J2) / (J1 J2); data of openTorsion ``test_shaft`` (which
    names no source), published there as 176.1 Hz (1 decimal)."""
    J1, J2, k = 211.4, 8.3, 9.775e6
    m = chain("two_disk", [J1, J2], [k])
    lt = LumpedTwin.from_machine(m)
    res = lt.modes()
    assert res.rigid_body_modes == 1
    exact = math.sqrt(k * (J1 + J2) / (J1 * J2)) / (2 * math.pi)
    assert_allclose(res.frequencies_hz, [exact], rtol=1e-12)
    assert_allclose(res.frequencies_hz, [176.1], rtol=0, atol=half_unit(1))
    # node of the mode divides the shaft in the ratio J2 : J1; shape amplitudes ∝ 1/J
    shape = res.modes[0].shape
    assert_allclose(shape["n1"] / shape["n0"], -J1 / J2, rtol=1e-10)


def test_three_disk_free_free_by_hand():
    """J1 -k1- J2 -k2- J3: det(K − ω² J) = −ω² [J1J2J3 ω⁴ − b ω² + k1k2(J1+J2+J3)] with
    b = k1 J3 (J1 + J2) + k2 J1 (J2 + J3); the two flexible ω² are the roots of the
    quadratic (e.g. Timoshenko, *Vibration Problems in Engineering*, shaft with three
    discs)."""
    J1, J2, J3 = 2.0, 0.5, 3.5
    k1, k2 = 4.0e5, 1.5e5
    a = J1 * J2 * J3
    b = k1 * J3 * (J1 + J2) + k2 * J1 * (J2 + J3)
    c = k1 * k2 * (J1 + J2 + J3)
    disc = math.sqrt(b * b - 4 * a * c)
    w2 = sorted([(b - disc) / (2 * a), (b + disc) / (2 * a)])
    exact = np.sqrt(w2) / (2 * math.pi)
    assert_allclose(frequencies(chain("three_disk", [J1, J2, J3], [k1, k2])), exact, rtol=1e-12)


# --------------------------------------------------------------------------- Friswell et al.


def test_friswell_ex_9_7_1_five_disk_chain_toml():
    """Friswell et al. Example 9.7.1 (openTorsion ``test_friswell_ex971``): five disks
    3.5e-3, 3.5e-3, 3.5e-3, 0.15, 0.05 kg m² on springs 12, 12, 14, 10 kN m/rad.
    Published 81.21, 141.21, 378.95, 536.36 Hz (2 decimals → ±0.005 Hz).
    Built through a model file with units."""
    text = """
name = "friswell_9_7_1"

[[inertia]]
name = "d1"
inertia = "3500 kg*mm^2"
[[inertia]]
name = "d2"
inertia = "3500 kg*mm^2"
[[inertia]]
name = "d3"
inertia = "35 kg*cm^2"
[[inertia]]
name = "d4"
inertia = "0.15 kg*m^2"
[[inertia]]
name = "d5"
inertia = "500 kg*cm^2"

[[shaft]]
name = "k1"
between = ["d1", "d2"]
stiffness = "12 kN*m/rad"
[[shaft]]
name = "k2"
between = ["d2", "d3"]
stiffness = 12e3
[[shaft]]
name = "k3"
between = ["d3", "d4"]
stiffness = "14000 N*m/rad"
[[shaft]]
name = "k4"
between = ["d4", "d5"]
stiffness = "10 kN*m/rad"
"""
    m = loads_machine(text)
    published = [81.21, 141.21, 378.95, 536.36]
    assert_allclose(frequencies(m), published, rtol=0, atol=half_unit(2))
    # the same train through the Python API gives the same numbers
    py = chain("friswell_9_7_1_py", [3.5e-3, 3.5e-3, 3.5e-3, 0.15, 0.05], [12e3, 12e3, 14e3, 10e3])
    assert_allclose(frequencies(py), frequencies(m), rtol=1e-12)


FRISWELL_GEARED_1TO1_TOML = """
name = "friswell_geared_1to1"
# motor -k_m- gear 1 == gear 2 (R1 = R2: external mesh, ratio -1)
# gear 2 -k_R- rotor a;  gear 1 -k_R- rotor b
[[inertia]]
name = "motor"
inertia = "400 kg*mm^2"
[[inertia]]
name = "gear1"
inertia = "25 kg*mm^2"
[[inertia]]
name = "gear2"
inertia = "25 kg*mm^2"
[[inertia]]
name = "rotor_a"
inertia = "700 kg*mm^2"
[[inertia]]
name = "rotor_b"
inertia = "700 kg*mm^2"

[[shaft]]
name = "k_m"
between = ["motor", "gear1"]
stiffness = "10 kN*m/rad"
[[shaft]]
name = "k_Ra"
between = ["gear2", "rotor_a"]
stiffness = "5 kN*m/rad"
[[shaft]]
name = "k_Rb"
between = ["gear1", "rotor_b"]
stiffness = "5 kN*m/rad"

[[gear]]
between = ["gear1", "gear2"]
ratio = -1.0
"""


def test_friswell_geared_one_to_one_toml():
    """Friswell et al. chapter 9 geared example as transcribed in openTorsion
    ``test_friswell_pagex`` (the test name gives no example number): motor 400e-6,
    two rotors 700e-6, two gears 25e-6 kg m², R1 = R2, k_m = 10 kN m/rad,
    k_R = 5 kN m/rad.  Published 425.4, 634.1, 3247.2 Hz (1 decimal → ±0.05 Hz)."""
    m = loads_machine(FRISWELL_GEARED_1TO1_TOML)
    res = LumpedTwin.from_machine(m).modes()
    assert res.rigid_body_modes == 1
    assert_allclose(res.frequencies_hz, [425.4, 634.1, 3247.2], rtol=0, atol=half_unit(1))
    # an internal mesh (ratio +1) has the same frequencies
    same_sense = replace(m, gears=(Gear(between=("gear1", "gear2"), ratio=1.0),))
    assert_allclose(frequencies(same_sense), res.frequencies_hz, rtol=1e-12)
    # the gear constraint holds in every mode shape: θ_gear2 = −θ_gear1
    for mode in res.modes:
        assert mode.shape["gear2"] == pytest.approx(-mode.shape["gear1"], rel=1e-12, abs=1e-12)


def friswell_9_6_3(sign: float = -1.0) -> Machine:
    """Friswell et al. Example 9.6.3 (transcribed in openTorsion ``test_friswell_ex971``
    under the comment ``# def friswell_9_6_3``): a 3200 kg m² drive on a 2.5 m, 200 mm
    shaft to gear 1 (200 kg m², R = 0.5); gear 1 meshes with gear 2 (200 kg m², R = 0.5)
    and gear 3 (800 kg m², R = 0.8); gear 2 meshes with gear 4 (800 kg m², R = 0.8);
    gears 3 and 4 each drive a 450 kg m² disk through a 3.5 m, 250 mm shaft;
    G = 68 GPa, shafts massless (rho = 0 in the transcription)."""
    G = 68e9

    def k(length: float, diameter: float) -> float:  # G J / L, J = π d⁴ / 32
        return G * math.pi * diameter**4 / 32.0 / length

    R1 = R2 = 0.5
    R3 = R4 = 0.8
    return Machine(
        name="friswell_9_6_3",
        inertias=(
            Inertia(name="drive", inertia=3200.0),
            Inertia(name="gear1", inertia=200.0),
            Inertia(name="gear2", inertia=200.0),
            Inertia(name="gear3", inertia=800.0),
            Inertia(name="gear4", inertia=800.0),
            Inertia(name="load3", inertia=450.0),
            Inertia(name="load4", inertia=450.0),
        ),
        shafts=(
            Shaft(name="s1", between=("drive", "gear1"), stiffness=k(2.5, 0.2)),
            Shaft(name="s3", between=("gear3", "load3"), stiffness=k(3.5, 0.25)),
            Shaft(name="s4", between=("gear4", "load4"), stiffness=k(3.5, 0.25)),
        ),
        gears=(
            Gear(between=("gear1", "gear2"), ratio=sign * R1 / R2),
            Gear(between=("gear1", "gear3"), ratio=sign * R1 / R3),
            Gear(between=("gear2", "gear4"), ratio=sign * R2 / R4),
        ),
    )


def test_friswell_ex_9_6_3_branched_geared():
    """Published 10.304, 20.479, 24.423 Hz (3 decimals → ±0.0005 Hz)."""
    m = friswell_9_6_3()
    lt = LumpedTwin.from_machine(m)
    res = lt.modes()
    assert lt.transform.shape == (7, 4)  # 3 gear constraints remove 3 of 7 node angles
    assert res.rigid_body_modes == 1
    assert_allclose(res.frequencies_hz, [10.304, 20.479, 24.423], rtol=0, atol=half_unit(3))
    # speed ratios: gear 2 (idler) at −1, gear 3 at −R1/R3, gear 4 at +R2/R4 through the idler
    T = lt.transform
    i = {n: j for j, n in enumerate(lt.node_names)}
    g1 = T[i["gear1"]].sum()
    assert_allclose(T[i["gear2"]].sum() / g1, -1.0, rtol=1e-12)
    assert_allclose(T[i["gear3"]].sum() / g1, -0.5 / 0.8, rtol=1e-12)
    assert_allclose(T[i["gear4"]].sum() / g1, +0.5 / 0.8, rtol=1e-12)
    # internal meshes everywhere (all ratios positive): same frequencies
    assert_allclose(frequencies(friswell_9_6_3(+1.0)), res.frequencies_hz, rtol=1e-12)


def test_friswell_ex_9_9_distributed_shaft():
    """Friswell et al. Example 9.9 (openTorsion ``test_friswell_09_09``): an 800 m tube,
    OD 0.78 m, ID 0.65 m, G = 75 GPa, ρ = 8000 kg/m³, with a 200 kg m² disk at one end
    and 10 kg m² at the other, meshed with 50 consistent-mass finite elements: published
    1.9106, 3.8232, 5.7394, 7.6613 Hz (4 decimals → ±0.00005 Hz).

    vproto's shafts are massless, so the book's consistent-mass elements cannot be
    rebuilt.  What can be checked is the textbook discretisation theory both models
    obey: on the same mesh h, a lumped-mass chain (vproto: ρ J h at the inner nodes,
    half at the ends) under-estimates and a consistent-mass mesh over-estimates each
    frequency by the same leading term, f_h / f = 1 ∓ (k h)² / 24 + O((k h)⁴) with
    k = ω / c (from the element dispersion relations ω² h² / c² = 2(1 − cos kh) and
    6(1 − cos kh)/(2 + cos kh)); the reference f is vproto's 400- and 800-element
    chains Richardson-extrapolated, (4 f_800 − f_400) / 3, which cancels that h² term
    (left: O((kh)⁴) ≈ 1e-10).  The leading term is checked to 5 % (the
    next terms are (kh)²/80 ≤ 0.1 % of it; the rest is the end disks), widened for the
    published values by their rounding."""
    L, OD, ID, G, rho = 800.0, 0.78, 0.65, 75e9, 8000.0
    I_drive, I_tip = 200.0, 10.0
    Jp = math.pi * (OD**4 - ID**4) / 32.0
    c = math.sqrt(G / rho)

    def lumped(n: int) -> np.ndarray:
        h = L / n
        J = np.full(n + 1, rho * Jp * h)
        J[0] = J[-1] = rho * Jp * h / 2.0
        J[0] += I_drive
        J[-1] += I_tip
        return frequencies(chain(f"tube_{n}", list(J), [G * Jp / h] * n))[:4]

    published_50 = np.array([1.9106, 3.8232, 5.7394, 7.6613])
    f = (4.0 * lumped(800) - lumped(400)) / 3.0  # Richardson: removes the h² error term
    n = 50
    h = L / n
    lead = (2 * math.pi * f * h / c) ** 2 / 24.0
    assert np.all(lead < 3e-3)
    rel_lumped = lumped(n) / f - 1.0
    rel_pub = published_50 / f - 1.0
    assert_allclose(rel_lumped, -lead, rtol=0.05, atol=0)
    tol = 0.05 * lead + half_unit(4) / f
    assert np.all(np.abs(rel_pub - lead) <= tol), (rel_pub, lead, tol)
    # the continuum itself: θ(x) = cos βx + B sin βx, β = ω/c, with the disk conditions
    # GJ θ'(0) = −ω² I_drive θ(0) and GJ θ'(L) = ω² I_tip θ(L); its roots (bracketed
    # near n c / 2L, the bare tube) agree with the extrapolated chain to round-off level.
    GJ = G * Jp

    def residual(w: float) -> float:
        b = w / c
        B = -w * w * I_drive / (GJ * b)
        th = math.cos(b * L) + B * math.sin(b * L)
        dth = b * (-math.sin(b * L) + B * math.cos(b * L))
        return GJ * dth - w * w * I_tip * th

    bare = 2 * math.pi * np.arange(1, 5) * c / (2 * L)
    exact = np.array([brentq(residual, 0.9 * w, 1.01 * w, xtol=1e-14) for w in bare]) / (2 * math.pi)
    assert_allclose(f, exact, rtol=1e-8)
