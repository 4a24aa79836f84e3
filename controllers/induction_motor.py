"""Induction motor: equivalent circuit, nameplate fit, dq machine, reference start-up.

Physics core only (no MuJoCo).  SI inside: ohm, henry, hertz, volt (RMS
line-to-line on the nameplate), rad/s, N m.

Circuit
-------
Per-phase T-equivalent circuit: stator ``Rs + jXls``, magnetising ``jXm``,
and one rotor cage ``Rr/s + jXlr`` (``rotor="single"``) or two cages in
parallel (``Rr/s + jXlr`` outer/starting cage, ``Rr2/s + jXlr2``
inner/running cage, ``rotor="double"``; the usual way to represent the deep-bar
effect with constant parameters).  ``X = 2π f L``.  Parameters are per phase
of the winding as connected: star (phase voltage ``V/√3``) or delta (phase
voltage ``V``).

dq machine
----------
Amplitude-invariant space vectors ``x = (2/3)(x_a + a x_b + a² x_c)``
(``a = e^{j2π/3}``), so a phase quantity is ``x_a = Re(x_dq e^{jω_e t})`` and
the peak phase value is ``|x_dq|``.  The frame rotates at the line angular frequency
``ω_e = 2π f`` (synchronous frame), its d axis on the phase-a axis at the
switching instant ``t = 0``.  A supply ``v_a = √2 V_ph cos(ω_e t + α)`` is then
the constant vector ``v_d = √2 V_ph cos α``, ``v_q = √2 V_ph sin α``: no time
is needed inside (all three poles closing together, α only rotates the
solution: the torque does not depend on it).  States are the flux linkages (V s) of the stator and of
each rotor cage, ``psi = [ψ_sd, ψ_sq, ψ_r1d, ψ_r1q (, ψ_r2d, ψ_r2q)]``
(4 or 6 entries, rotor quantities referred to the stator).  Motor reference
arrows::

    dψ_s/dt  = v − Rs i_s − j ω_e ψ_s
    dψ_rk/dt =   − Rrk i_rk − j (ω_e − ω_r) ψ_rk        (cages short-circuited)
    ψ = L i,  L = [[Ls, Lm, Lm], [Lm, Lr1, Lm], [Lm, Lm, Lr2]] per axis

with ``Ls = Lls + Lm``, ``Lrk = Llrk + Lm`` and the electrical rotor speed
``ω_r = (p/2) ω_m`` (``p`` poles, ``ω_m`` mechanical speed, rad/s).  Air-gap
torque ``T = (3/2)(p/2)(ψ_sd i_sq − ψ_sq i_sd)``: positive in the direction of
rotation of the field (motoring for ``0 < s < 1``, slip ``s = 1 − ω_r/ω_e``);
the stator (frame) carries the reaction ``−T``.

Transients (what the tests pin): at standstill each axis in the stator frame is a
transformer with a short-circuited secondary, two real modes: a leakage mode
``1/τ ≈ 1/τs' + 1/τr'`` (``τs' = σ Ls/Rs``, ``τr' = σ Lr/Rr``) and a magnetising
mode ``τ ≈ Ls/Rs + Lr/Rr`` (seconds for a large machine); in the synchronous
frame both show as line frequency in the torque.  With the rotor turning at
``ω_r ≫ 1/τr'`` the stator DC flux decays with ``τs'`` and the rotor flux with
``τr'`` at slip frequency.  :func:`linear_modes` gives the exact eigenvalues.

Events: switching on direct-on-line at angle α = the constant voltage above
from zero fluxes; terminal short circuit = ``v_d = v_q = 0`` with the fluxes
continuing; supply cut (open circuit) = stator current zero: project the state
with :func:`cut_supply` (rotor fluxes continuous, stator flux jumps to
``Lm Σ i_rk``) and integrate :func:`open_circuit_derivatives` (torque zero).

The flat parameter array of :func:`pack` is what the numba cores take; its
layout is given by the ``P_*`` index constants (``2 * int(p[P_NW])`` flux
states).  The cores allocate their small result arrays and have no other side
effects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from vproto.controllers._jit import njit

__all__ = [
    "InductionMotorParams",
    "NameplateFit",
    "from_nameplate",
    "steady_state",
    "steady_torque",
    "breakdown",
    "kloss_torque",
    "kloss_breakdown_slip",
    "pack",
    "n_flux",
    "currents",
    "flux_derivatives",
    "electromagnetic_torque",
    "open_circuit_derivatives",
    "cut_supply",
    "supply_voltage_dq",
    "steady_fluxes",
    "dq_steady_torque",
    "linear_modes",
    "fixed_speed_response",
    "start_up",
]

SQRT2 = math.sqrt(2.0)
SQRT3 = math.sqrt(3.0)


# --------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class NameplateFit:
    """What :meth:`InductionMotorParams.from_nameplate` fitted and how well.

    ``targets`` / ``achieved`` map each fitted quantity to the requested and the
    circuit's value; ``residuals`` are the relative misfits ``achieved/target − 1``;
    ``assumptions`` lists what was not given and had to be assumed.
    """

    targets: dict
    achieved: dict
    residuals: dict
    assumptions: dict
    max_residual: float


@dataclass(frozen=True)
class InductionMotorParams:
    """Per-phase equivalent-circuit parameters of a three-phase induction motor (SI).

    ``Rs, Rr, Lls, Llr, Lm`` [ohm, H]: stator resistance, rotor (outer cage)
    resistance and leakage, stator leakage, magnetising inductance.
    ``Rr2, Llr2``: the inner (running) cage of a double-cage rotor, ``None``
    for a single cage.  ``poles`` (even), ``frequency`` [Hz], ``voltage`` [V]
    RMS line-to-line, ``star`` (else delta).  ``rated_power`` [W] and
    ``rated_speed_rpm`` [rev/min] are optional nameplate data (needed for
    :attr:`rated_torque` / :attr:`rated_slip`); ``fit`` is the nameplate fit
    report when the parameters came from :meth:`from_nameplate`.
    """

    Rs: float
    Rr: float
    Lls: float
    Llr: float
    Lm: float
    poles: int
    frequency: float
    voltage: float
    star: bool = True
    Rr2: Optional[float] = None
    Llr2: Optional[float] = None
    rated_power: Optional[float] = None
    rated_speed_rpm: Optional[float] = None
    fit: Optional[NameplateFit] = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("Rs", "Rr", "Lls", "Llr", "Lm", "frequency", "voltage"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"InductionMotorParams.{name}: a positive finite number, got {v!r}")
        if not (isinstance(self.poles, (int, np.integer)) and self.poles >= 2 and self.poles % 2 == 0):
            raise ValueError(f"InductionMotorParams.poles: an even integer >= 2, got {self.poles!r}")
        if (self.Rr2 is None) != (self.Llr2 is None):
            raise ValueError("InductionMotorParams: give both Rr2 and Llr2 (double cage) or neither")
        for name in ("Rr2", "Llr2", "rated_power", "rated_speed_rpm"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"InductionMotorParams.{name}: a positive finite number or None, got {v!r}")

    # ---- derived quantities
    @property
    def double_cage(self) -> bool:
        return self.Rr2 is not None

    @property
    def pole_pairs(self) -> float:
        return self.poles / 2

    @property
    def omega_e(self) -> float:
        """Line angular frequency [rad/s]."""
        return 2.0 * math.pi * self.frequency

    @property
    def synchronous_speed(self) -> float:
        """Synchronous mechanical speed [rad/s]."""
        return self.omega_e / self.pole_pairs

    @property
    def synchronous_speed_rpm(self) -> float:
        return 60.0 * self.frequency / self.pole_pairs

    @property
    def phase_voltage(self) -> float:
        """RMS voltage across one phase winding [V]."""
        return self.voltage / SQRT3 if self.star else self.voltage

    @property
    def rated_slip(self) -> float:
        if self.rated_speed_rpm is None:
            raise ValueError("InductionMotorParams: rated_speed_rpm not given")
        return 1.0 - self.rated_speed_rpm / self.synchronous_speed_rpm

    @property
    def rated_torque(self) -> float:
        """Rated shaft torque ``P / ω_m,rated`` [N m]."""
        if self.rated_power is None or self.rated_speed_rpm is None:
            raise ValueError("InductionMotorParams: rated_power and rated_speed_rpm needed for the rated torque")
        return self.rated_power / (self.rated_speed_rpm * math.pi / 30.0)

    @property
    def sigma(self) -> float:
        """Leakage coefficient ``1 − Lm²/(Ls Lr)`` of the (outer-cage) single-cage circuit."""
        Ls, Lr = self.Lls + self.Lm, self.Llr + self.Lm
        return 1.0 - self.Lm**2 / (Ls * Lr)

    @property
    def stator_transient_time_constant(self) -> float:
        """``τ_s' = σ Ls / Rs`` [s] (single cage: decay of the stator DC flux with a fast rotor)."""
        return self.sigma * (self.Lls + self.Lm) / self.Rs

    @property
    def rotor_transient_time_constant(self) -> float:
        """``τ_r' = σ Lr / Rr`` [s] (single cage)."""
        return self.sigma * (self.Llr + self.Lm) / self.Rr

    def line_current(self, phase_current):
        """Line current from the phase-winding current (RMS)."""
        return np.asarray(phase_current) * (1.0 if self.star else SQRT3)

    # ---- nameplate fit
    @classmethod
    def from_nameplate(
        cls,
        rated_power: float,
        rated_speed_rpm: float,
        poles: int,
        frequency: float,
        voltage: float,
        breakdown_torque_ratio: float,
        locked_rotor_torque_ratio: float,
        starting_current_ratio: float,
        *,
        efficiency: Optional[float] = None,
        power_factor: Optional[float] = None,
        star: bool = True,
        rotor: str = "double",
        stator_resistance: Optional[float] = None,
        stator_copper_share: float = 0.4,
        stator_leakage_share: float = 0.4,
        tol: float = 1e-3,
    ) -> "InductionMotorParams":
        """Fit the equivalent circuit to nameplate / data-sheet values.

        Inputs: rated power [W] (shaft), rated speed [rev/min], poles, line
        frequency [Hz], line voltage [V RMS line-to-line]; breakdown (pull-out)
        torque, locked-rotor torque (both / rated torque) and locked-rotor
        current (/ rated current); optionally the rated efficiency and power
        factor.

        Method: nonlinear least squares (``scipy.optimize.least_squares``,
        trust-region reflective, unknowns as logarithms of per-unit values so
        they stay positive) on the relative residuals of

        1. air-gap torque at rated slip ``s_r = 1 − n_r/n_s`` = rated torque
           ``P/ω_m,r`` (mechanical losses are not in the circuit, so the
           air-gap torque stands for the shaft torque);
        2. maximum motoring torque over ``0 < s ≤ 1`` = breakdown ratio × rated;
        3. torque at ``s = 1`` = locked-rotor ratio × rated;
        4. ``|I_s(1)| / |I_s(s_r)|`` = starting-current ratio (rated current is
           the circuit's own current at rated slip);
        5. the stator resistance: ``stator_resistance`` [ohm] if given (then
           fixed, no residual); else the stator copper loss at rated slip
           ``3 |I_s|² Rs`` equals ``stator_copper_share`` × (total losses
           ``P(1/η − 1)`` − rotor copper loss ``s_r P_ag``) when the efficiency
           is given (the rest: core, friction, stray losses, which the circuit
           does not carry), or equals the rotor copper loss (a typical
           ratio for large machines) when it is not;
        6. power factor at rated slip = ``power_factor`` (assumed 0.85 if not
           given: it is what fixes ``Xm``).

        Unknowns: ``rotor="single"``: ``Rs, Rr, Xm`` and ``X_ls = X_lr``
        (4 unknowns, 6 residuals: over-determined, consistent only for a motor
        that really behaves like a single cage).  ``rotor="double"`` (default):
        ``Rs, Rr, X_lr`` (outer cage), ``Rr2, X_lr2`` (inner cage), ``Xm``,
        ``X_ls`` with the 7th condition ``X_ls = stator_leakage_share`` × the
        locked-rotor reactance ``Im Z_in(s=1)`` (IEEE 112's empirical split,
        0.4 for NEMA design B; 0.5 for A/D, 0.3 for C): 7 unknowns, 7
        residuals, square; the solution is the one reached from the documented
        Kloss-based initial guess (plus seeded restarts if that one stalls).  A single cage with a rated
        slip of about 1 % and a breakdown ratio about 2 has a locked-rotor torque
        of only about ``2 b s_b ≈ 0.15`` rated (Kloss, ``s_b ≈ s_r(b + √(b²−1))``);
        the data sheets of large motors (locked-rotor 0.7–1.5, current 5–7)
        need the deep-bar effect, i.e. the double cage.

        The residuals are reported in ``params.fit``; a ``ValueError`` names the
        residuals when the best fit misses any target by more than ``tol``
        (relative), or the data are inconsistent on their face.
        """
        return _fit_nameplate(
            cls, rated_power, rated_speed_rpm, poles, frequency, voltage,
            breakdown_torque_ratio, locked_rotor_torque_ratio, starting_current_ratio,
            efficiency=efficiency, power_factor=power_factor, star=star, rotor=rotor,
            stator_resistance=stator_resistance, stator_copper_share=stator_copper_share,
            stator_leakage_share=stator_leakage_share, tol=tol,
        )


# --------------------------------------------------------------------------- steady state (closed form)


def _impedances(params: InductionMotorParams, slip):
    """Circuit pieces at slip (arrays): Thevenin voltage/impedance seen by the rotor, rotor branch."""
    s = np.asarray(slip, dtype=float)
    we = params.omega_e
    Xls, Xm = we * params.Lls, we * params.Lm
    Zs = params.Rs + 1j * Xls
    Zm = 1j * Xm
    V = params.phase_voltage
    Vth = V * Zm / (Zs + Zm)
    Zth = Zs * Zm / (Zs + Zm)
    with np.errstate(divide="ignore", invalid="ignore"):
        Y = 1.0 / (params.Rr / s + 1j * we * params.Llr)
        if params.double_cage:
            Y = Y + 1.0 / (params.Rr2 / s + 1j * we * params.Llr2)
        Y = np.where(s == 0.0, 0.0, Y)
    return Vth, Zth, Y, Zs, Zm, V


def steady_torque(params: InductionMotorParams, slip) -> np.ndarray:
    """Steady air-gap torque [N m] of the equivalent circuit at slip (vectorised).

    Thevenin equivalent of supply, stator and magnetising branch seen by the
    rotor: ``V_th = V jXm/(Rs + j(Xls + Xm))``, ``Z_th = (Rs + jXls) ∥ jXm``;
    rotor current ``I_r = V_th/(Z_th + Z_r(s))`` with ``Z_r = Rr/s + jXlr``
    (single cage; for two cages their parallel combination); torque
    ``T = 3 |I_r|² Re Z_r / ω_s`` (air-gap power over synchronous mechanical
    speed).  For one cage this is the classical
    ``T = 3 V_th² (Rr/s) / (ω_s [(R_th + Rr/s)² + (X_th + X_lr)²])``.
    """
    Vth, Zth, Y, *_ = _impedances(params, slip)
    # with Y = 1/Z_r (0 at s = 0): I_r = V_th Y / (1 + Z_th Y) and Re Z_r = Re Y / |Y|², so
    # P_ag = 3 |I_r|² Re Z_r = 3 |V_th / (1 + Z_th Y)|² Re Y  (no division by zero at synchronism)
    pag = 3.0 * np.abs(Vth / (1.0 + Zth * Y)) ** 2 * np.real(Y)
    return pag / params.synchronous_speed


def steady_state(params: InductionMotorParams, slip) -> dict:
    """Steady operating point(s) at slip: torque [N m], stator phase current [A RMS],
    line current [A RMS], power factor, input power [W], mechanical (air-gap) power [W],
    circuit efficiency (no core / mechanical losses), rotor copper loss [W], stator copper loss [W].
    """
    s = np.asarray(slip, dtype=float)
    Vth, Zth, Y, Zs, Zm, V = _impedances(params, s)
    # input impedance Zs + Zm ∥ Zr; with Y = 1/Zr: Zm∥Zr = Zm/(1 + Zm Y)
    Zin = Zs + Zm / (1.0 + Zm * Y)
    Is = V / Zin
    Sin = 3.0 * V * np.conj(Is)
    pin = np.real(Sin)
    T = steady_torque(params, s)
    pag = T * params.synchronous_speed
    pmech = pag * (1.0 - s)
    pcu_s = 3.0 * np.abs(Is) ** 2 * params.Rs
    with np.errstate(divide="ignore", invalid="ignore"):
        eff = np.where(pin > 0, pmech / pin, np.nan)
    return {
        "torque": T,
        "stator_current": np.abs(Is),
        "line_current": params.line_current(np.abs(Is)),
        "power_factor": pin / np.abs(Sin),
        "input_power": pin,
        "mechanical_power": pmech,
        "efficiency": eff,
        "rotor_copper_loss": s * pag,
        "stator_copper_loss": pcu_s,
    }


def breakdown(params: InductionMotorParams) -> tuple[float, float]:
    """Breakdown (maximum motoring) torque [N m] and its slip over ``0 < s ≤ 1``."""
    from scipy.optimize import minimize_scalar

    if not params.double_cage:
        # closed form (single cage): s_b = Rr / |Z_th + jXlr|, T_b = 3 V_th² / (2 ω_s (R_th + |Z_th + jXlr|))
        Vth, Zth, *_ = _impedances(params, 1.0)
        zz = abs(Zth + 1j * params.omega_e * params.Llr)
        sb = params.Rr / zz
        if sb < 1.0:
            return 3.0 * abs(Vth) ** 2 / (2.0 * params.synchronous_speed * (Zth.real + zz)), sb
        return float(steady_torque(params, 1.0)), 1.0
    x = np.linspace(math.log(1e-5), 0.0, 400)
    T = steady_torque(params, np.exp(x))
    k = int(np.argmax(T))
    if k == len(x) - 1:
        return float(T[-1]), 1.0
    lo, hi = x[max(k - 1, 0)], x[min(k + 1, len(x) - 1)]
    res = minimize_scalar(lambda u: -float(steady_torque(params, math.exp(u))), bounds=(lo, hi),
                          method="bounded", options={"xatol": 1e-12})
    return -float(res.fun), math.exp(res.x)


def kloss_torque(slip, T_breakdown: float, s_breakdown: float) -> np.ndarray:
    """Kloss torque–slip curve ``T = 2 T_b / (s/s_b + s_b/s)`` [N m] (vectorised, odd in s).

    Steady only (no electrical transient).  Breakdown point either the circuit's own
    (:func:`breakdown`: exact at ``s_b``) or from the nameplate (:func:`kloss_breakdown_slip`:
    exact at the rated point and the breakdown torque); either way a small-slip model — it has no
    deep-bar effect, so it underestimates the locked-rotor torque of a large motor.
    """
    s = np.asarray(slip, dtype=float)
    return 2.0 * T_breakdown * s * s_breakdown / (s * s + s_breakdown * s_breakdown)


def kloss_breakdown_slip(rated_slip: float, breakdown_torque_ratio: float) -> float:
    """Breakdown slip of the Kloss curve through the rated point: ``s_b = s_r (b + √(b² − 1))``.

    With ``T_b = b T_rated`` the Kloss curve then passes through ``(s_r, T_rated)`` exactly.
    """
    b = breakdown_torque_ratio
    if not b > 1.0:
        raise ValueError(f"kloss_breakdown_slip: breakdown_torque_ratio must exceed 1, got {b!r}")
    return rated_slip * (b + math.sqrt(b * b - 1.0))


# --------------------------------------------------------------------------- nameplate fit


def _fit_nameplate(cls, P, n_r, poles, f, V, b, lr, ic, *, efficiency, power_factor, star, rotor,
                   stator_resistance, stator_copper_share, stator_leakage_share, tol):
    from scipy.optimize import least_squares

    def bad(msg):
        raise ValueError(f"from_nameplate: {msg}")

    for name, v in (("rated_power", P), ("rated_speed_rpm", n_r), ("frequency", f), ("voltage", V),
                    ("breakdown_torque_ratio", b), ("locked_rotor_torque_ratio", lr),
                    ("starting_current_ratio", ic)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            bad(f"{name} must be a positive finite number, got {v!r}")
    if not (isinstance(poles, (int, np.integer)) and poles >= 2 and poles % 2 == 0):
        bad(f"poles must be an even integer >= 2, got {poles!r}")
    if rotor not in ("single", "double"):
        bad(f"rotor must be 'single' or 'double', got {rotor!r}")
    n_s = 120.0 * f / poles
    s_r = 1.0 - n_r / n_s
    if not (0.0 < s_r < 0.5):
        bad(f"rated speed {n_r} rev/min must lie below the synchronous speed {n_s:g} rev/min "
            f"(rated slip {s_r:.4g} not in (0, 0.5))")
    if b <= 1.0:
        bad(f"breakdown_torque_ratio {b} must exceed 1 (the rated point lies below breakdown)")
    if lr > b:
        bad(f"locked_rotor_torque_ratio {lr} exceeds breakdown_torque_ratio {b} "
            f"(breakdown is the maximum torque over 0 < s <= 1)")
    if ic <= 1.0:
        bad(f"starting_current_ratio {ic} must exceed 1")
    if efficiency is not None and not (0.0 < efficiency < 1.0):
        bad(f"efficiency must lie in (0, 1), got {efficiency!r}")
    if power_factor is not None and not (0.0 < power_factor <= 1.0):
        bad(f"power_factor must lie in (0, 1], got {power_factor!r}")
    if not (0.0 < stator_copper_share <= 1.0):
        bad(f"stator_copper_share must lie in (0, 1], got {stator_copper_share!r}")
    if not (0.0 < stator_leakage_share < 1.0):
        bad(f"stator_leakage_share must lie in (0, 1), got {stator_leakage_share!r}")
    assumptions = {}
    pf = power_factor
    if pf is None:
        pf = 0.85
        assumptions["power_factor"] = "0.85 assumed (not given): fixes the magnetising reactance"
    T_n = P / (n_r * math.pi / 30.0)
    w_s = 2.0 * math.pi * f / (poles / 2)
    if efficiency is not None:
        # air-gap power at standstill (lr T_n ω_s) cannot exceed the input power 3 V_ph I_st ≤ ic · P/(η pf)
        if lr * T_n * w_s > ic * P / (efficiency * pf):
            bad(f"locked-rotor torque {lr} x rated needs an air-gap power of {lr * T_n * w_s / P:.3g} x rated power "
                f"but the starting current {ic} x rated can carry at most {ic / (efficiency * pf):.3g} x "
                f"(ic / (efficiency * power_factor))")
        p_loss = P * (1.0 / efficiency - 1.0)
        p_rcu = s_r / (1.0 - s_r) * P
        if stator_resistance is None and p_loss <= p_rcu:
            bad(f"efficiency {efficiency} leaves total losses {p_loss:.4g} W, not more than the rotor copper "
                f"loss at rated slip s_r P/(1-s_r) = {p_rcu:.4g} W")
    Vph = V / SQRT3 if star else V
    Zb = 3.0 * Vph**2 / P  # per-unit impedance base (per phase of the winding)
    Lb = Zb / (2.0 * math.pi * f)

    single = rotor == "single"
    # unknowns, per unit, as logarithms: names in order
    names = ["Rr", "Xlr", "Xm"] + ([] if single else ["Rr2", "Xlr2", "Xls"])
    if stator_resistance is None:
        names.append("Rs")
    ix = {k: i for i, k in enumerate(names)}

    def make(x):
        q = np.exp(np.asarray(x, float))
        rs = q[ix["Rs"]] if stator_resistance is None else stator_resistance / Zb
        xls = q[ix["Xlr"]] if single else q[ix["Xls"]]
        kw = {} if single else {"Rr2": float(q[ix["Rr2"]] * Zb), "Llr2": float(q[ix["Xlr2"]] * Lb)}
        return cls(Rs=float(rs * Zb), Rr=float(q[ix["Rr"]] * Zb), Lls=float(xls * Lb), Llr=float(q[ix["Xlr"]] * Lb),
                   Lm=float(q[ix["Xm"]] * Lb), poles=int(poles), frequency=float(f), voltage=float(V), star=star,
                   rated_power=float(P), rated_speed_rpm=float(n_r), **kw)

    def quantities(p):
        st = steady_state(p, np.array([s_r, 1.0]))
        Tb, sb = breakdown(p)
        q = {
            "rated_torque": float(st["torque"][0]),
            "breakdown_torque_ratio": Tb / T_n,
            "locked_rotor_torque_ratio": float(st["torque"][1]) / T_n,
            "starting_current_ratio": float(st["stator_current"][1] / st["stator_current"][0]),
            "power_factor": float(st["power_factor"][0]),
            "breakdown_slip": sb,
        }
        if stator_resistance is None:
            q["stator_copper_loss"] = float(st["stator_copper_loss"][0])
            q["stator_copper_loss_target"] = (
                stator_copper_share * (P * (1.0 / efficiency - 1.0) - float(st["rotor_copper_loss"][0]))
                if efficiency is not None else float(st["rotor_copper_loss"][0]))
        if not single:
            Zin = p.phase_voltage / float(st["stator_current"][1])  # |Z| at s = 1; reactance from the power factor
            x_lr_total = Zin * math.sqrt(max(1.0 - float(st["power_factor"][1]) ** 2, 0.0))
            q["stator_leakage"] = p.omega_e * p.Lls
            q["stator_leakage_target"] = stator_leakage_share * x_lr_total
        return q

    targets = {"rated_torque": T_n, "breakdown_torque_ratio": b, "locked_rotor_torque_ratio": lr,
               "starting_current_ratio": ic, "power_factor": pf}
    implicit = ["stator_copper_loss"] if stator_resistance is None else []
    if not single:
        implicit.append("stator_leakage")
    n_res = len(targets) + len(implicit)

    def resid(x):
        try:
            q = quantities(make(x))
        except ValueError:
            return np.full(n_res, 1e3)
        r = [q[k] / targets[k] - 1.0 for k in targets]
        for k in implicit:
            tgt = q[k + "_target"]
            r.append(q[k] / tgt - 1.0 if tgt > 0 else 1e3)
        return np.array(r)

    # initial guesses (per unit) from the Kloss shape: s_b ≈ s_r (b + √(b²−1)), total leakage ≈ 1/(2 b)
    s_b = s_r * (b + math.sqrt(b * b - 1.0))
    xtot = 1.0 / (2.0 * b)
    guess = {"Rr": s_b * xtot, "Xlr": xtot / 2, "Xm": 2.5, "Rs": 0.5 * s_r}
    if not single:
        # outer cage: high resistance (starting), small leakage; inner cage: low resistance, larger leakage
        guess.update({"Rr": 0.05, "Xlr": 0.03, "Rr2": s_r, "Xlr2": xtot / 2, "Xls": xtot / 2})
    x0 = np.log([guess[k] for k in names])
    best = None
    rng = np.random.default_rng(0)
    starts = [x0] + [x0 + rng.normal(0.0, 0.7, len(x0)) for _ in range(8)]
    for xs in starts:
        sol = least_squares(resid, xs, method="trf", xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=4000,
                            bounds=(np.full(len(xs), math.log(1e-6)), np.full(len(xs), math.log(1e3))))
        if best is None or sol.cost < best.cost:
            best = sol
        if np.max(np.abs(sol.fun)) < 1e-10:
            break
    p = make(best.x)
    q = quantities(p)
    achieved = {k: q[k] for k in targets}
    for k in implicit:
        targets[k] = q[k + "_target"]
        achieved[k] = q[k]
    residuals = {k: achieved[k] / targets[k] - 1.0 for k in targets}
    if stator_resistance is None:
        assumptions["stator_resistance"] = (
            f"stator copper loss = {stator_copper_share} x (total losses - rotor copper loss) at rated"
            if efficiency is not None else "stator copper loss = rotor copper loss at rated (typical ratio)")
    else:
        assumptions["stator_resistance"] = f"given: {stator_resistance} ohm"
    assumptions["leakage"] = ("X_ls = X_lr" if single else
                              f"X_ls = {stator_leakage_share} x locked-rotor reactance (IEEE 112 split)")
    achieved["breakdown_slip"] = q["breakdown_slip"]
    worst = max(abs(v) for v in residuals.values())
    fit = NameplateFit(targets=targets, achieved=achieved, residuals=residuals, assumptions=assumptions,
                       max_residual=worst)
    if worst > tol:
        lines = ", ".join(f"{k} {achieved[k]:.4g} (wanted {targets[k]:.4g}, {residuals[k]:+.2%})" for k in residuals)
        hint = ""
        if single:
            hint = (f"; a single cage with rated slip {s_r:.3%} and breakdown {b} reaches a locked-rotor torque of "
                    f"only about {2 * b * s_b / (1 + s_b**2):.2f} x rated (Kloss): use rotor='double'")
        bad(f"the nameplate data are inconsistent with a {rotor}-cage circuit: best fit misses by "
            f"{worst:.2%} > tol {tol:.2%}: {lines}{hint}")
    object.__setattr__(p, "fit", fit)
    return p


from_nameplate = InductionMotorParams.from_nameplate


# --------------------------------------------------------------------------- dq machine (numba cores)

# layout of the packed parameter array
P_NW = 0  # windings per axis: 2 (single cage) or 3 (double cage)
P_R = 1  # resistances R[w], w = 0 stator, 1 outer cage, 2 inner cage (3 entries)
P_WE = 4  # line angular frequency ω_e [rad/s]
P_PP = 5  # pole pairs p/2
P_GAM = 6  # inverse inductance matrix Γ = L⁻¹ per axis (3x3 row-major, 9 entries)
P_VPK = 15  # peak phase voltage √2 V_ph [V]
P_LM = 16  # magnetising inductance [H]
P_SIZE = 17


def pack(params: InductionMotorParams) -> np.ndarray:
    """Flat float64 parameter array for the numba cores (layout: the ``P_*`` constants)."""
    Lm = params.Lm
    if params.double_cage:
        L = np.array([[params.Lls + Lm, Lm, Lm], [Lm, params.Llr + Lm, Lm], [Lm, Lm, params.Llr2 + Lm]])
        R = [params.Rs, params.Rr, params.Rr2]
        nw = 3
    else:
        L = np.array([[params.Lls + Lm, Lm], [Lm, params.Llr + Lm]])
        R = [params.Rs, params.Rr, 0.0]
        nw = 2
    G = np.zeros((3, 3))
    G[:nw, :nw] = np.linalg.inv(L)
    p = np.zeros(P_SIZE)
    p[P_NW] = nw
    p[P_R:P_R + 3] = R
    p[P_WE] = params.omega_e
    p[P_PP] = params.pole_pairs
    p[P_GAM:P_GAM + 9] = G.ravel()
    p[P_VPK] = SQRT2 * params.phase_voltage
    p[P_LM] = Lm
    return p


def n_flux(params: InductionMotorParams) -> int:
    """Number of flux states (4 single cage, 6 double cage)."""
    return 6 if params.double_cage else 4


def supply_voltage_dq(params_array: np.ndarray, alpha: float = 0.0) -> tuple[float, float]:
    """``(v_d, v_q) = √2 V_ph (cos α, sin α)``: the line voltage switched on at phase angle α."""
    v = params_array[P_VPK]
    return v * math.cos(alpha), v * math.sin(alpha)


@njit
def currents(p, psi):
    """Winding currents [A] (peak, dq) from the flux linkages: ``i = Γ ψ`` per axis (same layout as psi)."""
    nw = int(p[P_NW])
    i = np.zeros(2 * nw)
    for ax in range(2):
        for r in range(nw):
            acc = 0.0
            for c in range(nw):
                acc += p[P_GAM + 3 * r + c] * psi[2 * c + ax]
            i[2 * r + ax] = acc
    return i


@njit
def flux_derivatives(p, psi, omega_mech, v_d, v_q):
    """dψ/dt [V] in the synchronous frame at mechanical speed ω_m [rad/s] and stator voltage (v_d, v_q) [V peak]."""
    nw = int(p[P_NW])
    we = p[P_WE]
    wr = p[P_PP] * omega_mech
    i = currents(p, psi)
    d = np.empty(2 * nw)
    d[0] = v_d - p[P_R] * i[0] + we * psi[1]
    d[1] = v_q - p[P_R] * i[1] - we * psi[0]
    ws = we - wr
    for w in range(1, nw):
        R = p[P_R + w]
        d[2 * w] = -R * i[2 * w] + ws * psi[2 * w + 1]
        d[2 * w + 1] = -R * i[2 * w + 1] - ws * psi[2 * w]
    return d


@njit
def electromagnetic_torque(p, psi):
    """Air-gap torque [N m], positive motoring: ``(3/2)(p/2)(ψ_sd i_sq − ψ_sq i_sd)``."""
    nw = int(p[P_NW])
    isd = 0.0
    isq = 0.0
    for c in range(nw):
        isd += p[P_GAM + c] * psi[2 * c]
        isq += p[P_GAM + c] * psi[2 * c + 1]
    return 1.5 * p[P_PP] * (psi[0] * isq - psi[1] * isd)


@njit
def _rotor_currents_open(p, psi):
    """Rotor currents with the stator open (i_s = 0): invert the rotor block of L per axis."""
    nw = int(p[P_NW])
    ir = np.zeros(2 * nw)
    # rotor block of L from Γ is awkward; rebuild it from the magnetising inductance and Γ's inverse diagonal:
    # L_rr = inverse of (Γ_rr − Γ_rs Γ_ss⁻¹ Γ_sr) (Schur complement identity)
    n = nw - 1
    A = np.zeros((n, n))
    g00 = p[P_GAM]
    for r in range(n):
        for c in range(n):
            A[r, c] = p[P_GAM + 3 * (r + 1) + (c + 1)] - p[P_GAM + 3 * (r + 1)] * p[P_GAM + (c + 1)] / g00
    # i_r = (L_rr)⁻¹ ψ_r = S ψ_r with S = Schur complement A
    for ax in range(2):
        for r in range(n):
            acc = 0.0
            for c in range(n):
                acc += A[r, c] * psi[2 * (c + 1) + ax]
            ir[2 * (r + 1) + ax] = acc
    return ir


@njit
def open_circuit_derivatives(p, psi, omega_mech):
    """dψ/dt with the supply cut (stator current zero): rotor fluxes decay, ψ_s = Lm Σ i_rk follows."""
    nw = int(p[P_NW])
    we = p[P_WE]
    ws = we - p[P_PP] * omega_mech
    ir = _rotor_currents_open(p, psi)
    d = np.zeros(2 * nw)
    for w in range(1, nw):
        R = p[P_R + w]
        d[2 * w] = -R * ir[2 * w] + ws * psi[2 * w + 1]
        d[2 * w + 1] = -R * ir[2 * w + 1] - ws * psi[2 * w]
    # stator flux = Lm Σ i_rk: its derivative from the rotor-current derivatives (ψ_s in the same frame)
    dr = _rotor_currents_open(p, d)
    for w in range(1, nw):
        d[0] += p[P_LM] * dr[2 * w]
        d[1] += p[P_LM] * dr[2 * w + 1]
    return d


@njit
def cut_supply(p, psi):
    """State right after the supply is cut: rotor fluxes kept, stator flux set so that i_s = 0."""
    nw = int(p[P_NW])
    out = psi.copy()
    ir = _rotor_currents_open(p, psi)
    out[0] = 0.0
    out[1] = 0.0
    for w in range(1, nw):
        out[0] += p[P_LM] * ir[2 * w]
        out[1] += p[P_LM] * ir[2 * w + 1]
    return out


# --------------------------------------------------------------------------- linear analysis at fixed speed


def _state_matrix(params: InductionMotorParams, omega_mech: float) -> tuple[np.ndarray, np.ndarray]:
    """``dψ/dt = A ψ + B v`` at fixed speed (real, synchronous frame): (A, B) with B (n, 2)."""
    p = pack(params)
    n = n_flux(params)
    A = np.zeros((n, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = 1.0
        A[:, k] = flux_derivatives(p, e, omega_mech, 0.0, 0.0)
    B = np.zeros((n, 2))
    B[0, 0] = 1.0
    B[1, 1] = 1.0
    return A, B


def steady_fluxes(params: InductionMotorParams, omega_mech: float, v_d: float, v_q: float = 0.0) -> np.ndarray:
    """Equilibrium of the flux ODE at fixed speed: solve ``A ψ = −B v`` (linear)."""
    A, B = _state_matrix(params, omega_mech)
    return np.linalg.solve(A, -B @ np.array([v_d, v_q]))


def dq_steady_torque(params: InductionMotorParams, slip) -> np.ndarray:
    """Steady torque of the dq machine at slip(s), from :func:`steady_fluxes` (vectorised over slip)."""
    p = pack(params)
    vd, _ = supply_voltage_dq(p, 0.0)
    s = np.atleast_1d(np.asarray(slip, dtype=float))
    out = np.array([electromagnetic_torque(p, steady_fluxes(params, (1.0 - si) * params.synchronous_speed, vd))
                    for si in s])
    return out.reshape(np.shape(slip))


def linear_modes(params: InductionMotorParams, omega_mech: float) -> np.ndarray:
    """Eigenvalues [1/s] of the flux ODE at fixed speed (synchronous frame).

    The electrical transients: ``−Re λ`` the decay rates, ``Im λ`` the
    frequencies in the synchronous frame (a component fixed to the stator
    shows up at ``±ω_e``).
    """
    A, _ = _state_matrix(params, omega_mech)
    return np.linalg.eigvals(A)


def fixed_speed_response(params: InductionMotorParams, omega_mech: float, t, alpha: float = 0.0,
                         psi0=None) -> tuple[np.ndarray, np.ndarray]:
    """Exact (matrix-exponential) flux and torque after switching on at fixed speed.

    The flux ODE is linear with constant coefficients at fixed speed:
    ``ψ(t) = ψ_∞ + V e^{Λ t} V⁻¹ (ψ_0 − ψ_∞)`` (eigen-decomposition of A).
    Returns ``(psi (len(t), n), T (len(t)))``.
    """
    p = pack(params)
    vd, vq = supply_voltage_dq(p, alpha)
    A, B = _state_matrix(params, omega_mech)
    x_inf = np.linalg.solve(A, -B @ np.array([vd, vq]))
    x0 = np.zeros(len(x_inf)) if psi0 is None else np.asarray(psi0, float)
    lam, V = np.linalg.eig(A)
    c = np.linalg.solve(V, (x0 - x_inf).astype(complex))
    t = np.asarray(t, dtype=float)
    psi = x_inf[None, :] + np.real((np.exp(np.outer(t, lam)) * c[None, :]) @ V.T)
    T = np.array([electromagnetic_torque(p, row) for row in psi])
    return psi, T


# --------------------------------------------------------------------------- reference start-up


def start_up(params: InductionMotorParams, J: float, load_torque: Callable[[float], float], t_end: float,
             alpha: float = 0.0, *, omega0: float = 0.0, method: str = "LSODA", rtol: float = 1e-9,
             atol: Optional[float] = None, t_eval=None, max_step: float = np.inf):
    """Direct-on-line start of a single inertia: dq fluxes + ``J dω/dt = T − T_load(ω)``.

    Switches on at ``t = 0`` with zero fluxes and voltage phase angle α
    (``v_a = √2 V_ph cos(ω_e t + α)``), from speed ``omega0`` [rad/s].
    ``scipy.integrate.solve_ivp`` (``method`` LSODA or Radau, tight
    tolerances; ``atol`` defaults to 1e-9 × the rated flux for the fluxes and
    1e-9 × ω_s for the speed).  Returns ``(t, ω_m, T)`` [s, rad/s, N m].
    """
    from scipy.integrate import solve_ivp

    if not (J > 0 and math.isfinite(J)):
        raise ValueError(f"start_up: J must be a positive finite inertia [kg m^2], got {J!r}")
    p = pack(params)
    n = n_flux(params)
    vd, vq = supply_voltage_dq(p, alpha)

    def rhs(_t, y):
        psi = y[:n]
        w = y[n]
        d = np.empty(n + 1)
        d[:n] = flux_derivatives(p, psi, w, vd, vq)
        d[n] = (electromagnetic_torque(p, psi) - load_torque(w)) / J
        return d

    if atol is None:
        psi_rated = p[P_VPK] / params.omega_e
        atol = np.r_[np.full(n, 1e-9 * psi_rated), 1e-9 * params.synchronous_speed]
    y0 = np.zeros(n + 1)
    y0[n] = omega0
    sol = solve_ivp(rhs, (0.0, t_end), y0, method=method, rtol=rtol, atol=atol, t_eval=t_eval,
                    max_step=max_step)
    if not sol.success:  # pragma: no cover - diagnostic
        raise RuntimeError(f"start_up: integration failed: {sol.message}")
    T = np.array([electromagnetic_torque(p, sol.y[:n, k]) for k in range(sol.y.shape[1])])
    return sol.t, sol.y[n], T
