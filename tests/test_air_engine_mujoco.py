"""The air engine in MuJoCo (``vproto.mujoco.air_engine``) against closed forms and its own balances.

The physics cores (nozzle, cylinder gas, cam law, valve area) are tested in
``test_air_engine_core.py``; here the assembled mechanism with its kernel is:

* the valve lift follows ``i S(θ) − lash`` up to the deflection of the
  valve train's three penalty contacts, the camshaft follows −θ (timing
  gears), the piston the exact slider-crank formula;
* the mass balance of every cycle closes to rounding, intake = exhaust per
  cycle at steady state;
* a closed adiabatic cylinder stays on its isentrope and does no net work;
* the cycle indicators agree with the recorded samples (∮ p dV, ∫ T dθ);
* the cam reaction torque is the follower force times dS/dθ;
* bad model files and a too-large time step give clear errors;
* the engine starts from rest with its starting torque.

Tolerances are derived in the comments next to each assertion.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from numpy.testing import assert_allclose
from vproto.controllers import air_engine as core

from vproto.results.air_engine import PROBES
from vproto.model.files import loads_machine
from vproto.model.load import load_air_engine
from vproto.sim.air_engine import (
    RK4_LIMIT,
    SAFETY,
    Mechanism,
    check_timestep,
    simulate,
    stiffest_rates,
)
from vproto.assets import example_model
from vproto.errors import ModelError, SimulationError

pytestmark = pytest.mark.mujoco

EPS = np.finfo(float).eps
RPM = math.pi / 30.0
# MuJoCo's soft equality constraints (vproto.mujoco.build: solref (τ, 1), solimp d = 0.9999, τ = 5 dt for
# the slider-crank loop, dt for the timing gears with RK4, gear_solref): in constraint space
# a1 + d (b v + k r) = (1 − d) a0, with k = 1/(d² τ² ζ²), ζ = 1.  A constant unconstrained relative
# acceleration a0 therefore leaves the violation r = (1 − d) a0 / (d k).
D_IMP = 0.9999


def constraint_compliance(h: float, steps: float = 5.0) -> float:
    """Violation per unit unconstrained acceleration [s²] of an equality of time constant ``steps``·``h``."""
    k = 1.0 / (D_IMP**2 * (steps * h) ** 2)
    return (1.0 - D_IMP) / (D_IMP * k)


# ---------------------------------------------------------------------------------------------
# runs shared by the tests (module scope: ~2 s of simulated time in all, plus numba's compilation)
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def engine():
    return load_air_engine(example_model("air_engine"))


@pytest.fixture(scope="module")
def steady(engine):
    """The example spinning near its steady speed (~240 rev/min with its load) for up to 2 s."""
    e = engine.replace(**{"start.speed": 240 * RPM, "start.torque": 0.0})
    r = simulate(e, duration=2.0, until_steady=True, progress=False)
    assert len(r.cycles()) >= 5, "the steady run must hold enough complete cycles"
    return r


def closed_engine(engine, timestep):
    """Valves held shut (lash 5 mm > i H = 3 mm), adiabatic, no load, no friction, spinning at 300 rev/min."""
    return engine.replace(**{
        "start.speed": 300 * RPM, "start.torque": 0.0, "intake_valve.lash": 0.005, "exhaust_valve.lash": 0.005,
        "gas.heat_transfer_coefficient": 0.0, "load.linear": 0.0, "friction.constant": 0.0,
        "friction.viscous": 0.0, "settings.timestep": timestep})


@pytest.fixture(scope="module")
def closed(engine):
    return simulate(closed_engine(engine, 2e-5), duration=0.45, progress=False)


def late_samples(r, n_cycles=2):
    """Sample slice of the last ``n_cycles`` complete cycles (far from the start's transient)."""
    bounds = r.cycle_bounds()
    return slice(bounds[-n_cycles][0], bounds[-1][1])


def tdc_at(r, i0):
    return 2 * math.pi * math.floor(r.theta[i0] / (2 * math.pi))


def cycle_samples(r, y, i0, i1, stride=1):
    """Samples of ``y`` over the cycle (i0, i1) with both ends interpolated at TDC (as ``cycles()`` does)."""
    th0 = tdc_at(r, i0)
    idx = np.arange(i0, i1, stride)
    return np.r_[r._at(y, i0, th0), y[idx], r._at(y, i1, th0 + 2 * math.pi)]


# ---------------------------------------------------------------------------------------------
# 1. valve lift follows the cam law; the camshaft follows the crank
# ---------------------------------------------------------------------------------------------

MAX_P2 = 10.0 / math.sqrt(3.0)  # max |P''(x)| of the 3-4-5 law P = 10x³ − 15x⁴ + 6x⁵ (at x = (3 ∓ √3)/6)


def chain_forces(valve, y_follower, y_valve, psi, acc_follower=0.0):
    """Contact forces (cam, pushrod, rocker→valve) of an open valve train at the follower lift
    ``y_follower``, valve lift ``y_valve``, rocker angle ψ and follower acceleration ``acc_follower``
    (the valve's is i times it, the rocker's ÷ a): the springs of the model (valve and follower
    springs with their preloads, rocker return spring 1 N m/rad, as in vproto.mujoco.air_engine)."""
    i, a = valve.rocker_ratio, valve.pushrod_arm
    f_valve = valve.spring_preload + valve.spring_stiffness * y_valve + valve.valve_mass * i * acc_follower
    m_rocker = valve.rocker_preload + 1.0 * psi + valve.rocker_inertia * acc_follower / (a * math.cos(psi))
    f_push = i * f_valve + m_rocker / (a * math.cos(psi))  # moments about the pivot, arms a cos ψ and b cos ψ
    f_cam = f_push + valve.follower_preload + valve.follower_spring_stiffness * y_follower \
        + valve.follower_mass * acc_follower
    return f_cam, f_push, f_valve


def chain_deflection(valve, forces):
    """Valve-lift loss of the three contacts in series, ``y_v = i (S − δ_cam − δ_push) − lash − δ_valve``
    (exact: the rocker relations are linear in sin ψ), with ``δ = F/k`` each."""
    f_cam, f_push, f_valve = forces
    k = valve.contact_stiffness
    return f_valve / k + valve.rocker_ratio * (f_push + f_cam) / k


def ideal_chain_forces(valve, S, acc_follower=0.0):
    """:func:`chain_forces` at the rigid-chain positions of cam lift S (follower S, valve i S − lash)."""
    return chain_forces(valve, S, valve.rocker_ratio * S - valve.lash, math.asin(S / valve.pushrod_arm),
                        acc_follower)


def static_valve_lift(valve, S):
    """Valve lift of the train at rest on cam lift S with the contacts compressed by their own forces
    (fixed point of δ = F/k; it contracts by ~k_spring/k_contact ≈ 3e-3 per pass)."""
    k, a, b = valve.contact_stiffness, valve.pushrod_arm, valve.valve_arm
    d_cam = d_push = d_valve = 0.0
    for _ in range(8):
        y_f = S - d_cam
        psi = math.asin((y_f - d_push) / a)
        y_v = b * math.sin(psi) - valve.lash - d_valve
        d_cam, d_push, d_valve = (f / k for f in chain_forces(valve, y_f, y_v, psi))
    return y_v


@pytest.mark.parametrize("which, reference", [("intake", 0.0), ("exhaust", math.pi)])
def test_valve_lift_follows_the_cam_law_within_the_contact_compliance(steady, which, reference):
    r = steady
    valve = getattr(r.engine, f"{which}_valve")
    sl = late_samples(r)
    th = r.theta[sl]
    S, _, _ = core.cam_lift(th, valve.timing(reference))
    expected = np.clip(valve.rocker_ratio * S - valve.lash, 0.0, None)
    lift = r.valve_lift[which][sl]
    # Tolerance: the three contacts (cam, pushrod, rocker→valve) are penalty springs k = 5e6 N/m in
    # series; each gives δ = F/k, the two before the rocker amplified by its ratio i.  The largest
    # forces: springs at full lift plus the inertia at the largest cam acceleration
    # H max|P''|/θ_o² ω_max² (both maxima together: an upper bound).  ~1.25e-4 m for the example.
    w_max = float(np.max(r.speed[sl]))
    acc = valve.cam_lift * MAX_P2 / min(valve.rise_angle, valve.return_angle) ** 2 * w_max**2
    bound = chain_deflection(valve, ideal_chain_forces(valve, valve.cam_lift, acc))
    assert_allclose(lift, expected, rtol=0, atol=bound)
    # ... and the tolerance is not loose: on the dwell at full lift the lift is the static lift of the
    # chain compressed by its spring forces.  Tolerance: the deflection under the peak inertia forces
    # alone (~9e-7 m), an upper bound of what the rise leaves behind (S'' = 0 on the dwell, and the
    # ringing is damped at ζ = 0.3); it is < 1 % of the static deflection being checked.
    dwell = S >= valve.cam_lift * (1 - 1e-12)
    assert dwell.sum() > 20
    static = static_valve_lift(valve, valve.cam_lift)
    inertia = bound - chain_deflection(valve, ideal_chain_forces(valve, valve.cam_lift))
    assert inertia < 0.01 * (valve.max_valve_lift - static)
    assert_allclose(lift[dwell], static, rtol=0, atol=inertia)


def test_camshaft_is_geared_to_minus_crank_angle(steady):
    r = steady
    err = r.signal("camshaft") + r.theta
    # Tolerance: the joint equality's violation r = (1 − d) a0/(d k) (constraint_compliance) under the
    # unconstrained relative acceleration a0 ≈ cam torque / camshaft inertia (the crank side, 5000×
    # heavier, is negligible); factor 3 for the dynamic terms b v and a1 ≠ 0.  ~4e-9 rad, far below the
    # issue's 1e-6 rad.
    a0 = np.max(np.abs(r.signal("cam_torque"))) / r.engine.geometry.camshaft_inertia
    tol = 3.0 * constraint_compliance(r.engine.settings.timestep, 1.0) * a0
    assert tol < 1e-7
    assert_allclose(err, 0.0, rtol=0, atol=tol)


# ---------------------------------------------------------------------------------------------
# 5. slider-crank kinematics
# ---------------------------------------------------------------------------------------------


def test_piston_travel_is_the_exact_slider_crank_formula(steady):
    r = steady
    g = r.engine.geometry
    rr, l = g.crank_radius, g.rod_length
    th = r.theta
    exact = (rr + l) - (rr * np.cos(th) + np.sqrt(l * l - (rr * np.sin(th)) ** 2))
    # Tolerance: the connect equality's violation r = (1 − d) a0/(d k) with a0 the unconstrained
    # acceleration of the piston pin relative to the rod's small end: the gas force on the piston
    # body plus the pin's centripetal r ω² (1 + r/l); factor 3 for the rod side and the dynamic
    # terms.  ~1e-8 m: the loop is closed to far below a µm.
    a0 = np.max(np.abs(r.signal("gas_force"))) / g.piston_mass + rr * np.max(r.speed) ** 2 * (1 + rr / l)
    tol = 3.0 * constraint_compliance(r.engine.settings.timestep) * a0
    assert tol < 1e-7
    assert_allclose(r.signal("piston"), exact, rtol=0, atol=tol)
    # the cylinder volume is the clearance plus the swept part of the simulated travel (exact)
    assert_allclose(r.signal("volume"), g.clearance_volume + g.piston_area * r.signal("piston"), rtol=1e-14)


# ---------------------------------------------------------------------------------------------
# 2. mass balance
# ---------------------------------------------------------------------------------------------


def test_cycle_mass_change_is_intake_minus_exhaust_to_rounding(steady):
    r = steady
    h = r.engine.settings.timestep
    act = np.abs(r.act[:, :4])
    for c in r.cycles():
        # m − m_in + m_out is a linear invariant of the gas equations (dm/dt = G_in − G_out from the
        # same evaluation), which RK4 keeps exactly and linear interpolation at TDC too; what is left
        # is the rounding of the three running sums, at most ~4 eps of their size per step over the
        # cycle's steps (the intake and exhaust integrals grow over the run).  ~1e-13 kg vs 2.6e-4 kg.
        n_steps = c.period / h
        tol = 4 * EPS * n_steps * float(np.max(act[:, 0] + act[:, 2] + act[:, 3]))
        assert tol < 1e-9 * c.intake_mass
        assert_allclose(c.mass_change, c.intake_mass - c.exhaust_mass, rtol=0, atol=tol)


def test_intake_equals_exhaust_mass_per_cycle_at_steady_state(steady):
    r = steady
    cyc = r.cycles()
    m = r.signal("mass")
    for k in range(len(cyc) - 3, len(cyc)):
        c = cyc[k]
        i0 = r.cycle_bounds()[k][0]
        m_tdc = r._at(m, i0, tdc_at(r, i0))  # gas trapped at TDC (exhaust shut at 345°, intake not yet open)
        drift = abs(c.mean_speed - cyc[k - 1].mean_speed) / c.mean_speed
        # Tolerance: intake − exhaust = the change of the trapped mass between two TDCs; the trapped
        # state follows the slowly drifting speed (exhaust throttling Δp ~ ω², wall heating time
        # ~ 1/ω: each a fraction of the state), so |Δm_TDC| <= m_TDC · ε · Δω/ω with an elasticity
        # ε = d ln m_TDC / d ln ω below 1 (0.15 measured in this run's transient).  ~1e-4 relative
        # to the intake mass for the last cycles (measured ~2e-5).
        tol = m_tdc * drift
        assert tol < 2e-3 * c.intake_mass
        assert_allclose(c.exhaust_mass, c.intake_mass, rtol=0, atol=tol)


# ---------------------------------------------------------------------------------------------
# 3. closed cylinder: isentrope and no net work
# ---------------------------------------------------------------------------------------------


def isentrope_deviation(r, until=math.inf):
    """Largest relative deviation of p V^k from its start over t <= ``until``."""
    keep = r.t <= until
    pvk = r.signal("pressure")[keep] * r.signal("volume")[keep] ** r.engine.gas.k
    return float(np.max(np.abs(pvk / pvk[0] - 1.0)))


def test_closed_cylinder_follows_the_isentrope(engine, closed):
    r = closed
    # the valves never lift, so not a gram crosses them: exact
    assert np.all(r.valve_lift["intake"] == 0.0) and np.all(r.valve_lift["exhaust"] == 0.0)
    assert_allclose(r.signal("mass"), r.signal("mass")[0], rtol=0, atol=0)
    assert_allclose(r.signal("intake_mass"), 0.0, atol=0)
    assert_allclose(r.signal("exhaust_mass"), 0.0, atol=0)
    assert r.theta[-1] - r.theta[0] > 2 * math.pi  # it went round (compression and expansion)
    # p V^k = const for the adiabatic closed gas: RK4's error only.  Measured 5e-13 (0.25 s) at dt = 2e-5;
    # it falls ~8× per halving of dt (third order: the valve-train contact kinks reach the piston
    # through the gears), so the 1e-10 tolerance is 100× the RK4 error and 1e8× below a leak or the
    # heat transfer of the example (~1e-2 per cycle).
    dev = isentrope_deviation(r)
    assert_allclose(dev, 0.0, atol=1e-10)
    # the deviation is the integrator's: a run at twice the step has at least 4× (2nd order) more
    coarse = simulate(closed_engine(engine, 4e-5), duration=0.25, progress=False)
    assert isentrope_deviation(coarse) > 4.0 * isentrope_deviation(r, until=coarse.t[-1] + 1e-9)


def test_closed_cylinder_does_no_indicated_work_per_cycle(closed):
    r = closed
    g = r.engine.geometry
    p, V = r.signal("pressure"), r.signal("volume")
    gross = np.abs(0.5 * (p[1:] + p[:-1]) * np.diff(V))
    cycles = r.cycles()
    assert cycles
    for (i0, i1), c in zip(r.cycle_bounds(), cycles):
        # ∮ p dV = 0 on the isentrope.  Tolerance: (a) the isentrope's deviation times the gross work
        # ∫|p dV| of the cycle; (b) the linear interpolation of the ∫p dV activation at the two TDCs:
        # there d(∫p dV)/dθ = p V' = 0 and the second derivative is p V''(0) = p A r (1 + r/l), so
        # each end is off by at most Δθ²/8 · p A r (1 + r/l).  ~6e-5 J vs ~4 J gross per cycle.
        interp = sum((r.theta[i] - r.theta[i - 1]) ** 2 / 8 * max(p[i], p[i - 1]) * g.piston_area
                     * g.crank_radius * (1 + g.crank_ratio) for i in (i0, i1))
        tol = isentrope_deviation(r) * float(np.sum(gross[i0 - 1:i1])) + interp
        assert tol < 1e-4 * float(np.sum(gross[i0 - 1:i1]))
        assert_allclose(c.work, 0.0, atol=tol)
        assert c.intake_mass == 0.0 and math.isnan(c.efficiency)  # no air used: no efficiency


# ---------------------------------------------------------------------------------------------
# 4. cycle indicators against the recorded samples
# ---------------------------------------------------------------------------------------------


def trapezoid_work(r, i0, i1, stride=1):
    p = cycle_samples(r, r.signal("pressure"), i0, i1, stride)
    V = cycle_samples(r, r.signal("volume"), i0, i1, stride)
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(V)))


def test_cycle_work_is_the_loop_integral_of_the_samples(steady):
    r = steady
    p, V = r.signal("pressure"), r.signal("volume")
    for (i0, i1), c in zip(r.cycle_bounds(), r.cycles()):
        # c.work is the RK4-integrated ∫ p dV/dt dt (no sampling error); the samples' trapezoid
        # Σ (p_i + p_i+1)/2 ΔV_i has the leading error Σ (h³/12)(p'' V' − p' V'') per panel (Taylor
        # expansion about the panel midpoint), estimated with central differences of the samples.
        # Its magnitude sum bounds the error (~1e-4 J of 13.8 J); the signed sum predicts it, up to
        # higher orders of relative size Δθ/θ_rise ≈ 5e-3/0.79 (< 5 %).
        sl = slice(i0 - 1, i1 + 1)
        pp, VV = p[sl], V[sl]
        term = ((pp[2:] - 2 * pp[1:-1] + pp[:-2]) * 0.5 * (VV[2:] - VV[:-2])
                - 0.5 * (pp[2:] - pp[:-2]) * (VV[2:] - 2 * VV[1:-1] + VV[:-2])) / 12
        trap = trapezoid_work(r, i0, i1)
        assert_allclose(trap, c.work, rtol=0, atol=float(np.sum(np.abs(term))))
        assert_allclose(trap - c.work, float(np.sum(term)), rtol=0.05)
        # O(Δθ²): every second sample quadruples the error (±12 % for the kinks at the valve events)
        ratio = (trapezoid_work(r, i0, i1, 2) - c.work) / (trap - c.work)
        assert_allclose(ratio, 4.0, rtol=0.12)


def test_cycle_indicators_follow_their_definitions(steady):
    r = steady
    e = r.engine
    T = r.signal("temperature")
    exergy_per_kg = e.gas.R * e.supply.temperature * math.log(e.supply.pressure / e.atmosphere)
    for (i0, i1), c in zip(r.cycle_bounds(), r.cycles()):
        # definitions: exact to rounding
        assert_allclose(c.efficiency, c.work / (c.intake_mass * exergy_per_kg), rtol=1e-14)
        assert_allclose(c.ideal_power, c.work / c.period, rtol=1e-14)
        assert_allclose(c.mean_torque, c.work / (2 * math.pi), rtol=1e-14)
        assert_allclose(c.mean_speed, 2 * math.pi / c.period, rtol=1e-14)
        # mean gas temperature = ∫T dθ / 2π (an activation); the samples' trapezoid differs by at most
        # (Δθ²/12) ∫|T''| dθ / 2π (second differences of the samples)
        th = cycle_samples(r, r.theta, i0, i1)
        Ts = cycle_samples(r, T, i0, i1)
        tol = np.sum(np.abs(np.diff(T[i0 - 1:i1 + 1], 2))) / 12 * np.max(np.diff(th)) / (2 * math.pi)
        assert_allclose(np.trapezoid(Ts, th) / (2 * math.pi), c.mean_gas_temperature, rtol=0, atol=tol)
    # an efficiency against the air's isothermal exergy is a fraction (the example's is ~0.72)
    s = r.steady(3)
    assert 0.0 < s.efficiency < 1.0


# ---------------------------------------------------------------------------------------------
# 6. cam reaction torque
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("deg, flank", [(20.0, "intake rise"), (120.0, "intake return"),
                                        (320.0, "exhaust return")])
def test_cam_torque_is_follower_force_times_lift_slope(engine, deg, flank):
    b = Mechanism.of(engine)
    theta = math.radians(deg)
    w = 25.0
    q = b.qpos(theta)
    qv = np.zeros(b.model.nv)
    qv[b.dadr("crank")] = w
    qv[b.dadr("camshaft")] = -w
    pen = 2e-5
    for v in ("intake", "exhaust"):  # both followers pressed 20 µm into their cams, at rest
        q[b.qadr(f"{v}/follower")] -= pen
    act = np.array([1e-4, 300.0, 0.0, 0.0, 0.0, 0.0])
    qfrc, _, out = b.probe(q, qv, act)
    torque = torque_fd = 0.0
    for v, ref, tag in (("intake", 0.0, "in"), ("exhaust", math.pi, "ex")):
        valve = getattr(engine, f"{v}_valve")
        timing = valve.timing(ref)
        S, dS, _ = core.cam_lift(theta, timing)
        # follower force: the penalty law k δ + c δ' with δ = S(θ) − y_f, δ' = S' ω (follower at rest)
        k = valve.contact_stiffness
        c = 2 * valve.contact_damping_ratio * math.sqrt(k * valve.follower_mass)
        gap = S - q[b.qadr(f"{v}/follower")]
        f = out[PROBES.index(f"cam_force_{tag}")]
        assert_allclose(f, k * gap + c * dS * w, rtol=1e-12)  # rounding of the 20 µm gap (S ~ 1e-3)
        # generalised force on the camshaft: −F ∂δ/∂q_cam, the derivative by central differences of the
        # cam law (error S''' ε²/6 and rounding eps S/ε: < 1e-9 relative at ε = 1e-6 rad)
        eps = 1e-6
        ddelta = (core.cam_lift(theta - eps, timing)[0] - core.cam_lift(theta + eps, timing)[0]) / (2 * eps)
        torque_fd += -f * ddelta
        torque += f * dS
        if flank.startswith(v):
            assert abs(dS) > 1e-3 and f > 40.0  # on the flank: a real torque
    # the probe: F S' summed over the two cams, exact to rounding; the generalised force on the
    # camshaft joint is the same (virtual work of the gap), to the finite differences' accuracy
    assert_allclose(out[PROBES.index("cam_torque")], torque, rtol=1e-14)
    assert_allclose(qfrc[b.dadr("camshaft")], torque_fd, rtol=1e-7)
    assert torque != 0.0


# ---------------------------------------------------------------------------------------------
# 7. bad input
# ---------------------------------------------------------------------------------------------

CYL = "[[air_cylinder]] 'cylinder'"
BAD_FILES = {
    "negative bore": ('bore = "52 mm"', 'bore = "-52 mm"', CYL, "bore", "'-52 mm'", "> 0"),
    "unknown field": ('[[air_cylinder]]\n', '[[air_cylinder]]\nbore_diameter = "52 mm"\n', CYL, "bore_diameter",
                      "'bore_diameter'", "one of the fields"),
    "duration < rise": ('duration = "100 deg"', 'duration = "30 deg"', "[[air_valve]] 'intake'", "duration",
                        "'30 deg'", ">= rise_angle (45 deg)"),
    "wrong dimension": ('stroke = "50 mm"', 'stroke = "50 kg"', CYL, "stroke", "'50 kg'",
                        "a length [m]"),
    "unknown unit": ('clearance_volume = "12 cm^3"', 'clearance_volume = "12 blorbs"', CYL,
                     "clearance_volume", "'12 blorbs'", "a volume with a unit"),
}


@pytest.mark.validation
@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_model_file_gives_a_clear_model_error(tmp_path, case):
    old, new, table, fld, given, allowed = BAD_FILES[case]
    text = example_model("air_engine").read_text()
    assert text.count(old) == 1
    path = tmp_path / "bad_engine.toml"
    path.write_text(text.replace(old, new))
    with pytest.raises(ModelError) as info:
        load_air_engine(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: {table}: field '{fld}': expected ")
    assert allowed in msg and msg.endswith(f"got {given}")
    assert (info.value.file, info.value.element, info.value.field) == (str(path), table, fld)
    # the same through the text loader
    with pytest.raises(ModelError, match=re.escape(f"x.toml: {table}: field '{fld}'")):
        loads_machine(path.read_text(), file="x.toml")


def hand_rates(e):
    """Stiffest rates by hand: contact ω = sqrt(k/m) with the reduced masses of the two bodies
    (rocker inertia I seen at an arm x as I/x²), ×sqrt(1 + ζ²) for the damped pair; the gas filling
    rate as the slope dṗ/dp of the pressure equation of a rigid, adiabatic clearance volume filling
    through the full intake opening (ṗ = R (T ṁ + m Ṫ)/V from the gas equations; it depends on p
    alone there, ṗ = k R T_s G(p)/V), by central differences in the nozzle law's linearised band."""
    v = e.intake_valve
    red = lambda m1, m2: m1 * m2 / (m1 + m2)
    masses = [v.follower_mass, red(v.follower_mass, v.rocker_inertia / v.pushrod_arm**2),
              red(v.valve_mass, v.rocker_inertia / v.valve_arm**2), v.valve_mass]
    contact = max(math.sqrt(v.contact_stiffness / m) for m in masses) * math.sqrt(1 + v.contact_damping_ratio**2)
    g, gas = e.geometry, e.gas
    A = v.discharge_coefficient * core.valve_area(v.max_valve_lift, v.diameter, v.seat_angle, v.port_area)
    Ts, Vc = e.supply.temperature, g.clearance_volume

    def pdot(p):
        m = p * Vc / (gas.R * Ts)
        dm, dT, *_ = core.cylinder_derivatives(m, Ts, Vc, 0.0, A, 0.0, (e.supply.pressure, Ts),
                                          (e.exhaust.pressure, e.exhaust.temperature), (Ts, 0.0, 0.0),
                                          (gas.k, gas.R), e.settings.linear_ratio)
        return gas.R * (Ts * dm + m * dT) / Vc

    p0, dp = 0.99 * e.supply.pressure, 1e-4 * e.supply.pressure
    gas_rate = abs(pdot(p0 + dp) - pdot(p0 - dp)) / (2 * dp)  # ṗ is linear in p in the band: exact
    return contact, gas_rate


@pytest.mark.validation
def test_too_large_timestep_is_refused_before_any_step(engine, monkeypatch):
    import mujoco

    contact, gas_rate = hand_rates(engine)
    rates = stiffest_rates(engine)
    # the check's rates are the physical ones: contact by reduced masses (exact formula), gas
    # filling from the gas equations (a straight line in the linearised band: differences exact to
    # rounding, eps p/Δp ~ 1e-12)
    assert_allclose(max(v for n, v in rates.items() if "gas" not in n), contact, rtol=1e-12)
    assert_allclose(rates["intake gas flow"], gas_rate, rtol=1e-9)
    h_ok = SAFETY * RK4_LIMIT / max(contact, gas_rate)

    steps = []
    monkeypatch.setattr(mujoco, "mj_step", lambda *a, **k: steps.append(a))
    bad = engine.replace(**{"settings.timestep": 2e-4})
    with pytest.raises(SimulationError) as info:
        simulate(bad, duration=0.01, progress=False)
    assert steps == []
    msg = str(info.value)
    assert str(engine.source) in msg and "timestep 0.0002 s" in msg and "remedy" in msg
    m = re.search(r"remedy: timestep <= ([0-9.eE+-]+) s", msg)
    assert m, msg
    assert_allclose(float(m.group(1)), h_ok, rtol=5e-3)  # printed with 3 significant digits
    check_timestep(engine, 0.99 * h_ok)  # the remedy works
    with pytest.raises(SimulationError):
        check_timestep(engine, 1.01 * h_ok)


# ---------------------------------------------------------------------------------------------
# 8. start from rest
# ---------------------------------------------------------------------------------------------


def test_engine_starts_from_rest_with_its_starting_torque(engine):
    e = engine
    assert e.start.speed == 0.0 and e.start.torque > 0
    r = simulate(e, duration=1.2, progress=False)
    # first sample after t = 0: at rest the gas is at ambient (no gas force), friction tanh(0) = 0,
    # the contacts unloaded, so the crank starts with M_start / J_train (the piston and rod add
    # m (dx/dθ)² ~ 1e-5 of it at 10°).  Tolerance: the intake train's reaction F S' at the start angle,
    # which builds up within a contact period (~0.1 ms; F from the springs, ~0.25 N m = 8 % of
    # M_start; the exhaust sits on its base circle), plus 1 % for the intake's filling in 0.2 ms.
    valve = e.intake_valve
    S0, dS0, _ = core.cam_lift(e.start.angle, valve.timing(0.0))
    assert valve.rocker_ratio * S0 > valve.lash  # the intake is open at the start angle
    reaction = ideal_chain_forces(valve, S0)[0] * dS0
    assert_allclose(core.cam_lift(e.start.angle, e.exhaust_valve.timing(math.pi))[1], 0.0, atol=0)
    alpha = r.speed[1] / r.t[1]
    assert_allclose(alpha, e.start.torque / e.geometry.crank_train_inertia, rtol=reaction / e.start.torque + 0.01)
    # the starting torque acts exactly while t < duration (the sample at t = duration may show either)
    st = r.signal("start_torque")
    h_rec = e.settings.record_interval
    assert_allclose(st[r.t < e.start.duration - 0.5 * h_rec], e.start.torque, rtol=0)
    assert_allclose(st[r.t > e.start.duration + 0.5 * h_rec], 0.0, atol=0)
    # the engine runs on its own air: complete cycles, positive and rising mean speed after the torque
    cyc = r.cycles()
    assert len(cyc) >= 2
    speeds = np.array([c.mean_speed for c in cyc])
    assert np.all(speeds > 0) and np.all(np.diff(speeds) > 0)
    assert cyc[0].start > e.start.duration  # the first TDC is passed on air, after the torque stopped
    assert np.all(r.speed[r.t > e.start.duration] > 0)
    assert all(c.work > 0 for c in cyc)


def test_starting_torque_acts_for_its_duration_whatever_the_record_interval(engine):
    # Same steps, same physics; only the recording differs (0.2 ms divides 10 ms, 8 ms does not), and
    # recording does not touch the state (the probes run on copies): the crank speed at 24 ms, a
    # common record time, must agree to rounding.  With the torque on until the 16 ms record instead
    # of 10 ms, it is 6 ms · M/J ≈ 0.18 rad/s too fast.
    e = engine.replace(**{"start.duration": 0.010})
    fine = simulate(e, duration=0.024, progress=False)
    coarse = simulate(e.replace(**{"settings.record_interval": 0.008}), duration=0.024, progress=False)
    i = int(np.argmin(np.abs(fine.t - 0.024)))
    j = int(np.argmin(np.abs(coarse.t - 0.024)))
    assert abs(fine.t[i] - 0.024) < 1e-9 and abs(coarse.t[j] - 0.024) < 1e-9
    assert_allclose(coarse.speed[j], fine.speed[i], rtol=1e-9)


@pytest.mark.validation
def test_temperature_without_a_space_reads_like_other_quantities(tmp_path):
    text = example_model("air_engine").read_text()
    old = 'supply_pressure = "0.24 MPa"       # source: the validation point\'s inlet pressure\n' \
          'supply_temperature = "293.15 K"'
    assert text.count(old) == 1
    path = tmp_path / "engine.toml"
    path.write_text(text.replace(old, old.replace('"0.24 MPa"', '"0.24MPa"').replace('"293.15 K"', '"293.15K"')))
    e = load_air_engine(path)
    assert_allclose([e.supply.pressure, e.supply.temperature], [0.24e6, 293.15], rtol=1e-15)


def test_run_ends_at_the_requested_duration(engine):
    # the records are every 10 steps of 20 µs; 24 ms is 120 of them: the last sample is at 24 ms
    # (to the rounding of d.time summed over 1200 steps, ~1e-15 s)
    e = engine.replace(**{"start.torque": 0.0, "start.speed": 20.0})
    r = simulate(e, duration=0.024, progress=False)
    assert_allclose(r.t[-1], 0.024, rtol=0, atol=1e-9)
    assert len(r.t) == 121


def test_the_pv_legend_stands_beside_the_loop(steady):
    """Issue 27: the p-V legend sat inside the loop; it goes beside the axes, clear of the trace."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = steady.plot("pv")
    FigureCanvasAgg(fig).draw()
    ax = fig.axes[0]
    assert ax.get_legend().get_window_extent().x0 >= ax.get_window_extent().x1 - 1
