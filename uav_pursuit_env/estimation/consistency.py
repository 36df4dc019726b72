"""Filter consistency: NEES, NIS and their chi-square bands (Bar-Shalom, Li & Kirubarajan 2001,
Sec. 5.4), with the quadratic form as a kernel beside its NumPy reference."""

from __future__ import annotations

import numpy as np
from numba import prange
from scipy import special

from ..compiled import block, kernel
from .linalg import lu_solve


def _quadratic(vector: np.ndarray, matrix: np.ndarray, where: np.ndarray | None, names: tuple[str, str]) -> np.ndarray:
    """``e^T M^-1 e`` ``(...)`` of vectors ``(..., n)`` and matrices ``(..., n, n)`` (batch axes
    broadcast), NaN where the mask ``where`` ``(...)`` is false (default: computed everywhere)."""
    e = np.asarray(vector, dtype=float)
    M = np.asarray(matrix, dtype=float)
    if e.ndim < 1 or M.shape[-2:] != (e.shape[-1], e.shape[-1]):
        raise ValueError(f"{names[1]} must have shape (..., n, n) with n = {names[0]}.shape[-1], got {M.shape}")
    n = e.shape[-1]
    batch = np.broadcast_shapes(e.shape[:-1], M.shape[:-2])
    if where is not None and np.shape(where) != batch:
        raise ValueError(f"where must have shape {batch} to match {names[0]}, got {np.shape(where)}")
    e = np.ascontiguousarray(np.broadcast_to(e, batch + (n,)))
    M = np.ascontiguousarray(np.broadcast_to(M, batch + (n, n)))
    active = np.ones(batch, dtype=bool) if where is None else np.array(where, dtype=bool, order="C")
    out = np.empty(batch)
    singular = quadratic_form(e.reshape(-1, n), M.reshape(-1, n, n), active.reshape(-1), out.reshape(-1))
    if singular >= 0:
        raise np.linalg.LinAlgError(f"Singular matrix: {names[1]} {singular} (flattened batch)")
    return out


def standard_deviations(covariance: np.ndarray) -> np.ndarray:
    """1-sigma ``(..., n)`` of covariances ``(..., n, n)``: the square roots of the diagonal, NaN
    where a diverged filter's covariance holds a negative variance."""
    diag = np.diagonal(covariance, axis1=-2, axis2=-1)
    return np.sqrt(np.where(diag >= 0, diag, np.nan))


def nees(error: np.ndarray, covariance: np.ndarray, where: np.ndarray | None = None) -> np.ndarray:
    """Normalised estimation error squared ``e^T P^-1 e`` ``(...)``; wrap angle errors first.
    NaN where the mask ``where`` is false (e.g. filters that hold no estimate)."""
    return _quadratic(error, covariance, where, ("error", "covariance"))


def nis(innovation: np.ndarray, innovation_covariance: np.ndarray, where: np.ndarray | None = None) -> np.ndarray:
    """Normalised innovation squared ``y^T S^-1 y`` ``(...)`` (NaN where ``where`` is false)."""
    return _quadratic(innovation, innovation_covariance, where, ("innovation", "innovation_covariance"))


def chi2_band(dof: int, n_runs: int = 1, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided ``confidence`` band of the run-averaged NEES / NIS of a consistent filter.

    The sum over ``n_runs`` independent runs of a ``dof``-dimensional NEES is chi-square with
    ``n_runs * dof`` degrees of freedom, so the average lies in
    ``[chi2.ppf(a/2, N dof), chi2.ppf(1 - a/2, N dof)] / N`` with ``a = 1 - confidence``.
    """
    if not isinstance(dof, (int, np.integer)) or dof < 1:
        raise ValueError(f"dof must be a positive integer, got {dof!r}")
    if not isinstance(n_runs, (int, np.integer)) or n_runs < 1:
        raise ValueError(f"n_runs must be a positive integer, got {n_runs!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    alpha = 1.0 - confidence
    k = n_runs * dof
    lo, hi = chi2_quantile(np.array([alpha / 2.0, 1.0 - alpha / 2.0]), k) / n_runs
    return float(lo), float(hi)


def chi2_quantile(q: float | np.ndarray, dof: int) -> np.ndarray:
    """The chi-square distribution's quantile ``chi2.ppf(q, dof)``, as ``scipy.stats`` computes it
    (``2 gammaincinv(dof / 2, q)``) without importing ``scipy.stats``, which takes about a second."""
    return 2.0 * special.gammaincinv(dof / 2.0, q)


def _quadratic_form_reference(vector: np.ndarray, matrix: np.ndarray, active: np.ndarray, out: np.ndarray) -> int:
    out[~active] = np.nan
    if not active.any():
        return -1
    M = matrix[active]
    singular = np.flatnonzero(np.linalg.det(M) == 0.0)
    if singular.size:
        return int(np.flatnonzero(active)[singular[0]])
    e = vector[active]
    out[active] = np.einsum("...i,...i->...", e, np.linalg.solve(M, e[..., None])[..., 0])
    return -1


@kernel(_quadratic_form_reference, min_rows=256)
def quadratic_form(vector: np.ndarray, matrix: np.ndarray, active: np.ndarray, out: np.ndarray, chunks: int) -> int:
    """:func:`nees` / :func:`nis` of vectors ``e`` ``(M, n)`` and matrices ``P`` ``(M, n, n)``:
    ``out[k] = e^T P^-1 e`` by :func:`~.linalg.lu_solve` (in place of ``np.linalg.solve`` and ``einsum``)
    where ``active[k]``, NaN elsewhere. Returns the index of the first singular active ``P``
    (``out`` is then incomplete), or -1."""
    M, n = vector.shape
    singular = np.full(chunks, -1)
    for chunk in prange(chunks):
        lo, hi = block(chunk, chunks, M)
        rhs, sol, LU = np.empty((n, 1)), np.empty((n, 1)), np.empty((n, n))
        for k in range(lo, hi):
            if not active[k]:
                out[k] = np.nan
                continue
            for i in range(n):
                rhs[i, 0] = vector[k, i]
            if not lu_solve(matrix[k], rhs, LU, sol):
                singular[chunk] = k
                break
            acc = 0.0
            for i in range(n):
                acc += vector[k, i] * sol[i, 0]
            out[k] = acc
    for chunk in range(chunks):
        if singular[chunk] >= 0:
            return singular[chunk]
    return -1
