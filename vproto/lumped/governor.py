"""Mean-speed governor gains: from a model file, or a default that leaves the orders alone.

The governor is a torsional spring and damper from node ``at`` to the
constant-speed driver (:class:`vproto.model.machine.Governor`).  On the rigid train
(inertia ``J_rigid``, the rigid-body mode of the lumped twin) it is a
one-degree-of-freedom oscillator of frequency ``f_g`` and damping ratio ``ζ_g``:
``k = J (2π f_g)²``, ``c = 2 ζ_g sqrt(k J)``.
"""

from __future__ import annotations

import math

import numpy as np

from vproto.model.machine import Governor, Machine
from vproto.model.rigid_motion import rigid_inertia, tuned_governor  # noqa: F401 - part of this API

__all__ = ["rigid_inertia", "tuned_governor", "default_governor", "DEFAULT_FREQUENCY_RATIO",
           "DEFAULT_DAMPING_RATIO", "hold_gains", "hold_loop_radius", "hold_settling_cycles", "HOLD_RADIUS"]

DEFAULT_FREQUENCY_RATIO = 0.01  # governor frequency / lowest excited frequency
DEFAULT_DAMPING_RATIO = 0.5


def default_governor(machine: Machine, rpm: float, lowest_order: float) -> Governor:
    """A soft governor whose mode sits at 1 % of the lowest excited frequency, ζ = 0.5.

    Against the train's inertia term at order n its stiffness is ``(f_g/f_n)²``
    (1e-4 at the lowest order) and its damping ``2 ζ f_g/f_n`` (1 %, a phase
    shift of the whole-body motion).  Near a lightly damped resonance, and at
    nodes where whole-body and elastic motion nearly cancel, that changes order
    amplitudes by much more (15 % at a three-inertia chain's resonance peak), so
    constant-speed runs use the cycle-mean hold instead; this governor serves
    ramps without a ``[governor]``, where it follows the driver.
    """
    f_low = lowest_order * rpm / 60.0
    k, c = tuned_governor(machine, DEFAULT_FREQUENCY_RATIO * f_low, DEFAULT_DAMPING_RATIO)
    return Governor(at=machine.flywheel, stiffness=k, damping=c)


# ---------------------------------------------------------------- the cycle-mean hold

HOLD_GAINS = (0.6, 0.1, 0.15, 0.4)  # kp = a J/T + b c, ki = d J/T² + e c/T (see hold_gains)


def hold_gains(inertia: float, damping: float, cycle_time: float) -> tuple[float, float]:
    """(kp [N m s/rad], ki [N m/rad]) of the cycle-mean hold on a rigid train of ``inertia``
    [kg m²] with absolute ``damping`` [N m s/rad] (both referred to the crank), updated every
    ``cycle_time`` [s].

    The hold is the default mean-speed control of constant-speed runs: a torque
    constant over each working cycle, ``T_{k+1} = T_ff − kp v̄_k − ki ā_k`` from
    the cycle-mean speed error ``v̄_k`` and angle error ``ā_k`` of the crank
    over the cycle just ended (``T_ff``: the mean torque of the train at the
    requested speed).  A torque constant over whole cycles has no content at
    any order of the cycle, so at the steady state it leaves every order
    amplitude exactly as the free train has it (the lumped twin's forced
    response).  With these gains the loop's spectral radius per cycle is at
    most :data:`HOLD_RADIUS` for any ratio ``c T / J`` (from 0, a free train,
    to a train held by its own dampers): :func:`hold_loop_radius`.
    """
    a, b, d, e = HOLD_GAINS
    J, c, T = float(inertia), float(damping), float(cycle_time)
    return a * J / T + b * c, d * J / T**2 + e * c / T


HOLD_RADIUS = 0.68  # bound on hold_loop_radius for the gains of hold_gains (tests/test_timedomain_trains.py)


def hold_loop_radius(kp: float, ki: float, inertia: float, damping: float, cycle_time: float) -> float:
    """Spectral radius per cycle of the hold on the rigid train ``J ẍ = F − c ẋ`` (exact discrete map:
    the torque ``F`` held over each cycle, the errors averaged over the cycle before)."""
    J, c, T = float(inertia), float(damping), float(cycle_time)
    M = np.zeros((4, 4))  # state [x, ẋ, ∫x dt] and the held input F
    M[0, 1] = 1.0
    M[1, 1] = -c / J
    M[2, 0] = 1.0
    M[1, 3] = 1.0 / J
    import scipy.linalg  # on first use: loading a model needs none
    E = scipy.linalg.expm(M * T)
    A = np.zeros((4, 4))  # closed loop on [x, ẋ, (∫x reset each cycle), F]
    for j in range(4):
        w = np.zeros(4)
        w[j] = 1.0
        z = np.array([w[0], w[1], 0.0, w[3]])
        ze = E @ z
        v_bar = (ze[0] - z[0]) / T
        a_bar = ze[2] / T
        A[:, j] = [ze[0], ze[1], 0.0, -kp * v_bar - ki * a_bar]
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def hold_settling_cycles(decay: float = 0.01) -> int:
    """Whole cycles for a disturbance of the hold loop to decay to ``decay``."""
    return max(1, math.ceil(math.log(1.0 / decay) / math.log(1.0 / HOLD_RADIUS)))
