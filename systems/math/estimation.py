"""The controller's estimates of the object: its pose from the contacts, its twist (19) and
the external wrench on it (18). No access to the true object.

Pose. Each contact frame C_i is held at its nominal place on the object, so R_NO follows
from the contact orientations: the geodesic midpoint of R_NCi R_OCi^T for two hands, their
chordal mean projected onto SO(3) for other numbers of hands, and for fingers (no
orientation) the least-squares (Kabsch) fit of the model points p_OCi to the measured p_i.
The reference point O is the mean of p_i - R_NO p_OCi.

Twist, eq. (19): ydot = G^+ J qdot, r_i = p_i - p_O; the residual is the contacts' velocity
relative to a rigid object (v_rel_i of eq. 3).

External wrench, eq. (18), quasi-static: F = -G^T f - m [g; r_G x g], r_G = R_NO p_OG.
"""

import numba
import numpy as np

from systems.math.grasp import (
    contact_rows, grasp_matrix_into, rigid_body_fit, split_contacts_into,
)
from systems.math.layout import (
    EST_G, EST_P, EST_QUAT, EST_R, EST_VREL, EST_WREL, EST_YDOT, EST_r, KIN_J, KIN_P,
    KIN_R, KIN_V, field,
)
from systems.math.small_linalg import mm, mv
from systems.math.so3 import midpoint_rotation, project_to_rotation, \
    rotation_to_quaternion_into


@numba.njit(cache=True)
def object_pose_from_contacts(p, R, p_OC, R_OC, hand):
    """(R_NO, p_NO) from contact positions p (n, 3), orientations R (n, 3, 3) and the grasp
    model p_OC (n, 3), R_OC (n, 3, 3)."""
    n = p.shape[0]
    nh = 0
    a, b = -1, -1
    for i in range(n):
        if hand[i]:
            nh += 1
            if a < 0:
                a = i
            elif b < 0:
                b = i
    if nh == 2:
        R_NO = midpoint_rotation(mm(R[a], R_OC[a].T), mm(R[b], R_OC[b].T))
    elif nh > 0:
        S = np.zeros((3, 3))
        for i in range(n):
            if hand[i]:
                S += mm(R[i], R_OC[i].T)
        R_NO = project_to_rotation(S)
    else:
        ca, cb = np.zeros(3), np.zeros(3)
        for i in range(n):
            ca += p_OC[i]
            cb += p[i]
        ca /= n
        cb /= n
        B = np.zeros((3, 3))
        for i in range(n):
            for j in range(3):
                for k in range(3):
                    B[j, k] += (p[i, j] - cb[j]) * (p_OC[i, k] - ca[k])
        R_NO = project_to_rotation(B)
    s = np.zeros(3)
    for i in range(n):
        s += p[i] - mv(R_NO, p_OC[i])
    return R_NO, s * (1.0 / n)


@numba.njit(cache=True)
def external_wrench(G, f, mass, r_G, gravity):
    """Eq. (18): F = -G^T f - m [g; r_G x g]; r_G from O to the centre of mass, in N."""
    g_hat = np.empty(6)
    g_hat[0:3] = gravity
    g_hat[3] = r_G[1] * gravity[2] - r_G[2] * gravity[1]
    g_hat[4] = r_G[2] * gravity[0] - r_G[0] * gravity[2]
    g_hat[5] = r_G[0] * gravity[1] - r_G[1] * gravity[0]
    F = np.empty(6)
    for j in range(6):
        s = 0.0
        for k in range(f.shape[0]):
            s += G[k, j] * f[k]
        F[j] = -s - mass * g_hat[j]
    return F


@numba.njit(cache=True)
def estimate_grasp(kin, kin_offsets, est, est_offsets, hand, nv, p_OC, R_OC):
    """The grasp estimate buffer (layout.GRASP_ESTIMATE) from the arm kinematics buffer
    (layout.ARM_KINEMATICS): pose, r_i, G (4), the twist and residual (19)."""
    n = hand.shape[0]
    _, m = contact_rows(hand)
    p = field(kin, kin_offsets, KIN_P).reshape((n, 3))
    R = field(kin, kin_offsets, KIN_R).reshape((n, 3, 3))
    J = field(kin, kin_offsets, KIN_J).reshape((m, nv))
    v = field(kin, kin_offsets, KIN_V)
    R_NO, p_NO = object_pose_from_contacts(p, R, p_OC, R_OC, hand)
    field(est, est_offsets, EST_R)[:] = R_NO.ravel()
    field(est, est_offsets, EST_P)[:] = p_NO
    rotation_to_quaternion_into(R_NO, field(est, est_offsets, EST_QUAT))
    r = field(est, est_offsets, EST_r).reshape((n, 3))
    for i in range(n):
        r[i] = p[i] - p_NO
    G = field(est, est_offsets, EST_G).reshape((m, 6))
    grasp_matrix_into(r, hand, G)
    ydot, residual = rigid_body_fit(G, mv(J, v))
    field(est, est_offsets, EST_YDOT)[:] = ydot
    split_contacts_into(residual, hand, field(est, est_offsets, EST_VREL).reshape((n, 3)),
                        field(est, est_offsets, EST_WREL).reshape((n, 3)))


@numba.njit(cache=True)
def estimate_external_wrench(est, est_offsets, f, mass, p_OG, gravity, F):
    """Eq. (18) from the grasp estimate buffer, r_G = R_NO p_OG, into F (6)."""
    R_NO = field(est, est_offsets, EST_R).reshape((3, 3))
    G = field(est, est_offsets, EST_G).reshape((f.shape[0], 6))
    F[:] = external_wrench(G, f, mass, mv(R_NO, p_OG), gravity)
