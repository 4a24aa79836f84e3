"""Compressed-air engine: cam lift law, balanced-valve area, nozzle flow, cylinder gas, cycle indicators.

Physics cores of the air-powered engine of DESIGN §3.4 (seed ``003_...``, the
virtual-prototype paper of Xu, Shi, Yu and Cai).  Pure functions, SI units
(m, m², Pa, K, kg, s, rad), no MuJoCo; the ones the time-domain kernel calls
are numba functions (:func:`vproto.controllers._jit.njit`) of scalars and
small tuples, returning tuples.

Cycle and angles
----------------
The source's engine is two-stroke-like: one working cycle per crank
revolution (intake near TDC, expansion, exhaust near BDC, exhaust stroke back
to TDC); its mean gas temperature is averaged over ``0 … 2π`` of crank angle
(eq. 16) and its advance angles are *crank* angles "relative to the TDC when
the intake valve starts to open" and "relative to the BDC" for the exhaust.
The camshaft is therefore driven 1:1 by the timing gears, and every cam angle
here is a **crank angle** θ [rad], measured from the cylinder's TDC (start of
the power stroke) in the direction of rotation; the lift law is periodic in
2π.  (A four-stroke camshaft at half crank speed would need θ/2 and cam-degree
timing; that case is not used.)

Cam lift law (eq. 11 and its symmetric fall)
--------------------------------------------
With the event angle ``φ = (θ − θ_ref + θ_a) mod 2π`` (``θ_ref`` = 0 for the
intake, reference TDC; π for the exhaust, reference BDC; ``θ_a`` the advance,
positive = opening *before* the dead centre), rise angle ``θ_o``, return
angle ``θ_c`` and duration ``λ`` (the whole event: start of rise to end of
return, ``λ ≥ θ_o + θ_c``; :class:`CamTiming` refuses a shorter one) and
``P(x) = 10x³ − 15x⁴ + 6x⁵``::

    rise    0 ≤ φ ≤ θ_o          S = i H P(x),  x = φ/θ_o       (= (θ + θ_a)/θ_o for θ_ref = 0)
    dwell   θ_o < φ < λ − θ_c    S = i H
    return  λ − θ_c ≤ φ ≤ λ      S = i H P(y),  y = (λ − φ)/θ_c
    closed  λ < φ < 2π           S = 0

The source does not define the duration's end points; its optimum (intake
duration 46° with rise and return angles "about 30°") does not fit the
whole-event reading, so a study quoting the source's durations must say how
it maps them (e.g. duration = rise + dwell, or between half-lift points).
``S`` is the *valve* lift (follower lift ``H P`` times the rocker ratio
``i``).  ``P'(x) = 30x²(1−x)²`` and ``P''(x) = 60x(1−x)(1−2x)`` vanish at both
ends, so lift, velocity and acceleration are continuous at every junction
(the jerk jumps by ``60 i H/θ_o³``).  Derivatives are with respect to crank
angle: ``dS/dt = S' ω``, ``d²S/dt² = S'' ω² + S' ω̇``.

Valve area (eq. 12)
-------------------
Curtain area of a poppet valve at low lift (Heywood's first stage), seat
angle α, valve diameter D::

    A = π S cos α (D + (S/2) sin 2α),     S ≤ 0 → A = 0,   A ≤ A_port

The cap ``A_port`` (port throat area, e.g. ``π/4 (d_port² − d_stem²)``) is
optional (pass ``math.inf`` for none); the formula is not valid beyond the lift where the
curtain stops being the smallest section, which is what the cap stands for.
The area is a geometric one: a discharge coefficient multiplies it.

Nozzle flow (eq. 8)
-------------------
Quasi-steady isentropic flow of an ideal gas (k, R) through an effective
area A from the upstream stagnation state ``(p_u, T_u)`` to ``p_d``, pressure
ratio ``r = p_d/p_u`` and critical ratio ``r* = (2/(k+1))^(k/(k−1))``::

    r ≤ r*  (choked)    G = A p_u sqrt(k/(R T_u) (2/(k+1))^((k+1)/(k−1)))
    r* < r ≤ 1          G = A p_u sqrt(2k/((k−1) R T_u) (r^(2/k) − r^((k+1)/k)))

Both branches meet at ``r*`` with zero slope ``dG/dr`` (the subsonic bracket
has its maximum there), and G falls to 0 at ``r = 1`` like ``sqrt(1 − r)``
(infinite slope; :func:`orifice_flow` can linearise the last bit).  For air
(k = 1.4, R = 287) the choked law is the classic ``G ≈ 0.0404 A p_u/sqrt(T_u)``.

Cylinder gas (eq. 14)
---------------------
State ``(m, T)`` of the well-mixed cylinder gas, ``p V = m R T``,
``c_v = R/(k−1)``, ``c_p = k c_v``, ``u = c_v T``, ``h = c_p T_upstream``.
Signs: ``G_in > 0`` into the cylinder through the intake valve, ``G_out > 0``
out of the cylinder through the exhaust valve (either may reverse: the
upstream side is the one at the higher pressure, and the enthalpy flux
carries the upstream temperature), ``dV/dt > 0`` on the expansion stroke,
heat positive into the gas::

    dm/dt       = G_in − G_out
    m c_v dT/dt = c_t A_h (T_w − T) + c_p T_in,up G_in − c_p T_out,up G_out − p dV/dt − c_v T (G_in − G_out)

The last term is ``−u dm/dt``: with ``U = m u``, ``dU/dt = m c_v dT/dt + u dm/dt``, so
the line above is the first law ``dU/dt = Q̇ + Σ h G − p dV/dt`` of the open system.

Cycle indicators (eq. 16)
-------------------------
Over one sampled cycle of period τ: ideal (indicated) power
``P = (1/τ) ∮ p dV``, efficiency against the isothermal exergy of the air
supplied ``η = P τ / (m_in R T_in ln(p_in/p_atm))`` (Cai's air power with the
supply at ambient temperature) and the mean gas temperature.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit

__all__ = [
    "CamTiming",
    "cam_lift",
    "cam_lift_core",
    "cam_lift_packed",
    "critical_pressure_ratio",
    "cycle_indicators",
    "cylinder_derivatives",
    "nozzle_mass_flow",
    "orifice_flow",
    "port_area",
    "valve_area",
    "wall_area",
]

TWO_PI = 2.0 * math.pi


# ---------------------------------------------------------------------------------------------
# cam lift law
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CamTiming:
    """Timing and lift of one cam-driven valve (angles in rad of crank angle, lifts in m).

    ``rise_angle`` θ_o, ``return_angle`` θ_c, ``duration`` λ (start of rise to
    end of return; a dwell at full lift fills ``λ − θ_o − θ_c``), ``advance``
    θ_a (the valve starts to open θ_a before the reference dead centre),
    ``lift`` H (cam/follower lift), ``rocker_ratio`` i (valve lift / follower
    lift), ``reference`` the crank angle of the reference dead centre from
    TDC (0 for an intake valve, π for an exhaust valve: use
    :meth:`intake` / :meth:`exhaust`).
    """

    rise_angle: float
    return_angle: float
    duration: float
    advance: float
    lift: float
    rocker_ratio: float = 1.0
    reference: float = 0.0

    def __post_init__(self):
        for name in ("rise_angle", "return_angle", "duration", "advance", "lift", "rocker_ratio", "reference"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"CamTiming: field '{name}': expected a finite number, got {v!r}")
        if self.rise_angle <= 0.0:
            raise ValueError(f"CamTiming: field 'rise_angle': expected > 0, got {self.rise_angle!r}")
        if self.return_angle <= 0.0:
            raise ValueError(f"CamTiming: field 'return_angle': expected > 0, got {self.return_angle!r}")
        lo = self.rise_angle + self.return_angle
        if not lo <= self.duration <= TWO_PI:
            raise ValueError(
                "CamTiming: field 'duration': expected rise_angle + return_angle "
                f"({lo!r}) <= duration <= 2π, got {self.duration!r}")
        if self.lift < 0.0:
            raise ValueError(f"CamTiming: field 'lift': expected >= 0, got {self.lift!r}")
        if self.rocker_ratio <= 0.0:
            raise ValueError(f"CamTiming: field 'rocker_ratio': expected > 0, got {self.rocker_ratio!r}")

    @classmethod
    def intake(cls, rise_angle, return_angle, duration, advance, lift, rocker_ratio=1.0) -> CamTiming:
        """Intake valve: advance measured before TDC (reference 0)."""
        return cls(rise_angle, return_angle, duration, advance, lift, rocker_ratio, 0.0)

    @classmethod
    def exhaust(cls, rise_angle, return_angle, duration, advance, lift, rocker_ratio=1.0) -> CamTiming:
        """Exhaust valve: advance measured before BDC (reference π)."""
        return cls(rise_angle, return_angle, duration, advance, lift, rocker_ratio, math.pi)

    @property
    def max_lift(self) -> float:
        """Full valve lift ``i H`` [m]."""
        return self.rocker_ratio * self.lift

    @property
    def opens(self) -> float:
        """Crank angle [rad] from TDC where the valve starts to open (in [0, 2π))."""
        return (self.reference - self.advance) % TWO_PI

    @property
    def closes(self) -> float:
        """Crank angle [rad] from TDC where the valve is shut again (in [0, 2π))."""
        return (self.reference - self.advance + self.duration) % TWO_PI

    def pack(self) -> np.ndarray:
        """Flat float64 array for :func:`cam_lift_packed` (the kernel's layout):
        ``[rise, return, duration, advance, lift, rocker_ratio, reference]``."""
        return np.array([self.rise_angle, self.return_angle, self.duration, self.advance,
                         self.lift, self.rocker_ratio, self.reference], dtype=np.float64)


@njit
def cam_lift_core(theta, rise, ret, duration, advance, lift, ratio, reference):
    """Valve lift S [m], dS/dθ [m/rad], d²S/dθ² [m/rad²] at crank angle θ [rad] from TDC.

    The 3-4-5 law of the module docstring; parameters as :class:`CamTiming`.
    """
    phi = (theta - reference + advance) % TWO_PI
    if phi < 0.0:  # pragma: no cover - float % already lands in [0, 2π]
        phi += TWO_PI
    s_max = ratio * lift
    if phi > duration:
        return 0.0, 0.0, 0.0
    if phi <= rise:
        x = phi / rise
        xm = 1.0 - x
        s = s_max * x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
        ds = s_max * 30.0 * x * x * xm * xm / rise
        d2s = s_max * 60.0 * x * xm * (1.0 - 2.0 * x) / (rise * rise)
        return s, ds, d2s
    if phi < duration - ret:
        return s_max, 0.0, 0.0
    y = (duration - phi) / ret
    ym = 1.0 - y
    s = s_max * y * y * y * (10.0 - 15.0 * y + 6.0 * y * y)
    ds = -s_max * 30.0 * y * y * ym * ym / ret
    d2s = s_max * 60.0 * y * ym * (1.0 - 2.0 * y) / (ret * ret)
    return s, ds, d2s


@njit
def cam_lift_packed(theta, p):
    """:func:`cam_lift_core` with the parameters of :meth:`CamTiming.pack` (``p`` a float64 array)."""
    return cam_lift_core(theta, p[0], p[1], p[2], p[3], p[4], p[5], p[6])


def cam_lift(theta, params: CamTiming):
    """Valve lift and its crank-angle derivatives ``(S, dS/dθ, d²S/dθ²)`` at θ [rad] from TDC.

    ``theta`` a number (floats returned) or an array (arrays of its shape).
    """
    p = params
    args = (p.rise_angle, p.return_angle, p.duration, p.advance, p.lift, p.rocker_ratio, p.reference)
    if np.ndim(theta) == 0:
        s, ds, d2s = cam_lift_core(float(theta), *args)
        return float(s), float(ds), float(d2s)
    th = np.asarray(theta, dtype=float)
    out = np.empty((3,) + th.shape)
    flat = th.ravel()
    res = out.reshape(3, -1)
    for j in range(flat.size):
        res[:, j] = cam_lift_core(flat[j], *args)
    return out[0], out[1], out[2]


# ---------------------------------------------------------------------------------------------
# valve area
# ---------------------------------------------------------------------------------------------


@njit
def valve_area(lift, diameter, seat_angle, port):
    """Flow area [m²] of the balanced poppet valve at lift S [m]: ``π S cos α (D + (S/2) sin 2α)``.

    ``seat_angle`` α [rad] (from the valve axis' normal, 45° usual),
    ``port`` the cap [m²] (pass ``math.inf`` for none); 0 at or below zero lift.
    """
    if lift <= 0.0:
        return 0.0
    a = math.pi * lift * math.cos(seat_angle) * (diameter + 0.5 * lift * math.sin(2.0 * seat_angle))
    return min(a, port)


def port_area(port_diameter: float, stem_diameter: float = 0.0) -> float:
    """Port throat area [m²] ``π/4 (d_port² − d_stem²)`` for the cap of :func:`valve_area`."""
    return 0.25 * math.pi * (port_diameter**2 - stem_diameter**2)


# ---------------------------------------------------------------------------------------------
# nozzle flow
# ---------------------------------------------------------------------------------------------


@njit
def critical_pressure_ratio(k):
    """``r* = (2/(k+1))^(k/(k−1))`` (0.5283 for k = 1.4)."""
    return (2.0 / (k + 1.0)) ** (k / (k - 1.0))


@njit
def nozzle_mass_flow(area, p_u, T_u, p_d, k, R):
    """Mass flow [kg/s] from upstream ``(p_u, T_u)`` to ``p_d`` through ``area`` [m²] (≥ 0).

    Choked for ``p_d/p_u ≤ r*``, subsonic above; 0 when ``p_d ≥ p_u`` or ``area ≤ 0``
    (reverse flow: :func:`orifice_flow`).
    """
    if area <= 0.0 or p_u <= 0.0 or p_d >= p_u:
        return 0.0
    r = p_d / p_u
    if r <= (2.0 / (k + 1.0)) ** (k / (k - 1.0)):
        return area * p_u * math.sqrt(k / (R * T_u) * (2.0 / (k + 1.0)) ** ((k + 1.0) / (k - 1.0)))
    b = r ** (2.0 / k) - r ** ((k + 1.0) / k)
    if b <= 0.0:  # r within rounding of 1
        return 0.0
    return area * p_u * math.sqrt(2.0 * k / ((k - 1.0) * R * T_u) * b)


@njit
def orifice_flow(area, p1, T1, p2, T2, k, R, r_lin=1.0):
    """Signed mass flow [kg/s] from side 1 to side 2 and the upstream temperature [K].

    The upstream side is the one at the higher pressure: ``G > 0`` (upstream
    T1) for ``p1 > p2``, ``G < 0`` (upstream T2) for ``p2 > p1``, ``G = 0``
    (T1 returned) at equal pressure.  ``r_lin < 1`` replaces the law for
    ``p_low/p_high > r_lin`` by the straight line in the ratio from
    ``G(r_lin)`` to 0 at equal pressures (finite slope at ``Δp = 0`` for
    explicit integrators); ``r_lin = 1`` (default) is the exact law.
    """
    if p1 >= p2:
        sign = 1.0
        pu = p1
        tu = T1
        pd = p2
    else:
        sign = -1.0
        pu = p2
        tu = T2
        pd = p1
    if area <= 0.0 or pu <= 0.0 or pd >= pu:
        return 0.0, tu
    r = pd / pu
    if r > r_lin:
        g = nozzle_mass_flow(area, pu, tu, r_lin * pu, k, R) * (1.0 - r) / (1.0 - r_lin)
    else:
        g = nozzle_mass_flow(area, pu, tu, pd, k, R)
    return sign * g, tu


# ---------------------------------------------------------------------------------------------
# cylinder gas
# ---------------------------------------------------------------------------------------------


@njit
def cylinder_derivatives(m, T, V, dVdt, A_in, A_out, supply, exhaust, wall, gas, r_lin=1.0):
    """Right-hand side of the cylinder gas: ``(dm/dt, dT/dt, p, G_in, G_out)``.

    ``m`` [kg] (> 0), ``T`` [K], ``V`` [m³], ``dVdt`` [m³/s]; ``A_in``,
    ``A_out`` effective intake / exhaust valve areas [m²]; ``supply`` =
    ``(p_s, T_s)``, ``exhaust`` = ``(p_e, T_e)`` (the reservoirs behind the
    valves), ``wall`` = ``(T_w, c_t, A_h)`` (wall temperature [K], heat
    transfer coefficient [W/(m² K)], area [m²]), ``gas`` = ``(k, R)``.
    ``p = m R T / V``; ``G_in`` > 0 into the cylinder, ``G_out`` > 0 out of it
    (module docstring for the equations and signs).  ``r_lin``: the valve
    flows' linearisation near equal pressures (:func:`orifice_flow`; 1 = exact).
    """
    k = gas[0]
    R = gas[1]
    cv = R / (k - 1.0)
    cp = k * cv
    p = m * R * T / V
    g_in, t_in = orifice_flow(A_in, supply[0], supply[1], p, T, k, R, r_lin)
    g_out, t_out = orifice_flow(A_out, p, T, exhaust[0], exhaust[1], k, R, r_lin)
    dm = g_in - g_out
    q = wall[1] * wall[2] * (wall[0] - T)
    de = q + cp * t_in * g_in - cp * t_out * g_out - p * dVdt - cv * T * dm
    return dm, de / (m * cv), p, g_in, g_out


@njit
def wall_area(V, bore):
    """Heat-transfer area [m²] of a cylinder of gas volume V: head + piston crown + exposed liner,
    ``2 (π/4) B² + 4 V / B``."""
    return 0.5 * math.pi * bore * bore + 4.0 * V / bore


# ---------------------------------------------------------------------------------------------
# cycle indicators
# ---------------------------------------------------------------------------------------------


def _loop_integral(y, x):
    """∮ y dx over the closed polygon of the samples (trapezoids plus the closing segment)."""
    inner = float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))
    return inner + 0.5 * float(y[-1] + y[0]) * float(x[0] - x[-1])


def cycle_indicators(t, p, V, T, mass_in_per_cycle, supply, p_atm, *, theta=None,
                     R=287.0, cycle_angle=TWO_PI) -> dict:
    """Indicators of one sampled working cycle (eq. 16 of the source).

    ``t`` [s] times spanning exactly one cycle (the last sample one period
    ``τ = t[-1] − t[0]`` after the first; if the end state differs slightly
    from the start, not quite periodic, ∮ p dV closes the loop with a
    straight segment), ``p`` [Pa], ``V`` [m³], ``T`` [K] gas state at those
    times; ``mass_in_per_cycle`` [kg] the net air admitted through the intake
    over the cycle; ``supply`` = ``(p_in, T_in)``; ``p_atm`` [Pa].  ``theta``
    (crank angles of the samples, optional): the mean temperature is then
    averaged over crank angle as in the source, else over time (equal at
    constant speed).  ``cycle_angle`` crank angle per cycle (2π: one cycle
    per revolution) for the indicated mean torque.

    Returns ``work_j`` (∮ p dV, > 0 when the gas does work on the piston),
    ``period_s``, ``ideal_power_w``, ``air_exergy_j`` (``m_in R T_in
    ln(p_in/p_atm)``), ``efficiency``, ``mean_gas_temperature_k``,
    ``indicated_mean_torque_nm`` (``work / cycle_angle``).
    """
    t = np.asarray(t, float)
    p = np.asarray(p, float)
    V = np.asarray(V, float)
    T = np.asarray(T, float)
    if not (t.ndim == 1 and t.size >= 3 and p.shape == t.shape and V.shape == t.shape and T.shape == t.shape):
        raise ValueError("cycle_indicators: t, p, V, T: expected 1-D arrays of one length >= 3, "
                         f"got shapes {t.shape}, {p.shape}, {V.shape}, {T.shape}")
    period = float(t[-1] - t[0])
    if not period > 0.0:
        raise ValueError(f"cycle_indicators: t: expected increasing times, got a span of {period!r} s")
    p_in, t_in = float(supply[0]), float(supply[1])
    if not p_in > p_atm > 0.0:
        raise ValueError(f"cycle_indicators: supply: expected p_in > p_atm > 0, got p_in={p_in!r}, p_atm={p_atm!r}")
    work = _loop_integral(p, V)
    power = work / period
    exergy = float(mass_in_per_cycle) * R * t_in * math.log(p_in / p_atm)
    x = t if theta is None else np.asarray(theta, float)
    t_mean = float(np.sum(0.5 * (T[1:] + T[:-1]) * np.diff(x)) / (x[-1] - x[0]))
    return {
        "work_j": work,
        "period_s": period,
        "ideal_power_w": power,
        "air_exergy_j": exergy,
        "efficiency": work / exergy if exergy > 0.0 else float("nan"),
        "mean_gas_temperature_k": t_mean,
        "indicated_mean_torque_nm": work / cycle_angle,
    }
