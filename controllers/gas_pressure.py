"""Gas pressure on a piston from the cylinder's pressure tables.

Pure core shared by the order-response sweep and the time-domain adapter:
the force on the piston at the cylinder's local crank angle and engine speed,
interpolated as the tables prescribe (linear in speed between the nearest
tables, pointwise in angle; nearest table outside).
"""

from __future__ import annotations

import numpy as np

from vproto import slider_crank
from vproto.machine import Cylinder

__all__ = ["pressure_angle", "piston_gas_force"]


def pressure_angle(cyl: Cylinder, theta) -> np.ndarray:
    """Pressure-table angle ψ [rad] (0 = geometric firing TDC) at crank angle θ [rad]."""
    tc = np.asarray(theta, dtype=float) - cyl.tdc_angle
    return tc - slider_crank.tdc_angle_offset(cyl.throw, cyl.rod_length, cyl.eccentricity)


def piston_gas_force(cyl: Cylinder, theta, rpm: float) -> np.ndarray:
    """Gas force [N] pushing the piston towards the crank: ``p(ψ, rpm) · A``."""
    if cyl.pressure is None:
        return np.zeros_like(np.asarray(theta, dtype=float))
    return cyl.pressure.at(rpm, pressure_angle(cyl, theta)) * cyl.piston_area
