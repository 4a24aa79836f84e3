"""Order-response sweep against closed-form steady-state solutions.

Every case is small enough to solve by hand: the 2 × 2 dynamic stiffness is
inverted with Cramer's rule written out below, never with a library solve.
Tolerance policy: exact algebra on both sides, so ``rtol=1e-10`` (the
conditioning of these 2 × 2 systems at the chosen speeds is ≲ 1e3, i.e.
round-off ≲ 1e-13); limits and sampled maxima get a tolerance derived in the
test from the neglected term.

Conventions (``vproto.lumped.sweep``): an ``[[excitation]]`` of amplitude ``A``,
phase ``φ`` and order ``n`` is the torque ``A cos(n θ + φ)`` = ``Re(A e^{iφ}
e^{i n Ω t})``; the response phasor ``X`` means ``θ(t) = Re(X e^{i n Ω t})``;
a shaft ``between = [a, b]`` carries ``(k + i ω c)(Xa − Xb)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import minimize_scalar

from vproto.model.kinds.damper import Damper
from vproto.model.kinds.excitation import Excitation
from vproto.model.machine import Gear, Inertia, Machine, Shaft
from vproto.model.files import loads_machine
from vproto.lumped.sweep import sweep

pytestmark = pytest.mark.analytic

RAD2DEG = 180.0 / math.pi


def omega(rpm: np.ndarray, order: float) -> np.ndarray:
    return np.asarray(rpm, float) * 2.0 * math.pi / 60.0 * order


def rpm_at(w: float, order: float) -> float:
    return w / order * 60.0 / (2.0 * math.pi)


# --------------------------------------------------------------------------- 1-DOF

# two inertias on one damped shaft: the relative coordinate x = θ1 − θ2 is a 1-DOF
# oscillator of inertia μ = J1 J2 / (J1 + J2), driven by F1 · J2 / (J1 + J2)
J1, J2 = 0.05, 0.25  # [kg m²]
K12 = 2.0e4  # [N m/rad]
MU = J1 * J2 / (J1 + J2)
WN = math.sqrt(K12 / MU)  # 692.8 rad/s
C12 = 2 * 0.02 * math.sqrt(K12 * MU)  # 2 % of critical on the relative coordinate

TWO_INERTIA_TOML = f"""
name = "two_inertia"

[[inertia]]
name = "a"
inertia = "{J1 * 1e6:.12g} kg*mm^2"
[[inertia]]
name = "b"
inertia = {J2!r}

[[shaft]]
name = "s"
between = ["a", "b"]
stiffness = "{K12 / 1e3:.12g} kN*m/rad"
damping = {C12!r}

[[excitation]]
at = "a"
order = 2
amplitude = "150 N*m"
phase = "30 deg"
"""


def test_two_inertia_relative_coordinate_is_a_1dof_oscillator():
    m = loads_machine(TWO_INERTIA_TOML)
    order, A, phi = 2.0, 150.0, math.radians(30.0)
    rpm = np.concatenate([np.linspace(600, 9000, 29), [rpm_at(WN, order)]])  # incl. resonance
    res = sweep(m, rpm)
    assert res.orders == (2.0,)
    w = omega(rpm, order)
    F = A * np.exp(1j * phi)
    kc = K12 + 1j * w * C12
    # closed form of the free-free pair, Cramer's rule
    det = (kc - w**2 * J1) * (kc - w**2 * J2) - kc**2  # = ω² (ω² J1 J2 − (J1 + J2) kc)
    Xa = (kc - w**2 * J2) * F / det
    Xb = kc * F / det
    assert_allclose(res.response[:, 0, 0], Xa, rtol=1e-10)
    assert_allclose(res.response[:, 0, 1], Xb, rtol=1e-10)
    # the relative coordinate: magnitude and phase of the textbook 1-DOF receptance
    x = res.response[:, 0, 0] - res.response[:, 0, 1]
    mag = J2 / (J1 + J2) * A / np.sqrt((K12 - MU * w**2) ** 2 + (w * C12) ** 2)
    lag = np.arctan2(w * C12, K12 - MU * w**2)  # 0 .. π, π/2 at resonance
    assert_allclose(np.abs(x), mag, rtol=1e-10)
    assert_allclose(np.angle(x * np.exp(-1j * phi)), -lag, rtol=0, atol=1e-10)
    assert_allclose(lag[-1], math.pi / 2, rtol=1e-12)
    # at resonance |x| = F_eff / (c ω_n): the 1/(2ζ) dynamic magnifier
    assert_allclose(np.abs(x[-1]), J2 / (J1 + J2) * A / (C12 * WN), rtol=1e-10)
    # amplitude in degrees and shaft torque T = (k + iωc)(Xa − Xb)
    assert_allclose(res.amplitude_deg("a", 2.0), np.abs(Xa) * RAD2DEG, rtol=1e-10)
    assert_allclose(res.shaft_torque[:, 0, 0], kc * (Xa - Xb), rtol=1e-10)
    assert_allclose(res.shaft_torque_nm("s", 2.0), np.abs(kc * (Xa - Xb)), rtol=1e-10)
    assert_allclose(res.twist[:, 0], x, rtol=1e-10)  # default twist nodes: nose a, flywheel b


def test_grounded_1dof_as_the_limit_of_a_huge_inertia():
    """vproto has no spring to ground; a node of inertia J_G ≫ J stands in for it.
    Exact: X = F (kc − ω² J_G) / (ω² (ω² J J_G − (J + J_G) kc)); against the grounded
    X₀ = F / (kc − ω² J) the relative error is, to first order in 1/J_G,
    ε ≈ kc / (ω² J_G) + (J / J_G) kc / (kc − ω² J) (the second term peaks at resonance
    as (J / J_G) / (2ζ)).  Checked at twice that estimate."""
    J, k, c, A = 0.05, 2.0e4, 2 * 0.05 * math.sqrt(2.0e4 * 0.05), 100.0
    wn = math.sqrt(k / J)
    rpm = np.concatenate([np.linspace(1000, 12000, 23), [rpm_at(wn, 1.0)]])
    w = omega(rpm, 1.0)
    kc = k + 1j * w * c
    X0 = A / (kc - w**2 * J)
    errors = []
    for ratio in (1e4, 1e6):
        JG = ratio * J
        m = Machine(
            name="grounded",
            inertias=(Inertia(name="mass", inertia=J), Inertia(name="ground", inertia=JG)),
            shafts=(Shaft(name="spring", between=("mass", "ground"), stiffness=k, damping=c),),
            elements=(Excitation(at="mass", order=1.0, amplitude=A),),
        )
        X = sweep(m, rpm).response[:, 0, 0]
        eps = np.abs(kc / (w**2 * JG)) + (J / JG) * np.abs(kc / (kc - w**2 * J))
        err = np.abs(X / X0 - 1.0)
        assert np.all(err <= 2.0 * eps + 1e-12), np.max(err / eps)
        errors.append(err.max())
    assert errors[1] < errors[0] / 50  # converges like 1/J_G


# --------------------------------------------------------------------------- 2-DOF

TWO_DOF_TOML = """
name = "two_dof_damped"
[analysis]
strokes = 2

[[inertia]]
name = "engine"
inertia = "0.12 kg*m^2"
[[inertia]]
name = "load"
inertia = "0.40 kg*m^2"

[[shaft]]
name = "coupling"
between = ["engine", "load"]
stiffness = "35 kN*m/rad"
damping = "4.0 N*m*s/rad"

[[damper]]
at = "engine"
damping = "2.5 N*m*s/rad"
[[damper]]
at = "load"
damping = "6 N*m*s/rad"

[[excitation]]
at = "engine"
order = 1.5
amplitude = "30 N*m"
phase = "10 deg"
[[excitation]]
at = "load"
order = 1.5
amplitude = "80 N*m"
phase = "-40 deg"
"""


def test_two_dof_relative_and_absolute_damping():
    m = loads_machine(TWO_DOF_TOML)
    Ja, Jb, k, c, da, db = 0.12, 0.40, 35e3, 4.0, 2.5, 6.0
    Fa = 30.0 * np.exp(1j * math.radians(10.0))
    Fb = 80.0 * np.exp(1j * math.radians(-40.0))
    wn = math.sqrt(k * (Ja + Jb) / (Ja * Jb))
    rpm = np.concatenate([np.linspace(300, 12000, 40), [rpm_at(wn, 1.5)]])
    res = sweep(m, rpm)
    w = omega(rpm, 1.5)
    kc = k + 1j * w * c
    z11 = kc - w**2 * Ja + 1j * w * da
    z22 = kc - w**2 * Jb + 1j * w * db
    z12 = -kc
    det = z11 * z22 - z12 * z12
    Xa = (z22 * Fa - z12 * Fb) / det
    Xb = (z11 * Fb - z12 * Fa) / det
    assert_allclose(res.response[:, 0, 0], Xa, rtol=1e-10)
    assert_allclose(res.response[:, 0, 1], Xb, rtol=1e-10)
    # magnitude and phase separately
    assert_allclose(res.amplitude_deg("engine", 1.5), np.abs(Xa) * RAD2DEG, rtol=1e-10)
    assert_allclose(np.angle(res.response[:, 0, 1]), np.angle(Xb), rtol=0, atol=1e-10)
    torque = kc * (Xa - Xb)
    assert_allclose(res.shaft_torque[:, 0, 0], torque, rtol=1e-10)
    assert_allclose(res.shaft_torque_nm("coupling"), np.abs(torque)[:, None], rtol=1e-10)
    # flywheel (largest inertia: load) speed variation i ω X, in rev/min
    assert_allclose(res.flywheel_speed_rpm(1.5), np.abs(w * Xb) * 60 / (2 * math.pi), rtol=1e-10)
    # each excitation alone adds up to the pair (linearity, phase kept)
    others = tuple(e for e in m.elements if e.table != "excitation")
    only_a = Machine(name="a", inertias=m.inertias, shafts=m.shafts, elements=others + m.of_kind("excitation")[:1])
    only_b = Machine(name="b", inertias=m.inertias, shafts=m.shafts, elements=others + m.of_kind("excitation")[1:])
    assert_allclose(sweep(only_a, rpm).response + sweep(only_b, rpm).response, res.response,
                    rtol=1e-10, atol=1e-12 * np.abs(res.response).max())


# --------------------------------------------------------------------------- totals


def brute_force_half_peak_to_peak(phasors: dict[float, complex], cycle: float) -> float:
    """½ (max − min) over the cycle of Σ Re(X_n e^{i n φ}): dense grid, then each
    extremum refined with a bounded scalar minimisation (to ~1e-14 of the amplitude)."""
    orders = np.array(list(phasors))
    X = np.array(list(phasors.values()))

    def f(phi):
        return np.real(np.exp(1j * np.multiply.outer(np.atleast_1d(phi), orders)) @ X)

    grid = np.linspace(0.0, cycle, 200_001)
    y = f(grid)
    step = grid[1] - grid[0]
    out = []
    for sign, i in ((+1, int(np.argmax(y))), (-1, int(np.argmin(y)))):
        r = minimize_scalar(lambda p: -sign * f(p)[0], bounds=(grid[i] - step, grid[i] + step),
                            method="bounded", options={"xatol": 1e-13})
        out.append(max(sign * y[i], -r.fun) * sign)
    return 0.5 * (out[0] - out[1])


def test_total_half_peak_to_peak_two_orders():
    """``total_deg`` (and the shaft-torque total) synthesise orders 1 and 2.5 over the
    720° cycle.  vproto samples the cycle at N ≥ 8192 points; a sampled extremum of a
    smooth θ(φ) misses the true one by at most max|θ''| (Δφ/2)² / 2 with
    max|θ''| ≤ Σ n² |X_n| and Δφ = 4π / N, so the half peak-to-peak is low by at most
    Σ n² |X_n| (4π / 8192)² / 8, and never high."""
    m = loads_machine(TWO_INERTIA_TOML.replace("""[[excitation]]
at = "a"
order = 2
amplitude = "150 N*m"
phase = "30 deg"
""", """[[excitation]]
at = "a"
order = 1
amplitude = "150 N*m"
phase = "30 deg"
[[excitation]]
at = "b"
order = 2.5
amplitude = "220 N*m"
phase = "-75 deg"
"""))
    assert m.cycle_angle == pytest.approx(4 * math.pi)
    rpm = np.array([1500.0, rpm_at(WN, 2.5), 3000.0, rpm_at(WN, 1.0), 9000.0])
    res = sweep(m, rpm)
    assert res.orders == (1.0, 2.5)
    dphi = 4 * math.pi / 8192
    for i in range(rpm.size):
        for node in ("a", "b"):
            j = res.node_names.index(node)
            ph = {o: res.response[i, k, j] for k, o in enumerate(res.orders)}
            truth = brute_force_half_peak_to_peak(ph, 4 * math.pi) * RAD2DEG
            bound = sum(o**2 * abs(x) for o, x in ph.items()) * dphi**2 / 8 * RAD2DEG
            got = res.total_deg[node][i]
            assert truth - bound - 1e-12 * truth <= got <= truth * (1 + 1e-12), (rpm[i], node, got, truth)
            # a genuine synthesis: neither a single order nor the arithmetic sum
            amps = [abs(x) * RAD2DEG for x in ph.values()]
            assert max(amps) * (1 - 1e-9) <= got <= sum(amps) * (1 + 1e-9)
        ph = {o: res.shaft_torque[i, k, 0] for k, o in enumerate(res.orders)}
        truth = brute_force_half_peak_to_peak(ph, 4 * math.pi)
        bound = sum(o**2 * abs(x) for o, x in ph.items()) * dphi**2 / 8
        got = res.shaft_torque_total_nm["s"][i]
        assert truth - bound - 1e-12 * truth <= got <= truth * (1 + 1e-12)


# --------------------------------------------------------------------------- gears


def test_rigid_gear_train_equals_reflected_inertia_train():
    """A -k1- B =gear(n)= C -k2- D with θC = n θB, against the train referred to B's
    speed: C merged into B as n² J_C, D' = θD / n with n² J_D, k2 n², c2 n², damper
    n² d_D, and a torque T_D at D acting as n T_D on D' (virtual work).  Then
    θA, θB agree, θC = n θB, θD = n θD', and the k2 torque is the referred one / n."""
    n = -2.5  # external mesh, C turns 2.5 times as fast as B, the other way
    JA, JB, JC, JD = 0.8, 0.05, 0.02, 0.3
    k1, c1, k2, c2, dD = 6.0e4, 3.0, 1.2e4, 0.8, 1.5
    TA, TD = 120.0 * np.exp(0.3j), 25.0 * np.exp(-1.1j)
    geared = Machine(
        name="geared",
        inertias=(Inertia(name="A", inertia=JA), Inertia(name="B", inertia=JB),
                  Inertia(name="C", inertia=JC), Inertia(name="D", inertia=JD)),
        shafts=(Shaft(name="k1", between=("A", "B"), stiffness=k1, damping=c1),
                Shaft(name="k2", between=("C", "D"), stiffness=k2, damping=c2)),
        gears=(Gear(between=("B", "C"), ratio=n),),
        elements=(Damper(at="D", damping=dD),
                  Excitation(at="A", order=1.0, amplitude=abs(TA), phase=float(np.angle(TA))),
                     Excitation(at="D", order=1.0, amplitude=abs(TD), phase=float(np.angle(TD))),
                     Excitation(at="D", order=3.0, amplitude=abs(TD), phase=0.0)),
    )
    # referred torque n·T_D has amplitude |n| |T_D| and phase arg(T_D) + arg(n)
    pn = math.pi if n < 0 else 0.0
    referred = Machine(
        name="referred",
        inertias=(Inertia(name="A", inertia=JA), Inertia(name="BC", inertia=JB + n**2 * JC),
                  Inertia(name="D'", inertia=n**2 * JD)),
        shafts=(Shaft(name="k1", between=("A", "BC"), stiffness=k1, damping=c1),
                Shaft(name="k2", between=("BC", "D'"), stiffness=n**2 * k2, damping=n**2 * c2)),
        elements=(Damper(at="D'", damping=n**2 * dD),
                  Excitation(at="A", order=1.0, amplitude=abs(TA), phase=float(np.angle(TA))),
                     Excitation(at="D'", order=1.0, amplitude=abs(n) * abs(TD),
                                phase=float(np.angle(TD)) + pn),
                     Excitation(at="D'", order=3.0, amplitude=abs(n) * abs(TD), phase=pn)),
    )
    rpm = np.linspace(200, 8000, 53)
    g = sweep(geared, rpm)
    r = sweep(referred, rpm)
    assert g.orders == r.orders == (1.0, 3.0)
    scale = np.abs(g.response).max()
    tol = dict(rtol=1e-10, atol=1e-13 * scale)
    assert_allclose(g.response[..., 0], r.response[..., 0], **tol)  # A
    assert_allclose(g.response[..., 1], r.response[..., 1], **tol)  # B
    assert_allclose(g.response[..., 2], n * r.response[..., 1], **tol)  # C = n B
    assert_allclose(g.response[..., 3], n * r.response[..., 2], **tol)  # D = n D'
    assert_allclose(g.shaft_torque[..., 0], r.shaft_torque[..., 0], rtol=1e-10)
    assert_allclose(g.shaft_torque[..., 1], r.shaft_torque[..., 1] / n, rtol=1e-10)
    # and the natural frequencies reported with the sweep agree
    assert_allclose(g.natural_frequencies_hz, r.natural_frequencies_hz, rtol=1e-10)
