"""Modal analysis of a linear torsional train ``J q̈ + C q̇ + K q = 0``.

Works in the reduced (independent) coordinates of a lumped twin or of a
linearised MuJoCo model and reports shapes on the named nodes.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import scipy.linalg

from vproto.results.modal import Mode, ModalResult  # the result classes live in the results layer

__all__ = ["Mode", "ModalResult", "modal_analysis"]

_RIGID_TOL = 1e-9  # |ω²| below this times the largest ω² counts as a rigid-body mode


def modal_analysis(
    J: np.ndarray,
    K: np.ndarray,
    C: np.ndarray,
    transform: np.ndarray,
    node_names: Sequence[str],
    *,
    engine: str,
    machine_name: str = "",
    rigid_modes: int | None = None,
) -> ModalResult:
    """Undamped and damped modes of ``J q̈ + C q̇ + K q = 0`` (reduced coordinates).

    ``transform`` maps reduced coordinates to node angles (``θ = T q``); shapes
    are reported on the nodes, normalised to a largest absolute value of 1
    with that entry positive.  ``rigid_modes``: the number of zero-frequency
    modes known from the structure (:func:`vproto.model.rigid_motion.rigid_body_mode_count`);
    the lowest that many eigenvalues are the rigid-body modes, however small the
    flexible ones are next to the largest.  ``None``: a threshold on the eigenvalues.
    """
    J = np.asarray(J, float)
    K = np.asarray(K, float)
    C = np.asarray(C, float)
    w2, vecs = scipy.linalg.eigh(K, J)
    scale = max(float(np.max(np.abs(w2))), 1e-300)
    if rigid_modes is None:
        rigid = w2 < _RIGID_TOL * scale
    else:
        rigid = np.arange(w2.size) < rigid_modes
    n_rigid = int(np.count_nonzero(rigid))
    flex = np.flatnonzero(~rigid)
    omegas = np.sqrt(w2[flex])

    # damped modes: state-space eigenvalues, paired to undamped modes by modal projection
    m = J.shape[0]
    zeta = np.zeros(len(flex))
    wd = omegas.copy()
    if np.any(C):
        Jinv = np.linalg.inv(J)
        A = np.block([[np.zeros((m, m)), np.eye(m)], [-Jinv @ K, -Jinv @ C]])
        lam, lvec = np.linalg.eig(A)
        osc = np.flatnonzero(lam.imag > 1e-9 * np.sqrt(scale))
        # modal assurance criterion of every (damped, undamped) pair, in matrix products:
        # |ψ^H J φ|² / ((ψ^H J ψ)(φ^T J φ)); each undamped mode in turn takes its best unused one
        phis = vecs[:, flex]
        psis = lvec[:m, osc]
        j_phis = J @ phis
        mac = np.abs(psis.conj().T @ j_phis) ** 2 / np.outer(
            np.einsum("ij,ij->j", psis.conj(), J @ psis).real, np.einsum("ij,ij->j", phis, j_phis))
        free = np.ones(len(osc), bool)
        for k in range(len(flex)):
            if not free.any():  # overdamped: fall back to the modal-projection estimate
                phi = phis[:, k]
                zeta[k] = float(phi @ C @ phi) / (2.0 * omegas[k] * float(phi @ J @ phi))
                wd[k] = 0.0
                continue
            pick = int(np.argmax(np.where(free, mac[:, k], -np.inf)))
            free[pick] = False
            lb = lam[osc[pick]]
            zeta[k] = -lb.real / abs(lb)
            wd[k] = lb.imag

    T = np.asarray(transform, float)
    modes = []
    for k, idx in enumerate(flex):
        shape = T @ vecs[:, idx]
        i = int(np.argmax(np.abs(shape)))
        shape = shape / shape[i]
        modes.append(Mode(
            frequency_hz=float(omegas[k] / (2 * np.pi)),
            damping_ratio=float(zeta[k]),
            damped_frequency_hz=float(wd[k] / (2 * np.pi)),
            shape={n: float(v) for n, v in zip(node_names, shape)},
        ))
    return ModalResult(engine=engine, node_names=tuple(node_names), modes=tuple(modes),
                       rigid_body_modes=n_rigid, machine_name=machine_name, meta={"model": machine_name})
