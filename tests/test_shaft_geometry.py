"""Shafts given by geometry (issue 12, item 1): stiffness from length, diameters and G; their own mass as
finite elements (consistent or lumped) against closed forms, the continuum, a published case and an
independent assembly of the element matrices."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vproto.errors import ModelError
from vproto.lumped.twin import LumpedTwin, gear_transform
from vproto.model.files import loads_machine
from vproto.model.machine import Inertia, Machine, Shaft
from vproto.model.shaft_geometry import MATERIALS, ShaftSection, polar_moment

pytestmark = pytest.mark.analytic

RTOL_ROUND = 1e-13  # a handful of roundings of the formula (products, a quotient, a sum of reciprocals)
G, RHO = 80e9, 8000.0
C_WAVE = math.sqrt(G / RHO)  # torsional wave speed
L, D = 2.0, 0.1
TINY = 1e-12  # [kg m^2] end inertia of a "free" end: 1e-11 of the shaft's 0.157 kg m^2 (shift ~1e-11)


def two_node(extra: str, *, ja: str = f"{TINY} ", jb: str = f"{TINY} ") -> str:
    return f"""
name = "shaft"
[[inertia]]
name = "a"
inertia = {ja.strip()}
[[inertia]]
name = "b"
inertia = {jb.strip()}
[[shaft]]
name = "s"
between = ["a", "b"]
{extra}
"""


# ---------------------------------------------------------------------------------------------- stiffness

def test_uniform_stiffness_is_the_formula_to_rounding():
    m = loads_machine(two_node('length = "1.25 m"\ndiameter = "180 mm"\ninner_diameter = "60 mm"\n'
                               'shear_modulus = "79.3 GPa"'))
    k = 79.3e9 * math.pi * (0.18**4 - 0.06**4) / (32 * 1.25)
    assert_allclose(m.shafts[0].stiffness, k, rtol=RTOL_ROUND)
    # the material's G is the same number
    s = Shaft(name="s", between=("a", "b"), length=1.25, diameter=0.18, inner_diameter=0.06, material="steel")
    assert_allclose(s.stiffness, k, rtol=RTOL_ROUND)
    assert MATERIALS["steel"].shear_modulus == 79.3e9 and MATERIALS["steel"].density == 7850.0


def test_stepped_sections_are_in_series():
    secs = [(0.4, 0.25, 0.0), (1.6, 0.2, 0.08), (0.9, 0.22, 0.0)]
    text = "sections = [" + ", ".join(f'{{length = "{a} m", diameter = "{b * 1e3:g} mm", inner_diameter = {c}}}'
                                      for a, b, c in secs) + ']\nshear_modulus = "81 GPa"'
    m = loads_machine(two_node(text))
    ks = [81e9 * math.pi * (b**4 - c**4) / (32 * a) for a, b, c in secs]
    assert_allclose(m.shafts[0].stiffness, 1.0 / sum(1.0 / k for k in ks), rtol=RTOL_ROUND)
    py = Shaft(name="s", between=("a", "b"), shear_modulus=81e9,
               sections=tuple(ShaftSection(length=a, diameter=b, inner_diameter=c) for a, b, c in secs))
    assert_allclose(py.stiffness, m.shafts[0].stiffness, rtol=RTOL_ROUND)


BAD = [
    ('stiffness = 1e6\nlength = 1\ndiameter = 0.1\nshear_modulus = 8e10', "stiffness", "not both"),
    ('length = 1\ndiameter = 0.1', "shear_modulus", "shear modulus"),
    ('length = 1\nshear_modulus = 8e10', "diameter", "length and diameter"),
    ('length = 1\ndiameter = 0.1\ninner_diameter = 0.1\nmaterial = "steel"', "inner_diameter", "below"),
    ('length = 1\ndiameter = 0.1\nmaterial = "steel"\ndensity = 7800', "density", "elements"),
    ('length = 1\ndiameter = 0.1\nshear_modulus = 8e10\nelements = 4', "density", "density"),
    ('stiffness = 1e6\nelements = 4', "elements", "geometry"),
    ('length = 1\ndiameter = 0.1\nmaterial = "steel"\nelements = 4\nelement_length = 0.1', "element_length",
     "not both"),
    ('length = "1000 m"\ndiameter = 0.1\nmaterial = "steel"\nelement_length = "1 m"', "element_length", "at most"),
    ('length = 1\ndiameter = 0.1\nmaterial = "unobtainium"', "material", "steel"),
    ('length = 1\ndiameter = 0.1\nmaterial = "steel"\nelements = 0', "elements", "from 1 to 500"),
    ('shear_modulus = "80 bar"\nlength = 1\ndiameter = 0.1', "shear_modulus", "check the unit"),
    ('shear_modulus = "80 kg"\nlength = 1\ndiameter = 0.1', "shear_modulus", "modulus"),
    ('length = 1\ndiameter = 0.1\nmaterial = "steel"\nelements = 2\ndensity = "7.85 kg/m^3"', "density",
     "check the unit"),
    ('sections = [{length = 1, diameter = 0.1}]\nlength = 1\nmaterial = "steel"', "length", "not both"),
    ('sections = [{length = 1, diameter = 0.1, inner_diameter = 0.2}]\nmaterial = "steel"', "inner_diameter",
     "below"),
    ('sections = [{length = 1}]\nmaterial = "steel"', "diameter", "required"),
    ('sections = [{length = 1, diameter = 0.1}, {length = 1, diameter = 0.1}]\nmaterial = "steel"\nelements = 1',
     "elements", "per section"),
]


@pytest.mark.validation
@pytest.mark.parametrize("text,field,words", BAD)
def test_bad_geometry_names_the_field(text, field, words):
    with pytest.raises(ModelError) as info:
        loads_machine(two_node(text), file="m.toml")
    exc = info.value
    assert exc.file == "m.toml" and exc.element.startswith("[[shaft]] 's'") and exc.field == field, str(exc)
    assert words is None or words in exc.allowed, str(exc)


def test_missing_stiffness_still_says_so():
    with pytest.raises(ModelError, match="required field 'stiffness' is missing"):
        loads_machine(two_node(""))


# -------------------------------------------------------------------------------------- the continuum

def uniform(n: int, mass_model: str, *, fixed: bool = False) -> Machine:
    """A uniform shaft of length L, diameter D, G and RHO in ``n`` elements.  Fixed–free: the 'fixed' end
    is an inertia of 1e8 kg m^2 (a tenth of the largest a model accepts), 6e8 times the shaft's own
    0.157 kg m^2; it moves the modes by the order of that ratio's inverse, ~2e-9 relative (measured: 1e6
    times the shaft's own moved the first mode by 2.5e-8)."""
    ja = "1e8" if fixed else f"{TINY}"
    return loads_machine(two_node(f'length = {L}\ndiameter = {D}\nshear_modulus = {G}\ndensity = {RHO}\n'
                                  f'elements = {n}\nmass_model = "{mass_model}"', ja=ja))


def exact(fixed: bool, modes: int) -> np.ndarray:
    n = np.arange(1, modes + 1)
    return (2 * n - 1) * C_WAVE / (4 * L) if fixed else n * C_WAVE / (2 * L)


def discrete(fixed: bool, modes: int, n_el: int, mass_model: str) -> np.ndarray:
    """The exact eigenfrequencies of the uniform chain of ``n_el`` equal elements (the FE model itself, in
    closed form: the modes are sampled cosines, θ = nπ/N free–free, (2n−1)π/(2N) fixed–free)."""
    n = np.arange(1, modes + 1)
    theta = (2 * n - 1) * np.pi / (2 * n_el) if fixed else n * np.pi / n_el
    h = L / n_el
    if mass_model == "consistent":  # k(2 − 2cos θ) = ω² (m/6)(4 + 2 cos θ)
        w2 = 6 * C_WAVE**2 / h**2 * (1 - np.cos(theta)) / (2 + np.cos(theta))
    else:  # k(2 − 2cos θ) = ω² m
        w2 = 2 * C_WAVE**2 / h**2 * (1 - np.cos(theta))
    return np.sqrt(w2) / (2 * np.pi)


@pytest.mark.parametrize("fixed", [False, True], ids=["free-free", "fixed-free"])
@pytest.mark.parametrize("mass_model", ["consistent", "lumped"])
def test_the_element_chain_is_its_closed_form(fixed, mass_model):
    f = LumpedTwin.from_machine(uniform(50, mass_model, fixed=fixed)).modes().frequencies_hz[:6]
    # free ends of 1e-12 kg m^2 and the 1e8 kg m^2 "fixed" end: shifts of ~1e-11 and ~2e-9 relative
    assert_allclose(f, discrete(fixed, 6, 50, mass_model), rtol=1e-8)


@pytest.mark.parametrize("fixed", [False, True], ids=["free-free", "fixed-free"])
def test_continuum_shaft_50_elements_within_0_05_percent(fixed):
    """50 elements: the modes whose element error (kh)²/24, kh = nπ/N (free–free) or (2n−1)π/(2N)
    (fixed–free), is below 0.05 %: the first free–free mode (0.016 %; the second is at 0.066 %) and the first
    two fixed–free modes (0.004 %, 0.037 %).  Consistent mass is above the continuum, lumped below."""
    count = 2 if fixed else 1
    ref = exact(fixed, count)
    for mass_model, sign in (("consistent", 1), ("lumped", -1)):
        f = LumpedTwin.from_machine(uniform(50, mass_model, fixed=fixed)).modes().frequencies_hz[:count]
        err = f / ref - 1
        assert np.all(np.abs(err) < 5e-4), (mass_model, err)
        assert np.all(sign * err > 0), (mass_model, err)


@pytest.mark.parametrize("fixed", [False, True], ids=["free-free", "fixed-free"])
def test_convergence_is_second_order_from_above_and_below(fixed):
    """N = 10, 20, 40, 80: consistent mass converges from above, lumped from below, each error falling
    like 1/N² (ratio 4 per doubling; the next term of the error, O(h⁴), moves the ratio by at most
    (kh)²/... ≈ 3 % for the third mode at N = 10, so 4 ± 0.15)."""
    ns = [10, 20, 40, 80]
    ref = exact(fixed, 3)
    errors = {}
    for mass_model, sign in (("consistent", 1), ("lumped", -1)):
        e = np.array([LumpedTwin.from_machine(uniform(n, mass_model, fixed=fixed)).modes().frequencies_hz[:3]
                      / ref - 1 for n in ns])
        assert np.all(sign * e > 0), (mass_model, e)
        assert np.all(np.diff(np.abs(e), axis=0) < 0), (mass_model, e)
        ratio = e[:-1] / e[1:]
        assert_allclose(ratio, 4.0, atol=0.15, err_msg=f"{mass_model}: error ratios {ratio}")
        # leading term: ±(kh)²/24 of the mode's wave number (1 % of it is the O(h⁴) remainder at N = 80)
        n = np.arange(1, 4)
        kh = ((2 * n - 1) * np.pi / 2 if fixed else n * np.pi) / ns[-1]
        assert_allclose(e[-1], sign * kh**2 / 24, rtol=0.01)
        errors[mass_model] = e
    print({k: v[:, 0].tolist() for k, v in errors.items()})


def test_opentorsion_continuum_case():
    """openTorsion 0.3.2 ``opentorsion/tests/tests.py::test_friswell_09_09`` (after Friswell, Penny, Garvey
    & Lees, *Dynamics of Rotating Machines*, Example 9.9: a drill string): 800 m of tube, 780/650 mm,
    G = 75 GPa, ρ = 8000 kg/m³, 200 kg m² at the top, 10 kg m² at the bit, 50 consistent-mass elements;
    published to 4 decimals: 1.9106, 3.8232, 5.7394, 7.6613 Hz (tolerance: half the last digit)."""
    text = """
name = "friswell_9_9"
[[inertia]]
name = "top"
inertia = "200 kg*m^2"
[[inertia]]
name = "bit"
inertia = "10 kg*m^2"
[[shaft]]
name = "string"
between = ["top", "bit"]
length = "800 m"
diameter = "780 mm"
inner_diameter = "650 mm"
shear_modulus = "75 GPa"
density = "8000 kg/m^3"
elements = 50
"""
    f = LumpedTwin.from_machine(loads_machine(text)).modes().frequencies_hz[:4]
    assert_allclose(f, [1.9106, 3.8232, 5.7394, 7.6613], rtol=0, atol=0.5e-4)
    # the lumped masses are low by 0.03 .. 0.52 % (as hand-lumping was, issue 12)
    fl = LumpedTwin.from_machine(loads_machine(text + 'mass_model = "lumped"\n')).modes().frequencies_hz[:4]
    assert np.all(fl < f) and 0.02e-2 < 1 - fl[0] / f[0] < 0.05e-2 and 0.45e-2 < 1 - fl[3] / f[3] < 0.6e-2


# --------------------------------------------------------------------------- random lines, independent FE

def _random_line(rng: np.random.Generator):
    """A chain of 4..7 user nodes, each span an explicit-stiffness shaft or a geometry shaft (uniform or
    stepped, massless or with N elements, consistent or lumped), one rigid gear between two neighbours.
    Returns the model text and the test's own description of every span."""
    nodes = [f"n{i}" for i in range(int(rng.integers(4, 8)))]
    J = {n: float(rng.uniform(0.05, 5.0)) for n in nodes}
    gear_at = int(rng.integers(0, len(nodes) - 1))
    ratio = float(rng.choice([-1, 1]) * rng.uniform(0.3, 4.0))
    lines = ['name = "random_line"'] + [f'[[inertia]]\nname = "{n}"\ninertia = {J[n]!r}' for n in nodes]
    spans = []
    for i in range(len(nodes) - 1):
        a, b = nodes[i], nodes[i + 1]
        if i == gear_at:
            lines.append(f'[[gear]]\nbetween = ["{a}", "{b}"]\nratio = {ratio!r}')
            continue
        kind = rng.integers(0, 3)
        name = f"s{i}"
        head = f'[[shaft]]\nname = "{name}"\nbetween = ["{a}", "{b}"]'
        if kind == 0:
            k = float(rng.uniform(1e5, 1e7))
            lines.append(f"{head}\nstiffness = {k!r}")
            spans.append(dict(name=name, a=a, b=b, parts=None, k=k))
            continue
        g, rho = float(rng.uniform(26e9, 81e9)), float(rng.uniform(2700, 8800))
        h = float(rng.uniform(0.05, 0.2))
        nsec = int(rng.integers(1, 4))
        secs = [(int(rng.integers(1, 6)) * h, float(rng.uniform(0.03, 0.12))) for _ in range(nsec)]
        secs = [(ln, d, float(rng.uniform(0, 0.7)) * d) for ln, d in secs]
        mass = bool(rng.integers(0, 2))
        model = str(rng.choice(["consistent", "lumped"]))
        body = "sections = [" + ", ".join(f"{{length = {ln!r}, diameter = {d!r}, inner_diameter = {di!r}}}"
                                          for ln, d, di in secs) + "]"
        body += f"\nshear_modulus = {g!r}"
        if mass:
            body += f'\ndensity = {rho!r}\nelement_length = {h!r}\nmass_model = "{model}"'
        lines.append(f"{head}\n{body}")
        # each section of length m·h is m elements of length h (the test's own discretisation)
        parts = [(h, math.pi * (d**4 - di**4) / 32) for ln, d, di in secs for _ in range(round(ln / h))]
        spans.append(dict(name=name, a=a, b=b, parts=parts if mass else None, g=g, rho=rho, model=model,
                          k=1 / sum(ln / (g * math.pi * (d**4 - di**4) / 32) for ln, d, di in secs)))
    return "\n".join(lines) + "\n", nodes, J, spans, (nodes[gear_at], nodes[gear_at + 1], ratio)


def _assemble(nodes, J, spans):
    """The test's own FE assembly: station names, M and K in node space."""
    names = list(nodes)
    for s in spans:
        if s["parts"]:
            n = len(s["parts"])
            at = names.index(s["a"]) + 1
            names[at:at] = [f"{s['name']}.{i}" for i in range(1, n)]
    idx = {n: i for i, n in enumerate(names)}
    M = np.diag([J.get(n, 0.0) for n in names])
    K = np.zeros_like(M)
    for s in spans:
        if not s["parts"]:
            i, j = idx[s["a"]], idx[s["b"]]
            K[np.ix_([i, j], [i, j])] += s["k"] * np.array([[1, -1], [-1, 1]])
            continue
        n = len(s["parts"])
        st = [s["a"], *[f"{s['name']}.{i}" for i in range(1, n)], s["b"]]
        for (le, ip), p, q in zip(s["parts"], st[:-1], st[1:]):
            ij = [idx[p], idx[q]]
            K[np.ix_(ij, ij)] += s["g"] * ip / le * np.array([[1, -1], [-1, 1]])
            m = s["rho"] * ip * le
            Me = m / 6 * np.array([[2, 1], [1, 2]]) if s["model"] == "consistent" else m / 2 * np.eye(2)
            M[np.ix_(ij, ij)] += Me
    return names, M, K


@pytest.mark.parametrize("seed", range(12))
def test_random_lines_against_an_independent_assembly(seed):
    rng = np.random.default_rng(seed)
    text, nodes, J, spans, (ga, gb, ratio) = _random_line(rng)
    machine = loads_machine(text)
    twin = LumpedTwin.from_machine(machine)
    names, M, K = _assemble(nodes, J, spans)
    assert set(twin.node_names) == set(names)
    order = [names.index(n) for n in twin.node_names]
    M, K = M[np.ix_(order, order)], K[np.ix_(order, order)]
    # sums of a few products of the same numbers in another order: 1e-12 of the largest entry
    assert_allclose(twin.M, M, rtol=0, atol=1e-12 * np.abs(M).max())
    assert_allclose(twin.K, K, rtol=0, atol=1e-12 * np.abs(K).max())
    assert_allclose(twin.J, M.sum(axis=1), rtol=1e-12)  # J: the row sums (the lumped diagonal)
    # the gear: θ_b = ratio θ_a, eliminated by the test's own T
    T, coords = gear_transform(machine)
    own = np.eye(len(names))[:, :][np.ix_(order, order)]
    keep = [i for i, n in enumerate(twin.node_names) if n != gb]
    Tt = own[:, keep].copy()
    Tt[twin.node_names.index(gb), keep.index(twin.node_names.index(ga))] = ratio
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(Tt.T @ M @ Tt, Tt.T @ K @ Tt)).real)
    f_own = np.sqrt(np.clip(w2[1:], 0, None)) / (2 * np.pi)
    f = twin.modes().frequencies_hz
    # eigenvalues of well-separated modes of matrices equal to 1e-12: 1e-8 relative leaves room for the
    # conditioning of the non-symmetric solve (ratio of the largest to the smallest frequency, < 1e3 here)
    assert_allclose(f, f_own, rtol=1e-8)
    # the stations appear in the mode shapes
    stations = [n for n in twin.node_names if "." in n]
    assert all(n in twin.modes().modes[0].shape for n in stations)


def test_python_api_expands_and_replace_keeps_it():
    from dataclasses import replace

    m = Machine(name="py", inertias=(Inertia(name="a", inertia=1.0), Inertia(name="b", inertia=2.0)),
                shafts=(Shaft(name="s", between=("a", "b"), length=2.0, diameter=0.2, material="steel",
                              elements=4, damping=8.0),))
    assert m.node_names == ("a", "s.1", "s.2", "s.3", "b")
    assert [s.name for s in m.shafts] == ["s.e1", "s.e2", "s.e3", "s.e4"]
    d = m.distributed_shafts[0]
    ip = polar_moment(0.2)
    assert_allclose(d.mass_inertia, 7850 * ip * 2.0, rtol=1e-14)
    assert_allclose(sum(m.inertia_of(n) for n in m.node_names), 3.0 + d.mass_inertia, rtol=1e-14)
    # series of the elements: the shaft's stiffness and damping
    assert_allclose(1 / sum(1 / s.stiffness for s in m.shafts), 79.3e9 * ip / 2.0, rtol=1e-13)
    assert_allclose(1 / sum(1 / s.damping for s in m.shafts), 8.0, rtol=1e-13)
    assert m.flywheel == "b"  # a station is never the default flywheel
    again = replace(m, name="py2")
    assert again.node_names == m.node_names and again.distributed_shafts == m.distributed_shafts
    with pytest.raises(ModelError, match="station names not already used"):
        Machine(name="clash", inertias=(Inertia(name="a", inertia=1.0), Inertia(name="s.1", inertia=1.0),
                                        Inertia(name="b", inertia=1.0)),
                shafts=(Shaft(name="s", between=("a", "b"), length=2.0, diameter=0.2, material="steel",
                              elements=2),
                        Shaft(name="t", between=("a", "s.1"), stiffness=1e6)))


def test_geared_line_with_geometry_shafts_in_the_sweep():
    import vproto

    text = two_node('length = 3\ndiameter = 0.15\nmaterial = "steel"\nelements = 6', ja="2.0", jb="5.0") + """
[[excitation]]
at = "a"
order = 1
amplitude = "100 N*m"
"""
    m = loads_machine(text)
    r = vproto.sweep(m, np.array([600.0, 900.0]))
    assert "s.3" in r.node_names
    assert np.all(np.isfinite(r.amplitude_deg("s.3", 1)))


@pytest.mark.mujoco
def test_mujoco_carries_the_stations_as_bodies():
    """The lumped mass model is what MuJoCo's bodies hold: its linearised modes equal the twin's (the
    consistent twin differs by the O(1/N²) of the mass model; test_continuum_* measure it)."""
    import vproto

    m = loads_machine(two_node(f'length = {L}\ndiameter = {D}\nshear_modulus = {G}\ndensity = {RHO}\n'
                               'elements = 8\nmass_model = "lumped"', ja="0.05", jb="0.08"))
    lumped = vproto.modes(m).frequencies_hz
    mj = vproto.modes(m, engine="mujoco").frequencies_hz
    assert len(mj) == len(lumped) == 8
    assert_allclose(mj, lumped, rtol=1e-6)


def test_the_propulsion_line_example():
    """examples/propulsion_line.toml: the shafts with their own mass are expanded as documented, their
    whole polar mass moment is ρ I_p L, and the sweep runs over its stations."""
    import vproto

    m = vproto.load("propulsion_line")
    d = {x.name: x for x in m.distributed_shafts}
    assert len(d["intermediate"].elements) == 10 and len(d["propeller_shaft"].elements) == 15  # 13 + 2
    assert "intermediate.9" in m.node_names and "propeller_shaft.14" in m.node_names
    assert_allclose(d["intermediate"].mass_inertia, 7850 * polar_moment(0.2) * 5.0, rtol=1e-13)
    assert_allclose(d["propeller_shaft"].mass_inertia,
                    7850 * (polar_moment(0.24) * 6.2 + polar_moment(0.2) * 0.8), rtol=1e-13)
    twin = LumpedTwin.cached(m)
    assert not np.allclose(twin.M, np.diag(twin.J))  # consistent mass in the twin
    f = twin.modes().frequencies_hz
    assert 5 < f[0] < 10 and 50 < f[2] < 60  # coupling mode and the engine's one-node mode (README)
    r = vproto.sweep(m, np.array([500.0, 900.0]))
    assert np.all(np.isfinite(r.amplitude_deg("propeller_shaft.7", 3)))
