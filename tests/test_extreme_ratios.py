"""Extreme stiffness ratios: the rigid-body modes counted from the structure, the low modes kept
accurate when one element is 1e8 stiffer than the rest, a refusal naming the element beyond that.

Accuracy law: ``eigh`` returns ω² with an absolute error of about ``eps·max ω²``,
so the lowest flexible frequency loses ``eps/2 · (f_max/f_1)²`` of its value;
vproto accepts up to ``ACCURACY_LOSS = 1e-6`` and refuses beyond, naming the
stiffest shaft.
"""

from __future__ import annotations

from dataclasses import replace

import pytest
from numpy.testing import assert_allclose

import vproto
from vproto.assets import example_model
from vproto.errors import ModelError
from vproto.lumped.twin import ACCURACY_LOSS, LumpedTwin
from vproto.model.kinds.mount import Mount
from vproto.model.machine import Inertia, ViscousDamper
from vproto.model.rigid_motion import rigid_body_mode_count

pytestmark = pytest.mark.analytic


@pytest.fixture(scope="module")
def i4():
    return vproto.load_machine(example_model("i4_crank"))


def _with_k0(m, k):
    return replace(m, shafts=tuple(replace(s, stiffness=k) if s.name == "K0" else s for s in m.shafts))


@pytest.mark.parametrize("k0", [1e9, 1e11, 1e13, 3e13])
def test_a_very_stiff_shaft_keeps_one_rigid_mode_and_the_low_modes(i4, k0):
    """K0 up to 1e8 times the softest shaft (3e13 N m/rad): one rigid-body mode (a threshold on the
    eigenvalues counted 2–5), the first mode within its accuracy bound of the nose-rigid limit."""
    r = vproto.modes(_with_k0(i4, k0))
    assert r.rigid_body_modes == 1
    # the limit k0 → ∞ (nose welded to throw 1), solved without the stiff element: merge the two nodes
    merged = replace(i4, inertias=tuple(replace(x, inertia=x.inertia + i4.inertia_of("nose")) if x.name == "throw1"
                                        else x for x in i4.inertias if x.name != "nose"),
                     shafts=tuple(s for s in i4.shafts if s.name != "K0"), analysis=replace(i4.analysis, nose="throw1",
                                                                                        twist=("throw1", "flywheel")),
                     cylinders=i4.cylinders, elements=())
    f_lim = LumpedTwin.from_machine(merged).modes().frequencies_hz[0]
    # the finite k0 lowers f1 below the limit by the nose's compliance, ~ (f1/f_K0)² relative
    f = r.frequencies_hz
    assert_allclose(f[0], f_lim, rtol=(f[0] / f[-1]) ** 2 * 10 + 1e-6)


def test_the_sweep_does_not_drift_with_a_stiff_element(i4):
    rpm = vproto.parse_rpm_range("750:6500:250")
    ref = vproto.sweep(_with_k0(i4, 1e9), rpm).total_deg["nose"]
    assert_allclose(vproto.sweep(_with_k0(i4, 3e13), rpm).total_deg["nose"], ref, rtol=1e-3)


@pytest.mark.validation
@pytest.mark.parametrize("k0", [1e14, 1e16])
def test_beyond_the_accuracy_limit_the_stiff_shaft_is_named(i4, k0):
    with pytest.raises(ModelError) as info:
        vproto.modes(_with_k0(i4, k0))
    msg = str(info.value)
    assert "[[shaft]] 'K0'" in msg and "field 'stiffness'" in msg and f"limit {ACCURACY_LOSS:g}" in msg
    assert "join its two nodes" in msg


def test_rigid_modes_are_counted_from_the_structure(i4):
    assert rigid_body_mode_count(i4) == 1
    ring = ViscousDamper(name="ring", at="throw4", ring_inertia=0.01, damping=5.0)
    from vproto.lumped.twin import with_viscous_dampers

    assert rigid_body_mode_count(with_viscous_dampers(i4, ring)) == 2  # the ring turns freely (no stiffness)
    held = replace(i4, inertias=i4.inertias + (Inertia(name="frame", inertia=1.0),),
                   elements=(Mount(at="frame", stiffness=1e6, damping=0.0),))
    assert rigid_body_mode_count(held) == 1  # the mounted frame is held, the train is free
    light = replace(i4, inertias=tuple(replace(x, inertia=1e-8) if x.name == "nose" else x for x in i4.inertias))
    assert vproto.modes(light).rigid_body_modes == 1


@pytest.mark.validation
def test_a_tiny_inertia_beyond_the_accuracy_limit_is_named(i4):
    """An inertia of 1e-12 kg m² (was: 5 rigid-body modes): the lowest mode would lose 5e-6."""
    tiny = replace(i4, inertias=tuple(replace(x, inertia=1e-12) if x.name == "nose" else x for x in i4.inertias))
    with pytest.raises(ModelError) as info:
        vproto.modes(tiny)
    msg = str(info.value)
    assert "[[inertia]] 'nose'" in msg and "field 'inertia'" in msg and "got 1e-12" in msg
