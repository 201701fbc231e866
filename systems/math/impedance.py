"""The multi-priority object impedance law, eqs. (20)-(22).

    ydd* = M_o^-1 (F - F* - B_o ydot - K_o dy)                              (22a)
    qdd* = J^# (G^ ydd* + h^ - (E Jdot) qdot) + N_j qdd_ns*                 (21)
    qdd_ns* = M_j^-1 (tau_f - B_j qdot - K_j (q - q*))                      (22b)
    tau = M qdd* + c - tau_f,   tau_f = -J^T f                              (20)

dy = [p - p*; angle-axis(R R*^T)]. J^# = W J^T (J W J^T)^-1 and N_j = I - J^# J with W = I
(the paper's plain projector) or W = M^-1 (inertia weighted, dynamically consistent).
"""

import numba
import numpy as np

from systems.math.annihilator import closed_chain_terms
from systems.math.grasp import contact_rows, velocity_product
from systems.math.layout import (
    EST_G, EST_P, EST_R, EST_VREL, EST_YDOT, EST_r, KIN_C, KIN_J, KIN_JDV, KIN_M, KIN_Q,
    KIN_V, field,
)
from systems.math.small_linalg import (
    back_substitution_transposed, chol_inverse, chol_solve, chol_solve_rows, cholesky, dot,
    forward_substitution, mm, mtv, mv, norm1,
)
from systems.math.so3 import quaternion_to_matrix, rotation_vector
from systems.math.status import INERTIA_NOT_SPD, OK

# Above this 1-norm condition number of J W J^T, (21) uses the SVD of J^.
CONDITION_LIMIT = 1e6


@numba.njit(cache=True)
def pose_error(p, R, pose_des):
    """dy of eq. (1): [p - p*; angle-axis of R R*^T (from desired to actual, frame N)];
    pose_des = [p*; quaternion wxyz]."""
    dy = np.empty(6)
    dy[0:3] = p - pose_des[0:3]
    dy[3:6] = rotation_vector(mm(R, quaternion_to_matrix(pose_des[3:7]).T))
    return dy


@numba.njit(cache=True)
def object_acceleration(M_o_inv, F, F_star, B_o, K_o, ydot, dy):
    """Eq. (22a): ydd* = M_o^-1 (F - F* - B_o ydot - K_o dy)."""
    return mv(M_o_inv, F - F_star - mv(B_o, ydot) - mv(K_o, dy))


@numba.njit(cache=True)
def null_space_acceleration(L_M, M_j_inv, has_M_j, tau_f, B_j, K_j, q, v, q_des):
    """Eq. (22b): qdd_ns* = M_j^-1 (tau_f - B_j qdot - K_j (q - q*)); M_j = M (Cholesky
    factor L_M) unless the gains give M_j."""
    x = tau_f - mv(B_j, v) - mv(K_j, q - q_des)
    return mv(M_j_inv, x) if has_M_j else chol_solve(L_M, x)


@numba.njit(cache=True)
def _priority_svd(Jh, L_M, weighted, rhs, qdd_ns, lambda2):
    """(21) near singular J^: the SVD of J^ (weighted: of J^ L^-T, M = L L^T); the primary
    term with the damped pseudo-inverse s / (s^2 + lambda^2), N from the orthonormal right
    singular vectors, so J^ N = 0 to rounding however ill-conditioned J^ is. Returns
    (the primary term alone, qdd*)."""
    if weighted:
        Jt = np.empty_like(Jh)  # J^ L^-T: row i solves L x = J^_i
        for i in range(Jh.shape[0]):
            Jt[i] = forward_substitution(L_M, Jh[i])
        y = mtv(L_M, qdd_ns)
    else:
        Jt = Jh.copy()
        y = qdd_ns.copy()
    U, sv, Vt = np.linalg.svd(Jt, full_matrices=False)
    Utr = mtv(U, rhs)
    primary = np.zeros(Jt.shape[1])
    null = y.copy()
    for i in range(sv.shape[0]):
        if sv[i] > 1e-10 * sv[0]:
            primary += (sv[i] / (sv[i] * sv[i] + lambda2) * Utr[i]) * Vt[i]
            null -= dot(Vt[i], y) * Vt[i]
    out = primary + null
    if weighted:
        return (back_substitution_transposed(L_M, primary),
                back_substitution_transposed(L_M, out))
    return primary, out


@numba.njit(cache=True)
def task_priority_accelerations(Jh, L_M, weighted, rhs, qdd_ns, lambda2):
    """Eq. (21) and its primary term from one factorisation: (J^# rhs, qdd*) with
    qdd* = J^# rhs + (I - J^# J^) qdd_ns, rhs = G^ ydd* + h^ - (E Jdot) qdot; with primary
    damping lambda the primary term uses (J W J^T + lambda^2 I)^-1 and N_j stays exact (the
    undamped J^#), so the secondary task never disturbs the primary. (The task-priority QP
    needs both: its first QP's unconstrained optimum is the primary term.)"""
    W_JT = chol_solve_rows(L_M, Jh) if weighted else Jh.T.copy()
    A = mm(Jh, W_JT)
    L_A, ok = cholesky(A)
    if not ok:
        return _priority_svd(Jh, L_M, weighted, rhs, qdd_ns, lambda2)
    A_inv = chol_inverse(L_A)
    if not norm1(A) * norm1(A_inv) < CONDITION_LIMIT:
        return _priority_svd(Jh, L_M, weighted, rhs, qdd_ns, lambda2)
    if lambda2 == 0.0:
        primary = mv(W_JT, mv(A_inv, rhs))
    else:
        Ad = A.copy()
        for i in range(A.shape[0]):
            Ad[i, i] += lambda2
        L_d, _ = cholesky(Ad)  # A + lambda^2 I is positive definite
        primary = mv(W_JT, chol_solve(L_d, rhs))
    return primary, primary + qdd_ns - mv(W_JT, mv(A_inv, mv(Jh, qdd_ns)))


@numba.njit(cache=True)
def task_priority_acceleration(Jh, L_M, weighted, rhs, qdd_ns, lambda2):
    """Eq. (21): qdd* = J^# rhs + (I - J^# J^) qdd_ns (task_priority_accelerations)."""
    return task_priority_accelerations(Jh, L_M, weighted, rhs, qdd_ns, lambda2)[1]


@numba.njit(cache=True)
def joint_torque(M, qdd, c, tau_f, limit, has_limit):
    """Eq. (20): tau = M qdd* + c - tau_f, then per-joint saturation at +-limit.
    Returns (tau, saturated)."""
    tau = mv(M, qdd) + c - tau_f
    saturated = False
    if has_limit:
        for i in range(tau.shape[0]):
            if tau[i] > limit[i]:
                tau[i] = limit[i]
                saturated = True
            elif tau[i] < -limit[i]:
                tau[i] = -limit[i]
                saturated = True
    return tau, saturated


# What the torque limits did at a tick (CONTROL_OUTPUT's `saturated`, logged as
# torque_saturated): nothing; each joint clipped on its own (`torque_limit_mode: clip`);
# with `priority`: the secondary (null-space) torque scaled down, the primary scaled too
# (no secondary left), or even the bias c - tau_f beyond the limits (clipped).
SAT_NONE, SAT_CLIPPED, SAT_SECONDARY, SAT_PRIMARY, SAT_BIAS_CLIPPED = 0, 1, 2, 3, 4


@numba.njit(cache=True)
def within_limits(tau, limit):
    for i in range(tau.shape[0]):
        if tau[i] > limit[i] or tau[i] < -limit[i]:
            return False
    return True


@numba.njit(cache=True)
def largest_scale(a, b, limit):
    """The largest s in [0, 1] with |a + s b| <= limit on every joint, for |a| <= limit
    (s = 0 is feasible, so each joint's feasible set is an interval around 0)."""
    s = 1.0
    for i in range(a.shape[0]):
        x = a[i] + b[i]
        if x > limit[i]:
            s = min(s, (limit[i] - a[i]) / b[i])
        elif x < -limit[i]:
            s = min(s, (-limit[i] - a[i]) / b[i])
    return max(s, 0.0)


@numba.njit(cache=True)
def prioritized_torque(M, qdd_primary, qdd, c, tau_f, limit):
    """Torque limits that keep the task priority of (21): tau = tau_b + beta tau_p +
    alpha tau_n, with the bias tau_b = c - tau_f (gravity, Coriolis, the contact forces),
    the primary tau_p = M qdd_p (qdd_p = J^# rhs, the object impedance and the squeeze) and
    the secondary tau_n = M (qdd* - qdd_p) (the joint impedance in the null space). The
    secondary is scaled down first (alpha: the largest in [0, 1] within the limits, beta =
    1); only when tau_b + tau_p alone exceeds them, alpha = 0 and the primary is scaled
    (beta); scaling keeps each torque's direction, where per-joint clipping bends it out of
    the null space. Returns (tau, SAT_* code)."""
    tau_b = c - tau_f
    tau_p = mv(M, qdd_primary)
    a = tau_b + tau_p
    if within_limits(a, limit):
        tau_n = mv(M, qdd - qdd_primary)
        return a + largest_scale(a, tau_n, limit) * tau_n, SAT_SECONDARY
    if within_limits(tau_b, limit):
        beta = largest_scale(tau_b, tau_p, limit)
        return tau_b + beta * tau_p, SAT_PRIMARY
    tau = tau_b.copy()
    for i in range(tau.shape[0]):
        tau[i] = min(max(tau[i], -limit[i]), limit[i])
    return tau, SAT_BIAS_CLIPPED


@numba.njit(cache=True)
def object_task_terms(kin, kin_offsets, est, est_offsets, hand, nv, F, f, a_rel, alpha_rel,
                      pose_des, q_des, M_o_inv, F_star, B_o, K_o, SpS, S_perp, B_j, K_j,
                      M_j_inv, has_M_j, mode):
    """The paper's two tasks at one sample, from the kinematics and grasp estimate buffers:
    dy of (1), ydd* of (22a), h of (3)-(4) with the squeeze's a_rel (15), the closed-chain
    J~, G~ and (E Jdot) qdot of (10), the Cholesky factor of M, tau_f = -J^T f, qdd_ns* of
    (22b) and rhs = G~ ydd* + h~ - (E Jdot) qdot of (21). The law (impedance_control) and
    the task-priority QP (math.task_priority_qp) both start from it, so the equations
    exist once. Returns (Jh, rhs, qdd_ns, L_M, tau_f, ydd, dy, status); on a status other
    than OK only Jh, ydd and dy are computed (the other arrays are zeros)."""
    n = hand.shape[0]
    _, m = contact_rows(hand)
    J = field(kin, kin_offsets, KIN_J).reshape((m, nv))
    M = field(kin, kin_offsets, KIN_M).reshape((nv, nv))
    R_NO = field(est, est_offsets, EST_R).reshape((3, 3))
    r = field(est, est_offsets, EST_r).reshape((n, 3))
    G = field(est, est_offsets, EST_G).reshape((m, 6))
    ydot = field(est, est_offsets, EST_YDOT)
    dy = pose_error(field(est, est_offsets, EST_P), R_NO, pose_des)
    ydd = object_acceleration(M_o_inv, F, F_star, B_o, K_o, ydot, dy)
    h = velocity_product(ydot[3:6], r, field(est, est_offsets, EST_VREL).reshape((n, 3)),
                         a_rel, alpha_rel, hand)
    Jh, rhs0, G_hat, status = closed_chain_terms(
        mode, J, field(kin, kin_offsets, KIN_JDV), G, SpS, h, r, S_perp)
    if status != OK:
        return (Jh, np.zeros(Jh.shape[0]), np.zeros(nv), np.zeros((nv, nv)), np.zeros(nv),
                ydd, dy, status)
    L_M, ok = cholesky(M)
    if not ok:
        return (Jh, np.zeros(Jh.shape[0]), np.zeros(nv), L_M, np.zeros(nv), ydd, dy,
                INERTIA_NOT_SPD)
    tau_f = -mtv(J, f)
    qdd_ns = null_space_acceleration(L_M, M_j_inv, has_M_j, tau_f, B_j, K_j,
                                     field(kin, kin_offsets, KIN_Q),
                                     field(kin, kin_offsets, KIN_V), q_des)
    rhs = mv(G_hat, ydd) + rhs0
    return Jh, rhs, qdd_ns, L_M, tau_f, ydd, dy, OK


@numba.njit(cache=True)
def impedance_control(kin, kin_offsets, est, est_offsets, hand, nv, F, f, a_rel, alpha_rel,
                      pose_des, q_des, M_o_inv, F_star, B_o, K_o, SpS, S_perp, B_j, K_j,
                      M_j_inv, has_M_j, limit, has_limit, lambda2, mode, weighted, out,
                      out_offsets, priority_limits=False):
    """Eqs. (20)-(22) for one sample, from the kinematics and grasp estimate buffers, into
    `out` (layout.CONTROL_OUTPUT: tau, qdd, ydd, dy, saturated). Returns a status."""
    Jh, rhs, qdd_ns, L_M, tau_f, ydd, dy, status = object_task_terms(
        kin, kin_offsets, est, est_offsets, hand, nv, F, f, a_rel, alpha_rel, pose_des,
        q_des, M_o_inv, F_star, B_o, K_o, SpS, S_perp, B_j, K_j, M_j_inv, has_M_j, mode)
    if status != OK:
        return status
    M = field(kin, kin_offsets, KIN_M).reshape((nv, nv))
    qdd = task_priority_acceleration(Jh, L_M, weighted, rhs, qdd_ns, lambda2)
    c = field(kin, kin_offsets, KIN_C)
    tau, saturated = joint_torque(M, qdd, c, tau_f, limit, has_limit and not priority_limits)
    code = SAT_CLIPPED if saturated else SAT_NONE
    if has_limit and priority_limits and not within_limits(tau, limit):
        qdd_primary = task_priority_acceleration(Jh, L_M, weighted, rhs, np.zeros(nv),
                                                 lambda2)
        tau, code = prioritized_torque(M, qdd_primary, qdd, c, tau_f, limit)
    field(out, out_offsets, 0)[:] = tau
    field(out, out_offsets, 1)[:] = qdd  # the command before the torque limits
    field(out, out_offsets, 2)[:] = ydd
    field(out, out_offsets, 3)[:] = dy
    field(out, out_offsets, 4)[0] = float(code)
    return OK
