"""Induction-motor core (``vproto.controllers.induction_motor``) against closed forms.

* the dq machine at a fixed speed, fluxes at their equilibrium, gives exactly
  the equivalent-circuit torque (the same circuit: agreement to rounding);
* the nameplate fit reproduces its own inputs, recovers a known circuit, and
  refuses inconsistent data;
* a single-inertia start-up from the dq model against the quadrature
  ``∫ J dω / (T_steady(ω) − T_load(ω))``: the difference is the electrical
  transient's angular-momentum defect, fixed in size, so its relative effect
  falls as 1/J, and its first-order effect predicts the time shift;
* the switched-on machine at fixed speed: the simulated torque fitted with the
  exact modal form (steady value + line-frequency terms decaying with the
  machine's transient time constants + their products); fitted frequency, time
  constants and steady value against the circuit's closed forms;
* Kloss against the circuit at small slips;
* the events: switching angle, supply cut (stator current zero, rotor flux
  decays with the open-circuit rotor time constant).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import cumulative_trapezoid, quad, solve_ivp
from scipy.optimize import least_squares

from vproto.controllers import induction_motor as im

pytestmark = pytest.mark.analytic

# The class of motor (DESIGN §3.2, seed 001): 16 poles, 50 Hz (375 rev/min synchronous),
# "?.4 MW" legible -> 2.4 MW; 6 kV star; 371 rev/min (1.07 % slip); breakdown 2.3, locked-rotor
# torque 0.88 ("0.88" next to T_Start/T_Rated in the seed), locked-rotor current 5.5; η 0.965, cos φ 0.84.
NAMEPLATE = dict(rated_power=2.4e6, rated_speed_rpm=371.0, poles=16, frequency=50.0, voltage=6000.0,
                 breakdown_torque_ratio=2.3, locked_rotor_torque_ratio=0.88, starting_current_ratio=5.5)
RATED = dict(efficiency=0.965, power_factor=0.84)
ZB = 6000.0**2 / 2.4e6  # per-unit impedance base [ohm]
LB = ZB / (2 * math.pi * 50.0)


@pytest.fixture(scope="module")
def motor():
    """The double-cage fit of the nameplate above."""
    return im.from_nameplate(**NAMEPLATE, **RATED)


@pytest.fixture(scope="module")
def single():
    """A single-cage reference machine on the same base (per unit: Rs 0.01, Rr 0.015, Xls = Xlr 0.08, Xm 3)."""
    return im.InductionMotorParams(Rs=0.01 * ZB, Rr=0.015 * ZB, Lls=0.08 * LB, Llr=0.08 * LB, Lm=3.0 * LB,
                                   poles=16, frequency=50.0, voltage=6000.0, rated_power=2.4e6,
                                   rated_speed_rpm=371.25)


# --------------------------------------------------------------------------- steady torque-slip


@pytest.mark.parametrize("which", ["single", "motor"])
def test_dq_steady_torque_equals_circuit(which, request):
    """Equilibrium of the flux ODE (linear solve) vs the Thevenin closed form, slips 0.001…1 and generating.

    Same circuit, two algebras (4x4 or 6x6 real flux equations vs complex impedances): rounding only;
    measured ≤ 2e-13 relative, asserted 1e-9.  The dq currents (peak) equal √2 × the circuit's RMS current.
    """
    p = request.getfixturevalue(which)
    s = np.r_[np.geomspace(1e-3, 1.0, 61), -0.01, -0.1]
    T_dq = im.dq_steady_torque(p, s)
    T_eq = im.steady_torque(p, s)
    assert_allclose(T_dq, T_eq, rtol=1e-9)
    pk = im.pack(p)
    vd, vq = im.supply_voltage_dq(pk, 0.3)
    for si, Ii in zip(s[::10], im.steady_state(p, s[::10])["stator_current"]):
        psi = im.steady_fluxes(p, (1 - si) * p.synchronous_speed, vd, vq)
        i = im.currents(pk, psi)
        assert math.hypot(i[0], i[1]) == pytest.approx(math.sqrt(2) * Ii, rel=1e-9)
    # motoring positive, generating negative, zero at synchronism
    assert np.all(T_eq[:61] > 0) and np.all(T_eq[61:] < 0)
    assert float(im.steady_torque(p, 0.0)) == 0.0


def test_single_cage_closed_form_is_the_classical_formula(single):
    """steady_torque = 3 V_th² (Rr/s) / (ω_s [(R_th + Rr/s)² + (X_th + X_lr)²]) written out by hand."""
    p = single
    w = p.omega_e
    Zs, Zm = p.Rs + 1j * w * p.Lls, 1j * w * p.Lm
    Vth = abs(p.phase_voltage * Zm / (Zs + Zm))
    Zth = Zs * Zm / (Zs + Zm)
    s = np.geomspace(1e-3, 1, 31)
    T = 3 * Vth**2 * (p.Rr / s) / (p.synchronous_speed * ((Zth.real + p.Rr / s) ** 2 + (Zth.imag + w * p.Llr) ** 2))
    assert_allclose(im.steady_torque(p, s), T, rtol=1e-12)


# --------------------------------------------------------------------------- nameplate fit


def test_from_nameplate_reproduces_its_inputs(motor):
    """Rated torque at rated speed, breakdown, locked-rotor torque and current, power factor: the fit is
    square (7 unknowns, 7 conditions incl. the loss and leakage splits) and converges to rounding (measured ≤ 2e-15); asserted 1e-9."""
    p = motor
    Tn = 2.4e6 / (371.0 * math.pi / 30)
    assert p.rated_torque == pytest.approx(Tn, rel=1e-15)
    assert p.synchronous_speed_rpm == pytest.approx(375.0)
    assert p.rated_slip == pytest.approx(4 / 375)
    st = im.steady_state(p, np.array([p.rated_slip, 1.0]))
    Tb, sb = im.breakdown(p)
    assert st["torque"][0] / Tn == pytest.approx(1.0, rel=1e-9)
    assert Tb / Tn == pytest.approx(2.3, rel=1e-9)
    assert st["torque"][1] / Tn == pytest.approx(0.88, rel=1e-9)
    assert st["stator_current"][1] / st["stator_current"][0] == pytest.approx(5.5, rel=1e-9)
    assert st["power_factor"][0] == pytest.approx(0.84, rel=1e-9)
    assert p.fit.max_residual < 1e-9
    assert p.double_cage and 0.0 < sb < 0.2
    # the assumed loss split holds: stator copper loss = 0.4 (total losses − rotor copper loss)
    p_loss = 2.4e6 * (1 / 0.965 - 1)
    assert st["stator_copper_loss"][0] == pytest.approx(0.4 * (p_loss - st["rotor_copper_loss"][0]), rel=1e-9)
    # per unit it is a plausible large low-speed motor
    pu = dict(Rs=p.Rs / ZB, Rr=p.Rr / ZB, Rr2=p.Rr2 / ZB, Xls=p.Lls / LB, Xlr=p.Llr / LB, Xlr2=p.Llr2 / LB,
              Xm=p.Lm / LB)
    assert 0.003 < pu["Rs"] < 0.02 and 1.5 < pu["Xm"] < 4 and pu["Rr"] > pu["Rr2"]


def test_single_cage_fit_recovers_a_known_circuit(single):
    """Nameplate computed from a single-cage circuit, fitted back (Rs given): the circuit comes back."""
    p = single
    s_r = p.rated_slip
    st = im.steady_state(p, np.array([s_r, 1.0]))
    Tb, _ = im.breakdown(p)
    Tn = float(st["torque"][0])
    P = Tn * p.rated_speed_rpm * math.pi / 30
    q = im.from_nameplate(P, p.rated_speed_rpm, 16, 50.0, 6000.0, Tb / Tn, st["torque"][1] / Tn,
                          st["stator_current"][1] / st["stator_current"][0],
                          power_factor=float(st["power_factor"][0]), rotor="single", stator_resistance=p.Rs)
    for name in ("Rs", "Rr", "Lls", "Llr", "Lm"):
        assert getattr(q, name) == pytest.approx(getattr(p, name), rel=1e-7), name
    assert q.fit.max_residual < 1e-9


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(rotor="single"), "single-cage circuit.*use rotor='double'"),  # deep-bar data, single cage
        (dict(breakdown_torque_ratio=2.0, starting_current_ratio=6.0), "inconsistent with a double-cage"),
        (dict(locked_rotor_torque_ratio=2.5), "exceeds breakdown_torque_ratio"),
        (dict(rated_speed_rpm=376.0), "below the synchronous speed"),
        (dict(breakdown_torque_ratio=4.0, locked_rotor_torque_ratio=3.5, starting_current_ratio=2.5),
         "locked-rotor torque .* needs an air-gap power"),
        (dict(efficiency=0.995), "not more than the rotor copper loss"),
        (dict(poles=15), "even integer"),
    ],
)
def test_inconsistent_nameplate_raises(change, match):
    """Data no circuit of the kind can meet: a ValueError that says why (the single-cage case names the
    residuals and the Kloss estimate of the reachable locked-rotor torque, 0.2 x rated here)."""
    kw = {**NAMEPLATE, **RATED, **change}
    with pytest.raises(ValueError, match=match):
        im.from_nameplate(**kw)


# --------------------------------------------------------------------------- start-up vs quadrature


def _t_cross(t, w, target):
    k = int(np.argmax(w >= target))
    assert k > 0, "target speed not reached"
    return t[k - 1] + (target - w[k - 1]) * (t[k] - t[k - 1]) / (w[k] - w[k - 1])


def test_startup_time_vs_quadrature(motor):
    """Time to 90 % synchronous speed, unloaded compressor (5 % friction + 5 % quadratic), J = 10× and 40×
    the train's 820 kg m² (run-up 3.8 s and 15 s).

    The dq run differs from the quasi-steady quadrature by the electrical transients' angular-momentum
    defect ΔH = ∫ (T_dq − T_steady(ω)) dt: the switch-on oscillation (averages out), the decaying DC
    flux braking the rotor as it leaves standstill, the flux lag behind the steady curve.  ΔH does not
    depend on J here (measured −0.171 and −0.170 T_n s), so the time shift Δt ≈ −∫ δT/T_net dt does not
    either (measured 0.1868 s and 0.1883 s) and the relative difference falls as 1/J (4.89 % → 1.23 %).
    Asserted: rel < 6 % and < 1.5 %; their ratio 4 ± 10 %; the shifts equal within 10 %; and the
    first-order prediction of Δt from the dq run's own torque defect within 1e-3 (measured 5e-5 and
    2e-6: the neglected second order is the speed ripple, (δω/ω)², which falls with J).  (For still
    larger J the rotor leaves standstill after the slow DC flux, τ ≈ 1.8 s, has decayed, the braking
    part of ΔH shrinks and Δt falls: 0.12 s at 160×, 0.045 s at 640×.)
    """
    p = motor
    Tn, ws = p.rated_torque, p.synchronous_speed
    load = lambda w: 0.05 * Tn + 0.05 * Tn * (w / ws) ** 2  # noqa: E731
    target = 0.9 * ws
    rel, shift = [], []
    for J in (8200.0, 32800.0):
        t_quad = quad(lambda w: J / (float(im.steady_torque(p, 1 - w / ws)) - load(w)), 0.0, target,
                      epsabs=0.0, epsrel=1e-11, limit=200)[0]
        t_eval = np.arange(0.0, 1.02 * t_quad + 0.3, 2e-4)
        t, w, T = im.start_up(p, J, load, t_eval[-1], t_eval=t_eval, max_step=0.01)
        t_dq = _t_cross(t, w, target)
        dT = T - im.steady_torque(p, 1 - w / ws)
        Tnet = im.steady_torque(p, 1 - w / ws) - load(w)
        k = int(np.argmax(w >= target))
        predicted = -cumulative_trapezoid(dT[: k + 1] / Tnet[: k + 1], t[: k + 1])[-1]
        assert t_dq - t_quad == pytest.approx(predicted, rel=1e-3)
        rel.append(abs(t_dq - t_quad) / t_quad)
        shift.append(t_dq - t_quad)
    assert rel[0] < 0.06 and rel[1] < 0.015
    assert rel[0] / rel[1] == pytest.approx(4.0, rel=0.1)
    assert shift[1] == pytest.approx(shift[0], rel=0.1)


# --------------------------------------------------------------------------- switch-on transient, modal fit


def _modal_basis(t, lam):
    """Real basis of the exact torque form: constant, e^{λk t}, e^{(λk+λl) t}, e^{(λk+λ̄l) t} (Re, Im)."""
    mus = list(lam)
    for a in range(len(lam)):
        for b in range(a, len(lam)):
            mus += [lam[a] + lam[b], lam[a] + np.conj(lam[b])]
    cols = [np.ones_like(t)]
    for mu in mus:
        e = np.exp(np.outer(t, [mu]))[:, 0]
        cols.append(e.real)
        if abs(mu.imag) > 1e-9 * abs(mu):
            cols.append(e.imag)
    return np.stack(cols, axis=1)


def _modal_fit(t, y, lam0):
    """Variable projection: nonlinear (decay, frequency) per mode, linear amplitudes; returns (λ, const)."""

    def unpack(x):
        return np.array([complex(-x[2 * k], x[2 * k + 1]) for k in range(len(lam0))])

    def res(x):
        B = _modal_basis(t, unpack(x))
        c = np.linalg.lstsq(B, y, rcond=None)[0]
        return B @ c - y

    x0 = np.ravel([[-l.real, l.imag] for l in lam0])
    sol = least_squares(res, x0, x_scale=np.abs(x0), xtol=1e-15, ftol=1e-15, gtol=1e-15)
    lam = np.array([complex(z.real, abs(z.imag)) for z in unpack(sol.x)])  # a mode and its conjugate: same basis
    c = np.linalg.lstsq(_modal_basis(t, lam), y, rcond=None)[0]
    return lam, c[0], np.max(np.abs(sol.fun))


def _simulate_fixed_speed(p, omega_m, t_end, dt=1e-4, alpha=0.0):
    pk = im.pack(p)
    vd, vq = im.supply_voltage_dq(pk, alpha)
    t = np.arange(0.0, t_end, dt)
    sol = solve_ivp(lambda _t, y: im.flux_derivatives(pk, y, omega_m, vd, vq), (0.0, t[-1]),
                    np.zeros(im.n_flux(p)), method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t)
    T = np.array([im.electromagnetic_torque(pk, y) for y in sol.y.T])
    return t, T


def test_locked_rotor_switch_on(single):
    """ω = 0, switched on at zero flux.  In the stationary frame each axis is the transformer with a
    short-circuited secondary, dψ/dt = v − R L⁻¹ ψ: two real modes, the roots of
    σ Ls Lr x² − (Rs Lr + Rr Ls) x + Rs Rr = 0 — a leakage mode x₁ ≈ 1/τs' + 1/τr' (τs' = σLs/Rs,
    τr' = σLr/Rr; both resistances damp the DC flux because the rotor does not turn) and a
    magnetising mode x₂ ≈ 1/(Ls/Rs + Lr/Rr).  The torque is then exactly
    T_lr + Σ e^{−x_k t}(a_k cos ω_e t + b_k sin ω_e t) + products; the simulated torque (DOP853,
    rtol 1e-12) fitted with that form gives the line frequency and both rates to 1e-6 (measured
    ≤ 1e-9, the data's own error), the steady value = closed-form locked-rotor torque to 1e-6.  The
    first-order rates are within O(x₂/x₁) ≈ 1.3 % (asserted 3 %).  The peak (≈ 7 T_lr here, after the
    leakage mode has died and the slow DC flux beats against the steady current) equals the
    matrix-exponential solution's to 1e-7.
    """
    p = single
    t, T = _simulate_fixed_speed(p, 0.0, 0.4)
    _, T_exact = im.fixed_speed_response(p, 0.0, t)
    assert_allclose(T, T_exact, atol=1e-7 * np.max(np.abs(T_exact)))
    assert T.max() == pytest.approx(T_exact.max(), rel=1e-7)
    Ls, Lr = p.Lls + p.Lm, p.Llr + p.Lm
    a, b, c = p.sigma * Ls * Lr, -(p.Rs * Lr + p.Rr * Ls), p.Rs * p.Rr
    x_fast, x_slow = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a), (-b - math.sqrt(b * b - 4 * a * c)) / (2 * a)
    approx_fast = 1 / p.stator_transient_time_constant + 1 / p.rotor_transient_time_constant
    approx_slow = 1 / (Ls / p.Rs + Lr / p.Rr)
    we = p.omega_e
    # start the fit from the first-order rates and 1 % off the line frequency
    lam, const, worst = _modal_fit(t, T / p.rated_torque,
                                   [complex(-approx_fast, 0.99 * we), complex(-approx_slow, 1.01 * we)])
    lam = sorted(lam, key=lambda z: z.real)
    assert worst < 1e-6
    assert lam[0].imag == pytest.approx(we, rel=1e-6) and lam[1].imag == pytest.approx(we, rel=1e-6)
    assert -lam[0].real == pytest.approx(x_fast, rel=1e-6)
    assert -lam[1].real == pytest.approx(x_slow, rel=1e-6)
    assert const * p.rated_torque == pytest.approx(float(im.steady_torque(p, 1.0)), rel=1e-6)
    assert x_fast == pytest.approx(approx_fast, rel=0.03)
    assert x_slow == pytest.approx(approx_slow, rel=0.03)
    assert T.max() > 4 * float(im.steady_torque(p, 1.0))


def test_switch_on_at_speed_decays_with_stator_transient_time_constant(single):
    """Switched on (zero flux) at the rated speed, held: the stator DC flux, seen by a rotor turning at
    ω_r ≫ 1/τr', is opposed by the rotor and decays with τs' = σ Ls/Rs; the torque oscillates at
    ≈ line frequency with that envelope; a second mode (rotor flux build-up, ≈ 1/τr', at slip frequency).
    Fitted (modal form, both modes): line-frequency mode rate vs 1/τs' within 1 % (first-order
    approximation, error O((1/(τr' ω_r))²) ≈ 1 %; measured 0.3 %), its frequency ω_e within 1 % (the DC
    flux drifts slowly in the stator frame, measured 0.6 %); both modes equal the exact eigenvalues to
    1e-6; steady value = rated torque of the circuit to 1e-6.
    """
    p = single
    wm = p.rated_speed_rpm * math.pi / 30
    t, T = _simulate_fixed_speed(p, wm, 0.3)
    ts, tr = p.stator_transient_time_constant, p.rotor_transient_time_constant
    s = p.rated_slip
    lam, const, worst = _modal_fit(t, T / p.rated_torque,
                                   [complex(-1 / ts, p.omega_e), complex(-1 / tr, s * p.omega_e)])
    lam = sorted(lam, key=lambda z: -abs(z.imag))
    exact = sorted([z for z in im.linear_modes(p, wm) if z.imag > 0], key=lambda z: -abs(z.imag))
    assert worst < 1e-6
    assert_allclose(lam, exact, rtol=1e-6)
    assert -lam[0].real == pytest.approx(1 / ts, rel=0.01)
    assert lam[0].imag == pytest.approx(p.omega_e, rel=0.01)
    assert const * p.rated_torque == pytest.approx(float(im.steady_torque(p, s)), rel=1e-6)


def test_fitted_motor_switch_on_torque(motor):
    """The fitted 2.4 MW motor switched on locked: peak air-gap torque 4.20 x rated at 114 ms (the seed's
    manufacturer formula: close to 6; large DOL motors 3.5–6 depending on T_lr and I_lr; asserted
    3.5–6.5), every mode at line frequency in the synchronous frame, settling at the locked-rotor torque
    (slowest mode 1.8 s: 12 s is 6.6 time constants)."""
    p = motor
    t = np.arange(0.0, 12.0, 2.5e-4)
    _, T = im.fixed_speed_response(p, 0.0, t)
    Tn = p.rated_torque
    assert 3.5 < T.max() / Tn < 6.5
    assert T[-1] / Tn == pytest.approx(0.88, abs=0.01)
    lam = im.linear_modes(p, 0.0)
    assert_allclose(np.abs(lam.imag), p.omega_e, rtol=1e-9)  # every switch-on mode: line frequency


# --------------------------------------------------------------------------- Kloss


def test_kloss_vs_circuit(single, motor):
    """Kloss with the circuit's own breakdown point: equal at s_b by construction.  Single cage: the
    circuit is exactly the generalised Kloss 2T_b(1+q)/(s/s_b + s_b/s + 2q), q = R_th/|Z_th + jX_lr|,
    so Kloss is low by at most q/(1+q) (→ at s → 0; q = 0.06 here) over 0 < s ≤ s_b.  Double cage:
    Kloss through the circuit's breakdown point is 11 % low at small slips (the running cage is
    stiffer than the curve through s_b; asserted 15 %); Kloss from the nameplate (T_b = b T_n,
    s_b = s_r(b + √(b²−1))) passes through the rated point exactly and stays within 1.7 % up to
    s_b (asserted 3 %); at standstill either misses the deep-bar torque (0.24 of it: < half)."""
    for p in (single, motor):
        Tb, sb = im.breakdown(p)
        assert float(im.kloss_torque(sb, Tb, sb)) == pytest.approx(Tb, rel=1e-14)
        assert float(im.kloss_torque(-sb, Tb, sb)) == pytest.approx(-Tb, rel=1e-14)
        assert float(im.kloss_torque(0.0, Tb, sb)) == 0.0
    p = single
    Tb, sb = im.breakdown(p)
    Vth, Zth, *_ = im._impedances(p, 1.0)
    q = Zth.real / abs(Zth + 1j * p.omega_e * p.Llr)
    s = np.geomspace(1e-4, 1.0, 200)
    T = im.steady_torque(p, s)
    assert_allclose(T, 2 * Tb * (1 + q) / (s / sb + sb / s + 2 * q), rtol=1e-10)
    small = s <= sb
    ratio = im.kloss_torque(s[small], Tb, sb) / T[small]
    assert np.all(ratio <= 1 + 1e-12) and np.all(ratio >= 1 / (1 + q) - 1e-12)
    p = motor
    Tb, sb = im.breakdown(p)
    s = np.geomspace(1e-4, sb, 100)
    assert_allclose(im.kloss_torque(s, Tb, sb), im.steady_torque(p, s), rtol=0.15)
    Tb_n, sb_n = 2.3 * p.rated_torque, im.kloss_breakdown_slip(p.rated_slip, 2.3)
    assert float(im.kloss_torque(p.rated_slip, Tb_n, sb_n)) == pytest.approx(p.rated_torque, rel=1e-12)
    assert Tb_n == pytest.approx(Tb, rel=1e-9)
    s = np.geomspace(1e-4, sb_n, 100)
    assert_allclose(im.kloss_torque(s, Tb_n, sb_n), im.steady_torque(p, s), rtol=0.03)
    assert float(im.kloss_torque(1.0, Tb_n, sb_n)) < 0.5 * float(im.steady_torque(p, 1.0))


# --------------------------------------------------------------------------- events and conventions


def test_switching_angle_rotates_the_solution(motor):
    """Simultaneous three-pole closing: α only rotates the dq solution, the torque does not change."""
    t = np.linspace(0.0, 0.2, 801)
    _, T0 = im.fixed_speed_response(motor, 0.0, t, alpha=0.0)
    psi1, T1 = im.fixed_speed_response(motor, 0.0, t, alpha=1.1)
    assert_allclose(T1, T0, atol=1e-9 * np.max(np.abs(T0)))


def test_supply_cut_and_short_circuit(single, motor):
    """Supply cut from rated running: stator current stays zero, torque zero, and (single cage) the rotor
    flux decays with the open-circuit rotor time constant Lr/Rr at slip frequency (exact, 1e-8).
    Terminal short circuit from rated running: fluxes continue, voltage zero, torque a decaying
    oscillation at about line frequency, peak several times rated, final zero."""
    for p in (single, motor):
        pk = im.pack(p)
        wm = p.rated_speed_rpm * math.pi / 30
        vd, vq = im.supply_voltage_dq(pk)
        psi0 = im.steady_fluxes(p, wm, vd, vq)
        assert im.electromagnetic_torque(pk, psi0) / p.rated_torque == pytest.approx(
            float(im.steady_torque(p, p.rated_slip)) / p.rated_torque, rel=1e-9)
        cut = im.cut_supply(pk, psi0)
        assert_allclose(cut[2:], psi0[2:], rtol=0, atol=0)
        t = np.linspace(0.0, 0.5, 51)
        sol = solve_ivp(lambda _t, y: im.open_circuit_derivatives(pk, y, wm), (0, 0.5), cut, method="DOP853",
                        rtol=1e-12, atol=1e-12, t_eval=t)
        scale = np.max(np.abs(im.currents(pk, psi0)))
        for y in sol.y.T:
            assert np.max(np.abs(im.currents(pk, y)[:2])) < 1e-9 * scale
            assert abs(im.electromagnetic_torque(pk, y)) < 1e-9 * p.rated_torque
        if p is single:
            Lr = p.Llr + p.Lm
            psr = sol.y[2] + 1j * sol.y[3]
            ws = p.omega_e - p.pole_pairs * wm
            assert_allclose(psr, psr[0] * np.exp((-p.Rr / Lr - 1j * ws) * t), rtol=1e-8)
        sc = solve_ivp(lambda _t, y: im.flux_derivatives(pk, y, wm, 0.0, 0.0), (0, 1.0), psi0, method="DOP853",
                       rtol=1e-11, atol=1e-9, t_eval=np.arange(0, 1.0, 1e-4))
        T = np.array([im.electromagnetic_torque(pk, y) for y in sc.y.T])
        assert np.max(np.abs(T)) > 3 * p.rated_torque
        assert abs(T[-1]) < 0.02 * p.rated_torque


def test_numba_cores_match_python(motor):
    """The jitted cores agree with their pure-Python bodies (the fallback when numba is missing)."""
    pk = im.pack(motor)
    rng = np.random.default_rng(1)
    psi = rng.normal(0, 15, 6)
    for fn, args in ((im.flux_derivatives, (pk, psi, 30.0, 8000.0, -100.0)), (im.currents, (pk, psi)),
                     (im.open_circuit_derivatives, (pk, psi, 30.0)), (im.cut_supply, (pk, psi))):
        py = getattr(fn, "py_func", fn)
        assert_allclose(fn(*args), py(*args), rtol=1e-13, atol=1e-12)
    torque_py = getattr(im.electromagnetic_torque, "py_func", im.electromagnetic_torque)
    assert im.electromagnetic_torque(pk, psi) == pytest.approx(torque_py(pk, psi), rel=1e-13)
