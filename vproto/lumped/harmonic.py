"""Steady harmonic response of a linear train at many frequencies.

Solves ``(Kc − ω² J + i ω C) x = F`` with ``Kc`` possibly complex (hysteretic
rubber).  The first-order system is eigen-decomposed once, so each frequency
then costs a few vector operations instead of a matrix solve.  A long chain or
tree (more than :data:`vproto.lumped.banded.MIN_BANDED` coordinates, banded
after reordering) is instead solved directly, one banded LU per frequency:
O(n b²) each, where the eigenbasis would cost O(n³) to build.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vproto.lumped.banded import band_plan, gb_layout, gb_solve
from vproto.lumped.modes import generalized_eigh

__all__ = ["HarmonicSolver"]

_COND_LIMIT = 1e8  # beyond this the eigenbasis loses > 8 digits: solve directly


@dataclass(frozen=True, eq=False)
class HarmonicSolver:
    """Receptance of ``J q̈ + C q̇ + Kc q = F e^{iωt}`` in modal form.

    A free rigid-body mode ``u`` (``Kc u = C u = 0``: no absolute damping) makes
    the zero eigenvalue defective; it is split off analytically
    (``q = u a + Q b``, ``Qᵀ J u = 0``).  An ill-conditioned eigenbasis falls
    back to direct solves.
    """

    Kc: np.ndarray
    C: np.ndarray
    J: np.ndarray
    rigid: np.ndarray | None  # u, scaled so that uᵀ J u = 1, when split off
    Q: np.ndarray | None  # basis of the J-orthogonal complement of u
    lam: np.ndarray | None  # eigenvalues of the (deflated) first-order system
    left: np.ndarray | None  # maps modal loads to displacements (n, 2m)
    right: np.ndarray | None  # maps loads to modal loads (2m, n)
    band: tuple | None = None  # (plan, zgbsv storage of Kc, C, J): a long chain or tree, solved directly
    #: Maxwell elements (:class:`vproto.lumped.twin.Junctions`): their stiffness depends on the frequency,
    #: so every frequency is solved directly, ``(Kc + K_M(iω) − ω² J + iω C) x = F``
    junctions: object | None = None


    @classmethod
    def build(cls, Kc: np.ndarray, C: np.ndarray, J: np.ndarray,
              rigid_mode: np.ndarray | None = None, *, eigenbasis: bool = True,
              junctions: object | None = None) -> "HarmonicSolver":
        """The solver of one train.  ``eigenbasis=False``: direct solves at every frequency (cheaper for a
        train solved at a few frequencies only: a speed-dependent twin, built afresh at each speed).
        ``junctions``: Maxwell elements (``stiffness(s)``), solved directly at every frequency."""
        Kc = np.asarray(Kc, complex)
        C = np.asarray(C, float)
        J = np.asarray(J, float)
        if junctions is not None:  # at ω > 0 the whole dynamic stiffness is regular, a free rigid mode too
            return cls(Kc=Kc, C=C, J=J, rigid=None, Q=None, lam=None, left=None, right=None, junctions=junctions)
        plan = band_plan(Kc, C, J)
        if plan is not None:
            # a long chain or tree: one banded solve per frequency, O(n b²) each, no eigenbasis to build
            # (the full dynamic stiffness is regular at ω > 0 even with a free rigid-body mode)
            b = plan.b
            return cls(Kc=Kc, C=C, J=J, rigid=None, Q=None, lam=None, left=None, right=None,
                       band=(plan, gb_layout(plan.permute(Kc), b), gb_layout(plan.permute(C), b).astype(complex),
                             gb_layout(plan.permute(J), b).astype(complex)))
        u = rigid_mode
        if u is None and J.shape[0] > 1:
            w2, modes = generalized_eigh(Kc.real, J)
            u = modes[:, 0] if abs(w2[0]) < 1e-9 * max(abs(w2[-1]), 1e-300) else None
        free = False
        if u is not None:
            s = np.abs(u).max()
            free = (np.abs(Kc @ u).max() <= 1e-12 * np.abs(Kc).max() * s
                    and np.abs(C @ u).max() <= 1e-12 * max(np.abs(C).max(), 1e-300) * s)
        Q = None
        if free:
            u = u / np.sqrt(u @ J @ u)
            # the J-orthogonal complement of the rigid mode: the null space of one row, as
            # scipy.linalg.null_space computes it (the right singular vectors past the rank, 1)
            Q = np.linalg.svd((J @ u)[None, :], full_matrices=True)[2][1:].T
            Kd, Cd, Jd = Q.T @ Kc @ Q, Q.T @ C @ Q, Q.T @ J @ Q
        else:
            u, Kd, Cd, Jd = None, Kc, C, J
        m = Jd.shape[0]
        lam = left = right = None
        if m and eigenbasis:
            Jinv = np.linalg.inv(Jd)
            A = np.block([[np.zeros((m, m)), np.eye(m)], [-Jinv @ Kd, -Jinv @ Cd]])
            lam, V = np.linalg.eig(A)
            if np.linalg.cond(V) <= _COND_LIMIT:
                right = np.linalg.solve(V, np.vstack([np.zeros((m, m)), Jinv]))
                left = V[:m] if Q is None else Q @ V[:m]
                if Q is not None:
                    right = right @ Q.T
            else:
                lam = None
        return cls(Kc=Kc, C=C, J=J, rigid=u, Q=Q, lam=lam, left=left, right=right)

    def solve(self, F: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Responses (n_freq, n) to loads ``F`` (n_freq, n) at frequencies ``w`` > 0 [rad/s]."""
        F = np.asarray(F, complex)
        w = np.asarray(w, float)
        if self.junctions is not None:
            x = np.empty_like(F)
            for i, wi in enumerate(w):
                Z = self.Kc - (wi * wi) * self.J + (1j * wi) * self.C + self.junctions.stiffness(1j * wi)
                x[i] = np.linalg.solve(Z, F[i])
            return x
        if self.band is not None:
            plan, gK, gC, gJ = self.band
            x = np.empty_like(F)
            Fp = F[:, plan.perm]
            xp = np.empty_like(Fp)
            for i, wi in enumerate(w):
                ab = np.asfortranarray(gK - (wi * wi) * gJ + (1j * wi) * gC)
                xp[i], info = gb_solve(ab, plan.b, Fp[i].copy())
                if info != 0:
                    raise np.linalg.LinAlgError(f"singular dynamic stiffness at {wi:g} rad/s")
            x[:, plan.perm] = xp
            return x
        if self.lam is None:  # ill-conditioned or trivial: direct solves
            if self.Q is not None and self.Q.shape[1] == 0:
                x = np.zeros_like(F)
            else:
                Z = self.Kc[None] - (w**2)[:, None, None] * self.J[None] + 1j * w[:, None, None] * self.C[None]
                if self.rigid is not None:  # solve the deflated part only
                    Q = self.Q
                    Zq = np.einsum("ai,kab,bj->kij", Q, Z, Q)
                    x = np.linalg.solve(Zq, (F @ Q)[..., None])[..., 0] @ Q.T
                else:
                    return np.linalg.solve(Z, F[..., None])[..., 0]
        else:
            x = ((F @ self.right.T) / (1j * w[:, None] - self.lam[None, :])) @ self.left.T
        if self.rigid is not None:
            u = self.rigid
            x = x - ((F @ u) / w**2)[:, None] * u[None, :]
        return x
