"""Sources of negative damping in the linearisation, against the time domain (issue 25).

* An engine whose torque rises with speed is a negative damper ``c = −∂T/∂ω`` at its node: the lumped twin
  linearises ``[engine_map]`` about its operating point.
* A slipping clutch whose friction falls with the sliding speed (judder) is a negative damper
  ``c = N F_n r_m² dμ/dv`` (``slip_damping``) between its nodes: the twin's ``state = "slipping"``.

On generated trains with both signs of a flexible mode's net damping, the MuJoCo run's envelope grows or
decays as ``exp(Re λ t)`` with ``λ`` the twin's eigenvalue (``Re λ = −ζω``), to 1e-3 in the exponent
(measured: 3e-5 at most): the laws are linear across the swing, so the only differences are RK4's and the
sampled peaks' (a peak read at a step of 50 µs is low by at most ``(ω h/2)²/2`` = 7e-5 at 77 Hz).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose
from scipy.optimize import brentq
from scipy.signal import find_peaks

from vproto import Damper, Inertia, LumpedTwin, Machine, Shaft
from vproto.model.driveline import EngineMap, EngineMapRow
from vproto.sim.elements.engine import EngineDrive


def engine_train(rng: np.random.Generator, slope: float, w0: float, torque: float) -> Machine:
    """Engine ``eng`` — shaft — load ``load`` with a damper to ground that absorbs the engine's torque at
    ``w0``; the map linear in speed over ``[w0/2, 3 w0/2]`` with ``slope`` [N m s/rad] through ``torque`` at
    ``w0``."""
    j1, j2 = rng.uniform(0.05, 0.2), rng.uniform(0.8, 3.0)  # the engine swings most in the flexible mode
    k, cs = rng.uniform(2e3, 2e4), rng.uniform(0.0, 0.2)
    speeds = (0.5 * w0, 1.5 * w0)
    row = (torque - 0.5 * w0 * slope, torque + 0.5 * w0 * slope)
    em = EngineMap(at="eng", speeds=speeds, rows=(EngineMapRow(throttle=1.0, torque=row),), throttle=1.0, speed=w0)
    return Machine(name="engine_train", inertias=(Inertia(name="eng", inertia=j1), Inertia(name="load", inertia=j2)),
                   shafts=(Shaft(name="s", between=("eng", "load"), stiffness=k, damping=cs),),
                   elements=(Damper(at="load", damping=torque / w0),), engine_map=em)


def flexible_eigenvalue(m: Machine) -> complex:
    tw = LumpedTwin.from_machine(m)
    n = tw.M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(tw.M, tw.K), -np.linalg.solve(tw.M, tw.C)]])
    lam = scipy.linalg.eigvals(A)
    return complex(max((x for x in lam if x.imag > 1e-6), key=lambda x: x.imag))


def run_twist(m: Machine, w0: float, duration: float, h: float = 5e-5, *, speeds=None, controllers=None,
              output=lambda q: q[0] - q[1]) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo from every node at ``w0`` (or ``speeds``), untwisted (so the mode rings with the static
    deflection's amplitude): times and ``output(node angles)`` (the shaft's twist) every step."""
    import mujoco

    from vproto.mujoco.build import build_spec
    from vproto.sim import kernel as native
    from vproto.sim.runtime import kernel_plan

    b = build_spec(m, timestep=h, integrator="RK4", driver=True, visuals=False)
    model = b.compile()
    d = mujoco.MjData(model)
    v = [w0] * len(m.node_names) if speeds is None else list(speeds)
    d.qvel[:] = b.qvel(model, np.zeros(len(v)), v)
    mujoco.mj_forward(model, d)
    plan = kernel_plan(m, b, model, [EngineDrive()] if controllers is None else controllers)
    A = b.node_map(model)
    n = int(round(duration / h))
    t, x = np.empty(n), np.empty(n)
    native.install(model, d, plan)
    try:
        for i in range(n):
            mujoco.mj_step(model, d)
            q = A @ d.qpos
            t[i], x[i] = d.time, output(q)
    finally:
        native.uninstall()
    return t, x


def envelope_rate(t: np.ndarray, x: np.ndarray) -> float:
    """Growth rate [1/s] of the oscillation about the twist's mean: a line through log |peaks − mean| (the
    mean from the peaks and troughs, the static twist)."""
    top, _ = find_peaks(x)
    low, _ = find_peaks(-x)
    k = min(len(top), len(low))
    top, low = top[:k], low[:k]
    amp = 0.5 * (x[top] - x[low])
    return float(np.polyfit(0.5 * (t[top] + t[low]), np.log(amp), 1)[0])


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("zeta", [-0.01, 0.01])
def test_engine_slope_growth_equals_the_twins_eigenvalue(seed, zeta):
    rng = np.random.default_rng(100 + seed)
    w0, torque = rng.uniform(80.0, 150.0), rng.uniform(200.0, 400.0)
    base = engine_train(rng, 0.0, w0, torque)

    def z(slope: float) -> float:
        lam = flexible_eigenvalue(engine_train(np.random.default_rng(100 + seed), slope, w0, torque))
        return -lam.real / abs(lam)

    # the slope that gives the flexible mode this damping ratio (positive slope: negative damping)
    slope = brentq(lambda a: z(a) - zeta, -50.0, 50.0)
    m = engine_train(np.random.default_rng(100 + seed), slope, w0, torque)
    assert m.elements[0].damping > slope  # the rigid mode stays stable: the load's damping beats the slope
    lam = flexible_eigenvalue(m)
    assert_allclose(-lam.real / abs(lam), zeta, rtol=1e-9)
    cycles = 2 * math.pi / lam.imag
    t, x = run_twist(m, w0, duration=min(40 * cycles, 1.5 / abs(lam.real)))
    keep = t > 3 * cycles  # the rigid mode's start-up transient out of the way
    rate = envelope_rate(t[keep], x[keep])
    assert rate * lam.real > 0  # grows where the twin's damping is negative, decays where positive
    assert_allclose(rate, lam.real, rtol=1e-3)
    assert base.engine_map.slope(w0) == 0.0


def test_the_engine_maps_slope_is_a_damper_of_its_sign():
    """``−∂T/∂ω`` of the bilinear map at the operating point: the segment's slope, interpolated across the
    throttle rows, 0 outside the map (clamped), as the twin's damper at the engine node."""
    em = EngineMap(at="eng", speeds=(100.0, 200.0, 400.0),
                   rows=(EngineMapRow(throttle=0.2, torque=(50.0, 40.0, 0.0)),
                         EngineMapRow(throttle=1.0, torque=(200.0, 260.0, 240.0))), throttle=0.6, speed=150.0)
    # at 0.6: halfway between the rows' slopes, -0.1 and 0.6 N m s/rad (first segment)
    assert_allclose(em.slope(150.0), 0.25, rtol=1e-14)
    assert_allclose(em.slope(300.0, throttle=1.0), -0.1, rtol=1e-14)
    assert em.slope(50.0) == em.slope(450.0) == 0.0
    m = Machine(name="e", inertias=(Inertia(name="eng", inertia=0.3), Inertia(name="load", inertia=1.0)),
                shafts=(Shaft(name="s", between=("eng", "load"), stiffness=1e4),), engine_map=em)
    tw = LumpedTwin.from_machine(m)
    assert_allclose(tw.C[0, 0], -0.25, rtol=1e-14)  # the rising torque: negative damping
    off = LumpedTwin.from_machine(replace(m, engine_map=replace(em, linearised=False)))
    assert off.C[0, 0] == 0.0


def judder_rig(rng: np.random.Generator, zeta: float) -> tuple[Machine, float]:
    """A drum (1e4 kg m², the input at ``omega``) drives a disc on a mount spring through a slipping clutch
    whose kinetic torque's slope gives the disc's mode the damping ratio ``zeta`` with the mount's damper:
    ``c_m + slip_damping = 2 ζ sqrt(k J)``."""
    from vproto import Mount
    from vproto.model.driveline import Clutch

    j, k, cm = rng.uniform(0.05, 0.5), rng.uniform(1e3, 2e4), rng.uniform(0.0, 0.5)
    cs = 2.0 * zeta * math.sqrt(k * j) - cm
    capacity = rng.uniform(20.0, 80.0)
    clutch = Clutch(name="c", between=("drum", "disc"), capacity=capacity, state="slipping",
                    slip_speed=0.05, slip_damping=cs)
    # a slip speed where the falling friction keeps half its torque (and ten times the disc's swing)
    m = Machine(name="judder", inertias=(Inertia(name="drum", inertia=1e4), Inertia(name="disc", inertia=j)),
                clutches=(clutch,), elements=(Mount(at="disc", stiffness=k, damping=cm),))
    omega = float(rng.uniform(60.0, 150.0))
    return m, min(omega, 0.5 * capacity / abs(cs)) if cs < 0 else omega


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("zeta", [-0.01, 0.01])
def test_clutch_judder_growth_equals_the_twins_eigenvalue(seed, zeta):
    from vproto.sim.elements.clutch import ClutchFriction

    m, omega = judder_rig(np.random.default_rng(200 + seed), zeta)
    assert zeta > 0 or m.clutches[0].slip_damping < 0  # negative damping needs friction falling with the speed
    lam = flexible_eigenvalue(m)
    j, k = m.inertias[1].inertia, m.elements[0].stiffness
    assert_allclose(-lam.real / abs(lam), zeta, rtol=1e-4)  # the drum is nearly ground: the disc on its mount
    assert_allclose(abs(lam), math.sqrt(k / j), rtol=1e-4)
    cycles = 2 * math.pi / lam.imag
    t, x = run_twist(m, 0.0, duration=min(40 * cycles, 1.5 / abs(lam.real)), speeds=[omega, 0.0],
                     controllers=[ClutchFriction()], output=lambda q: q[1])
    keep = t > 2 * cycles  # the stick spring's first millisecond out of the way
    rate = envelope_rate(t[keep], x[keep])
    assert rate * lam.real > 0  # grows where the friction falls with the sliding speed enough, decays else
    assert_allclose(rate, lam.real, rtol=1e-3)


def test_the_twin_takes_a_slipping_clutch_as_its_slope():
    from vproto.model.driveline import Clutch

    c = Clutch(name="c", between=("a", "b"), capacity=50.0, state="slipping", slip_damping=-0.7)
    m = Machine(name="two", inertias=(Inertia(name="a", inertia=1.0), Inertia(name="b", inertia=2.0)), clutches=(c,),
                shafts=(Shaft(name="s", between=("a", "b"), stiffness=1e3),))
    assert_allclose(LumpedTwin.from_machine(m).C, [[-0.7, 0.7], [0.7, -0.7]], rtol=0)
    for state in ("open", "locked"):
        assert not np.any(LumpedTwin.from_machine(replace(m, clutches=(replace(c, state=state),))).C)
    brake = replace(c, between=("b", "ground"))
    assert_allclose(LumpedTwin.from_machine(replace(m, clutches=(brake,))).C, [[0.0, 0.0], [0.0, -0.7]], rtol=0)


def test_a_linearised_motor_is_its_slip_curves_slope():
    """``[motor] linearised = true``: the twin's damper at the rotor is ``−∂T/∂ω`` of the single-cage circuit's
    steady torque, written out here in closed form (Thevenin: ``T = 3 |V_th|² (R_r/s) / (ω_s |Z_th + R_r/s +
    j X_r|²)``) and differentiated analytically; positive at the rated slip, negative beyond breakdown."""
    import vproto
    from vproto.model.motor import MotorSpec

    c = {"stator_resistance": 0.05, "rotor_resistance": 0.04, "stator_leakage_inductance": 6e-4,
         "rotor_leakage_inductance": 6e-4, "magnetizing_inductance": 0.02}
    mot = MotorSpec(at="rotor", poles=4, frequency=50.0, voltage=400.0, rated_speed=1470 * math.pi / 30,
                    circuit=c, linearised=True)
    we, ws = 2 * math.pi * 50.0, 2 * math.pi * 50.0 / 2
    zs, zm = c["stator_resistance"] + 1j * we * c["stator_leakage_inductance"], 1j * we * c["magnetizing_inductance"]
    vth, zth = (400.0 / math.sqrt(3)) * zm / (zs + zm), zs * zm / (zs + zm)
    xr, rr = we * c["rotor_leakage_inductance"], c["rotor_resistance"]

    def dT_ds(s: float) -> float:  # d/ds of 3|Vth|² (rr/s) / (ws ((Rth + rr/s)² + (Xth + xr)²))
        a, b = zth.real + rr / s, zth.imag + xr
        num, den = rr / s, a * a + b * b
        return 3 * abs(vth) ** 2 / ws * ((-rr / s**2) * den - num * 2 * a * (-rr / s**2)) / den**2

    for rpm in (1470.0, 1300.0, 900.0):
        s = 1 - rpm / 1500.0
        assert_allclose(mot.damping(rpm * math.pi / 30), dT_ds(s) / ws, rtol=1e-6)
    assert mot.damping() > 0 > mot.damping(900 * math.pi / 30)  # stable at rated, unstable past breakdown
    m = Machine(name="driven", inertias=(Inertia(name="rotor", inertia=2.0), Inertia(name="fan", inertia=5.0)),
                shafts=(Shaft(name="s", between=("rotor", "fan"), stiffness=1e5),), motor=mot)
    assert_allclose(LumpedTwin.from_machine(m).C[0, 0], mot.damping(), rtol=1e-15)
    assert not np.any(LumpedTwin.from_machine(replace(m, motor=replace(mot, linearised=False))).C)
    assert vproto.load("compressor_startup").motor.linearised is False  # opt-in: `vproto simulate` holds speed
