"""Road load of a vehicle: rolling resistance and aerodynamic drag (Gillespie; Zhang & Dutta-Roy 2004).

Plain numbers in and out, SI (the speed ``v`` in m/s; the rolling law's own mph is converted here):

* rolling resistance ``F_r = f_r m g`` with the coefficient on concrete
  ``f_r = f0 + 3.24 fs (V / 100)^2.5``, ``V`` the speed in mph;
* aerodynamic drag ``F_a = ½ ρ C_D A v²``;
* ``road_load_force = −tanh(v / V_EPS) (F_r + F_a)``: opposing motion; the ``tanh`` with
  ``V_EPS = 0.01 m/s`` replaces the sign of the rolling part so a vehicle at rest is not pushed back and forth
  (``|F| < F_r`` there, as a tyre at rest carries no rolling resistance);
* ``road_load_slope = d|F|/dv`` for ``v > 0``: the damping the road load adds to a linearised drive train
  (``r_w² · slope`` as an absolute torsional damper at the vehicle's node).

The torque at the wheel is ``r_w · F``.  Nothing of vproto is imported.
"""

from __future__ import annotations

import math

from vproto.controllers._jit import njit

__all__ = ["MPH", "GRAVITY", "V_EPS", "rolling_coefficient", "road_load_force", "road_load_torque",
           "road_load_slope"]

MPH = 0.44704  # [m/s] per mile per hour (exact)
GRAVITY = 9.80665  # [m/s^2] standard gravity
V_EPS = 0.01  # [m/s] width of the sign regularisation at standstill


@njit
def rolling_coefficient(f0, fs, v):
    """``f_r = f0 + 3.24 fs (V/100)^2.5`` with ``V = |v|`` in mph (``v`` [m/s])."""
    return f0 + 3.24 * fs * (abs(v) / MPH / 100.0) ** 2.5


@njit
def road_load_force(v, mass, f0, fs, air_density, drag_coefficient, frontal_area):
    """Road-load force [N] on a vehicle moving at ``v`` [m/s] (negative for ``v > 0``: it opposes motion)."""
    rolling = rolling_coefficient(f0, fs, v) * mass * GRAVITY
    aero = 0.5 * air_density * drag_coefficient * frontal_area * v * v
    return -math.tanh(v / V_EPS) * (rolling + aero)


@njit
def road_load_torque(v, wheel_radius, mass, f0, fs, air_density, drag_coefficient, frontal_area):
    """Road-load torque [N m] at the wheel: ``r_w · road_load_force``."""
    return wheel_radius * road_load_force(v, mass, f0, fs, air_density, drag_coefficient, frontal_area)


@njit
def road_load_slope(v, mass, f0, fs, air_density, drag_coefficient, frontal_area):
    """``d|F|/dv`` [N s/m] at ``|v|`` (without the standstill regularisation): the linearised damping."""
    a = abs(v)
    d_rolling = 3.24 * fs * 2.5 * (a / MPH / 100.0) ** 1.5 / (MPH * 100.0) * mass * GRAVITY
    return d_rolling + air_density * drag_coefficient * frontal_area * a
