"""Modal analysis of a linear torsional train ``J q̈ + C q̇ + K q = 0``.

Works in the reduced (independent) coordinates of a lumped twin or of a
linearised MuJoCo model and reports shapes on the named nodes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np
import scipy.linalg

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["Mode", "ModalResult", "modal_analysis"]

_RIGID_TOL = 1e-9  # |ω²| below this times the largest ω² counts as a rigid-body mode


@dataclass(frozen=True)
class Mode:
    """One flexible mode."""

    frequency_hz: float  # undamped natural frequency
    damping_ratio: float  # from the damped (state-space) eigenvalue paired with this mode
    damped_frequency_hz: float  # imaginary part of that eigenvalue / 2π
    shape: dict[str, float]  # undamped shape on the nodes, largest |value| = 1

    def to_dict(self) -> dict:
        return {"frequency_hz": self.frequency_hz, "damping_ratio": self.damping_ratio,
                "damped_frequency_hz": self.damped_frequency_hz, "shape": dict(self.shape)}


@dataclass(frozen=True)
class ModalResult:
    """Natural frequencies, damping ratios and shapes of a train."""

    engine: str  # "lumped" or "mujoco"
    node_names: tuple[str, ...]
    modes: tuple[Mode, ...]
    rigid_body_modes: int
    machine_name: str = ""

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Flexible undamped natural frequencies [Hz], ascending."""
        return np.array([m.frequency_hz for m in self.modes])

    @property
    def damping_ratios(self) -> np.ndarray:
        return np.array([m.damping_ratio for m in self.modes])

    def shapes(self) -> np.ndarray:
        """(n_modes, n_nodes) array of the shapes in node order."""
        return np.array([[m.shape[n] for n in self.node_names] for m in self.modes])

    def to_dict(self) -> dict:
        """The JSON contract of ``vproto modes --json``."""
        return {
            "engine": self.engine,
            "frequencies_hz": [float(f) for f in self.frequencies_hz],
            "modes": [m.to_dict() for m in self.modes],
            "rigid_body_modes": int(self.rigid_body_modes),
        }

    def to_json(self, path=None) -> str:
        from vproto.io import json_text, write_text_atomic

        text = json_text(self.to_dict(), indent=2)
        if path is not None:
            write_text_atomic(path, text + "\n")
        return text

    def plot(self, *, n: int = 4) -> "Figure":
        """Mode shapes of the first ``n`` flexible modes along the train."""
        from vproto.output.plots import plot_mode_shapes

        return plot_mode_shapes(self, n=n)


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
        used: set[int] = set()
        for k, idx in enumerate(flex):
            phi = vecs[:, idx]
            best, best_mac = None, -1.0
            for j in osc:
                if j in used:
                    continue
                psi = lvec[:m, j]
                mac = abs(np.vdot(psi, J @ phi)) ** 2 / (np.vdot(psi, J @ psi).real * (phi @ J @ phi))
                if mac > best_mac:
                    best, best_mac = j, mac
            if best is None:  # overdamped: fall back to the modal-projection estimate
                zeta[k] = float(phi @ C @ phi) / (2.0 * omegas[k] * float(phi @ J @ phi))
                wd[k] = 0.0
                continue
            used.add(best)
            lb = lam[best]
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
                       rigid_body_modes=n_rigid, machine_name=machine_name)
