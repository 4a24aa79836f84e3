"""Mean-speed governor gains: from a model file, or a default that leaves the orders alone.

The governor is a torsional spring and damper from node ``at`` to the
constant-speed driver (:class:`vproto.machine.Governor`).  On the rigid train
(inertia ``J_rigid``, the rigid-body mode of the lumped twin) it is a
one-degree-of-freedom oscillator of frequency ``f_g`` and damping ratio ``ζ_g``:
``k = J (2π f_g)²``, ``c = 2 ζ_g sqrt(k J)``.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from vproto.machine import Governor, Machine

__all__ = ["rigid_inertia", "tuned_governor", "default_governor", "DEFAULT_FREQUENCY_RATIO",
           "DEFAULT_DAMPING_RATIO"]

DEFAULT_FREQUENCY_RATIO = 0.01  # governor frequency / lowest excited frequency
DEFAULT_DAMPING_RATIO = 0.5


def rigid_inertia(machine: Machine, at: str | None = None) -> float:
    """Inertia [kg m²] of the rigid train referred to node ``at`` (gear ratios squared)."""
    from vproto.lumped import LumpedTwin

    twin = LumpedTwin.cached(machine)
    at = at or machine.flywheel
    _, V = scipy.linalg.eigh(twin.Kr, twin.Jr)
    u = twin.transform @ V[:, 0]  # the rigid-body mode on the nodes (gear ratios included)
    u = u / u[twin.node_names.index(at)]  # per unit rotation of `at`
    return float(np.sum(twin.J * u**2))


def tuned_governor(machine: Machine, frequency_hz: float, damping_ratio: float,
                   at: str | None = None) -> tuple[float, float]:
    """(stiffness, damping) giving the rigid train a governor mode at ``frequency_hz``."""
    J = rigid_inertia(machine, at)
    k = J * (2 * math.pi * frequency_hz) ** 2
    return k, 2 * damping_ratio * math.sqrt(k * J)


def default_governor(machine: Machine, rpm: float, lowest_order: float) -> Governor:
    """A soft governor whose mode sits at 1 % of the lowest excited frequency, ζ = 0.5.

    Against the train's inertia term at order n its stiffness is ``(f_g/f_n)²``
    (1e-4 at the lowest order) and its damping ``2 ζ f_g/f_n`` (1 %, a phase
    shift of the whole-body motion): order amplitudes change by about 1 % at
    most, at a node where whole-body and elastic motion nearly cancel, far less
    elsewhere (``tests/test_timedomain.py``).  The price is a slow mean-speed
    loop; models that need a stiffer one give a ``[governor]``.
    """
    f_low = lowest_order * rpm / 60.0
    k, c = tuned_governor(machine, DEFAULT_FREQUENCY_RATIO * f_low, DEFAULT_DAMPING_RATIO)
    return Governor(at=machine.flywheel, stiffness=k, damping=c)
