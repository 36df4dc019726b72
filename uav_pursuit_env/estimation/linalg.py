"""Small dense linear algebra: for the compiled filter kernels, plain loops in a fixed operation
order (numba's slice assignment and LAPACK calls cost tens of ns to microseconds per call on
matrices of a few rows); for every filter, :func:`symmetrize`."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..compiled import OPTIONS, helper


def symmetrize(M: np.ndarray) -> np.ndarray:
    """``(M + M^T) / 2`` over the last two axes: a covariance that rounding left slightly asymmetric."""
    return 0.5 * (M + np.swapaxes(M, -1, -2))


@helper
def fill(out: np.ndarray, value: float) -> None:
    """``out[:, :] = value`` as a plain loop (numba's slice assignment costs tens of ns per call)."""
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[i, j] = value


@helper
def copy(src: np.ndarray, out: np.ndarray, transpose: bool) -> None:
    """``out[:, :] = src.T if transpose else src`` as a plain loop (see :func:`fill`)."""
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[i, j] = src[j, i] if transpose else src[i, j]


@njit(fastmath={"contract"}, **OPTIONS)
def matmul(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """``out = A @ B`` for small matrices, each entry accumulated over ``k`` in order with fused
    multiply-adds -- the order of the BLAS kernel NumPy's ``@`` uses for these sizes, hence
    bit-identical results (checked by tests/test_kernels.py).

    Terms with ``A[i, k] == 0`` are skipped: the Jacobians and ``H`` are mostly zeros, and adding
    ``fma(0, b, acc)`` leaves ``acc`` unchanged for finite ``b`` (``acc`` starts at +0 and a
    round-to-nearest sum is never -0 unless both terms are), so the result keeps its bits."""
    n, m, p = A.shape[0], A.shape[1], B.shape[1]
    for i in range(n):
        for j in range(p):
            out[i, j] = 0.0
        for k in range(m):
            a = A[i, k]
            if a != 0.0:
                for j in range(p):
                    out[i, j] += a * B[k, j]


@helper
def product(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """``out = A @ B``, each entry summed over the inner index in order (no fused multiply-add:
    the rounding of a plain loop, unlike :func:`matmul`)."""
    for i in range(A.shape[0]):
        for j in range(B.shape[1]):
            a = 0.0
            for q in range(A.shape[1]):
                a += A[i, q] * B[q, j]
            out[i, j] = a


@helper
def product_transposed(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """``out = A @ B^T``, summed in order as :func:`product`."""
    for i in range(A.shape[0]):
        for j in range(B.shape[0]):
            a = 0.0
            for q in range(A.shape[1]):
                a += A[i, q] * B[j, q]
            out[i, j] = a


@helper
def cholesky(P: np.ndarray, L: np.ndarray) -> bool:
    """``L`` ``(n, n)`` lower triangular with ``L L^T = P`` (the lower triangle of ``P`` read), as
    LAPACK's ``potrf``; False at the first pivot that is not positive (``P`` not positive definite)."""
    n = P.shape[0]
    for j in range(n):
        d = P[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        L[j, j] = math.sqrt(d)
        for i in range(j + 1, n):
            a = P[i, j]
            for k in range(j):
                a -= L[i, k] * L[j, k]
            L[i, j] = a / L[j, j]
        for i in range(j):
            L[i, j] = 0.0
    return True


@helper
def lu_solve(S: np.ndarray, rhs: np.ndarray, LU: np.ndarray, out: np.ndarray) -> bool:
    """``out = solve(S, rhs)`` (``np.linalg.solve``, LAPACK ``gesv``): LU factorisation of the small
    ``S`` ``(m, m)`` with partial pivoting (row of the largest ``|pivot|``, as ``getrf``), then
    forward and back substitution for every column of ``rhs`` ``(m, p)``. Returns False if a pivot is
    exactly zero (singular ``S``: NumPy's ``LinAlgError``)."""
    m, p = S.shape[0], rhs.shape[1]
    copy(S, LU, False)
    copy(rhs, out, False)
    for c in range(m):
        piv = c
        for r in range(c + 1, m):
            if abs(LU[r, c]) > abs(LU[piv, c]):
                piv = r
        if LU[piv, c] == 0.0:
            return False
        if piv != c:
            for j in range(m):
                LU[c, j], LU[piv, j] = LU[piv, j], LU[c, j]
            for j in range(p):
                out[c, j], out[piv, j] = out[piv, j], out[c, j]
        for r in range(c + 1, m):
            f = LU[r, c] / LU[c, c]
            LU[r, c] = f
            for j in range(c + 1, m):
                LU[r, j] -= f * LU[c, j]
            for j in range(p):
                out[r, j] -= f * out[c, j]
    for c in range(m - 1, -1, -1):
        for j in range(p):
            a = out[c, j]
            for k in range(c + 1, m):
                a -= LU[c, k] * out[k, j]
            out[c, j] = a / LU[c, c]
    return True


@njit(inline="always", fastmath={"contract"}, **OPTIONS)
def minus_product(A: np.ndarray, X: np.ndarray, Y: np.ndarray, out: np.ndarray) -> None:
    """``out = A - X @ Y`` for ``X`` ``(n, m)``, ``Y`` ``(m, p)``, rows accumulated over ``m`` in order."""
    n, m, p = X.shape[0], X.shape[1], Y.shape[1]
    for i in range(n):
        for j in range(p):
            out[i, j] = A[i, j]
        for q in range(m):
            c = X[i, q]
            for j in range(p):
                out[i, j] -= c * Y[q, j]
