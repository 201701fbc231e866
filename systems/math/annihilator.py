"""The annihilator E of G S_perp (eq. 8) and the closed-chain quantities of eq. (10).

E has full row rank and E G S_perp = 0. Section IV gives it in closed form for the named
grasps and tasks: each row block is an identity, a difference of identities or an r_i^x, so
E A is a few row operations on A and E itself is never formed ("essentially no extra
computation"); `apply_annihilator(mode, r, A)` is that product, and E = apply(I). Elsewhere
the rows of E are an orthonormal basis of the left null space of G S_perp (SVD).

    J^ = E J,   (E Jdot) qdot,   G^ = E G S^+ S,   h^ = E h                     (10)

so that (11) reads J^ qdd + (E Jdot) qdot = G^ ydd + h^.
"""

import numba
import numpy as np

from systems.math.grasp import grasp_matrix, velocity_product
from systems.math.small_linalg import cross3, mm, mv, skew_into
from systems.math.status import COLLINEAR_CONTACTS, OK, PARALLEL_CONTACT_VECTORS

# Which form of E (annihilator_mode picks one from the grasp, the task and the method).
IDENTITY, TWO_HANDS_POSITION, TWO_HANDS_ORIENTATION = 0, 1, 2
FINGERS_ORIENTATION, FINGERS_POSITION, NUMERICAL = 3, 4, 5

EXPLICIT_FORMS = {
    (("hand", "hand"), "position_only"): TWO_HANDS_POSITION,       # IV B
    (("hand", "hand"), "orientation_only"): TWO_HANDS_ORIENTATION,  # IV A
    (("finger",) * 3, "orientation_only"): FINGERS_ORIENTATION,      # IV C
    (("finger",) * 3, "position_only"): FINGERS_POSITION,           # IV D, eqs. (12)-(13)
}
METHODS = ("explicit", "numerical")


def annihilator_mode(contact_types, task_name: str, num_free: int, method: str) -> int:
    """The form of E: IDENTITY when the task selects every DOF (num_free = 0 columns of
    S_perp), Section IV's explicit form for a named grasp and task when method is
    'explicit', NUMERICAL otherwise. The one place this choice is made."""
    if method not in METHODS:
        raise ValueError(f"unknown annihilator method {method!r}; expected one of {METHODS}")
    if num_free == 0:
        return IDENTITY
    if method == "explicit":
        return EXPLICIT_FORMS.get((tuple(contact_types), task_name), NUMERICAL)
    return NUMERICAL


@numba.njit(cache=True)
def _two_hands_position(r, A):
    """[I r1^x 0 0; 0 0 I r2^x; 0 I 0 -I] A: rows v1 + r1 x w1, v2 + r2 x w2, w1 - w2."""
    k = A.shape[1]
    out = np.empty((9, k))
    for blk in range(2):
        lin, ang = 6 * blk, 6 * blk + 3
        x, y, z = r[blk, 0], r[blk, 1], r[blk, 2]
        for j in range(k):
            a0, a1, a2 = A[ang, j], A[ang + 1, j], A[ang + 2, j]
            out[3 * blk, j] = A[lin, j] + y * a2 - z * a1
            out[3 * blk + 1, j] = A[lin + 1, j] + z * a0 - x * a2
            out[3 * blk + 2, j] = A[lin + 2, j] + x * a1 - y * a0
    for i in range(3):
        for j in range(k):
            out[6 + i, j] = A[3 + i, j] - A[9 + i, j]
    return out


@numba.njit(cache=True)
def _two_hands_orientation(A):
    """[I 0 -I 0; 0 I 0 0; 0 0 0 I] A: rows v1 - v2, w1, w2."""
    k = A.shape[1]
    out = np.empty((9, k))
    for i in range(3):
        for j in range(k):
            out[i, j] = A[i, j] - A[6 + i, j]
            out[3 + i, j] = A[3 + i, j]
            out[6 + i, j] = A[9 + i, j]
    return out


@numba.njit(cache=True)
def _fingers_orientation(A):
    """[I -I 0; I 0 -I] A: rows v1 - v2, v1 - v3."""
    k = A.shape[1]
    out = np.empty((6, k))
    for i in range(3):
        for j in range(k):
            out[i, j] = A[i, j] - A[3 + i, j]
            out[3 + i, j] = A[i, j] - A[6 + i, j]
    return out


@numba.njit(cache=True)
def _norm3(a):
    return np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@numba.njit(cache=True)
def fingers_position_params(r):
    """Eqs. (12)-(13): the renumbering `order` (r1 x r2 != 0 needs a non-parallel first
    pair) and alpha, beta, gamma with r3 = alpha r1 + beta r2 + gamma r1 x r2 (Cramer's
    rule: c = r1 x r2 is orthogonal to r1 and r2). Returns (order, alpha, beta, gamma,
    status): COLLINEAR_CONTACTS or PARALLEL_CONTACT_VECTORS for the degenerate geometries."""
    order = np.zeros(3, dtype=np.int64)
    d1 = (r[1, 0] - r[0, 0], r[1, 1] - r[0, 1], r[1, 2] - r[0, 2])
    d2 = (r[2, 0] - r[0, 0], r[2, 1] - r[0, 1], r[2, 2] - r[0, 2])
    if _norm3(cross3(d1, d2)) / max(_norm3(d1) * _norm3(d2), 1e-300) <= 1e-9:
        return order, 0.0, 0.0, 0.0, COLLINEAR_CONTACTS
    found = False
    for cand in ((0, 1, 2), (0, 2, 1), (1, 2, 0)):
        a = (r[cand[0], 0], r[cand[0], 1], r[cand[0], 2])
        b = (r[cand[1], 0], r[cand[1], 1], r[cand[1], 2])
        if _norm3(cross3(a, b)) > 1e-9 * max(_norm3(a) * _norm3(b), 1e-300):
            order[0], order[1], order[2] = cand[0], cand[1], cand[2]
            found = True
            break
    if not found:
        return order, 0.0, 0.0, 0.0, PARALLEL_CONTACT_VECTORS
    r1 = (r[order[0], 0], r[order[0], 1], r[order[0], 2])
    r2 = (r[order[1], 0], r[order[1], 1], r[order[1], 2])
    r3 = (r[order[2], 0], r[order[2], 1], r[order[2], 2])
    c = cross3(r1, r2)
    cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
    x32, x13 = cross3(r3, r2), cross3(r1, r3)
    alpha = (x32[0] * c[0] + x32[1] * c[1] + x32[2] * c[2]) / cc
    beta = (x13[0] * c[0] + x13[1] * c[1] + x13[2] * c[2]) / cc
    gamma = (r3[0] * c[0] + r3[1] * c[1] + r3[2] * c[2]) / cc
    return order, alpha, beta, gamma, OK


@numba.njit(cache=True)
def _fingers_position(r, order, al, be, ga, A):
    """E A for eq. (13): rows r1.A1, r2.A2, r2.A1 + r1.A2 and
    (alpha I - gamma r2^x) A1 + (beta I + gamma r1^x) A2 - A3, with Ak the rows of contact
    order[k]."""
    k = A.shape[1]
    out = np.empty((6, k))
    r1, r2 = r[order[0]], r[order[1]]
    o1, o2, o3 = 3 * order[0], 3 * order[1], 3 * order[2]
    for j in range(k):
        a0, a1, a2 = A[o1, j], A[o1 + 1, j], A[o1 + 2, j]
        b0, b1, b2 = A[o2, j], A[o2 + 1, j], A[o2 + 2, j]
        out[0, j] = r1[0] * a0 + r1[1] * a1 + r1[2] * a2
        out[1, j] = r2[0] * b0 + r2[1] * b1 + r2[2] * b2
        out[2, j] = r2[0] * a0 + r2[1] * a1 + r2[2] * a2 + r1[0] * b0 + r1[1] * b1 + \
            r1[2] * b2
        xa0, xa1, xa2 = r2[1] * a2 - r2[2] * a1, r2[2] * a0 - r2[0] * a2, r2[0] * a1 - r2[1] * a0
        xb0, xb1, xb2 = r1[1] * b2 - r1[2] * b1, r1[2] * b0 - r1[0] * b2, r1[0] * b1 - r1[1] * b0
        out[3, j] = al * a0 - ga * xa0 + be * b0 + ga * xb0 - A[o3, j]
        out[4, j] = al * a1 - ga * xa1 + be * b1 + ga * xb1 - A[o3 + 1, j]
        out[5, j] = al * a2 - ga * xa2 + be * b2 + ga * xb2 - A[o3 + 2, j]
    return out


@numba.njit(cache=True)
def numerical_annihilator(G, S_perp):
    """The rows of E: an orthonormal basis of the left null space of G S_perp (SVD)."""
    U, sv, _ = np.linalg.svd(mm(G, S_perp))
    rank = 0
    for s in sv:
        if s > 1e-10 * max(sv[0], 1.0):
            rank += 1
    return U[:, rank:].T.copy()


@numba.njit(cache=True)
def apply_annihilator(mode, r, G, S_perp, A):
    """(E A, status) for the form `mode` of E; r (n, 3) the contact vectors, G and S_perp
    (for NUMERICAL only). E = apply_annihilator(mode, r, G, S_perp, I)."""
    if mode == IDENTITY:
        return A.copy(), OK
    if mode == TWO_HANDS_POSITION:
        return _two_hands_position(r, A), OK
    if mode == TWO_HANDS_ORIENTATION:
        return _two_hands_orientation(A), OK
    if mode == FINGERS_ORIENTATION:
        return _fingers_orientation(A), OK
    if mode == FINGERS_POSITION:
        order, al, be, ga, status = fingers_position_params(r)
        if status != OK:
            return A[:6].copy(), status
        return _fingers_position(r, order, al, be, ga, A), OK
    return mm(numerical_annihilator(G, S_perp), A), OK


@numba.njit(cache=True)
def explicit_G_hat(mode, r):
    """G^ = E G S^+ S in closed form for IV A-C (E G's rows are differences of G's rows,
    whose identity blocks cancel): two hands, position only [I 0; I 0; 0 0]; two hands,
    orientation only [0 (r2 - r1)^x; 0 I; 0 I]; three fingers, orientation only
    [0 (r2 - r1)^x; 0 (r3 - r1)^x]."""
    if mode == TWO_HANDS_POSITION:
        out = np.zeros((9, 6))
        for i in range(3):
            out[i, i] = 1.0
            out[3 + i, i] = 1.0
        return out
    if mode == TWO_HANDS_ORIENTATION:
        out = np.zeros((9, 6))
        skew_into(out, 0, 3, r[1] - r[0])
        for i in range(3):
            out[3 + i, 3 + i] = 1.0
            out[6 + i, 3 + i] = 1.0
        return out
    out = np.zeros((6, 6))
    skew_into(out, 0, 3, r[1] - r[0])
    skew_into(out, 3, 3, r[2] - r[0])
    return out


@numba.njit(cache=True)
def closed_chain_terms(mode, J, Jdot_v, G, SpS, h, r, S_perp):
    """Eq. (10) as the control law uses it: (J^ = E J, E (h - Jdot qdot), G^ = E G S^+ S,
    status). The open chain (IDENTITY) without any product with E, IV A-C with G^ in closed
    form, eq. (13) and the numerical E as products."""
    b = (h - Jdot_v).reshape((-1, 1))
    if mode == IDENTITY:
        return J, b[:, 0], mm(G, SpS), OK
    if mode == TWO_HANDS_POSITION or mode == TWO_HANDS_ORIENTATION or \
            mode == FINGERS_ORIENTATION:
        Jh, _ = apply_annihilator(mode, r, G, S_perp, J)
        Eb, _ = apply_annihilator(mode, r, G, S_perp, b)
        return Jh, Eb[:, 0], explicit_G_hat(mode, r), OK
    GS = mm(G, SpS)
    if mode == FINGERS_POSITION:
        order, al, be, ga, status = fingers_position_params(r)
        if status != OK:
            return J[:6], b[:6, 0], GS[:6], status
        return (_fingers_position(r, order, al, be, ga, J),
                _fingers_position(r, order, al, be, ga, b)[:, 0],
                _fingers_position(r, order, al, be, ga, GS), OK)
    E = numerical_annihilator(G, S_perp)
    return mm(E, J), mv(E, b[:, 0]), mm(E, GS), OK


@numba.njit(cache=True)
def closed_chain_transform(mode, r, hand, J, Jdot_v, w, SpS, S_perp):
    """G (4), h (4) with v_rel = a_rel = alpha_rel = 0, then closed_chain_terms (10), for
    one sample: what scripts/benchmark.py times (the controller gets G from
    estimate_grasp and calls closed_chain_terms inside impedance_control)."""
    G = grasp_matrix(r, hand)
    zeros = np.zeros((r.shape[0], 3))
    h = velocity_product(w, r, zeros, zeros, zeros, hand)
    return closed_chain_terms(mode, J, Jdot_v, G, SpS, h, r, S_perp)
