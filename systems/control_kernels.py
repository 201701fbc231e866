"""Compiled (numba) forms of the per-tick math of the estimator, the squeeze PI and the
controller: the same equations as the plain-numpy functions in closed_chain.py and the
systems' `compute` methods, which stay the readable reference; tests/test_kernels.py checks
each kernel against that reference to rounding.

Why: at 2 kHz the controller has 500 us for everything, and the numpy forms spend most of
their time in per-call overhead on 3 x 3 to 14 x 14 arrays (about 60 calls a tick). The
kernels take their inputs as a few flat arrays (numba checks every argument's type on each
call) and return a status: 0 done; anything else means "take the reference path for this
sample" (a singular or ill-conditioned case, or a geometry that needs the descriptive error
of the reference), so the exact math and its error messages are never lost.

Layouts (n contacts, m constraint rows, nv joints):
- kinematics buffer: [p (n, 3), R (n, 3, 3), J (m, nv), Jdot_v (m), M (nv, nv), c (nv),
  q (nv), v (nv)] (tree_kinematics.output_size plus q, v);
- grasp-estimate buffer: [R_NO (3, 3), p_NO (3), r (n, 3), G (m, 6), ydot (6),
  v_rel (n, 3), w_rel (n, 3), quaternion of R_NO (wxyz, 4)].
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np

from systems.bushing_model import bushing_wrenches_kernel
from systems.tree_kinematics import tree_kinematics_packed

OK, NEEDS_REFERENCE = 0, 1

# Annihilator modes (closed_chain.annihilator's cases).
E_IDENTITY, E_TWO_HANDS_POSITION, E_TWO_HANDS_ORIENTATION = 0, 1, 2
E_FINGERS_ORIENTATION, E_FINGERS_POSITION, E_NUMERICAL = 3, 4, 5


@numba.njit(cache=True)
def all_finite(x):
    for v in x.ravel():
        if not np.isfinite(v):
            return False
    return True


def run(kernel, *args) -> bool:
    """True if the kernel handled the sample; False sends the caller to its reference path
    (the kernel declined, or LAPACK met a singular matrix, which numba raises)."""
    try:
        return kernel(*args) == OK
    except (np.linalg.LinAlgError, ZeroDivisionError):
        return False


def kin_joints(n, m, size):
    """The joint count nv with kin_size(n, m, nv) == size, or None (not such a buffer)."""
    # size = nv^2 + (m + 3) nv + 12 n + m
    b, c = m + 3, 12 * n + m - size
    disc = b * b - 4 * c
    if disc < 0:
        return None
    nv = (math.isqrt(disc) - b) // 2
    return nv if nv > 0 and kin_size(n, m, nv) == size else None


def kin_size(n, m, nv):
    return n * 12 + m * nv + m + nv * nv + 3 * nv


def est_size(n, m):
    return 22 + 9 * n + 6 * m  # R_NO, p_NO, r, G, ydot, v_rel, w_rel, quaternion


def kin_layout(n, m, nv):
    return _kin_layout(n, m, nv)


def est_layout(n, m):
    return _est_layout(n, m)


def est_views(buf, n, m):
    """(R_NO, p_NO, r, G, ydot, v_rel, w_rel) views of a grasp-estimate buffer."""
    return [buf[a:b].reshape(shape) for a, b, shape in _est_layout(n, m)]


@functools.lru_cache(maxsize=64)
def _kin_layout(n, m, nv):
    return _layout([(n, 3), (n, 3, 3), (m, nv), (m,), (nv, nv), (nv,), (nv,), (nv,)])


@functools.lru_cache(maxsize=64)
def _est_layout(n, m):
    return _layout([(3, 3), (3,), (n, 3), (m, 6), (6,), (n, 3), (n, 3), (4,)])


class BufferBacked:
    """Base of the data passed between the systems (ArmKinematicsData, GraspEstimate):
    built either from its fields (tests, the reference path) or from one flat buffer in a
    kernel's layout, whose field views are then made on first access only (making them all
    on every tick costs more than the kernels)."""

    FIELDS: tuple = ()

    def __init__(self, *args, buffer=None, layout=None, **kwargs):
        values = dict(zip(self.FIELDS, args))
        values.update(kwargs)
        for name in self.FIELDS:
            if name in values:
                self.__dict__[name] = values[name]
            elif buffer is None:
                self.__dict__[name] = None
        self.buffer = buffer
        self._layout_ = layout

    @classmethod
    def from_buffer(cls, buffer, layout):
        """The buffer-backed instance (the hot path: no per-field work until accessed)."""
        obj = cls.__new__(cls)
        obj.__dict__["buffer"] = buffer
        obj.__dict__["_layout_"] = layout
        return obj

    def __getattr__(self, name):
        layout = self.__dict__.get("_layout_")
        if layout is not None and name in self.FIELDS:
            a, b, shape = layout[self.FIELDS.index(name)]
            view = self.__dict__["buffer"][a:b].reshape(shape)
            self.__dict__[name] = view
            return view
        raise AttributeError(name)

    def __repr__(self):
        return f"{type(self).__name__}({', '.join(self.FIELDS)})"


def _layout(shapes):
    out, j = [], 0
    for shape in shapes:
        size = math.prod(shape)
        out.append((j, j + size, shape))
        j += size
    return tuple(out)


@numba.njit(cache=True)
def _rotation_vector(R, out):
    """closed_chain's rotation_vector (log map) for theta < pi - 1e-4; returns False near
    pi (the reference handles that branch)."""
    vx = R[2, 1] - R[1, 2]
    vy = R[0, 2] - R[2, 0]
    vz = R[1, 0] - R[0, 1]
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    c = max(-1.0, min(1.0, c))
    s = 0.5 * np.sqrt(vx * vx + vy * vy + vz * vz)
    theta = np.arctan2(s, c)
    if theta < 1e-6:
        k = 0.5 + theta * theta / 12.0
    elif np.pi - theta > 1e-4:
        k = theta / (2.0 * s)
    else:
        return False
    out[0], out[1], out[2] = k * vx, k * vy, k * vz
    return True


@numba.njit(cache=True)
def _rotation_matrix(v, R):
    x, y, z = v[0], v[1], v[2]
    theta2 = x * x + y * y + z * z
    if theta2 < 1e-16:
        a, b = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
    else:
        theta = np.sqrt(theta2)
        a, b = np.sin(theta) / theta, (1.0 - np.cos(theta)) / theta2
    R[0, 0] = 1.0 - b * (y * y + z * z)
    R[0, 1] = b * x * y - a * z
    R[0, 2] = b * x * z + a * y
    R[1, 0] = b * x * y + a * z
    R[1, 1] = 1.0 - b * (x * x + z * z)
    R[1, 2] = b * y * z - a * x
    R[2, 0] = b * x * z - a * y
    R[2, 1] = b * y * z + a * x
    R[2, 2] = 1.0 - b * (x * x + y * y)


@numba.njit(cache=True)
def rotation_to_quaternion(R, q):
    """q (wxyz, w >= 0) of the rotation matrix R, from its largest component (stable for
    every rotation); Drake's RotationMatrix.ToQuaternion gives the same (tested)."""
    t = R[0, 0] + R[1, 1] + R[2, 2]
    if t >= R[0, 0] and t >= R[1, 1] and t >= R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + t)
        q[0] = 0.25 * s
        q[1] = (R[2, 1] - R[1, 2]) / s
        q[2] = (R[0, 2] - R[2, 0]) / s
        q[3] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q[0] = (R[2, 1] - R[1, 2]) / s
        q[1] = 0.25 * s
        q[2] = (R[0, 1] + R[1, 0]) / s
        q[3] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] >= R[2, 2]:
        s = 2.0 * np.sqrt(1.0 - R[0, 0] + R[1, 1] - R[2, 2])
        q[0] = (R[0, 2] - R[2, 0]) / s
        q[1] = (R[0, 1] + R[1, 0]) / s
        q[2] = 0.25 * s
        q[3] = (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 - R[0, 0] - R[1, 1] + R[2, 2])
        q[0] = (R[1, 0] - R[0, 1]) / s
        q[1] = (R[0, 2] + R[2, 0]) / s
        q[2] = (R[1, 2] + R[2, 1]) / s
        q[3] = 0.25 * s
    norm = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = 1.0 if q[0] >= 0.0 else -1.0
    for i in range(4):
        q[i] *= sign / norm


@numba.njit(cache=True)
def _project_to_rotation(A):
    U, _, Vt = np.linalg.svd(A)
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U @ Vt))
    return U @ D @ Vt


@numba.njit(cache=True)
def _grasp_matrix(r, hand, G):
    G[:, :] = 0.0
    row = 0
    for i in range(r.shape[0]):
        x, y, z = r[i, 0], r[i, 1], r[i, 2]
        for k in range(3):
            G[row + k, k] = 1.0
        # -r^x in the angular columns of the linear rows
        G[row, 4], G[row, 5] = z, -y
        G[row + 1, 3], G[row + 1, 5] = -z, x
        G[row + 2, 3], G[row + 2, 4] = y, -x
        if hand[i]:
            for k in range(3):
                G[row + 3 + k, 3 + k] = 1.0
            row += 6
        else:
            row += 3


@numba.njit(cache=True)
def _mv(A, x):
    """A x with loops: for these sizes (3 to 14) faster than a BLAS call, and no
    intermediate arrays."""
    out = np.empty(A.shape[0])
    for i in range(A.shape[0]):
        s = 0.0
        for k in range(A.shape[1]):
            s += A[i, k] * x[k]
        out[i] = s
    return out


@numba.njit(cache=True)
def _mtv(A, x):
    """A^T x."""
    out = np.zeros(A.shape[1])
    for k in range(A.shape[0]):
        xk = x[k]
        for i in range(A.shape[1]):
            out[i] += A[k, i] * xk
    return out


@numba.njit(cache=True)
def _mm(A, B):
    """A B with loops, skipping A's zeros (annihilators and selections are mostly zeros)."""
    out = np.zeros((A.shape[0], B.shape[1]))
    for i in range(A.shape[0]):
        for k in range(A.shape[1]):
            a = A[i, k]
            if a != 0.0:
                for j in range(B.shape[1]):
                    out[i, j] += a * B[k, j]
    return out


@numba.njit(cache=True)
def _cholesky(A):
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
def _chol_solve(L, b):
    """x with L L^T x = b."""
    n = L.shape[0]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@numba.njit(cache=True)
def _chol_solve_rows(L, B):
    """X with L L^T X^T = B^T, i.e. the solves for every row of B at once (B: k x n);
    returns X^T (n x k), the layout W J^T needs."""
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
def _chol_inverse(L):
    return _chol_solve_rows(L, np.eye(L.shape[0]))


@numba.njit(cache=True)
def _norm1(A):
    """The 1-norm (largest column sum of |A|), as the reference's condition estimate."""
    best = 0.0
    for j in range(A.shape[1]):
        s = 0.0
        for i in range(A.shape[0]):
            s += abs(A[i, j])
        best = max(best, s)
    return best


@numba.njit(cache=True)
def _kin_parts(kin, n, m, nv):
    """(p, R, J, Jdot_v, M, c, q, v): views of a kinematics buffer (layout above)."""
    p = kin[0:3 * n].reshape((n, 3))
    R = kin[3 * n:12 * n].reshape((n, 3, 3))
    o = 12 * n
    J = kin[o:o + m * nv].reshape((m, nv))
    o += m * nv
    Jdv = kin[o:o + m]
    o += m
    M = kin[o:o + nv * nv].reshape((nv, nv))
    o += nv * nv
    return p, R, J, Jdv, M, kin[o:o + nv], kin[o + nv:o + 2 * nv], kin[o + 2 * nv:o + 3 * nv]


@numba.njit(cache=True)
def _est_parts(est, n, m):
    """(R_NO, p_NO, r, G, ydot, v_rel, w_rel, quaternion): views of an estimate buffer."""
    k = 12 + 3 * n
    G = est[k:k + 6 * m].reshape((m, 6))
    k += 6 * m
    return (est[0:9].reshape((3, 3)), est[9:12], est[12:12 + 3 * n].reshape((n, 3)), G,
            est[k:k + 6], est[k + 6:k + 6 + 3 * n].reshape((n, 3)),
            est[k + 6 + 3 * n:k + 6 + 6 * n].reshape((n, 3)),
            est[k + 6 + 6 * n:k + 10 + 6 * n])


@numba.njit(cache=True)
def estimate_kernel(kin, est, dims, nv, p_OC, R_OC):
    """ObjectStateEstimator.compute: pose from the contacts, eq. (19) and its residual.
    dims = [n, m, hand flags (n)]; nv joints."""
    n, m = dims[0], dims[1]
    hand = dims[2:2 + n] != 0
    p, R, J, _, _, _, _, v = _kin_parts(kin, n, m, nv)
    R_NO, p_NO, r, G, ydot, v_rel, w_rel, quat = _est_parts(est, n, m)
    nh = 0
    for i in range(n):
        if hand[i]:
            nh += 1
    if nh == 2:
        a, b = -1, -1
        for i in range(n):
            if hand[i]:
                if a < 0:
                    a = i
                else:
                    b = i
        Ra = _mm(R[a], R_OC[a].T)
        Rb = _mm(R[b], R_OC[b].T)
        half = np.empty(3)
        if not _rotation_vector(_mm(Ra.T, Rb), half):
            return NEEDS_REFERENCE
        half *= 0.5
        E = np.empty((3, 3))
        _rotation_matrix(half, E)
        R_NO[:, :] = _mm(Ra, E)
    elif nh > 0:
        S = np.zeros((3, 3))
        for i in range(n):
            if hand[i]:
                S += R[i] @ R_OC[i].T
        R_NO[:, :] = _project_to_rotation(S)
    else:
        ca = np.zeros(3)
        cb = np.zeros(3)
        for i in range(n):
            ca += p_OC[i]
            cb += p[i]
        ca /= n
        cb /= n
        B = np.zeros((3, 3))
        for i in range(n):
            B += np.outer(p[i] - cb, p_OC[i] - ca)
        R_NO[:, :] = _project_to_rotation(B)
    s = np.zeros(3)
    for i in range(n):
        s += p[i] - _mv(R_NO, p_OC[i])
    p_NO[:] = s * (1.0 / n)
    rotation_to_quaternion(R_NO, quat)
    for i in range(n):
        r[i] = p[i] - p_NO
    _grasp_matrix(r, hand, G)
    xdot = _mv(J, v)
    L, ok = _cholesky(_mm(G.T, G))
    if not ok:
        return NEEDS_REFERENCE  # G without full column rank: least squares (reference)
    ydot[:] = _chol_solve(L, _mtv(G, xdot))
    res = xdot - _mv(G, ydot)
    row = 0
    for i in range(n):
        v_rel[i] = res[row:row + 3]
        if hand[i]:
            w_rel[i] = res[row + 3:row + 6]
            row += 6
        else:
            w_rel[i, :] = 0.0
            row += 3
    return OK


@numba.njit(cache=True)
def interaction_kernel(f_all, est, dims, params, z, out):
    """InteractionForcePI's forces (15) and relative accelerations, paper's law plus the
    optional internal-wrench projector path (zero targets, no integral).
    dims = [n, m, hand flags (n), internal (0/1)];
    params = [k_P, k_I, targets (pairs), row_P (m)];
    out = [f_ij (pairs), a_rel (3n), alpha_rel (3n)]."""
    n, m = dims[0], dims[1]
    hand = dims[2:2 + n] != 0
    internal = dims[2 + n] != 0
    npairs = n * (n - 1) // 2
    kP, kI = params[0], params[1]
    target = params[2:2 + npairs]
    row_P = params[2 + npairs:2 + npairs + m]
    p_NO = est[9:12]
    r = est[12:12 + 3 * n].reshape((n, 3))
    G = est[12 + 3 * n:12 + 3 * n + 6 * m].reshape((m, 6))
    f_out = out[0:npairs]
    a = out[npairs:npairs + 3 * n].reshape((n, 3))
    alpha = out[npairs + 3 * n:npairs + 6 * n].reshape((n, 3))
    a[:, :] = 0.0
    alpha[:, :] = 0.0
    start = np.empty(n, dtype=np.int64)
    row = 0
    for i in range(n):
        start[i] = row
        row += 6 if hand[i] else 3
    u = np.empty((npairs, 3))
    k = 0
    for i in range(n):
        for j in range(i + 1, n):
            d = (p_NO + r[j]) - (p_NO + r[i])
            norm = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            if norm <= 1e-9:
                return NEEDS_REFERENCE
            u[k] = d / norm
            fi = f_all[start[i]:start[i] + 3]
            fj = f_all[start[j]:start[j] + 3]
            f_out[k] = (fi[0] - fj[0]) * u[k, 0] + (fi[1] - fj[1]) * u[k, 1] + \
                (fi[2] - fj[2]) * u[k, 2]
            gain = kP * (target[k] - f_out[k]) + kI * z[k]
            a[i] += gain * u[k]
            a[j] -= gain * u[k]
            k += 1
    if internal:
        # -(O O^T) f with O O^T = (I - G (G^T G)^-1 G^T) - Q Q^T, Q a basis of the squeezes.
        P = np.eye(m) - G @ np.linalg.solve(G.T @ G, G.T)
        S = np.zeros((m, npairs))
        k = 0
        for i in range(n):
            for j in range(i + 1, n):
                for c in range(3):
                    S[start[i] + c, k] = u[k, c] / np.sqrt(2.0)
                    S[start[j] + c, k] = -u[k, c] / np.sqrt(2.0)
                k += 1
        U, sv, _ = np.linalg.svd(S, full_matrices=False)
        PU = P @ U
        for c in range(npairs):
            if sv[c] > 1e-9 * max(sv[0], 1.0):
                P -= np.outer(PU[:, c], PU[:, c])
        x = -row_P * (P @ f_all)
        for i in range(n):
            a[i] += x[start[i]:start[i] + 3]
            if hand[i]:
                alpha[i] += x[start[i] + 3:start[i] + 6]
    return OK


@numba.njit(cache=True)
def wrench_on_object_kernel(F_A_A, R_NA, hand, f):
    """HandWrenchSensor's stacking: F_A_A (n, 6) Drake's [torque; force] on each hand frame A
    about Ao in A, R_NA (n, 3, 3); f = paper-ordered [-R_NA force; -R_NA torque] (the object
    feels minus the hand's wrench about the same point)."""
    row = 0
    for i in range(F_A_A.shape[0]):
        R = R_NA[i]
        for k in range(3):
            f[row + k] = -(R[k, 0] * F_A_A[i, 3] + R[k, 1] * F_A_A[i, 4] + R[k, 2] * F_A_A[i, 5])
        if hand[i]:
            for k in range(3):
                f[row + 3 + k] = -(R[k, 0] * F_A_A[i, 0] + R[k, 1] * F_A_A[i, 1]
                                   + R[k, 2] * F_A_A[i, 2])
            row += 6
        else:
            row += 3


@numba.njit(cache=True)
def wrench_kernel(f, est, params, out):
    """WrenchEstimator's eq. (18), F = -G^T f - m [g; r_G x g], r_G = R_NO p_OG.
    params = [m, p_OG (3), g (3)]; out = F (6); the contact count follows from the
    buffer sizes (est_size(n, m), m = len(f))."""
    m = f.shape[0]
    n = (est.shape[0] - 22 - 6 * m) // 9  # est_size(n, m) = 22 + 9 n + 6 m
    R = est[0:9].reshape((3, 3))
    G = est[12 + 3 * n:12 + 3 * n + 6 * m].reshape((m, 6))
    mass = params[0]
    p_OG = params[1:4]
    g = params[4:7]
    r = np.empty(3)
    for i in range(3):
        r[i] = R[i, 0] * p_OG[0] + R[i, 1] * p_OG[1] + R[i, 2] * p_OG[2]
    g_hat = np.empty(6)
    g_hat[0:3] = g
    g_hat[3] = r[1] * g[2] - r[2] * g[1]
    g_hat[4] = r[2] * g[0] - r[0] * g[2]
    g_hat[5] = r[0] * g[1] - r[1] * g[0]
    for j in range(6):
        s = 0.0
        for k in range(m):
            s += G[k, j] * f[k]
        out[j] = -s - mass * g_hat[j]
    return OK


@numba.njit(cache=True)
def _skew_into(E, row, col, r):
    E[row, col + 1], E[row, col + 2] = -r[2], r[1]
    E[row + 1, col], E[row + 1, col + 2] = r[2], -r[0]
    E[row + 2, col], E[row + 2, col + 1] = -r[1], r[0]


@numba.njit(cache=True)
def _cross3(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@numba.njit(cache=True)
def _fingers_position_params(r):
    """Eq. (12)-(13)'s renumbering and alpha, beta, gamma (r3 = alpha r1 + beta r2 + gamma
    r1 x r2, solved by Cramer's rule: c = r1 x r2 is orthogonal to r1 and r2); status
    NEEDS_REFERENCE for the degenerate geometries, whose descriptive errors the reference
    raises. Returns (order, r1, r2, alpha, beta, gamma, status)."""
    order = np.zeros(3, dtype=np.int64)
    zero = np.zeros(3)
    d1, d2 = r[1] - r[0], r[2] - r[0]
    cx, cy, cz = _cross3(d1, d2)
    scale = max(np.sqrt(d1 @ d1) * np.sqrt(d2 @ d2), 1e-300)
    if np.sqrt(cx * cx + cy * cy + cz * cz) / scale <= 1e-9:
        return order, zero, zero, 0.0, 0.0, 0.0, NEEDS_REFERENCE
    found = False
    for cand in ((0, 1, 2), (0, 2, 1), (1, 2, 0)):
        a, b = r[cand[0]], r[cand[1]]
        x, y, z = _cross3(a, b)
        if np.sqrt(x * x + y * y + z * z) > 1e-9 * max(np.sqrt(a @ a) * np.sqrt(b @ b),
                                                       1e-300):
            order[0], order[1], order[2] = cand[0], cand[1], cand[2]
            found = True
            break
    if not found:
        return order, zero, zero, 0.0, 0.0, 0.0, NEEDS_REFERENCE
    r1, r2, r3 = r[order[0]], r[order[1]], r[order[2]]
    c = np.array(_cross3(r1, r2))
    cc = c @ c
    al = (np.array(_cross3(r3, r2)) @ c) / cc
    be = (np.array(_cross3(r1, r3)) @ c) / cc
    ga = (r3 @ c) / cc
    return order, r1.copy(), r2.copy(), al, be, ga, OK


@numba.njit(cache=True)
def _apply_fingers_position(order, r1, r2, al, be, ga, A):
    """E A for eq. (13) without forming E: rows r1.A1, r2.A2, r2.A1 + r1.A2 and
    (alpha I - gamma r2^x) A1 + (beta I + gamma r1^x) A2 - A3, with Ak the rows of contact
    order[k]."""
    k = A.shape[1]
    out = np.empty((6, k))
    o1, o2, o3 = 3 * order[0], 3 * order[1], 3 * order[2]
    for j in range(k):
        a0, a1, a2 = A[o1, j], A[o1 + 1, j], A[o1 + 2, j]
        b0, b1, b2 = A[o2, j], A[o2 + 1, j], A[o2 + 2, j]
        out[0, j] = r1[0] * a0 + r1[1] * a1 + r1[2] * a2
        out[1, j] = r2[0] * b0 + r2[1] * b1 + r2[2] * b2
        out[2, j] = r2[0] * a0 + r2[1] * a1 + r2[2] * a2 + r1[0] * b0 + r1[1] * b1 + \
            r1[2] * b2
        # r2 x a and r1 x b
        xa0, xa1, xa2 = r2[1] * a2 - r2[2] * a1, r2[2] * a0 - r2[0] * a2, r2[0] * a1 - r2[1] * a0
        xb0, xb1, xb2 = r1[1] * b2 - r1[2] * b1, r1[2] * b0 - r1[0] * b2, r1[0] * b1 - r1[1] * b0
        out[3, j] = al * a0 - ga * xa0 + be * b0 + ga * xb0 - A[o3, j]
        out[4, j] = al * a1 - ga * xa1 + be * b1 + ga * xb1 - A[o3 + 1, j]
        out[5, j] = al * a2 - ga * xa2 + be * b2 + ga * xb2 - A[o3 + 2, j]
    return out


@numba.njit(cache=True)
def _numerical_annihilator(G, S_perp):
    """closed_chain.annihilator_numerical: the rows of E are an orthonormal basis of the
    left null space of G S_perp (the explicit forms are applied as row operations in
    closed_chain_kernel, without forming E)."""
    U, sv, _ = np.linalg.svd(G @ S_perp)
    rank = 0
    for s in sv:
        if s > 1e-10 * max(sv[0], 1.0):
            rank += 1
    return U[:, rank:].T.copy()


@numba.njit(cache=True)
def _velocity_product(w, r, v_rel, a_rel, alpha_rel, hand, m):
    n = r.shape[0]
    h = np.zeros(m)
    ww = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    row = 0
    for i in range(n):
        wr = w[0] * r[i, 0] + w[1] * r[i, 1] + w[2] * r[i, 2]
        vr = v_rel[i]
        wv0 = w[1] * vr[2] - w[2] * vr[1]
        wv1 = w[2] * vr[0] - w[0] * vr[2]
        wv2 = w[0] * vr[1] - w[1] * vr[0]
        h[row] = wr * w[0] - ww * r[i, 0] + 2.0 * wv0 + a_rel[i, 0]
        h[row + 1] = wr * w[1] - ww * r[i, 1] + 2.0 * wv1 + a_rel[i, 1]
        h[row + 2] = wr * w[2] - ww * r[i, 2] + 2.0 * wv2 + a_rel[i, 2]
        if hand[i]:
            for k in range(3):
                h[row + 3 + k] = alpha_rel[i, k]
            row += 6
        else:
            row += 3
    return h


@numba.njit(cache=True)
def _apply_explicit(mode, r, A):
    """E A for the explicit annihilators of Section IV A-C without forming E: each row
    block of E is an identity, a difference of identities or one r_i^x, so E A is a few
    row operations on A (the paper's "essentially no extra computation")."""
    k = A.shape[1]
    if mode == E_TWO_HANDS_POSITION:
        # [I r1^x 0 0; 0 0 I r2^x; 0 I 0 -I]: rows v1 + r1 x w1, v2 + r2 x w2, w1 - w2
        out = np.empty((9, k))
        for blk, (lin, ang, ri) in enumerate(((0, 3, 0), (6, 9, 1))):
            x, y, z = r[ri, 0], r[ri, 1], r[ri, 2]
            for j in range(k):
                a0, a1, a2 = A[ang, j], A[ang + 1, j], A[ang + 2, j]
                out[3 * blk, j] = A[lin, j] + y * a2 - z * a1
                out[3 * blk + 1, j] = A[lin + 1, j] + z * a0 - x * a2
                out[3 * blk + 2, j] = A[lin + 2, j] + x * a1 - y * a0
        for i in range(3):
            for j in range(k):
                out[6 + i, j] = A[3 + i, j] - A[9 + i, j]
        return out
    if mode == E_TWO_HANDS_ORIENTATION:
        # [I 0 -I 0; 0 I 0 0; 0 0 0 I]: rows v1 - v2, w1, w2
        out = np.empty((9, k))
        for i in range(3):
            for j in range(k):
                out[i, j] = A[i, j] - A[6 + i, j]
                out[3 + i, j] = A[3 + i, j]
                out[6 + i, j] = A[9 + i, j]
        return out
    # E_FINGERS_ORIENTATION: [I -I 0; I 0 -I]: rows v1 - v2, v1 - v3
    out = np.empty((6, k))
    for i in range(3):
        for j in range(k):
            out[i, j] = A[i, j] - A[3 + i, j]
            out[3 + i, j] = A[i, j] - A[6 + i, j]
    return out


@numba.njit(cache=True)
def _explicit_G_hat(mode, r):
    """G^ = E G S^+ S in closed form for the explicit annihilators of IV A-C (E G's rows
    are differences of G's rows, whose identity blocks cancel): two hands, position only:
    [I 0; I 0; 0 0]; two hands, orientation only: [0 (r2 - r1)^x; 0 I; 0 I]; three
    fingers, orientation only: [0 (r2 - r1)^x; 0 (r3 - r1)^x]. tests/test_kernels.py
    compares them with E G S^+ S."""
    if mode == E_TWO_HANDS_POSITION:
        out = np.zeros((9, 6))
        for i in range(3):
            out[i, i] = 1.0
            out[3 + i, i] = 1.0
        return out
    if mode == E_TWO_HANDS_ORIENTATION:
        out = np.zeros((9, 6))
        _skew_into(out, 0, 3, r[1] - r[0])
        for i in range(3):
            out[3 + i, 3 + i] = 1.0
            out[6 + i, 3 + i] = 1.0
        return out
    out = np.zeros((6, 6))
    _skew_into(out, 0, 3, r[1] - r[0])
    _skew_into(out, 3, 3, r[2] - r[0])
    return out


@numba.njit(cache=True)
def closed_chain_kernel(mode, J, Jdot_v, G, SpS, h, r, S_perp):
    """Eq. (10)-(11) as the controller uses them: (J^ = E J, E (h - Jdot qdot), G^ =
    E G S^+ S); the open chain (mode E_IDENTITY) without any product with E, the explicit
    forms of IV A-D (eq. 13 included) as row operations, the numerical E as a product."""
    b = (h - Jdot_v).reshape((-1, 1))
    if mode == E_IDENTITY:
        return J, b[:, 0], _mm(G, SpS), OK
    if mode == E_TWO_HANDS_POSITION or mode == E_TWO_HANDS_ORIENTATION or \
            mode == E_FINGERS_ORIENTATION:
        return (_apply_explicit(mode, r, J), _apply_explicit(mode, r, b)[:, 0],
                _explicit_G_hat(mode, r), OK)
    GS = _mm(G, SpS)
    if mode == E_FINGERS_POSITION:
        order, r1, r2, al, be, ga, status = _fingers_position_params(r)
        if status != OK:
            return J[:6], b[:6, 0], GS[:6], status
        return (_apply_fingers_position(order, r1, r2, al, be, ga, J),
                _apply_fingers_position(order, r1, r2, al, be, ga, b)[:, 0],
                _apply_fingers_position(order, r1, r2, al, be, ga, GS), OK)
    E = _numerical_annihilator(G, S_perp)  # E_NUMERICAL
    return _mm(E, J), _mv(E, b[:, 0]), _mm(E, GS), OK


@numba.njit(cache=True)
def closed_chain_transform(mode, r, hand, J, Jdot_v, w, SpS, S_perp):
    """The whole closed-chain transformation of one sample as the controller computes it
    (for the benchmark and the tests): G (4), h (4) with v_rel = a_rel = 0, E, and
    (J^, E (h - Jdot qdot), E G S^+ S) of (10)."""
    n = r.shape[0]
    m = 0
    for i in range(n):
        m += 6 if hand[i] else 3
    G = np.empty((m, 6))
    _grasp_matrix(r, hand, G)
    zeros = np.zeros((n, 3))
    h = _velocity_product(w, r, zeros, zeros, zeros, hand, m)
    return closed_chain_kernel(mode, J, Jdot_v, G, SpS, h, r, S_perp)


@numba.njit(cache=True)
def control_kernel(kin, est, inputs, params, dims, out):
    """ClosedChainImpedanceController.compute, eqs. (20)-(22), well-conditioned branch.
    dims = [n, m, nv, hand flags (n), E mode, inertia-weighted (0/1), has M_j (0/1),
            has torque limit (0/1), columns of S_perp];
    params = [M_o^-1 (36), F* (6), B_o (36), K_o (36), S^+S (36), B_j, K_j, M_j^-1 (nv^2
              each), limit (nv), lambda^2, S_perp (6 x k)];
    inputs = [F (6), f (m), a_rel (3n), alpha_rel (3n), pose_des (7), q_des (nv)];
    out = [tau (nv), qdd (nv), ydd (6), dy (6), saturated (1)]."""
    n, m, nv = dims[0], dims[1], dims[2]
    hand = dims[3:3 + n] != 0
    mode = dims[3 + n]
    weighted = dims[4 + n] != 0
    has_Mj = dims[5 + n] != 0
    has_limit = dims[6 + n] != 0
    kperp = dims[7 + n]
    _, _, J, Jdv, M, c, q, v = _kin_parts(kin, n, m, nv)
    R_NO, p_NO, r, G, ydot, v_rel, _, _ = _est_parts(est, n, m)
    F = inputs[0:6]
    f = inputs[6:6 + m]
    a_rel = inputs[6 + m:6 + m + 3 * n].reshape((n, 3))
    alpha_rel = inputs[6 + m + 3 * n:6 + m + 6 * n].reshape((n, 3))
    pose_des = inputs[6 + m + 6 * n:13 + m + 6 * n]
    q_des = inputs[13 + m + 6 * n:13 + m + 6 * n + nv]
    M_o_inv = params[0:36].reshape((6, 6))
    F_star = params[36:42]
    B_o = params[42:78].reshape((6, 6))
    K_o = params[78:114].reshape((6, 6))
    SpS = params[114:150].reshape((6, 6))
    k = 150
    B_j = params[k:k + nv * nv].reshape((nv, nv))
    k += nv * nv
    K_j = params[k:k + nv * nv].reshape((nv, nv))
    k += nv * nv
    M_j_inv = params[k:k + nv * nv].reshape((nv, nv))
    k += nv * nv
    limit = params[k:k + nv]
    k += nv
    lambda2 = params[k]
    S_perp = params[k + 1:k + 1 + 6 * kperp].reshape((6, kperp))
    tau = out[0:nv]
    qdd = out[nv:2 * nv]
    ydd = out[2 * nv:2 * nv + 6]
    dy = out[2 * nv + 6:2 * nv + 12]

    # dy of (1): [p - p*; angle-axis(R R*^T)]
    w_, x_, y_, z_ = pose_des[3], pose_des[4], pose_des[5], pose_des[6]
    nrm = np.sqrt(w_ * w_ + x_ * x_ + y_ * y_ + z_ * z_)
    w_, x_, y_, z_ = w_ / nrm, x_ / nrm, y_ / nrm, z_ / nrm
    R_des = np.empty((3, 3))
    R_des[0, 0] = 1 - 2 * (y_ * y_ + z_ * z_)
    R_des[0, 1] = 2 * (x_ * y_ - w_ * z_)
    R_des[0, 2] = 2 * (x_ * z_ + w_ * y_)
    R_des[1, 0] = 2 * (x_ * y_ + w_ * z_)
    R_des[1, 1] = 1 - 2 * (x_ * x_ + z_ * z_)
    R_des[1, 2] = 2 * (y_ * z_ - w_ * x_)
    R_des[2, 0] = 2 * (x_ * z_ - w_ * y_)
    R_des[2, 1] = 2 * (y_ * z_ + w_ * x_)
    R_des[2, 2] = 1 - 2 * (x_ * x_ + y_ * y_)
    for i in range(3):
        dy[i] = p_NO[i] - pose_des[i]
    rv = np.empty(3)
    RRt = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            RRt[i, j] = R_NO[i, 0] * R_des[j, 0] + R_NO[i, 1] * R_des[j, 1] + \
                R_NO[i, 2] * R_des[j, 2]
    if not _rotation_vector(RRt, rv):
        return NEEDS_REFERENCE
    dy[3:6] = rv
    e6 = F - F_star - _mv(B_o, ydot) - _mv(K_o, dy)
    ydd[:] = _mv(M_o_inv, e6)                                                # (22a)
    h = _velocity_product(ydot[3:6], r, v_rel, a_rel, alpha_rel, hand, m)
    Jh, rhs0, GSh, status = closed_chain_kernel(mode, J, Jdv, G, SpS, h, r, S_perp)
    if status != OK:
        return status
    rhs = _mv(GSh, ydd) + rhs0                   # G^ ydd + h^ - (E Jdot) qdot
    tau_f = -_mtv(J, f)
    L, ok = _cholesky(M)
    if not ok:
        return NEEDS_REFERENCE
    x = tau_f - _mv(B_j, v) - _mv(K_j, q - q_des)
    qdd_ns = _mv(M_j_inv, x) if has_Mj else _chol_solve(L, x)               # (22b)
    p = Jh.shape[0]
    W_JT = _chol_solve_rows(L, Jh) if weighted else Jh.T.copy()
    A = _mm(Jh, W_JT)
    LA, ok = _cholesky(A)
    if not ok:
        return NEEDS_REFERENCE  # singular J^: the SVD branch of the reference
    A_inv = _chol_inverse(LA)
    cond = _norm1(A) * _norm1(A_inv)
    if not cond < 1e6:
        return NEEDS_REFERENCE  # near-singular J^: the SVD branch of the reference
    if lambda2 == 0.0:
        primary = _mv(W_JT, _mv(A_inv, rhs))
    else:
        Ad = A.copy()
        for i in range(p):
            Ad[i, i] += lambda2
        Ld, ok = _cholesky(Ad)
        if not ok:
            return NEEDS_REFERENCE
        primary = _mv(W_JT, _chol_solve(Ld, rhs))
    qdd[:] = primary + qdd_ns - _mv(W_JT, _mv(A_inv, _mv(Jh, qdd_ns)))      # (21)
    tau[:] = _mv(M, qdd) + c - tau_f                                         # (20)
    sat = 0.0
    if has_limit:
        for i in range(nv):
            if tau[i] > limit[i]:
                tau[i] = limit[i]
                sat = 1.0
            elif tau[i] < -limit[i]:
                tau[i] = -limit[i]
                sat = 1.0
    out[2 * nv + 12] = sat
    for i in range(nv):
        if not np.isfinite(tau[i]):
            return NEEDS_REFERENCE
    return OK


# Header of tick_kernel's integer parameters: (start, stop) pairs into P_i or P_f.
(_TI_MI, _TI_EST, _TI_PI, _TI_CTRL, _TF_MF, _TF_POC, _TF_ROC, _TF_W, _TF_PI, _TF_CTRL,
 _TO_KIN, _TO_EST, _TO_F, _TO_PI, _TO_CTRL) = range(15)
_HEADER = 2 * 15


@numba.njit(cache=True)
def tick_kernel(x, f, pose_des, q_des, z, P_i, P_f, out):
    """One whole controller tick in one compiled call (ControlStack's fast path): the tree
    kinematics, estimate_kernel, wrench_kernel, interaction_kernel and control_kernel in
    sequence, with their parameters packed in P_i / P_f and their outputs in `out` (layout
    in P_i's header; see pack_tick). Returns OK, or the first kernel's refusal (the caller
    then runs the components one by one, reference paths included)."""
    def part_i(k):
        return P_i[P_i[2 * k]:P_i[2 * k + 1]]

    def part_f(k):
        return P_f[P_i[2 * k]:P_i[2 * k + 1]]

    def part_o(k):
        return out[P_i[2 * k]:P_i[2 * k + 1]]

    kin = part_o(_TO_KIN)
    est = part_o(_TO_EST)
    tree_kinematics_packed(x, part_i(_TI_MI), part_f(_TF_MF), kin)
    est_dims = part_i(_TI_EST)
    n = est_dims[0]
    p_OC = part_f(_TF_POC).reshape((n, 3))
    R_OC = part_f(_TF_ROC).reshape((n, 3, 3))
    status = estimate_kernel(kin, est, est_dims, q_des.shape[0], p_OC, R_OC)
    if status != OK:
        return status
    F = part_o(_TO_F)
    wrench_kernel(f, est, part_f(_TF_W), F)
    pi_out = part_o(_TO_PI)
    status = interaction_kernel(f, est, part_i(_TI_PI), part_f(_TF_PI), z, pi_out)
    if status != OK:
        return status
    m = est_dims[1]
    npairs = n * (n - 1) // 2
    inputs = np.empty(6 + m + 6 * n + 7 + q_des.shape[0])
    inputs[0:6] = F
    inputs[6:6 + m] = f
    inputs[6 + m:6 + m + 6 * n] = pi_out[npairs:npairs + 6 * n]  # a_rel, then alpha_rel
    inputs[6 + m + 6 * n:13 + m + 6 * n] = pose_des
    inputs[13 + m + 6 * n:] = q_des
    return control_kernel(kin, est, inputs, part_f(_TF_CTRL), part_i(_TI_CTRL),
                          part_o(_TO_CTRL))


def pack_tick(mi, mf, est_dims, p_OC, R_OC, w_params, pi_dims, pi_params, ctrl_dims,
              ctrl_params, kin_size_, est_size_, n_pairs, n, nq):
    """(P_i, P_f, out_size, out slices) for tick_kernel."""
    ints = [np.asarray(a, np.int64) for a in (mi, est_dims, pi_dims, ctrl_dims)]
    floats = [np.asarray(a, float).ravel() for a in (mf, p_OC, R_OC, w_params, pi_params,
                                                      ctrl_params)]
    header, data, k = [], [], _HEADER
    for a in ints:
        header += [k, k + a.size]
        data.append(a)
        k += a.size
    j = 0
    for a in floats:
        header += [j, j + a.size]
        j += a.size
    sizes = [kin_size_, est_size_, 6, n_pairs + 6 * n, 2 * nq + 13]
    o, slices = 0, []
    for size in sizes:
        header += [o, o + size]
        slices.append((o, o + size))
        o += size
    P_i = np.concatenate([np.array(header, np.int64)] + data)
    return P_i, np.concatenate(floats), o, slices


@numba.njit(cache=True)
def sensed_tick_kernel(x_plant, x_arm, pose_des, q_des, z, P_i, P_f, S_i, S_f, out, f, kin_s):
    """tick_kernel preceded by the compiled bushing model (the noiseless, unfiltered hand
    wrench sensor): f is measured from the plant state x_plant into `f`, then the tick runs
    on it. S_i = [obj_q, obj_v, n, n_robot_state, n_mi, n_mf, robot_idx, mi, hand];
    S_f = [mf, p_OC, R_OC, constants] (see pack_sensor)."""
    obj_q, obj_v, n, nr, n_mi, n_mf = S_i[0], S_i[1], S_i[2], S_i[3], S_i[4], S_i[5]
    robot_idx = S_i[6:6 + nr]
    mi = S_i[6 + nr:6 + nr + n_mi]
    hand = S_i[6 + nr + n_mi:6 + nr + n_mi + n]
    mf = S_f[0:n_mf]
    p_OC = S_f[n_mf:n_mf + 3 * n].reshape((n, 3))
    R_OC = S_f[n_mf + 3 * n:n_mf + 12 * n].reshape((n, 3, 3))
    constants = S_f[n_mf + 12 * n:n_mf + 24 * n].reshape((n, 12))
    if not bushing_wrenches_kernel(x_plant, robot_idx, mi, mf, obj_q, obj_v, p_OC, R_OC,
                                   constants, hand, kin_s, f):
        return NEEDS_REFERENCE
    for i in range(f.shape[0]):
        if not np.isfinite(f[i]):
            return NEEDS_REFERENCE
    return tick_kernel(x_arm, f, pose_des, q_des, z, P_i, P_f, out)


def pack_sensor(model):
    """(S_i, S_f) for sensed_tick_kernel from a BushingWrenchModel."""
    robot_idx, mi, mf, obj_q, obj_v, p_OC, R_OC, constants, hand = model.args
    n = len(hand)
    S_i = np.concatenate([[obj_q, obj_v, n, len(robot_idx), len(mi), len(mf)], robot_idx, mi,
                          np.asarray(hand, np.int64)]).astype(np.int64)
    S_f = np.concatenate([np.asarray(mf, float), np.ravel(p_OC), np.ravel(R_OC),
                          np.ravel(constants)])
    return S_i, S_f
