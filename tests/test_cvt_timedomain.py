"""The CVT powertrain in MuJoCo (issue 14, the time-domain half): the variator held at a ratio against the
lumped twin's exact response, a locked clutch against a shaft, a slipping clutch's energy balance, the
planetary constraint, the road load and the engine map in the kernel, and a short run of the studies."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose

import vproto
from vproto import Inertia, LumpedTwin, Machine, Shaft
from vproto.model.driveline import Clutch, EngineMap, EngineMapRow, Planetary, RatioPoint, Variator, Vehicle
from vproto.sim.elements.clutch import ClutchFriction, stick_damping, stick_stiffness
from vproto.sim.elements.engine import EngineDrive
from vproto.sim.elements.road_load import RoadLoad
from vproto.sim.elements.variator import VariatorContacts



def exact_response(twin: LumpedTwin, q0: np.ndarray, v0: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Speeds of ``M q̈ + C q̇ + K q = 0`` on the twin's coordinates from (q0, v0), by the matrix exponential."""
    n = twin.J.size
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(twin.M, twin.K), -np.linalg.solve(twin.M, twin.C)]])
    x0 = np.concatenate([q0, v0])
    return np.array([(scipy.linalg.expm(A * t) @ x0)[n:] for t in times])


def _run_from(m: Machine, speeds: dict, duration: float, controllers: list, h: float = 5e-5):
    """Run ``m`` from the given node speeds (angles 0), sampled every 0.5 ms (or every step if longer): (times,
    node speeds by name)."""
    import mujoco

    from vproto.mujoco.build import build_spec
    from vproto.sim import kernel as native
    from vproto.sim.runtime import kernel_plan

    b = build_spec(m, timestep=h, integrator="RK4", driver=True, visuals=False)
    model = b.compile()
    d = mujoco.MjData(model)
    v = [speeds.get(n, 0.0) for n in m.node_names]
    d.qvel[:] = b.qvel(model, np.zeros(len(v)), v)
    mujoco.mj_forward(model, d)
    plan = kernel_plan(m, b, model, controllers)
    A = b.node_map(model)
    every = max(1, int(round(5e-4 / h)))
    times, out = [0.0], [A @ d.qvel]
    native.install(model, d, plan)
    try:
        for _ in range(int(round(duration / (every * h)))):
            mujoco.mj_step(model, d, every)
            times.append(d.time)
            out.append(A @ d.qvel)
    finally:
        native.uninstall()
    w = np.array(out)
    return np.array(times), {n: w[:, i] for i, n in enumerate(m.node_names)}


def variator_train(ratio: float, damping: float = 0.5) -> Machine:
    v = Variator(name="cvu", input="inp", roller="rol", output="out", ratio_map=(RatioPoint(time=0.0, ratio=ratio),),
                 mean_radius=0.0625, roller_radius=0.04, input_stiffness=2e4, output_stiffness=3e4,
                 input_damping=damping, output_damping=damping)
    return Machine(name="cvu", inertias=(Inertia(name="eng", inertia=0.2), Inertia(name="inp", inertia=0.03),
                                         Inertia(name="rol", inertia=0.002), Inertia(name="out", inertia=0.03),
                                         Inertia(name="load", inertia=1.5)),
                   shafts=(Shaft(name="s1", between=("eng", "inp"), stiffness=1.5e4, damping=1.0),
                           Shaft(name="s2", between=("out", "load"), stiffness=8e3, damping=2.0)),
                   variators=(v,))


@pytest.mark.parametrize("ratio", [0.5, 1.0, 1.8])
def test_variator_held_at_a_ratio_equals_the_twin(ratio):
    """The kernel's contact law (deflections as states) at a fixed ratio is the twin's variator, which
    tests/test_cvt_powertrain.py checks against gears and shafts: free vibration from an initial speed of the
    engine, node speeds against the exact solution (RK4 at 20 µs, the stiffest mode 600 Hz: ω h = 0.08,
    error (ωh)^4 / 120 ~ 3e-7 per period)."""
    m = variator_train(ratio)
    twin = LumpedTwin.from_machine(m)
    t, w = _run_from(m, {"eng": 10.0}, 0.05, [VariatorContacts()], h=2e-5)
    v0 = np.zeros(len(m.node_names))
    v0[0] = 10.0
    want = exact_response(twin, np.zeros(len(m.node_names)), v0, t)
    for i, n in enumerate(m.node_names):
        assert_allclose(w[n], want[:, i], rtol=0, atol=1e-5 * 10.0, err_msg=n)


def clutch_pair(capacity: float, *, ratio: float = 1.0) -> Machine:
    c = Clutch(name="c", between=("a", "b"), capacity=capacity, friction_ratio=ratio, slip_speed=0.01)
    return Machine(name="clutch", inertias=(Inertia(name="a", inertia=1.0), Inertia(name="b", inertia=2.0),
                                            Inertia(name="c", inertia=0.5)),
                   shafts=(Shaft(name="s", between=("b", "c"), stiffness=4e3, damping=0.5),), clutches=(c,))


def test_locked_clutch_equals_a_shaft():
    """Below its static limit the clutch is its stick spring and damper: the same run as a shaft of them."""
    m = clutch_pair(1e6)
    c = m.clutches[0]
    k, cd = stick_stiffness(m, c), stick_damping(m, c)
    shafted = replace(m, clutches=(), shafts=m.shafts + (Shaft(name="stick", between=("a", "b"), stiffness=k,
                                                                damping=cd),))
    t1, w1 = _run_from(m, {"a": 3.0}, 0.2, [ClutchFriction()])
    t2, w2 = _run_from(shafted, {"a": 3.0}, 0.2, [])
    for n in m.node_names:
        assert_allclose(w1[n], w2[n], rtol=0, atol=1e-9)


def test_slipping_clutch_friction_work_equals_the_energy_lost():
    """Two wheels at different speeds, a clutch of 5 N m: it slips until the speeds meet. Over the slip the
    kinetic energy lost equals the friction work ∫ T_c tanh(ω_slip/ω_s) ω_slip dt; momentum is conserved."""
    m = Machine(name="slip", inertias=(Inertia(name="a", inertia=1.0), Inertia(name="b", inertia=2.0)),
                clutches=(Clutch(name="c", between=("a", "b"), capacity=5.0, slip_speed=0.01),))
    t, w = _run_from(m, {"a": 10.0}, 1.6, [ClutchFriction()])
    ke = 0.5 * (1.0 * w["a"] ** 2 + 2.0 * w["b"] ** 2)
    momentum = 1.0 * w["a"] + 2.0 * w["b"]
    assert_allclose(momentum, 10.0, rtol=1e-9)
    slip = w["a"] - w["b"]
    stop = int(np.argmax(slip < 0.05))  # the slip phase: until 0.05 rad/s (5 slip speeds)
    assert 1.2 < t[stop] < 1.4  # 10 rad/s at (1/1 + 1/2) x 5 N m = 7.5 rad/s^2: 1.33 s
    power = 5.0 * np.tanh(slip[:stop + 1] / 0.01) * slip[:stop + 1]
    work = np.trapezoid(power, t[:stop + 1])  # slip falls linearly: the trapezoid is exact but near the end
    assert_allclose(ke[0] - ke[stop], work, rtol=2e-4)
    # then it sticks: the two turn together at the common speed 10/3
    assert_allclose(w["a"][-1], 10.0 / 3.0, atol=1e-3)


def test_planetary_constraint_holds_in_mujoco():
    """Sun, ring and carrier as bodies, the constraint Z_s w_s + Z_r w_r = (Z_s + Z_r) w_c a tendon equality."""
    p = Planetary(name="ps", sun="sun", ring="ring", carrier="car", sun_teeth=36, ring_teeth=66)
    m = Machine(name="planet", inertias=(Inertia(name="sun", inertia=0.004), Inertia(name="ring", inertia=0.01),
                                         Inertia(name="car", inertia=0.015)), planetaries=(p,))
    t, w = _run_from(m, {"sun": 10.2, "ring": 0.0, "car": 3.6}, 0.1, [])
    res = 36 * w["sun"] + 66 * w["ring"] - 102 * w["car"]
    assert np.max(np.abs(res)) < 1e-6 * 367  # the constraint's residual, relative to 36 x 10.2


def test_road_load_and_engine_map_in_the_kernel():
    """A coasting vehicle decelerates by its road load; an engine on its own accelerates by its map: both
    against the Python laws integrated by scipy (rtol 1e-7)."""
    from scipy.integrate import solve_ivp

    veh = Vehicle(mass=1500.0, wheel_radius=0.3, f0=0.012, fs=0.006, drag_coefficient=0.32, frontal_area=2.2)
    m = Machine(name="coast", inertias=(Inertia(name="vehicle", inertia=veh.inertia),), vehicle=veh)
    t, w = _run_from(m, {"vehicle": 100.0}, 2.0, [RoadLoad()], h=1e-3)
    sol = solve_ivp(lambda _, y: [veh.road_load_torque(y[0] * 0.3) / veh.inertia], (0, t[-1]), [100.0],
                    t_eval=t, rtol=1e-11, atol=1e-11)
    assert_allclose(w["vehicle"], sol.y[0], rtol=1e-7)
    em = EngineMap(at="eng", speeds=(80.0, 300.0, 600.0), rows=(EngineMapRow(throttle=0.0, torque=(20.0, 10.0, -40.0)),
                                                              EngineMapRow(throttle=1.0, torque=(150.0, 200.0, 100.0))),
                   throttle=0.8)
    m = Machine(name="engine", inertias=(Inertia(name="eng", inertia=0.2),), engine_map=em)
    t, w = _run_from(m, {"eng": 100.0}, 1.0, [EngineDrive()], h=1e-4)
    sol = solve_ivp(lambda _, y: [em.torque(y[0]) / 0.2], (0, t[-1]), [100.0], t_eval=t, rtol=1e-11, atol=1e-11,
                    max_step=1e-3)
    assert_allclose(w["eng"], sol.y[0], rtol=1e-7)  # the map's kinks: RK4 and LSODA agree to 1e-8 here


def test_cvt_runs_short(tmp_path):
    """The studies on a shortened run (8 s): the summary's keys, the clutch change, the cases' ordering."""
    from vproto.studies import cvt

    m = vproto.load("cvt_powertrain")
    m = replace(m, cvt_runs=replace(m.cvt_runs, duration=8.0, window=0.5, settle=0.3, throttle_map=()))
    res = cvt.cvt_study(m, paper_form=False)
    s = res.summary
    assert s["clutch_change_s"] == 5.5 and s["clutch_change_end_s"] == 6.0
    assert set(s["min_damping_ratio"]) == set(s["roller_growth_ratio"]) == set(cvt.CASES)
    # without the engine's speed slope every frozen point is damped (the paper's elements cannot self-excite),
    # low damping least
    free = s["min_damping_ratio_without_engine_slope"]
    assert 0 < free["low_damping"] < free["nominal"]
    # with it the ~2 Hz shuffle mode's damping goes negative early in the run, while the engine turns on the
    # rising part of the 80 % map (800 - 1500 rpm: +0.68 N m s/rad, a negative damper)
    for case in ("nominal", "low_damping"):
        d = res.damping[case]
        z = np.array(d["damping_ratios"])
        i, k = np.unravel_index(np.argmin(z), z.shape)
        assert s["min_damping_ratio"][case] == z[i, k] < 0
        assert k == 0 and 1.5 < d["frequencies_hz"][i][k] < 2.5 and 800 < d["engine_speed_rpm"][i] < 1500
        assert np.array(d["damping_ratios_without_engine_slope"])[i, k] > 0
    assert set(s["critical_damping_scale"]) == set(cvt.CASES)
    assert all(math.isfinite(g) and g > 0 for g in s["roller_growth_ratio"].values())
    assert 40.0 < s["vehicle_speed_at_clutch_change_km_h"] < 90.0
    # the roller's oscillation is the firing harmonics' forced response where no clutch slips (the study's
    # stick twin; rtol 5 %: 1.5 % measured, the window-centre engine speed and the decaying transient of the
    # change), and where clutch2 slips (low damping: the harmonic's resonance asks more than its capacity)
    # the friction holds the roller well below the linear response
    lin = res.forced["nominal"]
    keep = [i for i, t in enumerate(lin["time_s"]) if t > 6.8 and not lin["slipping"][i]]
    assert len(keep) >= 3
    assert_allclose(np.take(lin["predicted_rms_rad_s"], keep), np.take(lin["measured_rms_rad_s"], keep), rtol=0.05)
    low = res.forced["low_damping"]
    late = [i for i, t in enumerate(low["time_s"]) if t > 7.0]
    assert late and all("clutch2" in low["slipping"][i] for i in late)
    assert all(low["measured_rms_rad_s"][i] < 0.6 * low["predicted_rms_rad_s"][i] for i in late)
    assert s["predicted_roller_growth_ratio"]["low_damping"] is None  # not linear: slipping in its windows
