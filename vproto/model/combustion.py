"""Single-zone cycle model of a spark-ignition cylinder: pressure tables.

Generates the cylinder pressure diagrams of the inline-4 example (DESIGN.md
§3.1).  The model is computed on crank angle θ [rad], 0 = firing TDC, one
4-stroke cycle = 4π; it is not a curve fit.

Geometry (exact slider-crank, no offsets)::

    x(θ) = r cos θ + sqrt(l² − r² sin² θ)        pin height above crank axis
    V(θ) = Vc + A (r + l − x(θ)),   Vc = Vd / (CR − 1),   A = π B² / 4

Gas: one ideal gas, R = const, ratio of specific heats falling with
temperature, k(T) = k0 − k1·T (Brunt, Rai & Emtage, SAE 981052), so
cv(T) = R / (k(T) − 1) and u(T) = ∫cv dT.

Closed part (IVC → EVO), first law for a closed system::

    dp/dθ = −k p/V dV/dθ + (k − 1)/V (dQc/dθ − dQw/dθ)

This is exact for u(T) above: d(pV)/(k − 1) = m cv dT = m du.  Heat release
(Wiebe)::

    Qc(θ) = Qtot (1 − exp(−a ((θ − θs)/Δθ)^(m+1)))   for θ ≥ θs
    Qtot  = ηc · LHV · m_fuel,   m_fuel = m_fresh · FA / (1 + FA),   FA = 1/(λ AFRst)

with start θs and duration Δθ growing linearly with speed.  Wall heat
(Woschni 1967, flat head and piston crown)::

    h  = 3.26 B^−0.2 (p/kPa)^0.8 T^−0.55 w^0.8                [W/(m² K)]
    w  = C1 Sp + C2 Vd T1/(p1 V1) (p − p_mot)                 (C2 after θs)
    dQw/dθ = h Aw (T − Tw) / ω,   Aw = 2A + π B V/A

with the reference state 1 at IVC, p_mot = p1 (V1/V)^1.33 and Sp the mean
piston speed.

Open part (EVO → IVC): valves are quasi-steady compressible orifices between
the cylinder and an intake plenum and an exhaust collector, both at fixed
pressure and temperature; no wall heat; k frozen at its local value::

    dm/dθ  = Σj ṁj / ω,   ṁj = Aj(θ) p_up/sqrt(R T_up) ψ(p_down/p_up, k(T_up))
    dp/dθ  = (−k p dV/dθ + k R Σj T_up,j dmj/dθ) / V

ψ is the isentropic orifice function (choked below the critical ratio,
linearised within 0.2 % of pressure equality, which removes its infinite
slope there).  Effective areas Aj(θ) = Aj,max sin²(π (θ − θo)/(θc − θo))
between zero-lift opening θo and closing θc.  The burned-gas mass is carried
along (the whole charge counts as burned at EVO; outflow leaves at the
cylinder's burned fraction, exhaust backflow is burned, plenum inflow is
fresh and gas pushed back into the plenum is lost in it), which
gives the residual fraction and the fresh charge that sets Qtot.  The plenum
pressure follows a breathing curve ``p_int(N) = p_amb (e0 − e2 ((N −
Ne)/Ns)²)`` that lumps what a quasi-steady model cannot produce (intake ram
tuning, air-filter and throttle-body loss); the exhaust back pressure grows
with the square of speed.

The cycle is iterated IVC → IVC until the trapped pressure and mass repeat
(relative 1e-7, 4 to 5 cycles), so residual gas, blow-down and the pumping
loop are consistent and the trace is periodic.  :func:`scipy.integrate.solve_ivp`
integrates in segments split at every valve event and at θs: DOP853 (rtol
1e-10) on the smooth closed part, LSODA (rtol 1e-9) on the open part, which
is stiff while the cylinder follows the plenum pressure at low speed.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from vproto.model.pressure import BAR, write_pressure_table
from vproto.units import RPM_PER_RAD_S
from vproto.errors import SimulationError, UsageError

__all__ = ["EngineCombustion", "CycleResult", "simulate_cycle", "pressure_trace",
           "write_tables", "summary_table", "main"]

CYCLE_DEG = 720.0
REGENERATE = "python -m vproto.model.combustion examples/pressure/cylpress --rpm 750:6500:250"
# closed part: smooth, explicit 8th order; open part: stiff near pressure equality (the
# cylinder follows the plenum), LSODA switches to BDF there.
RTOL = {"DOP853": 1e-10, "LSODA": 1e-9}


def _f(default: float, unit: str, doc: str):
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class EngineCombustion:
    """Parameters of the single-zone cycle model (SI; crank angles in deg).

    Crank angles are degrees of the 720 deg cycle, 0 = firing TDC, 360 =
    gas-exchange TDC; "BTDC" values are positive before TDC.  Every field has
    its unit and meaning in ``dataclasses.fields(EngineCombustion)[i].metadata``.
    """

    bore: float = _f(0.080, "m", "cylinder bore")
    crank_radius: float = _f(0.040, "m", "crank throw (half stroke)")
    rod_length: float = _f(0.130, "m", "connecting rod, centre to centre")
    compression_ratio: float = _f(10.5, "1", "geometric compression ratio")
    gas_constant: float = _f(287.0, "J/(kg K)", "gas constant of charge and burned gas")
    gamma_0: float = _f(1.392, "1", "k(T) = gamma_0 - gamma_1 T")
    gamma_1: float = _f(8.13e-5, "1/K", "k(T) = gamma_0 - gamma_1 T (0: constant k)")
    p_ambient: float = _f(1.0e5, "Pa", "ambient pressure (full load, naturally aspirated)")
    T_intake: float = _f(315.0, "K", "intake plenum temperature")
    breathing_peak: float = _f(1.00, "1", "e0: plenum pressure / ambient at the tuned speed")
    breathing_drop: float = _f(0.06, "1", "e2: fall of that ratio at Ne +- Ns")
    breathing_rpm: float = _f(4500.0, "rev/min", "Ne: tuned speed of the intake")
    breathing_span: float = _f(4000.0, "rev/min", "Ns")
    p_exhaust_0: float = _f(1.03e5, "Pa", "exhaust back pressure at zero speed")
    p_exhaust_rise: float = _f(0.20e5, "Pa", "back-pressure rise at 6500 rev/min (~ N^2)")
    T_exhaust: float = _f(1000.0, "K", "temperature of gas flowing back from the exhaust")
    ivo_deg: float = _f(340.0, "deg", "intake opens (20 BTDC gas exchange), zero lift")
    ivc_deg: float = _f(590.0, "deg", "intake closes (50 ABDC), zero lift")
    evo_deg: float = _f(125.0, "deg", "exhaust opens (55 BBDC), zero lift")
    evc_deg: float = _f(380.0, "deg", "exhaust closes (20 ATDC gas exchange), zero lift")
    intake_area: float = _f(9.0e-4, "m^2", "peak effective (Cd*A) intake flow area, 2 valves")
    exhaust_area: float = _f(7.0e-4, "m^2", "peak effective (Cd*A) exhaust flow area, 2 valves")
    lambda_: float = _f(0.9, "1", "air-fuel equivalence ratio (full-load enrichment)")
    afr_stoich: float = _f(14.7, "1", "stoichiometric air-fuel ratio of gasoline")
    lhv: float = _f(44.0e6, "J/kg", "lower heating value of gasoline")
    combustion_efficiency: float = _f(0.90, "1", "eta_c, fraction of fuel energy released (rich)")
    wiebe_a: float = _f(5.0, "1", "Wiebe efficiency parameter a")
    wiebe_m: float = _f(2.0, "1", "Wiebe form factor m")
    soc_rpm: tuple[float, float] = _f((1000.0, 6000.0), "rev/min", "speeds of the two anchors below")
    soc_btdc_deg: tuple[float, float] = _f((10.0, 21.0), "deg", "start of heat release BTDC (linear in N)")
    burn_deg: tuple[float, float] = _f((38.0, 54.0), "deg", "Wiebe duration (linear in N)")
    woschni_scale: float = _f(1.0, "1", "multiplier on the Woschni h (0: adiabatic)")
    woschni_c1: float = _f(2.28, "1", "C1")
    woschni_c2: float = _f(3.24e-3, "m/(s K)", "C2 (combustion and expansion)")
    woschni_k_motored: float = _f(1.33, "1", "polytropic exponent of p_mot")
    T_wall: float = _f(450.0, "K", "mean wall temperature (head, liner, piston)")

    # -- derived quantities ---------------------------------------------------------------
    @property
    def piston_area(self) -> float:
        """Piston area A [m²]."""
        return math.pi * self.bore**2 / 4.0

    @property
    def displacement(self) -> float:
        """Swept volume of one cylinder Vd [m³]."""
        return self.piston_area * 2.0 * self.crank_radius

    @property
    def clearance_volume(self) -> float:
        """Vc = Vd / (CR − 1) [m³]."""
        return self.displacement / (self.compression_ratio - 1.0)

    def volume(self, theta: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Cylinder volume V [m³] and dV/dθ [m³/rad] at crank angle θ [rad]."""
        r, l = self.crank_radius, self.rod_length
        s, c = np.sin(theta), np.cos(theta)
        root = np.sqrt(l * l - (r * s) ** 2)
        x = r * c + root
        dxdt = -r * s - r * r * s * c / root
        return self.clearance_volume + self.piston_area * (r + l - x), -self.piston_area * dxdt

    def _volume1(self, theta: float) -> tuple[float, float]:
        """Scalar :meth:`volume` with :mod:`math` (fast inside the ODE right-hand sides)."""
        r, l, A = self.crank_radius, self.rod_length, self.piston_area
        s, c = math.sin(theta), math.cos(theta)
        root = math.sqrt(l * l - (r * s) ** 2)
        return (self.clearance_volume + A * (r + l - r * c - root),
                A * (r * s + r * r * s * c / root))

    def gamma(self, T: np.ndarray | float) -> np.ndarray | float:
        """Ratio of specific heats k(T) [-] at temperature T [K]."""
        return self.gamma_0 - self.gamma_1 * T

    def internal_energy(self, T: np.ndarray | float) -> np.ndarray | float:
        """Specific internal energy u(T) = ∫cv dT [J/kg], cv = R/(k(T) − 1), u(0) arbitrary."""
        a, b, R = self.gamma_0 - 1.0, self.gamma_1, self.gas_constant
        return R * T / a if b == 0.0 else -R / b * np.log(a - b * T)

    def intake_pressure(self, rpm: float) -> float:
        """Intake plenum pressure p_int(N) [Pa] (breathing curve)."""
        u = (rpm - self.breathing_rpm) / self.breathing_span
        return self.p_ambient * (self.breathing_peak - self.breathing_drop * u * u)

    def exhaust_pressure(self, rpm: float) -> float:
        """Exhaust back pressure p_exh(N) [Pa]."""
        return self.p_exhaust_0 + self.p_exhaust_rise * (rpm / 6500.0) ** 2

    def _linear(self, pair: tuple[float, float], rpm: float) -> float:
        (n0, n1), (y0, y1) = self.soc_rpm, pair
        return y0 + (y1 - y0) * (rpm - n0) / (n1 - n0)

    def start_of_combustion_deg(self, rpm: float) -> float:
        """Wiebe start θs [deg], negative = before firing TDC."""
        return -self._linear(self.soc_btdc_deg, rpm)

    def burn_duration_deg(self, rpm: float) -> float:
        """Wiebe duration Δθ [deg crank]."""
        return self._linear(self.burn_deg, rpm)


# -- flow and heat transfer ------------------------------------------------------------------
_PSI_LINEAR = 2.0e-3  # below this 1 − p_down/p_up the orifice law is linearised: ψ has an
                      # infinite slope at pressure equality, which the integrator cannot follow


def _psi(pr: float, k: float) -> float:
    """Orifice flow function ψ(p_down/p_up) [-] (choked below the critical ratio)."""
    crit = (2.0 / (k + 1.0)) ** (k / (k - 1.0))
    if pr <= crit:
        return math.sqrt(k) * (2.0 / (k + 1.0)) ** ((k + 1.0) / (2.0 * (k - 1.0)))
    scale = 1.0
    if pr > 1.0 - _PSI_LINEAR:
        scale, pr = (1.0 - pr) / _PSI_LINEAR, 1.0 - _PSI_LINEAR
    return scale * math.sqrt(2.0 * k / (k - 1.0) * (pr ** (2.0 / k) - pr ** ((k + 1.0) / k)))


def _valve_area(theta_deg: float, open_deg: float, close_deg: float, area: float) -> float:
    if not open_deg < theta_deg < close_deg:
        return 0.0
    return area * math.sin(math.pi * (theta_deg - open_deg) / (close_deg - open_deg)) ** 2


def _flow(area: float, p_a: float, T_a: float, p_b: float, T_b: float, pe: EngineCombustion) -> float:
    """Mass flow [kg/s] from side a to side b (negative: b to a) through an orifice."""
    if area == 0.0:
        return 0.0
    if p_a >= p_b:
        return area * p_a / math.sqrt(pe.gas_constant * T_a) * _psi(p_b / p_a, pe.gamma(T_a))
    return -area * p_b / math.sqrt(pe.gas_constant * T_b) * _psi(p_a / p_b, pe.gamma(T_b))


# -- the cycle -------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class CycleResult:
    """One converged cycle at one speed.

    ``closed`` and ``open`` are the :func:`solve_ivp` solutions (dense output)
    on θ [rad]: closed IVC−4π → EVO with state (p [Pa], Qw [J]), open EVO → IVC
    with state (p [Pa], m [kg], m_burned [kg]).  ``mass`` and ``fresh_mass``
    are the trapped charge and its fresh part [kg], ``q_total`` the heat the
    Wiebe law releases [J], ``p_ivc`` [Pa] and ``T_ivc`` [K] the state at IVC,
    ``iterations`` the cycles run until the state repeated.
    """

    params: EngineCombustion
    rpm: float
    closed: list
    open: list
    mass: float
    fresh_mass: float
    q_total: float
    p_ivc: float
    T_ivc: float
    iterations: int

    @property
    def ivc(self) -> float:
        """Start of the closed part θ_IVC − 4π [rad]."""
        return math.radians(self.params.ivc_deg - CYCLE_DEG)

    @property
    def evo(self) -> float:
        """End of the closed part θ_EVO [rad]."""
        return math.radians(self.params.evo_deg)

    def pressure(self, angles_deg: np.ndarray) -> np.ndarray:
        """Cylinder pressure [Pa] at table angles [deg] (any value, wrapped to 0..720)."""
        a = np.mod(np.asarray(angles_deg, dtype=float), CYCLE_DEG)
        theta = np.radians(np.where(a >= self.params.ivc_deg, a - CYCLE_DEG, a))
        return self._eval(theta, 0)

    def _eval(self, theta: np.ndarray, row: int) -> np.ndarray:
        out = np.full(theta.shape, np.nan)
        for sol in self.closed + self.open:
            lo, hi = sol.t[0], sol.t[-1]
            sel = (theta >= lo) & (theta <= hi) & np.isnan(out)
            if sel.any():
                out[sel] = sol.sol(theta[sel])[row]
        return out

    def closed_state(self, theta: np.ndarray) -> dict[str, np.ndarray]:
        """Closed-part p [Pa], V [m³], T [K], Qc released [J], Qw lost [J] at θ [rad]."""
        theta = np.asarray(theta, dtype=float)
        if np.any(theta < self.ivc - 1e-12) or np.any(theta > self.evo + 1e-12):
            raise UsageError("closed_state: θ outside IVC−4π..EVO")
        p, qw = self._eval(theta, 0), self._eval(theta, 1)
        V, _ = self.params.volume(theta)
        return {"p": p, "V": V, "T": p * V / (self.mass * self.params.gas_constant),
                "Qc": self._wiebe(theta)[0], "Qw": qw}

    def _wiebe(self, theta: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        pe = self.params
        ts = math.radians(pe.start_of_combustion_deg(self.rpm))
        dt = math.radians(pe.burn_duration_deg(self.rpm))
        y = np.maximum((np.asarray(theta) - ts) / dt, 0.0)
        e = np.exp(-pe.wiebe_a * y ** (pe.wiebe_m + 1.0))
        dq = self.q_total * pe.wiebe_a * (pe.wiebe_m + 1.0) / dt * y**pe.wiebe_m * e
        return self.q_total * (1.0 - e), dq

    @property
    def volumetric_efficiency(self) -> float:
        """Trapped fresh charge / (ambient density · Vd) [-]."""
        pe = self.params
        return self.fresh_mass / (pe.p_ambient / (pe.gas_constant * pe.T_intake) * pe.displacement)

    @property
    def residual_fraction(self) -> float:
        """Burned-gas mass fraction of the trapped charge [-]."""
        return 1.0 - self.fresh_mass / self.mass


def _integrate(fun, t0: float, t1: float, y0, atol, method: str) -> object:
    sol = solve_ivp(fun, (t0, t1), y0, method=method, rtol=RTOL[method],
                    atol=np.asarray(atol) * RTOL[method], dense_output=True)
    if not sol.success:  # pragma: no cover - a parameter far outside the physical range
        raise SimulationError(f"combustion model: integration failed: {sol.message}")
    return sol


def _closed(pe: EngineCombustion, rpm: float, p1: float, m: float, fresh: float):
    """Integrate IVC → EVO; returns (segments, q_total)."""
    omega = rpm / RPM_PER_RAD_S
    R = pe.gas_constant
    fa = 1.0 / (pe.lambda_ * pe.afr_stoich)
    q_total = pe.combustion_efficiency * pe.lhv * fresh * fa / (1.0 + fa)
    t_ivc, t_evo = math.radians(pe.ivc_deg - CYCLE_DEG), math.radians(pe.evo_deg)
    ts = math.radians(pe.start_of_combustion_deg(rpm))
    dt = math.radians(pe.burn_duration_deg(rpm))
    a, mm = pe.wiebe_a, pe.wiebe_m
    V1, _ = pe.volume(t_ivc)
    T1 = p1 * V1 / (m * R)
    sp = 4.0 * pe.crank_radius * rpm / 60.0  # mean piston speed [m/s]
    A = pe.piston_area

    def rhs(t, y):
        p = y[0]
        V, dV = pe._volume1(t)
        T = p * V / (m * R)
        k = pe.gamma(T)
        dqc = 0.0
        if t > ts:
            u = (t - ts) / dt
            dqc = q_total * a * (mm + 1.0) / dt * u**mm * math.exp(-a * u ** (mm + 1.0))
        dqw = 0.0
        if pe.woschni_scale:
            w = pe.woschni_c1 * sp
            if t > ts:
                p_mot = p1 * (V1 / V) ** pe.woschni_k_motored
                w += pe.woschni_c2 * pe.displacement * T1 / (p1 * V1) * max(p - p_mot, 0.0)
            h = pe.woschni_scale * 3.26 * pe.bore**-0.2 * (p / 1e3) ** 0.8 * T**-0.55 * w**0.8
            dqw = h * (2.0 * A + math.pi * pe.bore * V / A) * (T - pe.T_wall) / omega
        return [(-k * p * dV + (k - 1.0) * (dqc - dqw)) / V, dqw]

    atol = [p1, q_total + 1e-2]
    cuts = [t_ivc] + ([ts] if t_ivc < ts < t_evo else []) + [t_evo]
    segs, y = [], [p1, 0.0]
    for t0, t1 in zip(cuts[:-1], cuts[1:]):
        segs.append(_integrate(rhs, t0, t1, y, atol, "DOP853"))
        y = segs[-1].y[:, -1]
    return segs, q_total


def _open(pe: EngineCombustion, rpm: float, p0: float, m0: float):
    """Integrate EVO → IVC (gas exchange); state (p, m, m_burned)."""
    omega = rpm / RPM_PER_RAD_S
    R = pe.gas_constant
    p_in, T_in = pe.intake_pressure(rpm), pe.T_intake
    p_ex, T_ex = pe.exhaust_pressure(rpm), pe.T_exhaust

    def rhs(t, y):
        p, m, mb = y
        V, dV = pe._volume1(t)
        T = p * V / (m * R)
        k = pe.gamma(T)
        deg = math.degrees(t)
        a_in = _valve_area(deg, pe.ivo_deg, pe.ivc_deg, pe.intake_area)
        a_ex = _valve_area(deg, pe.evo_deg, pe.evc_deg, pe.exhaust_area)
        dm_in = _flow(a_in, p_in, T_in, p, T, pe) / omega      # into cylinder from intake
        dm_ex = _flow(a_ex, p_ex, T_ex, p, T, pe) / omega      # into cylinder from exhaust
        h_in = T_in if dm_in > 0.0 else T
        h_ex = T_ex if dm_ex > 0.0 else T
        x = mb / m
        dmb = (0.0 if dm_in > 0.0 else x * dm_in) + (dm_ex if dm_ex > 0.0 else x * dm_ex)
        dp = (-k * p * dV + k * R * (h_in * dm_in + h_ex * dm_ex)) / V
        return [dp, dm_in + dm_ex, dmb]

    atol = [p0, m0, m0]
    events = sorted({pe.evo_deg, pe.ivo_deg, pe.evc_deg, pe.ivc_deg})
    cuts = [math.radians(e) for e in events if pe.evo_deg <= e <= pe.ivc_deg]
    segs, y = [], [p0, m0, m0]
    for t0, t1 in zip(cuts[:-1], cuts[1:]):
        segs.append(_integrate(rhs, t0, t1, y, atol, "LSODA"))
        y = segs[-1].y[:, -1]
    return segs


def simulate_cycle(params: EngineCombustion, rpm: float, *, tol: float = 1e-7,
                   max_cycles: int = 40) -> CycleResult:
    """Run the cycle at ``rpm`` [rev/min] from IVC to IVC until it repeats.

    Parameters
    ----------
    params : EngineCombustion
        Model parameters.
    rpm : float
        Engine speed [rev/min], > 0.
    tol : float
        Convergence: relative change of trapped pressure and mass between two
        cycles [-].
    max_cycles : int
        Give up (RuntimeError) after this many cycles.

    Returns
    -------
    CycleResult
        The converged cycle (dense solutions and trapped-charge data).
    """
    if not rpm > 0.0:
        raise UsageError(f"simulate_cycle: rpm must be > 0, got {rpm!r}")
    pe = params
    R = pe.gas_constant
    V1, _ = pe.volume(math.radians(pe.ivc_deg))
    p1 = pe.intake_pressure(rpm)
    m = p1 * V1 / (R * (pe.T_intake + 30.0))
    fresh = 0.95 * m
    for it in range(1, max_cycles + 1):
        closed, q_total = _closed(pe, rpm, p1, m, fresh)
        opened = _open(pe, rpm, closed[-1].y[0, -1], m)
        p2, m2, mb2 = opened[-1].y[:, -1]
        done = abs(p2 - p1) <= tol * p1 and abs(m2 - m) <= tol * m
        if done:
            break
        p1, m, fresh = p2, m2, m2 - mb2
    else:
        raise SimulationError(f"combustion model: no periodic cycle at {rpm} rev/min after {max_cycles} cycles")
    return CycleResult(params=pe, rpm=rpm, closed=closed, open=opened, mass=m, fresh_mass=fresh,
                       q_total=q_total, p_ivc=p1, T_ivc=p1 * V1 / (m * R), iterations=it)


def pressure_trace(params: EngineCombustion, rpm: float,
                   angles_deg: np.ndarray = np.arange(0.0, 720.0, 1.0)) -> np.ndarray:
    """Cylinder pressure [bar abs] at crank angles [deg] (0 = firing TDC) and ``rpm`` [rev/min]."""
    return simulate_cycle(params, rpm).pressure(angles_deg) / BAR


# -- tables ----------------------------------------------------------------------------------
def _peak(res: CycleResult) -> tuple[float, float]:
    a = np.arange(-60.0, 60.0, 0.05)
    p = res.pressure(a)
    j = int(np.argmax(p))
    return p[j] / BAR, a[j]


def _imep(res: CycleResult) -> float:
    """Net IMEP ∮p dV / Vd [bar] on a 0.05 deg grid (trapezoid)."""
    a = np.arange(0.0, 720.0 + 0.025, 0.05)
    V, _ = res.params.volume(np.radians(a))
    return float(np.trapezoid(res.pressure(a), V)) / res.params.displacement / BAR


def _header(res: CycleResult) -> str:
    pe = res.params
    pmax, amax = _peak(res)
    lines = [
        f"cylinder pressure, inline-4 example, {res.rpm:g} rev/min, full load",
        "columns: crank angle [deg] (0 = firing TDC, 360 = gas-exchange TDC), pressure [bar abs]",
        "model: vproto.model.combustion single-zone cycle (slider-crank volume, first law with Wiebe",
        "  heat release, Woschni wall heat, k(T) = gamma_0 - gamma_1 T, quasi-steady valve flow),",
        "  see vproto/combustion.py and examples/pressure/README.md",
        f"regenerate: {REGENERATE}",
        "parameters:",
    ]
    for f in fields(pe):
        lines.append(f"  {f.name} = {getattr(pe, f.name)!r} [{f.metadata['unit']}]  {f.metadata['doc']}")
    lines += [
        "at this speed:",
        f"  intake plenum {pe.intake_pressure(res.rpm) / BAR:.4f} bar, exhaust {pe.exhaust_pressure(res.rpm) / BAR:.4f} bar",
        f"  start of combustion {pe.start_of_combustion_deg(res.rpm):.2f} deg, duration {pe.burn_duration_deg(res.rpm):.2f} deg",
        f"  trapped mass {res.mass * 1e6:.2f} mg, residual fraction {res.residual_fraction:.4f},"
        f" volumetric efficiency {res.volumetric_efficiency:.4f}",
        f"  heat released {res.q_total:.2f} J, p at IVC {res.p_ivc / BAR:.4f} bar, T at IVC {res.T_ivc:.1f} K",
        f"  peak {pmax:.2f} bar at {amax:.2f} deg, net IMEP {_imep(res):.3f} bar",
    ]
    return "\n".join(lines)


def _rpm_name(rpm: float) -> str:
    return f"{rpm:g}" if rpm != int(rpm) else str(int(rpm))


def motored(params: EngineCombustion) -> EngineCombustion:
    """The same engine with no heat release: the pressure trace of a misfiring (motored) cylinder."""
    from dataclasses import replace

    return replace(params, combustion_efficiency=0.0)


def write_tables(prefix: Path, rpms, params: EngineCombustion | None = None) -> list[Path]:
    """Write ``PREFIX.<rpm>`` tables (0..719 deg, 1 deg) for each speed.

    Parameters
    ----------
    prefix : Path
        Path prefix; ``prefix.<rpm>`` is written for each speed.
    rpms : iterable of float
        Engine speeds [rev/min].
    params : EngineCombustion, optional
        Model parameters (default: the inline-4 example's).

    Returns
    -------
    list of Path
        The files written, in the order of ``rpms``.
    """
    params = params or EngineCombustion()
    prefix = Path(prefix)
    prefix.parent.mkdir(parents=True, exist_ok=True)
    angles = np.arange(0.0, CYCLE_DEG, 1.0)
    out = []
    for rpm in rpms:
        res = simulate_cycle(params, float(rpm))
        path = prefix.with_name(f"{prefix.name}.{_rpm_name(float(rpm))}")
        write_pressure_table(path, angles, res.pressure(angles) / BAR, header=_header(res))
        out.append(path)
    return out


def summary_table(rpms, params: EngineCombustion | None = None) -> str:
    """Markdown table: speed, breathing, peak pressure and angle, IMEP per speed."""
    params = params or EngineCombustion()
    rows = ["| rev/min | p_int [bar] | eta_v [-] | x_res [-] | p_max [bar] | at [deg ATDC] | IMEP [bar] |",
            "|---:|---:|---:|---:|---:|---:|---:|"]
    for rpm in rpms:
        res = simulate_cycle(params, float(rpm))
        pmax, amax = _peak(res)
        rows.append(f"| {_rpm_name(float(rpm))} | {params.intake_pressure(rpm) / BAR:.3f} |"
                    f" {res.volumetric_efficiency:.3f} | {res.residual_fraction:.3f} |"
                    f" {pmax:.1f} | {amax:.1f} | {_imep(res):.2f} |")
    return "\n".join(rows)


def _rpm_range(text: str) -> list[float]:
    """``START:STOP:STEP`` (inclusive) or a comma list, in rev/min."""
    if ":" in text:
        start, stop, step = (float(v) for v in text.split(":"))
        n = int(math.floor((stop - start) / step + 1e-9)) + 1
        return [start + i * step for i in range(n)]
    return [float(v) for v in text.split(",")]


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m vproto.model.combustion OUTPREFIX --rpm 750:6500:250``."""
    ap = argparse.ArgumentParser(prog="python -m vproto.model.combustion",
                                 description="Write single-zone cylinder pressure tables PREFIX.<rpm>.")
    ap.add_argument("prefix", type=Path, help="output prefix, e.g. examples/pressure/cylpress")
    ap.add_argument("--rpm", default="750:6500:250", help="START:STOP:STEP (inclusive) or a,b,c [rev/min]")
    ap.add_argument("--summary", action="store_true", help="also print the Markdown peak-pressure table")
    ap.add_argument("--motored", action="store_true",
                    help="no heat release (combustion efficiency 0): the motored trace of a misfiring cylinder")
    args = ap.parse_args(argv)
    rpms = _rpm_range(args.rpm)
    params = motored(EngineCombustion()) if args.motored else None
    for path in write_tables(args.prefix, rpms, params):
        print(path)
    if args.summary:
        print(summary_table(rpms))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
