"""The object admittance (`controller: admittance`): the paper's object impedance (1) as a
motion reference, resolved to joint velocities through the first-order closed-chain
transformation J~ qdot = G~ ydot (Section III C: "For first-order controllers, the
transformation becomes J~ qdot = G~ ydot"), with relative contact velocities for the
squeeze.

One step of period h, state (p_d, R_d, ydot_d, q_c):

    ydd_d = M_o^-1 (F - F* - B_o ydot_d - K_o dy_d),  dy_d = pose_error(y_d, y*)    (1), (22a)
    ydot_d <- ydot_d + h ydd_d;  p_d <- p_d + h v_d;  R_d <- exp(h w_d) R_d        (semi-implicit)
    ydot_r = ydot_d - k_t pose_error(y, y_d)             tracking of the estimated pose y (19)
    v_rel_i = k_v sum_j (f_ij* - f_ij) u_ij              the squeeze (15) at velocity level
    qdot_ns = qdot_c + h M_j^-1 (-B_j qdot_c - K_j (q - q*))          (22b), tau_f left out
    qdot_c <- J~^# (G~ ydot_r + E x_rel) + N qdot_ns                             (21)
    q_c <- q_c + h qdot_c

F is the quasi-static estimate (18), so the object's own inertia enters as in eq. (23). The
selection S acts through G~ = E G S^+ S (the DOFs the task leaves free are not commanded);
x_rel stacks v_rel_i (and zero angular rows for hands). The null-space task is the joint
impedance (2) as a joint admittance integrated from the last command qdot_c, without its
contact term tau_f (an arm's position servo does not feel tau_f; with tau_f the squeeze's
reaction would drive the null space); J~^# and N are the law's
(math.impedance.task_priority_acceleration, plain or inertia weighted). The same functions as the law build every quantity:
pose_error, object_acceleration, closed_chain_terms, squeeze_accelerations.
"""

import numba
import numpy as np

from systems.math.annihilator import closed_chain_terms
from systems.math.grasp import contact_rows
from systems.math.impedance import (
    null_space_acceleration, object_acceleration, pose_error, task_priority_acceleration,
)
from systems.math.layout import (
    EST_G, EST_P, EST_R, EST_r, KIN_J, KIN_M, KIN_Q, field,
)
from systems.math.small_linalg import cholesky, mm, mv
from systems.math.so3 import rotation_matrix, rotation_to_quaternion_into
from systems.math.squeeze import interaction_forces, squeeze_accelerations
from systems.math.status import INERTIA_NOT_SPD, OK

# The discrete state: [initialized, p_d (3), R_d (9, row-major), ydot_d (6), q_c (nv),
# qdot_c (nv)].
ADM_INIT, ADM_P, ADM_R, ADM_YD, ADM_Q = 0, 1, 4, 13, 19


def state_size(nv):
    return ADM_Q + 2 * nv


@numba.njit(cache=True)
def admittance_acceleration(M_o_inv, F, F_star, B_o, K_o, SpS, ydot_d, dy_d):
    """Eq. (1) solved for the reference's acceleration on the selected DOFs:
    S^+ S M_o^-1 (F - F* - B_o ydot_d - K_o dy_d)."""
    return mv(SpS, object_acceleration(M_o_inv, F, F_star, B_o, K_o, ydot_d, dy_d))


@numba.njit(cache=True)
def integrate_reference(p_d, R_d, ydot_d, ydd_d, h):
    """Semi-implicit Euler: ydot_d + h ydd_d, then the pose along the new twist."""
    yd = ydot_d + h * ydd_d
    p = p_d + h * yd[0:3]
    R = mm(rotation_matrix(h * yd[3:6]), R_d)
    return p, R, yd


@numba.njit(cache=True)
def admittance_step(kin, kin_offsets, est, est_offsets, hand, nv, state, F, f, pose_des,
                    q_des, M_o_inv, F_star, B_o, K_o, SpS, S_perp, B_j, K_j, M_j_inv,
                    has_M_j, mode, weighted, k_track, k_squeeze, squeeze_target, h, out):
    """One step (module docstring): writes the next state into `out` (state_size(nv)) and
    returns (qdot_c, status). An uninitialized state (state[0] == 0) starts at the
    estimated pose, at rest, q_c = q."""
    n = hand.shape[0]
    _, m = contact_rows(hand)
    R_NO = field(est, est_offsets, EST_R).reshape((3, 3))
    p_NO = field(est, est_offsets, EST_P)
    q = field(kin, kin_offsets, KIN_Q)
    out[:] = state
    if state[ADM_INIT] == 0.0:
        out[ADM_INIT] = 1.0
        out[ADM_P:ADM_P + 3] = p_NO
        out[ADM_R:ADM_R + 9] = R_NO.ravel()
        out[ADM_YD:ADM_YD + 6] = 0.0
        out[ADM_Q:ADM_Q + nv] = q
        out[ADM_Q + nv:ADM_Q + 2 * nv] = 0.0
    p_d = out[ADM_P:ADM_P + 3].copy()
    R_d = out[ADM_R:ADM_R + 9].copy().reshape((3, 3))
    ydot_d = out[ADM_YD:ADM_YD + 6].copy()
    dy_d = pose_error(p_d, R_d, pose_des)
    ydd_d = admittance_acceleration(M_o_inv, F, F_star, B_o, K_o, SpS, ydot_d, dy_d)
    p_d, R_d, ydot_d = integrate_reference(p_d, R_d, ydot_d, ydd_d, h)
    pose_d = np.empty(7)
    pose_d[0:3] = p_d
    rotation_to_quaternion_into(R_d, pose_d[3:7])
    ydot_r = ydot_d - k_track * mv(SpS, pose_error(p_NO, R_NO, pose_d))
    # the squeeze at velocity level: per contact a relative linear velocity, stacked
    r = field(est, est_offsets, EST_r).reshape((n, 3))
    p = r + p_NO  # the estimated contact points, as the squeeze servo (15) uses
    f_ij, u, status = interaction_forces(f, p, hand)
    if status != OK:
        return np.zeros(nv), status
    v_rel = squeeze_accelerations(u, k_squeeze * (squeeze_target - f_ij), n)
    x_rel = np.zeros(m)
    start, _ = contact_rows(hand)
    for i in range(n):
        x_rel[start[i]:start[i] + 3] = v_rel[i]
    J = field(kin, kin_offsets, KIN_J).reshape((m, nv))
    G = field(est, est_offsets, EST_G).reshape((m, 6))
    # E x_rel - E 0: the first-order transformation (no Jdot qdot term)
    Jh, rhs0, G_hat, status = closed_chain_terms(mode, J, np.zeros(m), G, SpS, x_rel, r,
                                                 S_perp)
    if status != OK:
        return np.zeros(nv), status
    M = field(kin, kin_offsets, KIN_M).reshape((nv, nv))
    L_M, ok = cholesky(M)
    if not ok:
        return np.zeros(nv), INERTIA_NOT_SPD
    qdot_prev = out[ADM_Q + nv:ADM_Q + 2 * nv].copy()
    qdot_ns = qdot_prev + h * null_space_acceleration(L_M, M_j_inv, has_M_j, np.zeros(nv),
                                                      B_j, K_j, q, qdot_prev, q_des)
    qdot_c = task_priority_acceleration(Jh, L_M, weighted, mv(G_hat, ydot_r) + rhs0,
                                        qdot_ns, 0.0)
    out[ADM_P:ADM_P + 3] = p_d
    out[ADM_R:ADM_R + 9] = R_d.ravel()
    out[ADM_YD:ADM_YD + 6] = ydot_d
    out[ADM_Q:ADM_Q + nv] = out[ADM_Q:ADM_Q + nv] + h * qdot_c
    out[ADM_Q + nv:ADM_Q + 2 * nv] = qdot_c
    return qdot_c, OK


def squeeze_gain_for_time_constant(time_constant_s, U, C_servo, C_contact):
    """k_v ((m/s)/N) of the squeeze at velocity level, v_rel = k_v U (f* - f), such that its
    fastest mode has the time constant `time_constant_s` (plain numpy, at build time).

    Each contact i is a translational spring K_i = (C_servo_i + C_contact_i)^-1 (3 x 3,
    frame N): the servo's compliance at the contact point, J_i K_p^-1 J_i^T for the joint
    stiffness K_p, in series with the contact's (the grasp bushing's). With the object
    held still, a contact moving at v_i changes its force on the object by K_i v_i, and
    f = U^T f_c (eq. (15)), so the squeezes obey

        df/dt = -k_v L (f - f*),    L = U^T diag(K_i) U   (symmetric, >= 0)

    and k_v = 1 / (time_constant_s lambda_max(L)): every mode at least as slow as the time
    constant (two contacts: one mode, L = u^T (K_1 + K_2) u; three equal fingers at 120 deg:
    the common squeeze at the time constant, the other two modes half as fast). Quasi-
    static: it leaves out the servo's own lag (valid when the time constant is well above
    1 / (2 pi f) of the servo) and the object's rigid motion (exact for symmetric grasps).
    Returns (k_v, the eigenvalues of L in N/m)."""
    if not (np.isfinite(time_constant_s) and time_constant_s > 0):
        raise ValueError(f"squeeze_gain_for_time_constant: time_constant_s = "
                         f"{time_constant_s!r}; expected > 0")
    n = len(C_servo)
    K = np.zeros((3 * n, 3 * n))
    for i in range(n):
        K[3 * i:3 * i + 3, 3 * i:3 * i + 3] = np.linalg.inv(np.asarray(C_servo[i], float)
                                                            + np.asarray(C_contact[i], float))
    L = U.T @ K @ U
    lam = np.linalg.eigvalsh(0.5 * (L + L.T))
    if not lam[-1] > 0:
        raise ValueError("squeeze_gain_for_time_constant: the grasp has no squeeze "
                         "stiffness (L = U^T K U is zero)")
    return 1.0 / (time_constant_s * lam[-1]), lam


def admittance_closed_form(M, B, K, F, t):
    """The step response of M x'' + B x' + K x = F from rest (one DOF; F a step at t = 0):
    x(t) for t >= 0 (under-, critically or over-damped), the reference the tests hold the
    integrated admittance to."""
    t = np.asarray(t, float)
    x_inf = F / K
    disc = B * B - 4.0 * M * K
    if abs(disc) < 1e-12 * B * B:
        w = B / (2.0 * M)
        return x_inf * (1.0 - (1.0 + w * t) * np.exp(-w * t))
    if disc > 0:
        s1 = (-B + np.sqrt(disc)) / (2.0 * M)
        s2 = (-B - np.sqrt(disc)) / (2.0 * M)
        return x_inf * (1.0 + (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s1 - s2))
    sigma = B / (2.0 * M)
    wd = np.sqrt(-disc) / (2.0 * M)
    return x_inf * (1.0 - np.exp(-sigma * t) * (np.cos(wd * t) + sigma / wd * np.sin(wd * t)))
