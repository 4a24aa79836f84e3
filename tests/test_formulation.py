"""The absolute-angle MuJoCo formulation (every node hinged to the world, shafts as fixed tendons)
moves exactly like the nested one (twist hinges) on generated trains.

Both integrate the same equations of motion with RK4 from the same state, so they differ only by
round-off in a different summation order and by the gear constraints' soft impedance acting on
joint instead of tendon coordinates (the same solref and the same physical constraint).  Over
2000 steps of a lightly damped train the node speeds agree to 2e-10 of the largest flexible
speed excursion (measured on these cases); we allow 1e-8.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose

import vproto
from vproto.errors import BuildError
from vproto.mujoco.build import build_spec
from tests._trains import geared_train

pytestmark = pytest.mark.mujoco


def _motion(machine, formulation, steps=2000, h=2e-5):
    """Node angles over ``steps`` RK4 steps: the train turning rigidly at 50 rad/s on its first node,
    its flexible modes excited by a torque pulse of 50 steps on the first node."""
    build = build_spec(machine, timestep=h, integrator="RK4", formulation=formulation)
    model = build.compile()
    data = mujoco.MjData(model)
    angles = build.rigid_node_angles(0.3)
    speeds = {n: 50.0 * r for n, r in build.rigid_node_angles(1.0).items()}
    data.qpos[:] = build.qpos(model, angles)
    data.qvel[:] = build.qvel(model, angles, speeds)
    A = build.node_map(model)
    first = model.body(build.node_body[machine.node_names[0]]).id
    out = []
    for k in range(steps):  # a torque about the shaft axis x on the body (a joint force would be a twist pair)
        data.xfrc_applied[first, 3] = 200.0 if k < 50 else 0.0
        mujoco.mj_step(model, data)
        out.append(A @ data.qvel)
    return np.array(out)


CASES = ["i4_crank_damper"] + [(seed, gears) for gears in (1, 2) for seed in range(4)]


@pytest.mark.parametrize("case", CASES, ids=str)
def test_absolute_formulation_moves_like_the_nested_one(case):
    """The I4 with its tuned damper and slider-cranks, and random chains with one or two gears of
    either sign (the generator draws the signs and ratios 1/4 … 4)."""
    m = vproto.load(case) if isinstance(case, str) else geared_train(case[0], gears=case[1])
    rel = _motion(m, "relative")
    ab = _motion(m, "absolute")
    flex = rel - rel[:, :1] * np.array(list(build_spec(m).rigid_node_angles(1.0).values()))
    assert_allclose(ab, rel, rtol=0, atol=1e-8 * np.max(np.abs(flex)))


def test_absolute_formulation_has_every_node_on_the_world_and_shafts_as_tendons():
    m = vproto.load("i4_crank_damper")
    build = build_spec(m, formulation="absolute")
    model = build.compile()
    assert all(p is None for p in build.node_parent.values())
    assert all(kind == "tendon" for kind, _ in build.shaft_element.values())
    for n in m.node_names:
        assert model.body_parentid[model.body(n).id] == 0  # the world
    assert_allclose(build.node_map(model)[:, [model.jnt_dofadr[model.joint(build.node_joint[n]).id]
                                              for n in m.node_names]], np.eye(len(m.node_names)))


def test_unknown_formulation_is_refused():
    with pytest.raises(BuildError, match="formulation: expected 'relative' or 'absolute', got 'flat'"):
        build_spec(vproto.load("i4_crank"), formulation="flat")
