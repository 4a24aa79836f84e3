"""Compressed-air engine cores (``vproto.controllers.air_engine``) against closed forms.

* nozzle flow: both branches against the formulas of DESIGN §3.4 (to
  rounding), Fliegner's 0.0404 for air, continuity of value and slope at the
  critical ratio, zero flow at equal pressures, reverse flow antisymmetric;
* cylinder gas, integrated with ``solve_ivp`` (tolerances follow its
  ``rtol``): a closed adiabatic cylinder follows ``p V^k = const`` with its
  mass unchanged; a closed rigid vessel relaxes to the wall temperature
  exponentially; adiabatic filling of a rigid tank follows the energy balance
  ``m c_v T = m0 c_v T0 + (m − m0) c_p T_s`` (empty tank: ``T = k T_s``);
  adiabatic discharge (through the exhaust, or backwards through the intake)
  leaves the remaining gas on its isentrope; the first law term by term;
* a whole engine cycle at constant speed (cam laws → valve areas → nozzle
  flows → gas): periodic mass and energy balances and an efficiency below 1;
* cam lift law: lift, velocity and acceleration continuous at every junction,
  0 outside the event, ``i H`` at the top, derivatives consistent, symmetric fall;
* valve area at a hand-computed point; cycle indicators on a loop with a
  closed-form ∮ p dV.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from vproto.controllers import air_engine as ae
from vproto.controllers.air_engine import CamTiming

pytestmark = pytest.mark.analytic

K, R = 1.4, 287.0
CV = R / (K - 1.0)
CP = K * CV
RSTAR = (2.0 / (K + 1.0)) ** (K / (K - 1.0))
NO_WALL = (293.15, 0.0, 0.0)


def choked(A, pu, Tu, k=K, r=R):
    return A * pu * math.sqrt(k / (r * Tu) * (2.0 / (k + 1.0)) ** ((k + 1.0) / (k - 1.0)))


def subsonic(A, pu, Tu, pd, k=K, r=R):
    x = pd / pu
    return A * pu * math.sqrt(2.0 * k / ((k - 1.0) * r * Tu) * (x ** (2.0 / k) - x ** ((k + 1.0) / k)))


# ---------------------------------------------------------------------------------------------
# nozzle flow
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("k", [1.4, 1.3, 1.667])
def test_nozzle_choked_branch_matches_closed_form(k):
    A, Tu = 3.2e-5, 293.15
    assert_allclose(ae.critical_pressure_ratio(k), (2 / (k + 1)) ** (k / (k - 1)), rtol=1e-15)
    for pu in (2.4e5, 1.0e6):
        for frac in (0.0, 0.2, 0.6, 0.9, 1.0):  # of the critical ratio
            g = ae.nozzle_mass_flow(A, pu, Tu, frac * ae.critical_pressure_ratio(k) * pu, k, R)
            assert_allclose(g, choked(A, pu, Tu, k), rtol=1e-12)


@pytest.mark.parametrize("k", [1.4, 1.3, 1.667])
def test_nozzle_subsonic_branch_matches_closed_form(k):
    A, Tu = 3.2e-5, 250.0
    rs = ae.critical_pressure_ratio(k)
    for pu in (2.4e5, 1.0e6):
        for ratio in np.linspace(rs, 1.0, 9)[1:-1]:
            g = ae.nozzle_mass_flow(A, pu, Tu, ratio * pu, k, R)
            assert_allclose(g, subsonic(A, pu, Tu, ratio * pu, k), rtol=1e-12)


def test_choked_air_flow_is_fliegners_formula():
    """Air (k = 1.4, R = 287): G = 0.0404 A p/√T (the coefficient is 0.04042; rtol from its 3 digits)."""
    A, pu, Tu = 1e-4, 1.0e6, 293.15
    assert_allclose(ae.nozzle_mass_flow(A, pu, Tu, 1.0e5, K, R), 0.0404 * A * pu / math.sqrt(Tu), rtol=1.5e-3)


def test_nozzle_flow_continuous_in_value_and_slope_at_critical_ratio():
    A, pu, Tu = 3.2e-5, 6.0e5, 293.15
    g_star = choked(A, pu, Tu)
    assert_allclose(subsonic(A, pu, Tu, RSTAR * pu), g_star, rtol=1e-14)  # the branches meet
    eps = 1e-12
    below = ae.nozzle_mass_flow(A, pu, Tu, RSTAR * (1 - eps) * pu, K, R)
    above = ae.nozzle_mass_flow(A, pu, Tu, RSTAR * (1 + eps) * pu, K, R)
    assert_allclose([below, above], g_star, rtol=1e-12)
    # slope dG/dr: 0 on the choked side, and → 0 from above (maximum of the subsonic bracket):
    # the one-sided difference quotient is O(δ) and G decreases with the back pressure
    g = lambda r: ae.nozzle_mass_flow(A, pu, Tu, r * pu, K, R)
    for d in (1e-3, 1e-4):
        assert g(RSTAR - d) == g_star
        drop = (g_star - g(RSTAR + d)) / (g_star * d)  # −(1/G*) dG/dr over [r*, r* + δ]
        assert 0.0 < drop < 5.0 * d
    r = np.linspace(RSTAR, 1.0, 2001)
    assert np.all(np.diff([g(x) for x in r]) < 0.0)  # strictly falling back-pressure characteristic


def test_zero_flow_at_equal_pressure_and_reverse_flow_antisymmetric():
    A = 2e-5
    assert ae.nozzle_mass_flow(A, 3e5, 293.0, 3e5, K, R) == 0.0
    assert ae.nozzle_mass_flow(A, 3e5, 293.0, 4e5, K, R) == 0.0  # one-way law: no reverse flow
    assert ae.nozzle_mass_flow(0.0, 3e5, 293.0, 1e5, K, R) == 0.0
    g, tu = ae.orifice_flow(A, 3e5, 293.0, 3e5, 250.0, K, R)
    assert g == 0.0 and tu == 293.0
    for p2 in (1e5, 2.5e5):  # choked and subsonic
        g12, t12 = ae.orifice_flow(A, 3e5, 293.0, p2, 250.0, K, R)
        g21, t21 = ae.orifice_flow(A, p2, 250.0, 3e5, 293.0, K, R)
        assert g12 > 0.0 and t12 == 293.0  # upstream = the higher pressure
        assert g21 == -g12 and t21 == 293.0
        assert g12 == ae.nozzle_mass_flow(A, 3e5, 293.0, p2, K, R)


def test_linearised_tail_is_continuous_and_exact_elsewhere():
    A, pu, Tu, rl = 2e-5, 3e5, 293.0, 0.99
    exact = lambda r: ae.orifice_flow(A, pu, Tu, r * pu, Tu, K, R)[0]
    lin = lambda r: ae.orifice_flow(A, pu, Tu, r * pu, Tu, K, R, rl)[0]
    for r in (0.2, 0.7, 0.98, rl):
        assert lin(r) == exact(r)
    assert_allclose(lin(rl + 1e-12), exact(rl), rtol=1e-9)
    assert_allclose(lin(0.995), 0.5 * exact(rl), rtol=1e-12)
    assert lin(1.0) == 0.0


# ---------------------------------------------------------------------------------------------
# cylinder gas
# ---------------------------------------------------------------------------------------------

BORE, STROKE, LAMBDA = 0.052, 0.050, 0.263  # the source's engine (DESIGN §3.4)
CRANK = STROKE / 2
ROD = CRANK / LAMBDA
PISTON = math.pi * BORE**2 / 4
V_CLEAR = 1.5e-5


def volume(theta):
    """Gas volume and dV/dθ of the slider crank (θ = 0 at TDC)."""
    s, c = np.sin(theta), np.cos(theta)
    root = np.sqrt(ROD**2 - (CRANK * s) ** 2)
    x = CRANK * (1 - c) + ROD - root  # piston travel from TDC
    dx = CRANK * s + CRANK**2 * s * c / root
    return V_CLEAR + PISTON * x, PISTON * dx


def test_closed_adiabatic_cylinder_follows_isentrope_and_keeps_its_mass():
    omega = 2 * math.pi * 200 / 60
    m0, T0 = 2.0e-4, 293.15

    def rhs(t, y):
        V, dV = volume(omega * t)
        dm, dT, *_ = ae.cylinder_derivatives(y[0], y[1], V, dV * omega, 0.0, 0.0, (6e5, 293.15),
                                             (1e5, 293.15), NO_WALL, (K, R))
        assert dm == 0.0
        return [dm, dT]

    rtol = 1e-10
    sol = solve_ivp(rhs, (0.0, 2 * 2 * math.pi / omega), [m0, T0], method="DOP853", rtol=rtol, atol=[1e-20, 1e-12],
                    dense_output=True)
    assert sol.success
    t = np.linspace(0, sol.t[-1], 401)
    m, T = sol.sol(t)
    V, _ = volume(omega * t)
    assert np.all(m == m0)
    p = m * R * T / V
    pvk = p * V**K
    assert_allclose(pvk, pvk[0], rtol=100 * rtol)
    assert_allclose(T * V ** (K - 1), T0 * V[0] ** (K - 1), rtol=100 * rtol)
    assert p.max() / p.min() > 5  # it was really compressed and expanded


def test_closed_rigid_vessel_relaxes_to_wall_temperature():
    """m c_v dT/dt = c_t A_h (T_w − T): T = T_w + (T0 − T_w) exp(−t c_t A_h/(m c_v))."""
    m, V, T0, wall = 1e-3, 1e-3, 400.0, (300.0, 80.0, 0.02)
    tau = m * CV / (wall[1] * wall[2])
    rhs = lambda t, y: [ae.cylinder_derivatives(m, y[0], V, 0.0, 0.0, 0.0, (6e5, 293.0), (1e5, 293.0), wall,
                                                (K, R))[1]]
    rtol = 1e-10
    sol = solve_ivp(rhs, (0, 3 * tau), [T0], method="DOP853", rtol=rtol, atol=1e-12, dense_output=True)
    t = np.linspace(0, 3 * tau, 50)
    assert_allclose(sol.sol(t)[0], 300.0 + 100.0 * np.exp(-t / tau), rtol=100 * rtol)


def fill(p0, T0, p_s, T_s, V=1e-4, A=1e-6, t_end=None):
    """Rigid adiabatic tank filled through the intake from the supply (exhaust shut).

    The flow is linearised near equal pressures (``r_lin``): the energy balance holds for any flow
    law, and the exact law's ``sqrt(1 − r)`` end would make the integrator crawl.
    """
    m0 = p0 * V / (R * T0)

    def rhs(t, y):
        dm, dT, *_ = ae.cylinder_derivatives(y[0], y[1], V, 0.0, A, 0.0, (p_s, T_s), (1e5, 293.0), NO_WALL, (K, R),
                                             0.999)
        return [dm, dT]

    t_end = t_end or 5 * V * p_s / (R * T_s) / choked(A, p_s, T_s)
    sol = solve_ivp(rhs, (0, t_end), [m0, T0], method="DOP853", rtol=1e-10, atol=[1e-14 * m0, 1e-9])
    assert sol.success
    m, T = sol.y
    return m, T, m * R * T / V, m0


@pytest.mark.parametrize("p0, T0", [(1e5, 293.15), (2e5, 250.0)])
def test_adiabatic_filling_of_rigid_tank_obeys_energy_balance(p0, T0):
    """m c_v T = m0 c_v T0 + (m − m0) c_p T_s, i.e. T = p / (p0/T0 + (p − p0)/(k T_s)), at every instant."""
    p_s, T_s = 6e5, 293.15
    m, T, p, m0 = fill(p0, T0, p_s, T_s)
    assert_allclose(m * CV * T, m0 * CV * T0 + (m - m0) * CP * T_s, rtol=1e-8)
    assert_allclose(T, p / (p0 / T0 + (p - p0) / (K * T_s)), rtol=1e-8)
    assert_allclose(p[-1], p_s, rtol=1e-6)  # filled up to the supply pressure
    assert T[-1] > T_s  # the flow work heats the tank


def test_adiabatic_filling_of_empty_tank_ends_at_k_times_supply_temperature():
    """Classic: an initially evacuated rigid tank filled adiabatically ends at T = k T_s (any p0 → 0)."""
    p_s, T_s, p0 = 6e5, 293.15, 6e5 * 1e-6
    _, T, _, _ = fill(p0, T_s, p_s, T_s)
    t_closed = p_s / (p0 / T_s + (p_s - p0) / (K * T_s))  # the energy balance with the residue p0
    assert_allclose(T[-1], t_closed, rtol=1e-7)
    assert_allclose(T[-1], K * T_s, rtol=2e-6)  # limit p0 → 0; the residue shifts it by (k − 1) p0/p_s


@pytest.mark.parametrize("through", ["exhaust", "intake backwards"])
def test_adiabatic_discharge_leaves_the_remaining_gas_on_its_isentrope(through):
    V, p0, T0, A = 1e-4, 6e5, 293.15, 1e-5
    m0 = p0 * V / (R * T0)
    back = (1e5, 200.0)  # the back-reservoir's temperature must not enter (outflow carries the tank's)

    def rhs(t, y):
        if through == "exhaust":
            r = ae.cylinder_derivatives(y[0], y[1], V, 0.0, 0.0, A, (6e5, 293.0), back, NO_WALL, (K, R))
            assert r[4] >= 0.0
        else:
            r = ae.cylinder_derivatives(y[0], y[1], V, 0.0, A, 0.0, back, (1e5, 293.0), NO_WALL, (K, R))
            assert r[3] <= 0.0
        return [r[0], r[1]]

    # stopped at 1.2 bar, before the back pressure: the outflow is then one-way (no trial step refills)
    stop = lambda t, y: y[0] * R * y[1] / V - 1.2e5
    stop.terminal = True
    sol = solve_ivp(rhs, (0, 1.0), [m0, T0], method="DOP853", rtol=1e-10, atol=[1e-14 * m0, 1e-9], events=stop)
    assert sol.status == 1
    m, T = sol.y
    p = m * R * T / V
    assert_allclose(p[-1], 1.2e5, rtol=1e-9)
    assert_allclose(T / T0, (p / p0) ** ((K - 1) / K), rtol=1e-8)


def test_cylinder_derivatives_are_the_first_law_term_by_term():
    """d(m c_v T)/dt = Q̇ + c_p T_up,in G_in − c_p T_up,out G_out − p dV/dt, with G from the orifice law."""
    m, T, V, dV = 1.2e-4, 260.0, 6e-5, 3e-3
    supply, exhaust, wall = (6e5, 293.15), (1.01e5, 293.15), (300.0, 120.0, 0.01)
    p = m * R * T / V
    for a_in, a_out in [(2e-5, 0.0), (0.0, 3e-5), (2e-5, 3e-5)]:
        for ps in (6e5, 1.0e5):  # inflow; backflow into the supply
            sup = (ps, supply[1])
            dm, dT, pc, g_in, g_out = ae.cylinder_derivatives(m, T, V, dV, a_in, a_out, sup, exhaust, wall, (K, R))
            assert_allclose(pc, p, rtol=1e-15)
            gi, ti = ae.orifice_flow(a_in, ps, sup[1], p, T, K, R)
            go, to = ae.orifice_flow(a_out, p, T, *exhaust, K, R)
            assert (g_in, g_out) == (gi, go)
            assert ti == (sup[1] if ps > p else T) and to == T
            d_u = CV * (m * dT + T * dm)
            rate = wall[1] * wall[2] * (wall[0] - T) + CP * ti * gi - CP * to * go - p * dV
            assert_allclose(d_u, rate, rtol=1e-12, atol=1e-12 * abs(p * dV))
            assert dm == gi - go


def test_wall_area_of_a_cylinder():
    V = PISTON * 0.03
    assert_allclose(ae.wall_area(V, BORE), 2 * PISTON + math.pi * BORE * 0.03, rtol=1e-14)


# ---------------------------------------------------------------------------------------------
# a whole engine cycle at constant speed
# ---------------------------------------------------------------------------------------------


def test_engine_cycle_at_constant_speed_balances_mass_and_energy():
    """Cams → valve areas → flows → gas over 4 revolutions at 200 rev/min; the last one is periodic.

    Extra states integrate the mass and enthalpy admitted and exhausted, heat and work, so the
    cycle's balances are checked against independent quadratures: m periodic ⇒ ∫G_in = ∫G_out;
    U periodic ⇒ W = H_in − H_out + Q; and η < 1 (second law, wall and supply at ambient).
    """
    omega = 2 * math.pi * 200 / 60
    intake = CamTiming.intake(math.radians(20), math.radians(20), math.radians(70), math.radians(5), 3e-3, 1.3)
    exhaust = CamTiming.exhaust(math.radians(30), math.radians(30), math.radians(200), math.radians(20), 3e-3, 1.3)
    D, alpha = 0.018, math.radians(45)
    port = ae.port_area(0.016, 0.005)
    supply, atm, T_w = (6e5, 293.15), (1.013e5, 293.15), 293.15
    c_t = 60.0

    def rhs(t, y):
        th = omega * t
        V, dV = volume(th)
        a_in = ae.valve_area(ae.cam_lift_core(th, *intake.pack())[0], D, alpha, port)
        a_out = ae.valve_area(ae.cam_lift_packed(th, exhaust.pack())[0], D, alpha, port)
        wall = (T_w, c_t, ae.wall_area(V, BORE))
        dm, dT, p, gi, go = ae.cylinder_derivatives(y[0], y[1], V, dV * omega, a_in, a_out, supply, atm, wall,
                                                    (K, R), 0.999)
        ti = supply[1] if gi >= 0 else y[1]
        to = y[1] if go >= 0 else atm[1]
        return [dm, dT, gi, go, CP * ti * gi, CP * to * go, c_t * wall[2] * (T_w - y[1]), p * dV * omega]

    period = 2 * math.pi / omega
    V0, _ = volume(0.0)
    y0 = [atm[0] * V0 / (R * atm[1]), atm[1], 0, 0, 0, 0, 0, 0]
    sol = solve_ivp(rhs, (0, 4 * period), y0, method="LSODA", rtol=1e-9, atol=[1e-13, 1e-7, 1e-13, 1e-13,
                                                                                1e-8, 1e-8, 1e-8, 1e-8],
                    dense_output=True)
    assert sol.success
    a, b = sol.sol(3 * period), sol.sol(4 * period)
    d = b - a
    m_in, m_out, h_in, h_out, q, w = d[2:]
    assert_allclose(b[0], a[0], rtol=1e-5)  # periodic steady state (the last cycle)
    assert_allclose(m_in - m_out, b[0] - a[0], rtol=1e-6, atol=1e-9 * m_in)
    assert_allclose(m_in, m_out, rtol=1e-5)
    du = CV * (b[0] * b[1] - a[0] * a[1])
    assert_allclose(w, h_in - h_out + q - du, rtol=1e-6)
    assert_allclose(du, 0.0, atol=1e-3 * w)
    # indicators from the sampled last cycle
    t = np.linspace(3 * period, 4 * period, 3601)
    y = sol.sol(t)
    V, _ = volume(omega * t)
    p = y[0] * R * y[1] / V
    ind = ae.cycle_indicators(t, p, V, y[1], m_in, supply, atm[0])
    assert_allclose(ind["work_j"], w, rtol=1e-4)
    assert 0.2 < ind["efficiency"] < 1.0
    assert ind["mean_gas_temperature_k"] < supply[1]  # the expanding air is cooled
    assert ind["ideal_power_w"] > 0


# ---------------------------------------------------------------------------------------------
# cam lift law and valve area
# ---------------------------------------------------------------------------------------------

CAMS = {
    "intake with dwell": CamTiming.intake(math.radians(30), math.radians(25), math.radians(100), math.radians(5),
                                          4e-3, 1.5),
    "exhaust with dwell": CamTiming.exhaust(math.radians(30), math.radians(30), math.radians(124),
                                            math.radians(20), 4e-3, 1.2),
    "no dwell": CamTiming.intake(math.radians(23), math.radians(23), math.radians(46), math.radians(5), 4e-3, 1.0),
    "event across 0": CamTiming(math.radians(40), math.radians(60), math.radians(150), math.radians(-300), 5e-3,
                                1.1, 0.0),
}


def junctions(c: CamTiming):
    o = c.reference - c.advance
    return [o, o + c.rise_angle, o + c.duration - c.return_angle, o + c.duration]


@pytest.mark.parametrize("name", list(CAMS))
def test_cam_lift_velocity_acceleration_continuous_at_every_junction(name):
    c = CAMS[name]
    s_max = c.max_lift
    th_min = min(c.rise_angle, c.return_angle)
    # max |S'|, |S''|, |S'''| of the 3-4-5 law: max |P'| = 30/16, max |P''| = 10/√3, max |P'''| = 60
    bounds = (1.875 * s_max / th_min, 5.7735027 * s_max / th_min**2, 60.0 * s_max / th_min**3)
    scale = (s_max, s_max / th_min, s_max / th_min**2)
    delta = 1e-7
    for tj in junctions(c):
        left = np.array(ae.cam_lift(tj - delta, c))
        right = np.array(ae.cam_lift(tj + delta, c))
        at = np.array(ae.cam_lift(tj, c))
        for q in range(3):
            tol = 2 * delta * bounds[q] + 1e-12 * scale[q]
            assert abs(right[q] - left[q]) <= tol, (name, tj, q)
            assert abs(at[q] - left[q]) <= tol and abs(at[q] - right[q]) <= tol
        # at the junction itself: velocity and acceleration vanish, lift is 0 or i H (to rounding)
        assert min(abs(at[0]), abs(at[0] - s_max)) <= 1e-13 * s_max
        assert abs(at[1]) <= 1e-13 * scale[1] and abs(at[2]) <= 1e-13 * scale[2]


@pytest.mark.parametrize("name", list(CAMS))
def test_cam_lift_zero_outside_event_full_at_top(name):
    c = CAMS[name]
    o, r_end, f_start, close = junctions(c)
    outside = np.linspace(close, o + 2 * np.pi, 200)[1:-1]
    s, ds, d2s = ae.cam_lift(outside, c)
    assert np.all(s == 0) and np.all(ds == 0) and np.all(d2s == 0)
    inside = np.linspace(o, close, 2001)[1:-1]
    s, ds, d2s = ae.cam_lift(inside, c)
    assert np.all(s > 0) and s.max() <= c.max_lift * (1 + 1e-15)
    if f_start > r_end:
        dwell = np.linspace(r_end, f_start, 50)[1:-1]
        assert np.all(ae.cam_lift(dwell, c)[0] == c.max_lift)
    assert_allclose(ae.cam_lift(r_end, c)[0], c.max_lift, rtol=1e-14)
    # rising on the rise, falling on the return, periodic in one crank revolution
    rise = np.linspace(o, r_end, 100)[1:-1]
    fall = np.linspace(f_start, close, 100)[1:-1]
    assert np.all(ae.cam_lift(rise, c)[1] > 0) and np.all(ae.cam_lift(fall, c)[1] < 0)
    assert_allclose(np.array(ae.cam_lift(inside + 2 * np.pi, c)), np.array(ae.cam_lift(inside, c)),
                    rtol=1e-9, atol=1e-12 * c.max_lift)
    assert_allclose([c.opens, c.closes], np.mod([o, close], 2 * np.pi), atol=1e-15)


def test_cam_lift_values_derivatives_and_symmetric_fall():
    c = CamTiming.intake(math.radians(30), math.radians(30), math.radians(110), math.radians(5), 4e-3, 1.5)
    o = -c.advance
    # eq. (11) at a hand point: x = 0.5 → S = i H (10/8 − 15/16 + 6/32) = i H / 2, S' = 30/16 i H / θ_o, S'' = 0
    s, ds, d2s = ae.cam_lift(o + 0.5 * c.rise_angle, c)
    assert_allclose([s, ds], [0.5 * c.max_lift, 1.875 * c.max_lift / c.rise_angle], rtol=1e-14)
    assert abs(d2s) < 1e-12 * c.max_lift / c.rise_angle**2
    # symmetric fall: S(open + u) = S(close − u), S' antisymmetric, S'' symmetric
    u = np.linspace(0, c.rise_angle, 41)
    a = np.array(ae.cam_lift(o + u, c))
    b = np.array(ae.cam_lift(o + c.duration - u, c))
    assert_allclose(b[0], a[0], rtol=1e-9, atol=1e-15)
    assert_allclose(b[1], -a[1], rtol=1e-9, atol=1e-12)
    assert_allclose(b[2], a[2], rtol=1e-9, atol=1e-10)
    # derivatives consistent with central differences (error h² S'''/6 ≈ 1e-9 relative)
    th = np.linspace(o + 1e-3, o + c.duration - 1e-3, 301)
    h = 1e-5
    _, d0, dd0 = ae.cam_lift(th, c)
    sp, dp, _ = ae.cam_lift(th + h, c)
    sm, dm, _ = ae.cam_lift(th - h, c)
    assert_allclose((sp - sm) / (2 * h), d0, atol=1e-7 * c.max_lift / c.rise_angle)
    assert_allclose((dp - dm) / (2 * h), dd0, atol=1e-6 * c.max_lift / c.rise_angle**2)
    # the packed kernel layout is the same law
    assert ae.cam_lift_packed(0.3, c.pack()) == ae.cam_lift(0.3, c)


def test_cam_timing_refuses_a_duration_shorter_than_rise_plus_return():
    with pytest.raises(ValueError, match="field 'duration'"):
        CamTiming.intake(math.radians(30), math.radians(30), math.radians(46), 0.0, 4e-3)
    with pytest.raises(ValueError, match="field 'rise_angle'"):
        CamTiming.intake(0.0, math.radians(30), math.radians(90), 0.0, 4e-3)
    with pytest.raises(ValueError, match="field 'rocker_ratio'"):
        CamTiming.exhaust(0.5, 0.5, 2.0, 0.0, 4e-3, -1.0)


def test_valve_area_at_a_hand_point():
    """D = 30 mm, α = 45°, S = 2 mm: A = π · 2e-3 · (√2/2) · (30e-3 + 1e-3 · 1) = 3.1e-5 √2 π m²."""
    D, alpha = 0.030, math.radians(45)
    a = ae.valve_area(2e-3, D, alpha, math.inf)
    assert_allclose(a, 3.1e-5 * math.sqrt(2) * math.pi, rtol=1e-14)
    assert_allclose(a, 1.3772e-4, rtol=1e-4)
    assert ae.valve_area(0.0, D, alpha, math.inf) == 0.0
    assert ae.valve_area(-1e-4, D, alpha, math.inf) == 0.0
    port = ae.port_area(0.026, 0.006)
    assert_allclose(port, math.pi / 4 * (0.026**2 - 0.006**2), rtol=1e-15)
    assert ae.valve_area(2e-3, D, alpha, port) == a  # below the cap
    assert ae.valve_area(8e-3, D, alpha, port) == port  # capped at the port throat


# ---------------------------------------------------------------------------------------------
# cycle indicators
# ---------------------------------------------------------------------------------------------


def test_cycle_indicators_on_a_closed_form_loop():
    """p = p0 + a sin ωt, V = V0 − b cos ωt: ∮ p dV = π a b.

    The trapezoid polygon Σ ½(p_i + p_i+1)(V_i+1 − V_i) on N equal steps h = 2π/N gives exactly
    π a b sin(h)/h (sum-to-product identities), so it is pinned to rounding, and to π a b at O(h²).
    """
    tau, p0, a, V0, b = 0.3, 4e5, 2e5, 8e-5, 4e-5
    t = np.linspace(0.0, tau, 721)
    w = 2 * np.pi / tau
    p, V = p0 + a * np.sin(w * t), V0 - b * np.cos(w * t)
    T = 250.0 + 30.0 * np.sin(w * t) + 10 * np.cos(2 * w * t)
    m_in, supply, p_atm = 2e-4, (6e5, 293.15), 1.0e5
    ind = ae.cycle_indicators(t, p, V, T, m_in, supply, p_atm)
    h = 2 * np.pi / 720
    assert_allclose(ae.cycle_indicators(t, p, V, T, m_in, supply, p_atm)["work_j"], np.pi * a * b, rtol=h**2 / 6 * 1.01)
    work = np.pi * a * b * np.sin(h) / h
    exergy = m_in * 287.0 * 293.15 * math.log(6.0)
    assert_allclose(ind["work_j"], work, rtol=1e-12)
    assert_allclose(ind["ideal_power_w"], work / tau, rtol=1e-12)
    assert_allclose(ind["air_exergy_j"], exergy, rtol=1e-14)
    assert_allclose(ind["efficiency"], work / exergy, rtol=1e-12)
    assert_allclose(ind["mean_gas_temperature_k"], 250.0, rtol=1e-12)
    assert_allclose(ind["indicated_mean_torque_nm"], work / (2 * np.pi), rtol=1e-12)
    # the loop closes itself when the last sample is left off; the crank-angle average option
    ind2 = ae.cycle_indicators(t[:-1], p[:-1], V[:-1], T[:-1], m_in, supply, p_atm, theta=w * t[:-1])
    assert_allclose(ind2["work_j"], work, rtol=1e-12)
    with pytest.raises(ValueError, match="supply"):
        ae.cycle_indicators(t, p, V, T, m_in, (0.9e5, 293.0), p_atm)
