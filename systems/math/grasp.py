"""The grasp map of eqs. (3)-(4) and the rigid-body fit of eq. (19).

Conventions (the paper's): object twist ydot = [v; w] of the reference point O in the
ground frame N; r_i from O to contact i in N; constraint rows contact by contact, [v_i; w_i]
for a hand (6 rows), v_i for a finger (3 rows); `hand` is a boolean array, one per contact.
"""

import numba
import numpy as np

from systems.math.small_linalg import cholesky, chol_solve, mtv, mm, mv


@numba.njit(cache=True)
def contact_rows(hand):
    """The first constraint row of each contact, and m."""
    start = np.empty(hand.shape[0], dtype=np.int64)
    row = 0
    for i in range(hand.shape[0]):
        start[i] = row
        row += 6 if hand[i] else 3
    return start, row


@numba.njit(cache=True)
def grasp_matrix_into(r, hand, G):
    """G of eq. (4), xdot = G ydot: a linear block [I3, -r_i^x] (v_i = v + w x r_i), an
    angular block [0, I3]."""
    G[:, :] = 0.0
    row = 0
    for i in range(r.shape[0]):
        x, y, z = r[i, 0], r[i, 1], r[i, 2]
        for k in range(3):
            G[row + k, k] = 1.0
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
def grasp_matrix(r, hand):
    """G of eq. (4) for contact vectors r (n, 3)."""
    _, m = contact_rows(hand)
    G = np.empty((m, 6))
    grasp_matrix_into(r, hand, G)
    return G


@numba.njit(cache=True)
def velocity_product(w, r, v_rel, a_rel, alpha_rel, hand):
    """h of eq. (4), the terms of (3) that do not multiply ydd: linear rows
    w x (w x r_i) + 2 w x v_rel_i + a_rel_i, angular rows alpha_rel_i (all (n, 3))."""
    n = r.shape[0]
    ww = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    lin = np.empty((n, 3))
    for i in range(n):
        wr = w[0] * r[i, 0] + w[1] * r[i, 1] + w[2] * r[i, 2]
        vr = v_rel[i]
        wv0 = w[1] * vr[2] - w[2] * vr[1]
        wv1 = w[2] * vr[0] - w[0] * vr[2]
        wv2 = w[0] * vr[1] - w[1] * vr[0]
        lin[i, 0] = wr * w[0] - ww * r[i, 0] + 2.0 * wv0 + a_rel[i, 0]
        lin[i, 1] = wr * w[1] - ww * r[i, 1] + 2.0 * wv1 + a_rel[i, 1]
        lin[i, 2] = wr * w[2] - ww * r[i, 2] + 2.0 * wv2 + a_rel[i, 2]
    return stack_contacts(lin, alpha_rel, hand)


@numba.njit(cache=True)
def rigid_body_fit(G, xdot):
    """Eq. (19): the least-squares object twist ydot = G^+ xdot, and the residual
    xdot - G ydot (the contacts' velocities relative to a rigid object). A G without full
    column rank (e.g. two point contacts) takes the minimum-norm solution."""
    L, ok = cholesky(mm(G.T, G))
    if ok:
        ydot = chol_solve(L, mtv(G, xdot))
    else:  # minimum-norm least squares from the SVD (rank-revealing, as pinv)
        U, sv, Vt = np.linalg.svd(np.ascontiguousarray(G), full_matrices=False)
        Utx = mtv(U, xdot)
        ydot = np.zeros(G.shape[1])
        for i in range(sv.shape[0]):
            if sv[i] > 1e-15 * max(G.shape[0], G.shape[1]) * sv[0]:
                ydot += (Utx[i] / sv[i]) * Vt[i]
    return ydot, xdot - mv(G, ydot)


@numba.njit(cache=True)
def split_contacts_into(x, hand, lin, ang):
    """The per-contact linear parts (n, 3) and angular parts (n, 3; zero for a finger) of a
    stacked constraint-space vector x."""
    row = 0
    for i in range(hand.shape[0]):
        for k in range(3):
            lin[i, k] = x[row + k]
        if hand[i]:
            for k in range(3):
                ang[i, k] = x[row + 3 + k]
            row += 6
        else:
            for k in range(3):
                ang[i, k] = 0.0
            row += 3


@numba.njit(cache=True)
def stack_contacts(lin, ang, hand):
    """The inverse of split_contacts_into: [lin_1; ang_1; lin_2; ...] (ang for hands only)."""
    _, m = contact_rows(hand)
    x = np.empty(m)
    row = 0
    for i in range(hand.shape[0]):
        for k in range(3):
            x[row + k] = lin[i, k]
        if hand[i]:
            for k in range(3):
                x[row + 3 + k] = ang[i, k]
            row += 6
        else:
            row += 3
    return x
