"""Small dense linear algebra for the compiled per-tick math (3 x 3 to 14 x 14).

Why hand-written loops: at these sizes a BLAS/LAPACK call through numba costs more in setup
than the arithmetic, and each temporary array is a heap allocation. Two families:
- arrays: mv, mtv, mm, cholesky, chol_solve, chol_solve_rows, chol_inverse, norm1;
- 3-vectors and row-major 3 x 3 matrices as tuples (v3, m33, add3, sub3, scale3, cross3,
  mv3, mtv3, mm3, mtm3), which numba keeps on the stack (the bushing law and the SO(3) maps).
"""

import numba
import numpy as np


@numba.njit(cache=True)
def mv(A, x):
    """A x."""
    out = np.empty(A.shape[0])
    for i in range(A.shape[0]):
        s = 0.0
        for k in range(A.shape[1]):
            s += A[i, k] * x[k]
        out[i] = s
    return out


@numba.njit(cache=True)
def mtv(A, x):
    """A^T x."""
    out = np.zeros(A.shape[1])
    for k in range(A.shape[0]):
        xk = x[k]
        for i in range(A.shape[1]):
            out[i] += A[k, i] * xk
    return out


@numba.njit(cache=True)
def mm(A, B):
    """A B, skipping A's zeros (annihilators and selections are mostly zeros)."""
    out = np.zeros((A.shape[0], B.shape[1]))
    for i in range(A.shape[0]):
        for k in range(A.shape[1]):
            a = A[i, k]
            if a != 0.0:
                for j in range(B.shape[1]):
                    out[i, j] += a * B[k, j]
    return out


@numba.njit(cache=True)
def cholesky(A):
    """(L, ok): A = L L^T for a symmetric positive-definite A; ok False otherwise."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return L, False
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / L[j, j]
    return L, True


@numba.njit(cache=True)
def forward_substitution(L, b):
    """y with L y = b, L lower triangular."""
    n = L.shape[0]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    return y


@numba.njit(cache=True)
def back_substitution_transposed(L, y):
    """x with L^T x = y, L lower triangular."""
    n = L.shape[0]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@numba.njit(cache=True)
def chol_solve(L, b):
    """x with L L^T x = b."""
    return back_substitution_transposed(L, forward_substitution(L, b))


@numba.njit(cache=True)
def chol_solve_rows(L, B):
    """X^T (n x k) with L L^T X^T = B^T: the solves for every row of B (k x n) at once,
    the layout W J^T needs."""
    n, k = L.shape[0], B.shape[0]
    X = np.empty((n, k))
    for c in range(k):
        for i in range(n):
            s = B[c, i]
            for j in range(i):
                s -= L[i, j] * X[j, c]
            X[i, c] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = X[i, c]
            for j in range(i + 1, n):
                s -= L[j, i] * X[j, c]
            X[i, c] = s / L[i, i]
    return X


@numba.njit(cache=True)
def chol_inverse(L):
    """(L L^T)^-1."""
    return chol_solve_rows(L, np.eye(L.shape[0]))


@numba.njit(cache=True)
def mmt(A, B):
    """A B^T."""
    out = np.zeros((A.shape[0], B.shape[0]))
    for i in range(A.shape[0]):
        for j in range(B.shape[0]):
            s = 0.0
            for k in range(A.shape[1]):
                s += A[i, k] * B[j, k]
            out[i, j] = s
    return out


@numba.njit(cache=True)
def dot(a, b):
    """a . b for 1-D arrays."""
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


@numba.njit(cache=True)
def det3(A):
    """The determinant of a 3 x 3 matrix."""
    return (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
            - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
            + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))


@numba.njit(cache=True)
def norm1(A):
    """The 1-norm (largest column sum of |A|)."""
    best = 0.0
    for j in range(A.shape[1]):
        s = 0.0
        for i in range(A.shape[0]):
            s += abs(A[i, j])
        best = max(best, s)
    return best


@numba.njit(cache=True)
def skew_into(E, row, col, r):
    """Writes r^x (skew(r) a = r x a) into E[row:row + 3, col:col + 3] (off-diagonal)."""
    E[row, col + 1], E[row, col + 2] = -r[2], r[1]
    E[row + 1, col], E[row + 1, col + 2] = r[2], -r[0]
    E[row + 2, col], E[row + 2, col + 1] = -r[1], r[0]


@numba.njit(cache=True)
def all_finite(x):
    """True if every entry of the float array x is finite."""
    for v in x.ravel():
        if not np.isfinite(v):
            return False
    return True


# --- tuples -------------------------------------------------------------------------------
@numba.njit(cache=True, inline="always")
def v3(a, i):
    """Row i of an (n, 3) array as a tuple."""
    return (a[i, 0], a[i, 1], a[i, 2])


@numba.njit(cache=True, inline="always")
def m33(A, i):
    """A[i] of an (n, 3, 3) array as a row-major 9-tuple."""
    return (A[i, 0, 0], A[i, 0, 1], A[i, 0, 2], A[i, 1, 0], A[i, 1, 1], A[i, 1, 2],
            A[i, 2, 0], A[i, 2, 1], A[i, 2, 2])


@numba.njit(cache=True, inline="always")
def add3(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@numba.njit(cache=True, inline="always")
def sub3(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@numba.njit(cache=True, inline="always")
def scale3(k, a):
    return (k * a[0], k * a[1], k * a[2])


@numba.njit(cache=True, inline="always")
def cross3(a, b):
    """a x b."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@numba.njit(cache=True, inline="always")
def dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@numba.njit(cache=True, inline="always")
def mv3(A, x):
    """A x for a row-major 9-tuple A."""
    return (A[0] * x[0] + A[1] * x[1] + A[2] * x[2], A[3] * x[0] + A[4] * x[1] + A[5] * x[2],
            A[6] * x[0] + A[7] * x[1] + A[8] * x[2])


@numba.njit(cache=True, inline="always")
def mtv3(A, x):
    """A^T x."""
    return (A[0] * x[0] + A[3] * x[1] + A[6] * x[2], A[1] * x[0] + A[4] * x[1] + A[7] * x[2],
            A[2] * x[0] + A[5] * x[1] + A[8] * x[2])


@numba.njit(cache=True, inline="always")
def mm3(A, B):
    """A B."""
    return (A[0] * B[0] + A[1] * B[3] + A[2] * B[6], A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
            A[0] * B[2] + A[1] * B[5] + A[2] * B[8], A[3] * B[0] + A[4] * B[3] + A[5] * B[6],
            A[3] * B[1] + A[4] * B[4] + A[5] * B[7], A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
            A[6] * B[0] + A[7] * B[3] + A[8] * B[6], A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
            A[6] * B[2] + A[7] * B[5] + A[8] * B[8])


@numba.njit(cache=True, inline="always")
def mtm3(A, B):
    """A^T B."""
    return (A[0] * B[0] + A[3] * B[3] + A[6] * B[6], A[0] * B[1] + A[3] * B[4] + A[6] * B[7],
            A[0] * B[2] + A[3] * B[5] + A[6] * B[8], A[1] * B[0] + A[4] * B[3] + A[7] * B[6],
            A[1] * B[1] + A[4] * B[4] + A[7] * B[7], A[1] * B[2] + A[4] * B[5] + A[7] * B[8],
            A[2] * B[0] + A[5] * B[3] + A[8] * B[6], A[2] * B[1] + A[5] * B[4] + A[8] * B[7],
            A[2] * B[2] + A[5] * B[5] + A[8] * B[8])
