"""Vibratory shear stress of shafts (issue 26, item 1): ``τ = SCF · T / W_p`` with the polar section modulus
``W_p = π (D⁴ − d⁴) / (16 D)`` of each shaft given by geometry (each element of one with its own mass, the
smallest section of a stepped one without) or its ``section_modulus``, per order and synthesised, in the
sweep's JSON, CSV and labelled views.

References: the torsion of a circular shaft, ``τ_max = T r / J_p`` at the surface ``r = D/2`` with
``J_p = π (D⁴ − d⁴) / 32`` (Timoshenko, *Strength of Materials*, part I, ch. IX), written out here.
"""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import vproto
from vproto import Excitation, Inertia, Machine, Shaft
from vproto.errors import UnknownNameError


def surface_stress(torque: np.ndarray, D: float, d: float = 0.0, scf: float = 1.0) -> np.ndarray:
    return scf * torque * (D / 2.0) / (math.pi * (D**4 - d**4) / 32.0)


def _train(rng: np.random.Generator, shaft: Shaft) -> Machine:
    return Machine(name="stressed", inertias=(Inertia(name="a", inertia=rng.uniform(1.0, 5.0)),
                                             Inertia(name="b", inertia=rng.uniform(1.0, 5.0))),
                   shafts=(shaft,), elements=(Excitation(at="a", order=1.0, amplitude=rng.uniform(1e3, 5e3)),))


@pytest.mark.parametrize("seed", range(4))
def test_uniform_hollow_shaft_stress_is_the_surface_stress_of_its_torque(seed):
    rng = np.random.default_rng(seed)
    D = rng.uniform(0.05, 0.3)
    d = rng.uniform(0.0, 0.8) * D
    scf = rng.uniform(1.0, 2.5)
    s = Shaft(name="s", between=("a", "b"), length=rng.uniform(0.5, 5.0), diameter=D, inner_diameter=d,
              material="steel", stress_concentration=scf)
    m = _train(rng, s)
    r = vproto.sweep(m, np.linspace(100.0, 3000.0, 30))
    assert_allclose(r.shaft_stress_pa("s"), surface_stress(r.shaft_torque_nm("s"), D, d, scf), rtol=1e-13)
    assert_allclose(r.shaft_stress_total_pa["s"], surface_stress(r.shaft_torque_total_nm["s"], D, d, scf),
                    rtol=1e-13)
    d_ = r.to_dict()
    assert_allclose(d_["shaft_stress_pa"]["s"]["1"], r.shaft_stress_pa("s", 1.0), rtol=0)
    assert_allclose(d_["shaft_stress_total_pa"]["s"], r.shaft_stress_total_pa["s"], rtol=0)


def test_a_shaft_with_its_own_mass_stresses_each_element_by_its_section():
    """A stepped shaft cut into elements: each element's stress from its own step's section; without
    elements the stepped shaft's stress is its smallest step's (the highest along it)."""
    secs = [{"length": 1.0, "diameter": 0.24}, {"length": 2.0, "diameter": 0.2, "inner_diameter": 0.05}]
    from vproto.model.shaft_geometry import ShaftSection

    steps = tuple(ShaftSection(**x) for x in secs)
    cut = Shaft(name="p", between=("a", "b"), sections=steps, material="steel", elements=6)
    m = _train(np.random.default_rng(7), cut)
    r = vproto.sweep(m, [600.0, 1200.0])
    names = [s.name for s in m.shafts]
    assert names == [f"p.e{i}" for i in range(1, 7)]
    for name in names:  # 2 elements of the 1 m step, 4 of the 2 m step
        D, d = (0.24, 0.0) if name in ("p.e1", "p.e2") else (0.2, 0.05)
        assert_allclose(r.shaft_stress_pa(name), surface_stress(r.shaft_torque_nm(name), D, d), rtol=1e-13)
    whole = Shaft(name="p", between=("a", "b"), sections=steps, material="steel", stress_concentration=1.3)
    w = vproto.sweep(_train(np.random.default_rng(7), whole), [600.0])
    assert_allclose(w.shaft_stress_pa("p"), surface_stress(w.shaft_torque_nm("p"), 0.2, 0.05, 1.3), rtol=1e-13)


def test_a_section_modulus_without_geometry_and_shafts_without_a_section():
    s = Shaft(name="s", between=("a", "b"), stiffness=2e6, section_modulus=4e-4)
    m = _train(np.random.default_rng(3), s)
    r = vproto.sweep(m, [900.0])
    assert_allclose(r.shaft_stress_pa("s"), r.shaft_torque_nm("s") / 4e-4, rtol=1e-15)
    plain = vproto.sweep(_train(np.random.default_rng(3), Shaft(name="s", between=("a", "b"), stiffness=2e6)),
                         [900.0])
    assert plain.stressed_shafts == () and plain.to_dict()["shaft_stress_pa"] == {}
    with pytest.raises(UnknownNameError, match="section_modulus"):
        plain.shaft_stress_pa("s")


def test_the_propulsion_line_reports_its_shafting_stress_in_every_output(tmp_path):
    m = vproto.load("propulsion_line")
    r = vproto.sweep(m, np.arange(300.0, 901.0, 50.0))
    stressed = r.stressed_shafts
    assert "input_shaft" in stressed and "intermediate.e1" in stressed and "crank0" not in stressed
    text = r.to_csv()
    rows = [x for x in csv.DictReader(io.StringIO(text)) if x["quantity"] == "shaft_stress"]
    assert {x["element"] for x in rows} == set(stressed) and {x["unit"] for x in rows} == {"Pa"}
    got = json.loads(r.to_json())
    assert set(got["shaft_stress_total_pa"]) == set(stressed)
    ds = r.to_xarray()
    assert ds["shaft_stress_pa"].attrs["units"] == "Pa"
    assert np.isnan(ds["shaft_stress_pa"].sel(shaft="crank0")).all()
    assert_allclose(ds["shaft_stress_total_pa"].sel(shaft="intermediate.e3").values,
                    r.shaft_stress_total_pa["intermediate.e3"], rtol=0)
    back = vproto.load_result(r.save(tmp_path / "s.npz"))
    assert back.shaft_stress_factors == r.shaft_stress_factors
