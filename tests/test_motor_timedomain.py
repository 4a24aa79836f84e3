"""The induction motor inside the MuJoCo time domain against the reference integration."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vproto.controllers import induction_motor as im
from vproto.model.machine import Inertia, Machine, Shaft
from vproto.sim.runtime import InductionMotor, LoadTorque, SimConfig, simulate

pytestmark = pytest.mark.mujoco

PARAMS = im.InductionMotorParams.from_nameplate(2.4e6, 371.0, 16, 50.0, 6000.0, 2.3, 0.88, 5.5,
                                                efficiency=0.965, power_factor=0.84)


def single_inertia(J: float) -> Machine:
    # a rigid-ish shaft to a small tail inertia: MuJoCo needs a train; the tail adds 1 kg m² to J
    return Machine(name="single", inertias=(Inertia(name="motor", inertia=J - 1.0), Inertia(name="tail", inertia=1.0)),
                   shafts=(Shaft(name="s", between=("motor", "tail"), stiffness=2e7, damping=1e3),))


def test_dol_start_matches_reference_integration():
    """MuJoCo (RK4, fluxes as activations) vs scipy LSODA on the same dq model: the speed curves agree to
    the integrators' errors (RK4 at 1e-4 s on the 50 Hz electrical dynamics: (ωh)⁴/120 ~ 1e-8)."""
    J, c0 = 8200.0, 0.3 * PARAMS.rated_torque
    r = simulate(single_inertia(J), SimConfig(rpm=0.0, duration=6.0, start="rest", timestep=1e-4),
                 controllers=[InductionMotor(at="motor", params=PARAMS), LoadTorque(at="motor", constant=c0)])
    _, w_ref, _ = im.start_up(PARAMS, J, lambda w: c0 * np.tanh(w / 0.01), 6.0, t_eval=r.time)
    assert_allclose(r["node/motor/speed"], w_ref, rtol=0, atol=1e-6 * PARAMS.synchronous_speed)
    assert r["node/motor/speed"][-1] > 0.98 * PARAMS.synchronous_speed


def test_kloss_start_follows_the_steady_curve():
    """With the Kloss option the run-up time equals the quadrature ∫ J dω / (T_kloss − T_load) (rtol 1e-3).

    (Kloss through the breakdown point starts with only ~0.2 × rated torque, so the load is light.)"""
    from scipy.integrate import quad

    J, c0 = 2000.0, 0.05 * PARAMS.rated_torque
    tb, sb = im.breakdown(PARAMS)
    ws = PARAMS.synchronous_speed
    r = simulate(single_inertia(J), SimConfig(rpm=0.0, duration=5.0, start="rest", timestep=1e-4),
                 controllers=[InductionMotor(at="motor", params=PARAMS, kloss=True),
                              LoadTorque(at="motor", constant=c0)])
    w = r["node/motor/speed"]
    target = 0.9 * ws
    t90 = float(np.interp(target, w, r.time))

    def rate(x):
        s = 1.0 - x / ws
        return J / (float(im.kloss_torque(s, tb, sb)) - c0 * np.tanh(x / 0.01))

    t_quad = quad(rate, 0.0, target, limit=200)[0]
    assert_allclose(t90, t_quad, rtol=1e-3)


def test_supply_cut_coasts_down_and_torque_vanishes():
    """Running at rated slip, the supply is cut at 0.5 s: the air-gap torque is zero afterwards and the
    train decelerates by the load alone: ω(t) = ω0 − c0 t / J (friction constant)."""
    J, c0 = 2000.0, 0.2 * PARAMS.rated_torque
    s_op = 0.004
    r = simulate(single_inertia(J), SimConfig(rpm=(1 - s_op) * PARAMS.synchronous_speed_rpm, duration=1.5,
                                             start="rigid", timestep=1e-4),
                 controllers=[InductionMotor(at="motor", params=PARAMS, initial_slip=s_op,
                                             events=((0.0, "on"), (0.5, "off"))),
                              LoadTorque(at="motor", constant=c0)])
    t = r.time
    w = r["node/motor/speed"]
    after = t > 0.6
    slope = np.polyfit(t[after], w[after], 1)[0]
    assert_allclose(slope, -c0 / J, rtol=2e-3)


def test_coast_down_energy_balance():
    """After the supply is cut, kinetic energy lost = friction work + energy dissipated in the shaft damping
    (+ the change of elastic energy): ∫ (c0 ω + c_s (Δω)²) dt by the trapezoid rule on 2 kHz samples
    (relative quadrature error ~ (Δt/T)², T the shortest time scale here, the 30 Hz shaft mode: ~4e-4)."""
    J1, J2, k, c = 1500.0, 500.0, 2.0e6, 800.0
    m = Machine(name="two_mass", inertias=(Inertia(name="motor", inertia=J1), Inertia(name="load", inertia=J2)),
                shafts=(Shaft(name="coupling", between=("motor", "load"), stiffness=k, damping=c),))
    c0 = 0.15 * PARAMS.rated_torque
    s_op = 0.004
    r = simulate(m, SimConfig(rpm=(1 - s_op) * PARAMS.synchronous_speed_rpm, duration=2.0, start="rigid",
                              timestep=1e-4),
                 controllers=[InductionMotor(at="motor", params=PARAMS, initial_slip=s_op,
                                             events=((0.0, "on"), (0.5, "off"))),
                              LoadTorque(at="load", constant=c0)])
    t = r.time
    sel = t >= 0.55
    w1, w2 = r["node/motor/speed"][sel], r["node/load/speed"][sel]
    tw = r["shaft/coupling/twist"][sel]
    E = 0.5 * J1 * w1**2 + 0.5 * J2 * w2**2 + 0.5 * k * tw**2
    friction = c0 * np.tanh(w2 / 0.01) * w2
    dissipated = c * (w1 - w2) ** 2
    lost = E[0] - E[-1]
    work = np.trapezoid(friction + dissipated, t[sel])
    assert_allclose(lost, work, rtol=2e-3)


def test_stator_reaction_on_a_mounted_frame():
    """[motor] stator = "frame" with a [[mount]]: the frame carries −T. In steady running its mean angle is
    −T_load / k_mount (the motor's mean torque equals the load), and the lumped twin has the frame's own
    mode sqrt(k/J) next to the train's."""
    from vproto.lumped.twin import LumpedTwin
    from vproto.model.kinds.mount import Mount

    J1, J2, Jf, kf = 1500.0, 500.0, 4000.0, 4.0e7
    m = Machine(name="framed", inertias=(Inertia(name="motor", inertia=J1), Inertia(name="load", inertia=J2),
                                         Inertia(name="frame", inertia=Jf)),
                shafts=(Shaft(name="coupling", between=("motor", "load"), stiffness=2e6, damping=800.0),),
                elements=(Mount(at="frame", stiffness=kf, damping=2e4),))
    f = LumpedTwin.from_machine(m).modes().frequencies_hz
    assert np.min(np.abs(f - np.sqrt(kf / Jf) / (2 * np.pi))) < 1e-9 * f.max()
    c0 = 0.5 * PARAMS.rated_torque
    s_op = 0.0055
    r = simulate(m, SimConfig(rpm=(1 - s_op) * PARAMS.synchronous_speed_rpm, duration=3.0, start="periodic",
                              timestep=1e-4),
                 controllers=[InductionMotor(at="motor", params=PARAMS, initial_slip=s_op, stator="frame"),
                              LoadTorque(at="load", constant=c0)])
    late = r.time > 2.0
    assert_allclose(np.mean(r["node/frame/angle"][late]), -c0 / kf, rtol=2e-2)
    assert abs(np.mean(r["node/frame/speed"][late])) < 1e-4  # it vibrates (~1e-3 rad/s) but does not turn
