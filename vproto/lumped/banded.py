"""Banded storage and solvers for long trains (chains and trees of nodes).

The matrices of a drive train couple a node only to its neighbours, so after a
bandwidth-reducing ordering (reverse Cuthill–McKee on the union of the
patterns of ``J``, ``K``, ``C``) they are banded: a chain has bandwidth 1
(2 with a consistent-mass shaft of several elements it is still 1), a tree a
few.  :func:`band_plan` finds the ordering and bandwidth; :func:`eigh_banded`
solves the symmetric-definite problem ``K φ = ω² J φ`` for a general banded
SPD ``J`` (LAPACK ``dsbgvd``: Crawford's banded reduction, then divide and
conquer) and :func:`gb_solve` one complex banded system (LAPACK ``zgbsv``).
All costs are O(n b²) per solve and O(n²) for all eigenvectors, against O(n³)
for the dense routines, and none of them calls a multithreaded BLAS-3 kernel.
"""

from __future__ import annotations

import ctypes
from collections import deque
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["BandPlan", "band_plan", "eigh_banded", "gb_layout", "gb_solve", "band_matvec", "one_per_row"]

MIN_BANDED = 64  # at most this many coordinates: the dense routines (fast, and the reference of the tests)


@dataclass(frozen=True, eq=False)
class BandPlan:
    """A symmetric permutation ``perm`` (new index -> old) under which the pattern has bandwidth ``b``."""

    perm: np.ndarray
    b: int

    def permute(self, A: np.ndarray) -> np.ndarray:
        return A[np.ix_(self.perm, self.perm)]


def _cuthill_mckee(adj: list[list[int]]) -> list[int]:
    """Reverse Cuthill–McKee order of an undirected graph (every component, each from a pseudo-peripheral node)."""
    n = len(adj)
    deg = [len(a) for a in adj]
    seen = [False] * n
    order: list[int] = []

    def bfs_last(start: int) -> tuple[int, int]:
        dist = {start: 0}
        q = deque([start])
        last = start
        while q:
            u = q.popleft()
            for v in adj[u]:
                if v not in dist:
                    dist[v] = dist[u] + 1
                    q.append(v)
                    if dist[v] > dist[last] or (dist[v] == dist[last] and deg[v] < deg[last]):
                        last = v
        return last, dist[last]

    for s in range(n):
        if seen[s]:
            continue
        # pseudo-peripheral start: repeat BFS from the farthest node while the eccentricity grows
        start, ecc = bfs_last(s)
        for _ in range(4):
            nxt, e2 = bfs_last(start)
            if e2 <= ecc:
                break
            start, ecc = nxt, e2
        seen[start] = True
        q = deque([start])
        while q:
            u = q.popleft()
            order.append(u)
            for v in sorted((v for v in adj[u] if not seen[v]), key=lambda v: deg[v]):
                seen[v] = True
                q.append(v)
    return order[::-1]


def band_plan(*mats: np.ndarray, limit: int | None = None) -> BandPlan | None:
    """Ordering and bandwidth of the union pattern of ``mats`` (square, symmetric pattern), or ``None``
    when the matrices are too small (at most :data:`MIN_BANDED`) or the bandwidth exceeds ``limit``
    (default ``max(4, n // 16)``): then the dense routines are as fast."""
    n = mats[0].shape[0]
    if n <= MIN_BANDED:
        return None
    pattern = np.zeros((n, n), bool)
    for M in mats:
        pattern |= np.asarray(M) != 0
    pattern |= pattern.T
    np.fill_diagonal(pattern, False)
    rows, cols = np.nonzero(pattern)
    adj: list[list[int]] = [[] for _ in range(n)]
    for i, j in zip(rows.tolist(), cols.tolist()):
        adj[i].append(j)
    perm = np.asarray(_cuthill_mckee(adj), dtype=np.intp)
    pos = np.empty(n, np.intp)
    pos[perm] = np.arange(n)
    b = int(np.abs(pos[rows] - pos[cols]).max()) if rows.size else 0
    if b > (max(4, n // 16) if limit is None else limit):
        return None
    return BandPlan(perm=perm, b=b)


def _lower_band(A: np.ndarray, b: int) -> np.ndarray:
    """LAPACK lower symmetric band storage: ``ab[d, j] = A[j + d, j]`` (Fortran order)."""
    n = A.shape[0]
    ab = np.zeros((b + 1, n), dtype=A.dtype, order="F")
    for d in range(b + 1):
        ab[d, : n - d] = np.diagonal(A, -d)
    return ab


@lru_cache(maxsize=None)
def _lapack(name: str):
    """A LAPACK routine of scipy's own build (``scipy.linalg.cython_lapack``), every argument a pointer."""
    from scipy.linalg import cython_lapack

    cap = cython_lapack.__pyx_capi__[name]
    get_name = ctypes.pythonapi.PyCapsule_GetName
    get_name.restype, get_name.argtypes = ctypes.c_char_p, [ctypes.py_object]
    get_ptr = ctypes.pythonapi.PyCapsule_GetPointer
    get_ptr.restype, get_ptr.argtypes = ctypes.c_void_p, [ctypes.py_object, ctypes.c_char_p]
    ptr = get_ptr(cap, get_name(cap))
    nargs = cap.__repr__().split('"')[1].count("*")
    return ctypes.CFUNCTYPE(None, *([ctypes.c_void_p] * nargs))(ptr)


def _call(name: str, *args) -> None:
    """Call LAPACK ``name``: str -> one char, int -> int, ndarray -> its data; raises on info != 0."""
    keep, ptrs = [], []
    for a in args:
        if isinstance(a, str):
            c = ctypes.c_char(a.encode())
        elif isinstance(a, (int, np.integer)):
            c = ctypes.c_int(int(a))
        else:
            ptrs.append(a.ctypes.data_as(ctypes.c_void_p))
            continue
        keep.append(c)
        ptrs.append(ctypes.cast(ctypes.pointer(c), ctypes.c_void_p))
    info = ctypes.c_int(0)
    _lapack(name)(*ptrs, ctypes.cast(ctypes.pointer(info), ctypes.c_void_p))
    if info.value != 0:
        raise np.linalg.LinAlgError(f"LAPACK {name} failed (info = {info.value})")


def eigh_banded(K: np.ndarray, J: np.ndarray, b: int, *, vectors: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """All eigenpairs of ``K φ = ω² J φ`` (symmetric ``K``, SPD ``J``, both of bandwidth ``b``), ascending,
    with ``φᵀ J φ = 1`` (as ``scipy.linalg.eigh(K, J)``).

    LAPACK: split Cholesky of ``J`` (``dpbstf``), Crawford's reduction to a standard problem of the same
    bandwidth (``dsbgst``), band to tridiagonal (``dsbtrd``), then MRRR (``dstemr``): O(n² b) and one
    matrix product for the vectors, no divide-and-conquer or dense reduction.
    """
    import scipy.linalg

    n = K.shape[0]
    kb = b if any(np.any(np.diagonal(J, -d)) for d in range(1, b + 1)) else 0
    if kb == 0 and b <= 1:  # diagonal J, chain: scale to a standard tridiagonal problem directly
        s = 1.0 / np.sqrt(np.diagonal(J).astype(float))
        d = np.diagonal(K) * s * s
        e = np.diagonal(K, -1) * s[1:] * s[:-1]
        if not vectors:
            return scipy.linalg.eigh_tridiagonal(d, e, eigvals_only=True, lapack_driver="stemr"), None
        w, z = scipy.linalg.eigh_tridiagonal(d, e, lapack_driver="stemr")
        return w, s[:, None] * z
    ab = _lower_band(np.asarray(K, float), b)
    bb = _lower_band(np.asarray(J, float), kb)
    _call("dpbstf", "L", n, kb, bb, kb + 1)
    x = np.zeros((n, n), order="F")
    _call("dsbgst", "V" if vectors else "N", "L", n, b, kb, ab, b + 1, bb, kb + 1, x, n, np.zeros(2 * n))
    d, e = np.zeros(n), np.zeros(max(n - 1, 1))
    _call("dsbtrd", "U" if vectors else "N", "L", n, b, ab, b + 1, d, e, x, n, np.zeros(n))
    if not vectors:
        return scipy.linalg.eigh_tridiagonal(d, e[: n - 1], eigvals_only=True, lapack_driver="stemr"), None
    w, z = scipy.linalg.eigh_tridiagonal(d, e[: n - 1], lapack_driver="stemr")
    return w, np.asarray(x) @ z


def gb_layout(A: np.ndarray, b: int) -> np.ndarray:
    """``zgbsv`` storage of a matrix of bandwidth ``b``: ``ab[2b + i - j, j] = A[i, j]`` ((3b + 1, n))."""
    n = A.shape[0]
    ab = np.zeros((3 * b + 1, n), dtype=A.dtype)
    for d in range(-b, b + 1):  # d = i - j
        diag = np.diagonal(A, -d)
        if d >= 0:
            ab[2 * b + d, : n - d] = diag
        else:
            ab[2 * b + d, -d:] = diag
    return ab


def band_matvec(diags: list[tuple[int, np.ndarray]], x: np.ndarray) -> np.ndarray:
    """``A x`` from the diagonals of ``A`` (``(d, A[i, i + d])`` pairs)."""
    n = x.shape[0]
    y = np.zeros(n, dtype=np.result_type(x, diags[0][1]) if diags else x.dtype)
    for d, v in diags:
        if d >= 0:
            y[: n - d] += v * x[d:]
        else:
            y[-d:] += v * x[: n + d]
    return y


def diagonals(A: np.ndarray, b: int) -> list[tuple[int, np.ndarray]]:
    """The nonzero diagonals of ``A`` within the band, as ``(d, A[i, i + d])``."""
    out = []
    for d in range(-b, b + 1):
        v = np.diagonal(A, d).copy()
        if np.any(v):
            out.append((d, v))
    return out


def gb_solve(ab: np.ndarray, b: int, rhs: np.ndarray) -> tuple[np.ndarray, int]:
    """Solve the complex banded system in ``zgbsv`` storage; returns (x, info) (info > 0: singular)."""
    from scipy.linalg.lapack import zgbsv

    _, _, x, info = zgbsv(b, b, ab, rhs, overwrite_ab=True, overwrite_b=True)
    return x, int(info)


def one_per_row(T: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """``(col, factor)`` when every row of ``T`` has exactly one nonzero (a gear transformation), so that
    ``T @ x == factor[:, None] * x[col]``; else ``None``."""
    T = np.asarray(T, float)
    nz = T != 0
    if T.ndim != 2 or not np.all(nz.sum(axis=1) == 1):
        return None
    col = np.argmax(nz, axis=1)
    return col, T[np.arange(T.shape[0]), col]
