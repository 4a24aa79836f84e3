"""Harmonic excitation torques ``A cos(n θ_ref + φ)``, θ_ref the driver's (mean) crank angle.

Record (one per ``[[excitation]]``):

=========  =======  ==========================================================
node       int64    excited node
amplitude  float64  A [N m]
order      float64  n, per crank revolution
phase      float64  φ [rad]
=========  =======  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vproto.controllers._jit import njit
from vproto.sim.elements.state import NO_DATA, add_torque, table

NAME = "excitation"
DTYPE = np.dtype([("node", np.int64), ("amplitude", np.float64), ("order", np.float64), ("phase", np.float64)])


@dataclass(frozen=True)
class HarmonicExcitation:
    """``[[excitation]]`` torques ``A cos(n θ_ref + φ)``, θ_ref the driver (mean) crank angle."""


CONTROLLER = HarmonicExcitation


def records(d):
    rows = [(d.node(x.at), x.amplitude, x.order, x.phase)
            for _ in d.of(HarmonicExcitation) for x in d.machine.of_kind("excitation")]
    return table(DTYPE, rows), NO_DATA


@njit
def apply(recs, data, s):
    for r in recs:
        add_torque(s, r.node, r.amplitude * np.cos(r.order * s.th_ref + r.phase))
