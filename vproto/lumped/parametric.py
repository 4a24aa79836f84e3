"""Parametric linear analysis of a variable-ratio train: the lumped twin's modes across a variator's range.

At each sampled point the variator is held at a ratio (:meth:`LumpedTwin.from_machine`, the contacts through
``R1``, ``R2`` of that ratio), the clutches in a state (locked: rigid; open: nothing), and the damped modes
computed; each mode is tracked from point to point by its shape — the mass-weighted modal assurance
criterion ``MAC = |φaᵀ M φb|² / ((φaᵀ M φa)(φbᵀ M φb))`` between the shapes at neighbouring points,
matched one to one (``scipy.optimize.linear_sum_assignment`` on ``1 − MAC``) — not by sorting frequencies,
so a mode keeps its index through crossings.  The tracked modes are the ``modes`` lowest at the first point.

Sampling (``along``):

* ``"ratio"`` (default): ``n`` speed ratios evenly over the map's range (or the given ``ratios``), the
  clutches as the machine has them, the vehicle at its ``speed``;
* ``"schedule"``: ``n`` points evenly along the map's own axis (time or vehicle speed); each clutch with an
  engagement profile on the same axis is locked where its engagement is at least one half, and with a speed
  axis the vehicle's road load is linearised at that speed.

Stability: a point is flagged where a damping ratio is below ``margin`` (default :data:`DEFAULT_MARGIN`,
1 % of critical: a free oscillation then loses less than half its amplitude in 11 cycles), negative
included.  With non-negative viscous elements (shafts, contacts, road load) the damping matrix is positive
semi-definite and no frozen-ratio damping ratio can be negative (``Re λ = −½ φᴴCφ / φᴴJφ ≤ 0`` for each
eigenpair); the margin flags the weakly damped ones.
"""

from __future__ import annotations

import dataclasses
from typing import Iterable, Mapping, Sequence

import numpy as np

from vproto.errors import UsageError
from vproto.lumped.twin import LumpedTwin
from vproto.model.driveline import Schedule, Variator
from vproto.model.machine import Machine
from vproto.results.parametric import ParametricModesResult

__all__ = ["parametric_modes", "at_ratio", "with_clutch_states", "track_modes", "DEFAULT_MARGIN"]

DEFAULT_MARGIN = 0.01  # damping ratio below which a mode is flagged (1 % of critical)
MAX_POINTS = 2001


def _variator(machine: Machine, name: str | None) -> Variator:
    if not machine.variators:
        raise UsageError(f"machine {machine.name!r} has no [[variator]]: nothing to vary")
    if name is None:
        return machine.variators[0]
    for v in machine.variators:
        if v.name == name:
            return v
    raise UsageError(f"machine {machine.name!r}: no variator {name!r} (it has "
                     f"{[v.name for v in machine.variators]})")


def at_ratio(machine: Machine, ratio: float, variator: str | None = None) -> Machine:
    """``machine`` with its variator (default the first) held at speed ratio ``ratio``."""
    v = _variator(machine, variator)
    held = dataclasses.replace(v, ratio=float(ratio))
    return dataclasses.replace(machine, variators=tuple(held if x is v else x for x in machine.variators))


def with_clutch_states(machine: Machine, states: Mapping[str, str]) -> Machine:
    """``machine`` with the named clutches set ``"locked"`` or ``"open"``."""
    names = {c.name for c in machine.clutches}
    unknown = sorted(set(states) - names)
    if unknown:
        raise UsageError(f"machine {machine.name!r}: no clutch {unknown[0]!r} (it has {sorted(names)})")
    return dataclasses.replace(machine, clutches=tuple(
        dataclasses.replace(c, state=states[c.name]) if c.name in states else c for c in machine.clutches))


def _states_text(machine: Machine) -> str:
    return ",".join(f"{c.name}={c.state}" for c in machine.clutches)


def track_modes(shapes: Sequence[np.ndarray], weights: Sequence[np.ndarray], keep: int) -> tuple[np.ndarray,
                                                                                                   np.ndarray]:
    """Order of the modes at each point that follows the first point's ``keep`` lowest by shape.

    ``shapes[i]``: (n_modes_i, n) shapes at point ``i`` (frequency order); ``weights[i]``: (n, n) the mass
    matrix there.  Returns ``order`` (p, keep): index into point ``i``'s modes of each tracked mode, and
    ``mac`` (p, keep) of each match with the previous point.
    """
    from scipy.optimize import linear_sum_assignment

    p = len(shapes)
    order = np.zeros((p, keep), dtype=int)
    mac = np.ones((p, keep))
    order[0] = np.arange(keep)
    for i in range(1, p):
        prev = shapes[i - 1][order[i - 1]]
        cur = shapes[i]
        M = 0.5 * (weights[i - 1] + weights[i])
        num = np.abs(prev @ M @ cur.T) ** 2
        den = np.outer(np.einsum("ij,jk,ik->i", prev, M, prev), np.einsum("ij,jk,ik->i", cur, M, cur))
        m = num / np.maximum(den, 1e-300)
        rows, cols = linear_sum_assignment(1.0 - m)
        order[i, rows] = cols
        mac[i, rows] = m[rows, cols]
    return order, mac


def _points(machine: Machine, v: Variator, along: str, n: int, ratios) -> list[tuple[float, float, Machine]]:
    """(x, ratio, machine at that point) for each sampled point."""
    sched = v.schedule
    if along == "ratio":
        if ratios is None:
            lo, hi = sched.span
            ratios = np.linspace(lo, hi, n) if hi > lo else np.array([lo])
        return [(float(r), float(r), at_ratio(machine, r, v.name)) for r in np.asarray(ratios, float)]
    if along != "schedule":
        raise UsageError(f"along must be 'ratio' or 'schedule', got {along!r}")
    if ratios is not None:
        raise UsageError("ratios go with along='ratio' (along='schedule' samples the map's own axis)")
    xs = np.linspace(sched.x[0], sched.x[-1], n) if len(sched.x) > 1 else np.array(sched.x)
    out = []
    for x in xs:
        m = at_ratio(machine, sched(float(x))[0], v.name)
        states = {}
        for c in machine.clutches:
            prof: Schedule | None = c.profile
            if prof is not None and prof.axis == sched.axis:
                states[c.name] = "locked" if prof(float(x))[0] >= 0.5 else "open"
        m = with_clutch_states(m, states)
        if sched.axis == "speed" and m.vehicle is not None:
            m = dataclasses.replace(m, vehicle=dataclasses.replace(m.vehicle, speed=float(x)))
        out.append((float(x), sched(float(x))[0], m))
    return out


def parametric_modes(machine: Machine, *, variator: str | None = None, along: str = "ratio", n: int = 41,
                     ratios: Iterable[float] | None = None, modes: int = 4,
                     margin: float = DEFAULT_MARGIN) -> ParametricModesResult:
    """Frequencies and damping ratios of the ``modes`` lowest flexible modes (at the first point), tracked
    across the variator's range (see the module docstring for ``along`` and ``margin``)."""
    if not (isinstance(n, int) and 1 <= n <= MAX_POINTS):
        raise UsageError(f"n: expected an integer from 1 to {MAX_POINTS}, got {n!r}")
    if not (isinstance(modes, int) and modes >= 1):
        raise UsageError(f"modes: expected a positive integer, got {modes!r}")
    if not (isinstance(margin, (int, float)) and 0.0 <= margin < 1.0):
        raise UsageError(f"margin: expected a damping ratio from 0 to 1, got {margin!r}")
    v = _variator(machine, variator)
    pts = _points(machine, v, along, n, ratios)
    results, weights = [], []
    for _, _, m in pts:
        twin = LumpedTwin.from_machine(m)
        results.append(twin.modes())
        weights.append(twin.M)
    nodes = results[0].node_names
    count = min(len(r.modes) for r in results)
    if count < 1:
        raise UsageError(f"machine {machine.name!r} has no flexible mode")
    keep = min(modes, count)
    shapes = [r.shapes() for r in results]
    order, mac = track_modes(shapes, weights, keep)
    f = np.array([[r.modes[k].frequency_hz for k in row] for r, row in zip(results, order)])
    z = np.array([[r.modes[k].damping_ratio for k in row] for r, row in zip(results, order)])
    sh = np.array([s[row] for s, row in zip(shapes, order)])
    for i in range(1, len(pts)):  # keep each shape's sign continuous
        flip = np.einsum("jk,jk->j", sh[i], sh[i - 1]) < 0
        sh[i, flip] *= -1.0
    axis = "ratio" if along == "ratio" else v.schedule.axis
    return ParametricModesResult(
        machine_name=machine.name, variator=v.name, axis=axis, x=np.array([p[0] for p in pts]),
        ratios=np.array([p[1] for p in pts]), frequencies_hz=f, damping_ratios=z, shapes=sh, mac=mac,
        node_names=tuple(nodes), clutch_states=tuple(_states_text(p[2]) for p in pts), margin=float(margin),
        meta={"model": machine.name, "along": along, "points": len(pts), "modes": keep})
