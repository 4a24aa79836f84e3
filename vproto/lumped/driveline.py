"""The driveline kinds in the lumped twin (:mod:`vproto.model.driveline`): constraint elimination for locked
clutches and planetary sets, and the variator's contact gradients.

* **Constraints.** Every rigid gear (``θ_b − ratio θ_a = 0``), locked clutch (``θ_a − θ_b = 0``; a locked brake
  ``θ_a = 0``) and planetary set (``Z_s θ_s + Z_r θ_r − (Z_s + Z_r) θ_c = 0``) is a row of ``A θ = 0``; the
  transformation ``θ = T q`` spans its null space, the independent coordinates ``q`` being nodes (the
  earliest-listed of each constrained group stay independent, as :func:`vproto.lumped.twin.gear_transform`
  keeps the first node of a geared group), so ``J_r = Tᵀ M T`` as for gears.
* **Variator** (held at its ``ratio``): contact 1 ``δ1 = R1 θ_in − θ_roller``, contact 2
  ``δ2 = R2 θ_roller − θ_out``; each adds ``k g gᵀ`` to ``K`` and ``c g gᵀ`` to ``C`` with ``g = ∂δ/∂θ``
  (the paper's element matrices ``k [[R², −R], [−R, 1]]``).
"""

from __future__ import annotations

import numpy as np

from vproto.model.machine import Machine

__all__ = ["constraint_rows", "constraint_transform", "variator_gradients", "needs_constraint_transform"]

_PIVOT_TOL = 1e-12  # relative: a pivot below this times the row's largest entry is zero


def needs_constraint_transform(machine: Machine) -> bool:
    """Locked clutches or planetary sets: the general elimination instead of the gear tree."""
    return any(c.locked for c in machine.clutches) or bool(machine.planetaries)


def constraint_rows(machine: Machine) -> np.ndarray:
    """The rows of ``A θ = 0`` over ``machine.node_names``: gears, locked clutches and brakes, planetaries."""
    idx = {n: i for i, n in enumerate(machine.node_names)}
    rows = []

    def row(pairs) -> None:
        r = np.zeros(len(idx))
        for node, a in pairs:
            r[idx[node]] += a
        rows.append(r)

    for g in machine.gears:
        row(((g.between[1], 1.0), (g.between[0], -float(g.ratio))))
    for c in machine.clutches:
        if c.locked:
            row(((c.between[0], 1.0),) if c.is_brake else ((c.between[0], 1.0), (c.between[1], -1.0)))
    for p in machine.planetaries:
        row(zip(p.nodes, p.coefficients))
    return np.array(rows).reshape(len(rows), len(idx))


def constraint_transform(machine: Machine) -> tuple[np.ndarray, tuple[str, ...]]:
    """``(T, coordinates)``: ``θ = T q`` spans ``{θ : A θ = 0}``; ``coordinates`` are the independent nodes.

    Gauss–Jordan elimination of ``A`` choosing pivots (dependent nodes) from the last-listed node backwards,
    with partial pivoting within that order; redundant rows (a loop of consistent ratios) drop out.
    """
    names = machine.node_names
    A = constraint_rows(machine).astype(float)
    n = len(names)
    pivots: list[int] = []
    r = 0
    R = A.copy()
    for col in reversed(range(n)):
        if r >= R.shape[0]:
            break
        sub = np.abs(R[r:, col])
        if sub.size == 0:
            break
        k = int(np.argmax(sub)) + r
        scale = np.max(np.abs(R[k])) if R.shape[0] else 0.0
        if sub[k - r] <= _PIVOT_TOL * max(scale, 1e-300):
            continue
        R[[r, k]] = R[[k, r]]
        R[r] /= R[r, col]
        for i in range(R.shape[0]):
            if i != r and R[i, col] != 0.0:
                R[i] -= R[i, col] * R[r]
        pivots.append(col)
        r += 1
    free = [j for j in range(n) if j not in set(pivots)]
    T = np.zeros((n, len(free)))
    for c, j in enumerate(free):
        T[j, c] = 1.0
    for i, p in enumerate(pivots):  # θ_p = − Σ_free R[i, j] θ_j
        for c, j in enumerate(free):
            T[p, c] = -R[i, j]
    T[np.abs(T) < 1e-15 * max(float(np.abs(T).max()), 1.0)] = 0.0
    return T, tuple(names[j] for j in free)


def variator_gradients(machine: Machine, index: dict[str, int]) -> list[tuple[np.ndarray, float, float]]:
    """Per variator contact: ``(g, k, c)`` with ``g = ∂δ/∂q`` on the twin's coordinates ``index``."""
    out = []
    for v in machine.variators:
        r1, r2 = v.stage_ratios()
        for (a, ra), b, k, c in (((v.input, r1), v.roller, v.input_stiffness, v.input_damping),
                                 ((v.roller, r2), v.output, v.output_stiffness, v.output_damping)):
            g = np.zeros(len(index))
            g[index[a]] += ra
            g[index[b]] -= 1.0
            out.append((g, k, c))
    return out
