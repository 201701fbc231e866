"""The squeeze servo of eq. (15) and, beyond the paper, the PI on the rest of the internal
wrench (the derivation is in systems/interaction_force_pi.py).

    f_ij = (f_i - f_j) . u_ij                                               (15)
    a_rel_i += (k_P (f_ij* - f_ij) + k_I z_ij) u_ij,  a_rel_j -= the same

u_ij the unit vector from contact i to contact j. The internal wrenches are null(G^T)
(Section V); the squeeze directions s_ij = [u_ij at i; -u_ij at j] / sqrt(2) lie in it, and
O (m x k) is an orthonormal basis of the rest, c = O^T f its coordinates.
"""

import numba
import numpy as np

from systems.math.grasp import contact_rows, split_contacts_into
from systems.math.layout import EST_G, EST_P, EST_r, SQ_A, SQ_ALPHA, SQ_C, SQ_F, field
from systems.math.small_linalg import chol_solve_rows, cholesky, dot, mm, mmt, mtv, mv
from systems.math.status import COINCIDENT_CONTACTS, OK, SINGULAR_GRASP


@numba.njit(cache=True)
def pair_count(n):
    """The number of contact pairs i < j of n contacts."""
    return n * (n - 1) // 2


@numba.njit(cache=True)
def interaction_forces(f, p, hand):
    """Eq. (15) for every pair i < j (in order (0, 1), (0, 2), ..., (1, 2), ...): (f_ij,
    u_ij (pairs, 3), status). p (n, 3) the contact points, f the stacked measured contact
    wrenches ON the object, so f_ij > 0 is squeeze. COINCIDENT_CONTACTS if two coincide."""
    n = p.shape[0]
    start, _ = contact_rows(hand)
    npairs = pair_count(n)
    f_ij = np.zeros(npairs)
    u = np.zeros((npairs, 3))
    k = 0
    for i in range(n):
        for j in range(i + 1, n):
            d = p[j] - p[i]
            norm = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            if norm <= 1e-9:
                return f_ij, u, COINCIDENT_CONTACTS
            u[k] = d / norm
            a, b = start[i], start[j]
            f_ij[k] = (f[a] - f[b]) * u[k, 0] + (f[a + 1] - f[b + 1]) * u[k, 1] + \
                (f[a + 2] - f[b + 2]) * u[k, 2]
            k += 1
    return f_ij, u, OK


@numba.njit(cache=True)
def squeeze_accelerations(u, gain, n):
    """a_rel (n, 3) of (15): each pair's gain pushes i along u_ij and j against it."""
    a = np.zeros((n, 3))
    k = 0
    for i in range(n):
        for j in range(i + 1, n):
            a[i] += gain[k] * u[k]
            a[j] -= gain[k] * u[k]
            k += 1
    return a


@numba.njit(cache=True)
def squeeze_directions(u, hand):
    """The unit squeeze directions s_ij (pairs, m) in constraint (wrench) space:
    f_ij = sqrt(2) s_ij . f."""
    n = hand.shape[0]
    start, m = contact_rows(hand)
    s = np.zeros((u.shape[0], m))
    k = 0
    for i in range(n):
        for j in range(i + 1, n):
            for c in range(3):
                s[k, start[i] + c] = u[k, c] / np.sqrt(2.0)
                s[k, start[j] + c] = -u[k, c] / np.sqrt(2.0)
            k += 1
    return s


@numba.njit(cache=True)
def internal_projector(G):
    """I - G (G^T G)^-1 G^T: the orthogonal projector onto null(G^T), the internal
    wrenches (Section V). NaN where G^T G is singular (a grasp that does not fix the
    object: callers report SINGULAR_GRASP)."""
    L, ok = cholesky(mm(G.T, G))
    if not ok:
        return np.full((G.shape[0], G.shape[0]), np.nan)
    P = -mm(G, chol_solve_rows(L, G))  # G (G^T G)^-1 G^T
    for i in range(G.shape[0]):
        P[i, i] += 1.0
    return P


@numba.njit(cache=True)
def span_basis(vectors, tol=1e-9):
    """An orthonormal basis (columns) of the span of the rows of `vectors`, rank-revealing
    (SVD): dependent or nearly dependent rows do not inflate it."""
    if vectors.shape[0] == 0:
        return np.zeros((vectors.shape[1], 0))
    U, sv, _ = np.linalg.svd(np.ascontiguousarray(vectors.T), full_matrices=False)
    keep = 0
    for s in sv:
        if s > tol * max(sv[0], 1.0):
            keep += 1
    return U[:, :keep].copy()


@numba.njit(cache=True)
def internal_other_projector(G, squeeze):
    """O O^T = (I - G (G^T G)^-1 G^T) - Q Q^T, Q an orthonormal basis of the squeeze
    directions re-projected onto null(G^T) (for nearly dependent directions the basis
    carries rounding of order eps / (smallest kept singular value) outside it). It does
    not depend on how O is chosen."""
    P = internal_projector(G)
    PQ = mm(P, span_basis(squeeze))
    return P - mmt(PQ, PQ)


@numba.njit(cache=True)
def internal_other_basis(G, squeeze):
    """O (m x k): Gram-Schmidt over the constraint-space unit vectors in order (contact 1's
    force x, y, z, its torque x, y, z, contact 2's, ...), each first projected onto
    null(G^T) minus span(squeeze), k = the projector's trace. Deterministic: for two hands
    near the paper's pose, the shear forces along y and z, then twist and bending."""
    m = G.shape[0]
    P = internal_other_projector(G, squeeze)
    k = int(np.round(np.trace(P)))
    O = np.zeros((m, k))
    found = 0
    for e in range(m):
        if found == k:
            break
        v = P[:, e].copy()
        for b in range(found):
            v -= dot(O[:, b], v) * O[:, b]
        norm = np.sqrt(dot(v, v))
        if norm > 1e-6:
            O[:, found] = v / norm
            found += 1
    return O[:, :found].copy()


@numba.njit(cache=True)
def internal_other_coordinates(G, u, hand, f):
    """c = O^T f, O = internal_other_basis of the squeeze directions of u."""
    return mtv(internal_other_basis(G, squeeze_directions(u, hand)), f)


@numba.njit(cache=True)
def internal_other_command(G, u, hand, f, row_P, row_I, target, z_other, projector_only):
    """x_rel = D_P O (c* - c) + D_I O integral(c* - c), the relative acceleration (m) of the
    internal-wrench PI, and c = O^T f. With zero targets and no integral it is
    -D_P (O O^T) f, computed from the projector (no basis needed; c is then empty)."""
    s = squeeze_directions(u, hand)
    if projector_only:
        return -row_P * mv(internal_other_projector(G, s), f), np.zeros(0)
    O = internal_other_basis(G, s)
    c = mtv(O, f)
    return row_P * mv(O, target - c) + row_I * mv(O, z_other), c


@numba.njit(cache=True)
def integral_next(z, f_ij, c, target, other_target, projector_only, period, limit, out):
    """The PI integral (15) after one period, into out: forward Euler of the errors, the
    squeeze pairs' (target - f_ij) first, then the other internal components'
    (other_target - c; none on the projector-only path, whose c is empty), clipped to
    +-limit. One implementation for both stacks (InteractionForcePI's update, the fused
    tick)."""
    n = target.shape[0]
    for i in range(z.shape[0]):
        if i < n:
            e = target[i] - f_ij[i]
        elif projector_only:
            e = 0.0
        else:
            e = other_target[i - n] - c[i - n]
        out[i] = min(max(z[i] + period * e, -limit), limit)


@numba.njit(cache=True)
def _contact_points(est, est_offsets, n):
    p_NO = field(est, est_offsets, EST_P)
    r = field(est, est_offsets, EST_r).reshape((n, 3))
    p = np.empty((n, 3))
    for i in range(n):
        p[i] = p_NO + r[i]
    return p


@numba.njit(cache=True)
def squeeze_command(f, est, est_offsets, hand, k_P, k_I, target, z, out, out_offsets):
    """Eq. (15) for one sample from the grasp estimate buffer, into `out`
    (layout.SQUEEZE_COMMAND: f_ij, a_rel; alpha_rel zero, c untouched); returns a status.
    z[:pairs] are the squeeze integrals."""
    n = hand.shape[0]
    f_ij, u, status = interaction_forces(f, _contact_points(est, est_offsets, n), hand)
    if status != OK:
        return status
    gain = k_P * (target - f_ij) + k_I * z[:f_ij.shape[0]]
    field(out, out_offsets, SQ_F)[:] = f_ij
    field(out, out_offsets, SQ_A)[:] = squeeze_accelerations(u, gain, n).ravel()
    field(out, out_offsets, SQ_ALPHA)[:] = 0.0
    return OK


@numba.njit(cache=True)
def internal_wrench_command(f, est, est_offsets, hand, row_P, row_I, other_target, z,
                            projector_only, out, out_offsets):
    """The internal-wrench PI on top of squeeze_command's output: adds x_rel's linear rows
    to a_rel and its angular rows to alpha_rel, and writes c (basis path). z[pairs:] are
    the other components' integrals. A separate function so that the paper's law alone
    does not compile the projector's linear algebra."""
    n = hand.shape[0]
    _, u, status = interaction_forces(f, _contact_points(est, est_offsets, n), hand)
    if status != OK:
        return status
    _, m = contact_rows(hand)
    G = field(est, est_offsets, EST_G).reshape((m, 6))
    if not cholesky(mm(G.T, G))[1]:
        return SINGULAR_GRASP
    x, c = internal_other_command(G, u, hand, f, row_P, row_I, other_target,
                                  z[u.shape[0]:], projector_only)
    lin, ang = np.empty((n, 3)), np.empty((n, 3))
    split_contacts_into(x, hand, lin, ang)
    field(out, out_offsets, SQ_A)[:] += lin.ravel()
    field(out, out_offsets, SQ_ALPHA)[:] += ang.ravel()
    field(out, out_offsets, SQ_C)[:] = c
    return OK


def squeeze_matrix(p) -> np.ndarray:
    """U (3n, pairs), plain numpy (build time): column ij is +u_ij at contact i and -u_ij
    at contact j (pairs i < j in interaction_forces' order), u_ij the unit vector from p_i
    to p_j. Eq. (15) is f_ij = (U^T f)_ij for the stacked contact forces f (on the object),
    and squeeze_accelerations(u, g, n) stacks to U g."""
    p = np.asarray(p, float)
    n = len(p)
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    U = np.zeros((3 * n, len(pairs)))
    for k, (i, j) in enumerate(pairs):
        u = (p[j] - p[i]) / np.linalg.norm(p[j] - p[i])
        U[3 * i:3 * i + 3, k], U[3 * j:3 * j + 3, k] = u, -u
    return U
