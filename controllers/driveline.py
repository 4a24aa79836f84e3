"""Force laws of a vehicle driveline: the variator's contacts, the friction clutch, the engine map.

Plain numbers and arrays in and out, SI; nothing of vproto is imported.

* :func:`schedule` — a piecewise-linear map (ratio or engagement) of time [s] or vehicle speed [m/s],
  continuous, constant beyond its end points.
* :func:`stage_ratios` — a half-toroidal variator at speed ratio ``s = ω_out / ω_in``: contact radii
  ``r1 + r2 = 2 r_m``, ``s = r1 / r2``; roller over input ``R1 = r1 / r_roller``, output over roller
  ``R2 = r_roller / r2``.
* :func:`contact_torque` — one traction contact: the slip deflection ``δ`` is a state with
  ``δ̇ = R ω_driver − ω_driven`` (the velocity form: a ratio that changes does not strain the contact),
  the torque on the driven member ``T = k δ + c δ̇``, on the driver ``−R T``.
* :func:`clutch_torque` — an elasto-plastic friction clutch: a stick spring ``k`` with deflection ``z``
  (a state) carries ``k z + c ω_slip`` while ``|k z|`` stays below the static limit
  ``friction_ratio · T_c``; beyond it the clutch slips with the kinetic torque
  ``T_c tanh(ω_slip / ω_s) + c_μ ω_slip`` (``c_μ`` the friction's speed slope, ``N F_n r_m² dμ/dv``, times
  the engagement; the kinetic torque never turns against the slip) and ``z`` relaxes to ``T_c / k`` (time constant :data:`RELAX`), so a released
  clutch (``T_c → 0``) lets go.  ``T_c = capacity · engagement``.  In slip the power ``T ω_slip`` is
  the friction work (dissipated); in stick the spring stores ``½ k z²``.
* :func:`engine_torque` — bilinear in (speed, throttle) over a table, clamped at its edges.
"""

from __future__ import annotations

import math

from vproto.controllers._jit import njit

__all__ = ["schedule", "stage_ratios", "contact_torque", "clutch_torque", "engine_torque", "RELAX"]

RELAX = 1e-3  # [s] relaxation of the stick spring to the kinetic level while slipping


@njit
def schedule(at, xs, ys, n):
    """Piecewise-linear value at ``at`` of the ``n`` points ``(xs[k], ys[k])`` (clamped beyond the ends)."""
    if n == 1 or at <= xs[0]:
        return ys[0]
    if at >= xs[n - 1]:
        return ys[n - 1]
    k = 0
    while xs[k + 1] < at:
        k += 1
    return ys[k] + (ys[k + 1] - ys[k]) * (at - xs[k]) / (xs[k + 1] - xs[k])


@njit
def stage_ratios(s, mean_radius, roller_radius):
    """``(R1, R2)`` of a half-toroidal variator at speed ratio ``s``."""
    r2 = 2.0 * mean_radius / (1.0 + s)
    return s * r2 / roller_radius, roller_radius / r2


@njit
def contact_torque(delta, ratio, w_driver, w_driven, stiffness, damping):
    """``(T on the driven member, δ̇)`` of a traction contact at deflection ``delta`` [rad of the driven side]."""
    rate = ratio * w_driver - w_driven
    return stiffness * delta + damping * rate, rate


@njit
def clutch_torque(z, w_slip, capacity, stiffness, damping, friction_ratio, slip_speed, slip_damping):
    """``(T, ż)``: the torque [N m] the clutch passes from side a to side b (``−T`` on a, ``+T`` on b) and the
    rate of its stick deflection ``z`` [rad], at slip speed ``w_slip = ω_a − ω_b``, torque capacity
    ``capacity`` and kinetic speed slope ``slip_damping`` [N m s/rad] (both already times the engagement)."""
    if capacity <= 0.0:
        return 0.0, -z / RELAX
    elastic = stiffness * z + damping * w_slip
    static = friction_ratio * capacity
    if abs(stiffness * z) < static and abs(elastic) <= static:
        return elastic, w_slip  # stick
    if w_slip != 0.0:
        kinetic = capacity * math.tanh(w_slip / slip_speed) + slip_damping * w_slip
        if kinetic * w_slip < 0.0:  # friction falling with the sliding speed stops at zero, never drives
            kinetic = 0.0
    else:
        kinetic = math.copysign(capacity, z)
    target = kinetic / stiffness
    rate = (target - z) / RELAX
    if (z - target) * w_slip < 0.0:  # unloading towards the kinetic level: follow the slip, not faster
        rate = w_slip if abs(w_slip) < abs(rate) else rate
    return kinetic, rate


@njit
def engine_torque(speed, throttle, speeds, n_speeds, throttles, n_throttles, table):
    """Engine torque [N m] at ``speed`` [rad/s] and ``throttle`` (0..1): bilinear over ``table`` (row-major,
    one row of ``n_speeds`` torques per throttle), clamped at the map's edges."""
    w = min(max(speed, speeds[0]), speeds[n_speeds - 1])
    i = 0
    while i < n_speeds - 2 and speeds[i + 1] < w:
        i += 1
    a = (w - speeds[i]) / (speeds[i + 1] - speeds[i]) if n_speeds > 1 else 0.0
    th = min(max(throttle, throttles[0]), throttles[n_throttles - 1])
    j = 0
    while j < n_throttles - 2 and throttles[j + 1] < th:
        j += 1
    b = (th - throttles[j]) / (throttles[j + 1] - throttles[j]) if n_throttles > 1 else 0.0
    lo = table[j * n_speeds + i] * (1.0 - a) + table[j * n_speeds + i + 1] * a
    if n_throttles == 1:
        return lo
    hi = table[(j + 1) * n_speeds + i] * (1.0 - a) + table[(j + 1) * n_speeds + i + 1] * a
    return lo * (1.0 - b) + hi * b
