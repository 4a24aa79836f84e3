"""User torque callbacks for `vproto simulate ... --callback examples/callbacks.py:NAME`.

A callback is called at every evaluation of the dynamics (four times per RK4 step) after the
built-in controllers (gas pressure, governor or mean-speed hold, loads, motor):

- plain Python: ``f(t, angle, speed) -> {node: torque}``, with the time [s] and read-only
  mappings node name -> absolute angle [rad] and speed [rad/s]; returns torques [N m];
- numba: ``@numba.njit f(t, angle, speed, torque)`` with arrays by node index (the order of
  ``machine.node_names``: for the I4 nose, throw1..throw4, flywheel); it adds its torques into
  ``torque``.  It is compiled into the simulation kernel and costs almost nothing per step.

``alternator_ripple`` is exactly the declared excitation

    [[excitation]]
    at = "nose"
    order = 2
    amplitude = "15 N*m"
    phase = "30 deg"

at 3000 rev/min (``tests/test_callbacks.py`` checks the two runs agree), written as a function of
time as a user with a measured ripple would.  ``fan_drag`` depends on the state: a quadratic drag on
the flywheel's speed, which no table of the model file says in this form.
"""

import math

import numba

RPM = 3000.0
OMEGA = RPM * math.pi / 30.0  # crank speed [rad/s]
RIPPLE = 15.0  # [N m]
PHASE = math.radians(30.0)


def alternator_ripple(t, angle, speed):
    """Second-order alternator torque ripple on the nose pulley at 3000 rev/min."""
    return {"nose": RIPPLE * math.cos(2.0 * OMEGA * t + PHASE)}


@numba.njit
def alternator_ripple_numba(t, angle, speed, torque):
    """The same ripple, compiled into the kernel (node 0 is the nose)."""
    torque[0] += RIPPLE * math.cos(2.0 * OMEGA * t + PHASE)


def fan_drag(t, angle, speed):
    """A cooling fan on the flywheel: ``-k ω|ω|`` with k = 2e-5 N m s²."""
    w = speed["flywheel"]
    return {"flywheel": -2e-5 * w * abs(w)}
