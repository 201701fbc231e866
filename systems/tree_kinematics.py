"""Compiled rigid-body kinematics and dynamics of a robot made of 1-DOF joints, for the
controller's hot path: contact poses, Jacobians J (eq. 5), bias accelerations Jdot qdot,
the inertia matrix M and c = C(q, qdot) qdot - tau_g(q) (eq. 16), in one call.

Why not Drake's own calls: each pydrake call costs a few microseconds of binding overhead,
and the eleven a tick needs (pose, Jacobian and bias acceleration per contact frame, M, the
bias term and gravity) cost about 50 us, most of the controller's budget at 2 kHz. Here the
same quantities come from one numba-compiled function (a few microseconds). The model is
read from the MultibodyPlant itself, so a user's robot works unchanged, and `TreeKinematics
.from_plant` checks the result against Drake's computation at random states before it is
used; robots it cannot model (multi-DOF or other joint types, or any mismatch) are
refused with the reason, and ArmKinematics then uses Drake's calls.

The algorithms, all in the world frame W:
- forward kinematics along the tree: X_WB = X_WP X_PF X_FM(q) X_MB;
- point Jacobians from the joint axes a_j and origins o_j of the body's ancestors:
  revolute columns [a_j x (p - o_j); a_j], prismatic [a_j; 0];
- bias accelerations (qdd = 0) by the forward recursion of velocities and accelerations;
- M = sum_b m_b Jc_b^T Jc_b + Jw_b^T I_b Jw_b (composite over bodies, COM Jacobians);
- C qdot = sum_b Jc_b^T m_b ac_b + Jw_b^T (I_b alpha_b + w_b x I_b w_b) (Newton-Euler about
  each COM with the bias accelerations), tau_g = sum_b Jc_b^T m_b g.
Outputs use the paper's ordering, [linear; angular] per hand, linear only per finger.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

WELD, REVOLUTE, PRISMATIC = 0, 1, 2


@numba.njit(cache=True)
def tree_kinematics(q, v, parent, jtype, qidx, R_PF, p_PF, R_MB, p_MB, axis, mass, p_Bcm,
                    I_Bo, anc, frame_body, R_BQ, p_BQ, frame_hand, gravity,
                    p_out, R_out, J_out, Jdv_out, M_out, c_out, dynamics=True):
    """Fills p_out (k, 3), R_out (k, 3, 3), J_out (m, nv), Jdv_out (m,), M_out (nv, nv),
    c_out (nv,) for the k frames (body frame_body[i], pose R_BQ[i], p_BQ[i] in that body;
    frame_hand[i] nonzero: 6 rows, else 3). Bodies are in topological order (parent first;
    parent -1 is the world); anc[b, j] is nonzero when dof j moves body b.

    Written with scalar indexing throughout: in numba every array view (R[b], X[b, 0], ...)
    costs a reference-count update, and views in these loops cost more than the math."""
    nb = parent.shape[0]
    nv = v.shape[0]
    # Per body (index nb: the world): R_WB, and rows p, w, v, alpha, a of Bo (qdd = 0).
    R_WB = np.zeros((nb + 1, 3, 3))
    X = np.zeros((nb + 1, 5, 3))
    for i in range(3):
        R_WB[nb, i, i] = 1.0
    a_W = np.zeros((nv, 3))  # joint axis in W, by dof
    o_W = np.zeros((nv, 3))  # joint origin (Mo) in W, by dof
    jt = np.zeros(nv, dtype=np.int64)
    R_FM = np.empty((3, 3))
    R_WF = np.empty((3, 3))
    R_WM = np.empty((3, 3))
    pM = np.empty(3)
    vM = np.empty(3)
    aM = np.empty(3)
    w = np.empty(3)
    al = np.empty(3)
    aw = np.empty(3)
    r = np.empty(3)
    for b in range(nb):
        P = parent[b] if parent[b] >= 0 else nb
        t = jtype[b]
        k = qidx[b]
        for i in range(3):
            for j in range(3):
                R_WF[i, j] = (R_WB[P, i, 0] * R_PF[b, 0, j] + R_WB[P, i, 1] * R_PF[b, 1, j]
                              + R_WB[P, i, 2] * R_PF[b, 2, j])
        for i in range(3):
            pM[i] = X[P, 0, i] + (R_WB[P, i, 0] * p_PF[b, 0] + R_WB[P, i, 1] * p_PF[b, 1]
                                  + R_WB[P, i, 2] * p_PF[b, 2])
            w[i] = X[P, 1, i]
            al[i] = X[P, 3, i]
        if t == REVOLUTE:
            x, y, z = axis[b, 0], axis[b, 1], axis[b, 2]
            c, s_ = np.cos(q[k]), np.sin(q[k])
            u = 1.0 - c
            R_FM[0, 0], R_FM[0, 1], R_FM[0, 2] = c + u * x * x, u * x * y - s_ * z, u * x * z + s_ * y
            R_FM[1, 0], R_FM[1, 1], R_FM[1, 2] = u * x * y + s_ * z, c + u * y * y, u * y * z - s_ * x
            R_FM[2, 0], R_FM[2, 1], R_FM[2, 2] = u * x * z - s_ * y, u * y * z + s_ * x, c + u * z * z
            for i in range(3):
                for j in range(3):
                    R_WM[i, j] = (R_WF[i, 0] * R_FM[0, j] + R_WF[i, 1] * R_FM[1, j]
                                  + R_WF[i, 2] * R_FM[2, j])
        else:
            for i in range(3):
                for j in range(3):
                    R_WM[i, j] = R_WF[i, j]
        if t != WELD:
            for i in range(3):
                aw[i] = R_WF[i, 0] * axis[b, 0] + R_WF[i, 1] * axis[b, 1] + R_WF[i, 2] * axis[b, 2]
            if t == PRISMATIC:
                for i in range(3):
                    pM[i] += aw[i] * q[k]
            for i in range(3):
                a_W[k, i] = aw[i]
                o_W[k, i] = pM[i]
            jt[k] = t
        # Velocity and bias acceleration of Mo as a point of P: v_P + w_P x d,
        # a_P + al_P x d + w_P x (w_P x d), d = Mo - Po.
        d0, d1, d2 = pM[0] - X[P, 0, 0], pM[1] - X[P, 0, 1], pM[2] - X[P, 0, 2]
        w0, w1, w2 = X[P, 1, 0], X[P, 1, 1], X[P, 1, 2]
        l0, l1, l2 = X[P, 3, 0], X[P, 3, 1], X[P, 3, 2]
        c0, c1, c2 = w1 * d2 - w2 * d1, w2 * d0 - w0 * d2, w0 * d1 - w1 * d0  # w_P x d
        vM[0], vM[1], vM[2] = X[P, 2, 0] + c0, X[P, 2, 1] + c1, X[P, 2, 2] + c2
        aM[0] = X[P, 4, 0] + (l1 * d2 - l2 * d1) + (w1 * c2 - w2 * c1)
        aM[1] = X[P, 4, 1] + (l2 * d0 - l0 * d2) + (w2 * c0 - w0 * c2)
        aM[2] = X[P, 4, 2] + (l0 * d1 - l1 * d0) + (w0 * c1 - w1 * c0)
        if t == REVOLUTE:
            qd = v[k]
            e0, e1, e2 = w1 * aw[2] - w2 * aw[1], w2 * aw[0] - w0 * aw[2], w0 * aw[1] - w1 * aw[0]
            w[0] += aw[0] * qd
            w[1] += aw[1] * qd
            w[2] += aw[2] * qd
            al[0] += e0 * qd
            al[1] += e1 * qd
            al[2] += e2 * qd
        elif t == PRISMATIC:
            qd = v[k]
            e0, e1, e2 = w1 * aw[2] - w2 * aw[1], w2 * aw[0] - w0 * aw[2], w0 * aw[1] - w1 * aw[0]
            for i in range(3):
                vM[i] += aw[i] * qd
            aM[0] += 2.0 * qd * e0
            aM[1] += 2.0 * qd * e1
            aM[2] += 2.0 * qd * e2
        for i in range(3):
            for j in range(3):
                R_WB[b, i, j] = (R_WM[i, 0] * R_MB[b, 0, j] + R_WM[i, 1] * R_MB[b, 1, j]
                                 + R_WM[i, 2] * R_MB[b, 2, j])
            r[i] = R_WM[i, 0] * p_MB[b, 0] + R_WM[i, 1] * p_MB[b, 1] + R_WM[i, 2] * p_MB[b, 2]
        c0, c1, c2 = w[1] * r[2] - w[2] * r[1], w[2] * r[0] - w[0] * r[2], w[0] * r[1] - w[1] * r[0]
        X[b, 0, 0], X[b, 0, 1], X[b, 0, 2] = pM[0] + r[0], pM[1] + r[1], pM[2] + r[2]
        X[b, 2, 0], X[b, 2, 1], X[b, 2, 2] = vM[0] + c0, vM[1] + c1, vM[2] + c2
        X[b, 4, 0] = aM[0] + (al[1] * r[2] - al[2] * r[1]) + (w[1] * c2 - w[2] * c1)
        X[b, 4, 1] = aM[1] + (al[2] * r[0] - al[0] * r[2]) + (w[2] * c0 - w[0] * c2)
        X[b, 4, 2] = aM[2] + (al[0] * r[1] - al[1] * r[0]) + (w[0] * c1 - w[1] * c0)
        for i in range(3):
            X[b, 1, i] = w[i]
            X[b, 3, i] = al[i]

    # M, C qdot and gravity from each body's COM Jacobian (skipped when only the frames
    # are wanted: the bushing model).
    M_out[:, :] = 0.0
    c_out[:] = 0.0
    nb_dyn = nb if dynamics else 0
    Jc = np.zeros((3, nv))
    Jw = np.zeros((3, nv))
    IJw = np.zeros((3, nv))
    I_cm = np.empty((3, 3))
    RI = np.empty((3, 3))
    rc = np.empty(3)
    pc = np.empty(3)
    force = np.empty(3)
    moment = np.empty(3)
    cols = np.empty(nv, dtype=np.int64)
    for b in range(nb_dyn):
        m = mass[b]
        n = 0
        for j in range(nv):
            if anc[b, j] != 0:
                cols[n] = j
                n += 1
        if n == 0:
            continue
        for i in range(3):
            rc[i] = (R_WB[b, i, 0] * p_Bcm[b, 0] + R_WB[b, i, 1] * p_Bcm[b, 1]
                     + R_WB[b, i, 2] * p_Bcm[b, 2])
            pc[i] = X[b, 0, i] + rc[i]
        for jj in range(n):
            j = cols[jj]
            if jt[j] == REVOLUTE:
                t0, t1, t2 = pc[0] - o_W[j, 0], pc[1] - o_W[j, 1], pc[2] - o_W[j, 2]
                Jc[0, jj] = a_W[j, 1] * t2 - a_W[j, 2] * t1
                Jc[1, jj] = a_W[j, 2] * t0 - a_W[j, 0] * t2
                Jc[2, jj] = a_W[j, 0] * t1 - a_W[j, 1] * t0
                for i in range(3):
                    Jw[i, jj] = a_W[j, i]
            else:
                for i in range(3):
                    Jc[i, jj] = a_W[j, i]
                    Jw[i, jj] = 0.0
        # Rotational inertia about the COM, in W (parallel-axis from Bo).
        for i in range(3):
            for j in range(3):
                RI[i, j] = (R_WB[b, i, 0] * I_Bo[b, 0, j] + R_WB[b, i, 1] * I_Bo[b, 1, j]
                            + R_WB[b, i, 2] * I_Bo[b, 2, j])
        rr = rc[0] * rc[0] + rc[1] * rc[1] + rc[2] * rc[2]
        for i in range(3):
            for j in range(3):
                I_cm[i, j] = (RI[i, 0] * R_WB[b, j, 0] + RI[i, 1] * R_WB[b, j, 1]
                              + RI[i, 2] * R_WB[b, j, 2] + m * rc[i] * rc[j])
            I_cm[i, i] -= m * rr
        for jj in range(n):
            for i in range(3):
                IJw[i, jj] = I_cm[i, 0] * Jw[0, jj] + I_cm[i, 1] * Jw[1, jj] + \
                    I_cm[i, 2] * Jw[2, jj]
        for aa in range(n):
            for bb in range(aa, n):
                s = 0.0
                for i in range(3):
                    s += m * Jc[i, aa] * Jc[i, bb] + Jw[i, aa] * IJw[i, bb]
                M_out[cols[aa], cols[bb]] += s
        w0, w1, w2 = X[b, 1, 0], X[b, 1, 1], X[b, 1, 2]
        l0, l1, l2 = X[b, 3, 0], X[b, 3, 1], X[b, 3, 2]
        c0, c1, c2 = w1 * rc[2] - w2 * rc[1], w2 * rc[0] - w0 * rc[2], w0 * rc[1] - w1 * rc[0]
        force[0] = m * (X[b, 4, 0] + (l1 * rc[2] - l2 * rc[1]) + (w1 * c2 - w2 * c1)
                        - gravity[0])
        force[1] = m * (X[b, 4, 1] + (l2 * rc[0] - l0 * rc[2]) + (w2 * c0 - w0 * c2)
                        - gravity[1])
        force[2] = m * (X[b, 4, 2] + (l0 * rc[1] - l1 * rc[0]) + (w0 * c1 - w1 * c0)
                        - gravity[2])
        Iw0 = I_cm[0, 0] * w0 + I_cm[0, 1] * w1 + I_cm[0, 2] * w2
        Iw1 = I_cm[1, 0] * w0 + I_cm[1, 1] * w1 + I_cm[1, 2] * w2
        Iw2 = I_cm[2, 0] * w0 + I_cm[2, 1] * w1 + I_cm[2, 2] * w2
        moment[0] = I_cm[0, 0] * l0 + I_cm[0, 1] * l1 + I_cm[0, 2] * l2 + (w1 * Iw2 - w2 * Iw1)
        moment[1] = I_cm[1, 0] * l0 + I_cm[1, 1] * l1 + I_cm[1, 2] * l2 + (w2 * Iw0 - w0 * Iw2)
        moment[2] = I_cm[2, 0] * l0 + I_cm[2, 1] * l1 + I_cm[2, 2] * l2 + (w0 * Iw1 - w1 * Iw0)
        for jj in range(n):
            s = 0.0
            for i in range(3):
                s += Jc[i, jj] * force[i] + Jw[i, jj] * moment[i]
            c_out[cols[jj]] += s
    for a in range(nv):
        for b in range(a):
            M_out[a, b] = M_out[b, a]

    # The contact frames.
    row = 0
    for f in range(frame_body.shape[0]):
        b = frame_body[f]
        for i in range(3):
            r[i] = (R_WB[b, i, 0] * p_BQ[f, 0] + R_WB[b, i, 1] * p_BQ[f, 1]
                    + R_WB[b, i, 2] * p_BQ[f, 2])
            pc[i] = X[b, 0, i] + r[i]
            p_out[f, i] = pc[i]
            for j in range(3):
                R_out[f, i, j] = (R_WB[b, i, 0] * R_BQ[f, 0, j] + R_WB[b, i, 1] * R_BQ[f, 1, j]
                                  + R_WB[b, i, 2] * R_BQ[f, 2, j])
        w0, w1, w2 = X[b, 1, 0], X[b, 1, 1], X[b, 1, 2]
        l0, l1, l2 = X[b, 3, 0], X[b, 3, 1], X[b, 3, 2]
        c0, c1, c2 = w1 * r[2] - w2 * r[1], w2 * r[0] - w0 * r[2], w0 * r[1] - w1 * r[0]
        Jdv_out[row] = X[b, 4, 0] + (l1 * r[2] - l2 * r[1]) + (w1 * c2 - w2 * c1)
        Jdv_out[row + 1] = X[b, 4, 1] + (l2 * r[0] - l0 * r[2]) + (w2 * c0 - w0 * c2)
        Jdv_out[row + 2] = X[b, 4, 2] + (l0 * r[1] - l1 * r[0]) + (w0 * c1 - w1 * c0)
        hand = frame_hand[f] != 0
        if hand:
            Jdv_out[row + 3], Jdv_out[row + 4], Jdv_out[row + 5] = l0, l1, l2
        rows = 6 if hand else 3
        for j in range(nv):
            for i in range(rows):
                J_out[row + i, j] = 0.0
            if anc[b, j] != 0:
                if jt[j] == REVOLUTE:
                    t0, t1, t2 = pc[0] - o_W[j, 0], pc[1] - o_W[j, 1], pc[2] - o_W[j, 2]
                    J_out[row, j] = a_W[j, 1] * t2 - a_W[j, 2] * t1
                    J_out[row + 1, j] = a_W[j, 2] * t0 - a_W[j, 0] * t2
                    J_out[row + 2, j] = a_W[j, 0] * t1 - a_W[j, 1] * t0
                    if hand:
                        for i in range(3):
                            J_out[row + 3 + i, j] = a_W[j, i]
                else:
                    for i in range(3):
                        J_out[row + i, j] = a_W[j, i]
        row += rows


@numba.njit(cache=True)
def tree_kinematics_packed(x, mi, mf, out, dynamics=True):
    """tree_kinematics with the model and the outputs packed in flat arrays (numba checks
    each argument's type on every call, about 0.2 us an array): x = [q; v];
    mi = [nb, nv, nf, parent, jtype, qidx, anc, frame_body, frame_hand];
    mf = [R_PF, p_PF, R_MB, p_MB, axis, mass, p_Bcm, I_Bo, R_BQ, p_BQ, gravity];
    out = [p, R, J, Jdot_v, M, c] (see pack_outputs)."""
    nb, nv, nf = mi[0], mi[1], mi[2]
    o = 3
    parent = mi[o:o + nb]
    jtype = mi[o + nb:o + 2 * nb]
    qidx = mi[o + 2 * nb:o + 3 * nb]
    o += 3 * nb
    anc = mi[o:o + nb * nv].reshape((nb, nv))
    o += nb * nv
    frame_body = mi[o:o + nf]
    frame_hand = mi[o + nf:o + 2 * nf]
    m = 0
    for f in range(nf):
        m += 6 if frame_hand[f] != 0 else 3
    k = 0
    R_PF = mf[k:k + 9 * nb].reshape((nb, 3, 3))
    k += 9 * nb
    p_PF = mf[k:k + 3 * nb].reshape((nb, 3))
    k += 3 * nb
    R_MB = mf[k:k + 9 * nb].reshape((nb, 3, 3))
    k += 9 * nb
    p_MB = mf[k:k + 3 * nb].reshape((nb, 3))
    k += 3 * nb
    axis = mf[k:k + 3 * nb].reshape((nb, 3))
    k += 3 * nb
    mass = mf[k:k + nb]
    k += nb
    p_Bcm = mf[k:k + 3 * nb].reshape((nb, 3))
    k += 3 * nb
    I_Bo = mf[k:k + 9 * nb].reshape((nb, 3, 3))
    k += 9 * nb
    R_BQ = mf[k:k + 9 * nf].reshape((nf, 3, 3))
    k += 9 * nf
    p_BQ = mf[k:k + 3 * nf].reshape((nf, 3))
    k += 3 * nf
    gravity = mf[k:k + 3]
    j = 0
    p_out = out[j:j + 3 * nf].reshape((nf, 3))
    j += 3 * nf
    R_out = out[j:j + 9 * nf].reshape((nf, 3, 3))
    j += 9 * nf
    J_out = out[j:j + m * nv].reshape((m, nv))
    j += m * nv
    Jdv_out = out[j:j + m]
    j += m
    M_out = out[j:j + nv * nv].reshape((nv, nv))
    j += nv * nv
    c_out = out[j:j + nv]
    j += nv
    if out.shape[0] >= j + 2 * nv:  # room for the state after the outputs: copy it there
        out[j:j + 2 * nv] = x[:2 * nv]
    tree_kinematics(x[:nv], x[nv:2 * nv], parent, jtype, qidx, R_PF, p_PF, R_MB, p_MB, axis,
                    mass, p_Bcm, I_Bo, anc, frame_body, R_BQ, p_BQ, frame_hand, gravity,
                    p_out, R_out, J_out, Jdv_out, M_out, c_out, dynamics)


def pack_outputs(buffer, nf, m, nv):
    """Views (p, R, J, Jdot_v, M, c) into a flat buffer of output_size(nf, m, nv)."""
    shapes = [(nf, 3), (nf, 3, 3), (m, nv), (m,), (nv, nv), (nv,)]
    views, j = [], 0
    for shape in shapes:
        size = int(np.prod(shape))
        views.append(buffer[j:j + size].reshape(shape))
        j += size
    return views


def output_size(nf, m, nv):
    return nf * 12 + m * nv + m + nv * nv + nv


class UnsupportedTree(ValueError):
    """The plant has something tree_kinematics does not model."""


@dataclass
class TreeKinematics:
    """A plant's tree, packed for tree_kinematics_packed, and the contact frames."""

    mi: np.ndarray
    mf: np.ndarray
    frames: tuple
    nq: int
    m: int
    nf: int

    @staticmethod
    def from_plant(plant, frames, hand_flags, check_states=3, rtol=1e-9):
        """Reads the tree of `plant` (bodies in topological order, 1-DOF revolute or
        prismatic joints and welds), then compares every output with Drake's at random
        states; raises UnsupportedTree with the reason if anything differs."""
        model = _read_tree(plant, frames, hand_flags)
        if check_states:
            _check_against_drake(model, plant, frames, hand_flags, check_states, rtol)
        return model

    def new_buffer(self):
        """A flat output buffer and its views (p, R, J, Jdot_v, M, c)."""
        buffer = np.zeros(output_size(self.nf, self.m, self.nq))
        return buffer, pack_outputs(buffer, self.nf, self.m, self.nq)

    def compute_into(self, x, buffer):
        """Fills buffer (see new_buffer) at the state x = [q; v]."""
        tree_kinematics_packed(x, self.mi, self.mf, buffer)

    def compute(self, q, v):
        """(p (k, 3), R (k, 3, 3), J (m, nv), Jdot_v (m,), M, c) at the state (q, v)."""
        buffer, views = self.new_buffer()
        self.compute_into(np.concatenate([q, v]).astype(float), buffer)
        return views


def _read_tree(plant, frames, hand_flags) -> TreeKinematics:
    from pydrake.multibody.tree import BodyIndex

    nq, nv = plant.num_positions(), plant.num_velocities()
    if nq != nv:
        raise UnsupportedTree(f"num_positions {nq} != num_velocities {nv} "
                              "(only 1-DOF revolute/prismatic joints and welds)")
    world = plant.world_body().index()
    joint_of = {}
    for j in plant.GetJointIndices():
        joint = plant.get_joint(j)
        joint_of[joint.child_body().index()] = joint
    order, seen = [], {world}
    pending = [BodyIndex(i) for i in range(plant.num_bodies()) if BodyIndex(i) != world]
    while pending:  # topological order: a body after its parent
        progressed = False
        for b in list(pending):
            joint = joint_of.get(b)
            if joint is None:
                raise UnsupportedTree(f"body {plant.get_body(b).name()!r} has no inboard "
                                      "joint (a floating body)")
            if joint.parent_body().index() in seen:
                order.append(b)
                seen.add(b)
                pending.remove(b)
                progressed = True
        if not progressed:
            raise UnsupportedTree("the bodies do not form a tree rooted at the world")
    pos = {b: k for k, b in enumerate(order)}
    nb = len(order)
    parent = np.full(nb, -1, dtype=np.int64)
    jtype = np.zeros(nb, dtype=np.int64)
    qidx = np.zeros(nb, dtype=np.int64)
    R_PF, p_PF = np.zeros((nb, 3, 3)), np.zeros((nb, 3))
    R_MB, p_MB = np.zeros((nb, 3, 3)), np.zeros((nb, 3))
    axis = np.zeros((nb, 3))
    mass, p_Bcm, I_Bo = np.zeros(nb), np.zeros((nb, 3)), np.zeros((nb, 3, 3))
    for k, b in enumerate(order):
        body = plant.get_body(b)
        joint = joint_of[b]
        P = joint.parent_body().index()
        parent[k] = -1 if P == world else pos[P]
        kind = joint.type_name()
        if kind == "weld":
            jtype[k] = WELD
        elif kind == "revolute" and joint.num_velocities() == 1:
            jtype[k], axis[k] = REVOLUTE, joint.revolute_axis()
        elif kind == "prismatic" and joint.num_velocities() == 1:
            jtype[k], axis[k] = PRISMATIC, joint.translation_axis()
        else:
            raise UnsupportedTree(f"joint {joint.name()!r} of type {kind!r} "
                                  "(only revolute, prismatic and weld)")
        if jtype[k] != WELD:
            if joint.position_start() != joint.velocity_start():
                raise UnsupportedTree(f"joint {joint.name()!r}: position and velocity "
                                      "indices differ")
            qidx[k] = joint.velocity_start()
        X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        X_BM = joint.frame_on_child().GetFixedPoseInBodyFrame()
        X_MB = X_BM.inverse()
        R_PF[k], p_PF[k] = X_PF.rotation().matrix(), X_PF.translation()
        R_MB[k], p_MB[k] = X_MB.rotation().matrix(), X_MB.translation()
        M_BBo_B = body.default_spatial_inertia()
        mass[k] = M_BBo_B.get_mass()
        p_Bcm[k] = M_BBo_B.get_com()
        I_Bo[k] = M_BBo_B.CalcRotationalInertia().CopyToFullMatrix3()
    anc = np.zeros((nb, nv), dtype=np.bool_)
    for k in range(nb):
        a = k
        while a >= 0:
            if jtype[a] != WELD:
                anc[k, qidx[a]] = True
            a = parent[a]
    for actuator_index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(actuator_index)
        if actuator.default_reflected_inertia() != 0.0:
            raise UnsupportedTree(f"actuator {actuator.name()!r} has reflected inertia")
    frame_body = np.array([pos[f.body().index()] for f in frames], dtype=np.int64)
    R_BQ = np.array([f.GetFixedPoseInBodyFrame().rotation().matrix() for f in frames])
    p_BQ = np.array([f.GetFixedPoseInBodyFrame().translation() for f in frames])
    hands = np.array([bool(h) for h in hand_flags], dtype=np.bool_)
    gravity = np.array(plant.gravity_field().gravity_vector(), float)
    nf = len(frames)
    mi = np.concatenate([[nb, nv, nf], parent, jtype, qidx, anc.ravel().astype(np.int64),
                         frame_body, hands.astype(np.int64)]).astype(np.int64)
    mf = np.concatenate([a.ravel() for a in (R_PF, p_PF, R_MB, p_MB, axis, mass, p_Bcm,
                                             I_Bo, R_BQ, p_BQ, gravity)]).astype(float)
    m = int(sum(6 if h else 3 for h in hands))
    return TreeKinematics(mi, mf, tuple(frames), nv, m, nf)


def drake_kinematics(plant, context, frames, hand_flags):
    """The same quantities from Drake's own calls, in the paper's ordering."""
    from pydrake.multibody.tree import JacobianWrtVariable

    world = plant.world_frame()
    zero = np.zeros(3)
    nv = plant.num_velocities()
    m = sum(6 if h else 3 for h in hand_flags)
    p, R = np.zeros((len(frames), 3)), np.zeros((len(frames), 3, 3))
    J, Jdv = np.zeros((m, nv)), np.zeros(m)
    row = 0
    for i, (frame, hand) in enumerate(zip(frames, hand_flags)):
        X = frame.CalcPoseInWorld(context)
        p[i], R[i] = X.translation(), X.rotation().matrix()
        Jw = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, frame, zero,
                                               world, world)
        bias = plant.CalcBiasSpatialAcceleration(context, JacobianWrtVariable.kV, frame,
                                                 zero, world, world)
        J[row:row + 3] = Jw[3:]
        Jdv[row:row + 3] = bias.translational()
        if hand:
            J[row + 3:row + 6] = Jw[:3]
            Jdv[row + 3:row + 6] = bias.rotational()
        row += 6 if hand else 3
    M = plant.CalcMassMatrix(context)
    c = plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context)
    return p, R, J, Jdv, M, c


def _check_against_drake(model, plant, frames, hand_flags, states, rtol):
    rng = np.random.default_rng(12345)
    context = plant.CreateDefaultContext()
    names = ("contact positions", "contact rotations", "J", "Jdot v", "M", "c")
    for _ in range(states):
        q = rng.uniform(-np.pi, np.pi, model.nq)
        v = rng.uniform(-2.0, 2.0, model.nq)
        plant.SetPositionsAndVelocities(context, np.concatenate([q, v]))
        ours = model.compute(q, v)
        drake = drake_kinematics(plant, context, frames, hand_flags)
        for name, a, b in zip(names, ours, drake):
            scale = max(1.0, float(np.abs(b).max()))
            err = float(np.abs(a - b).max())
            if not err <= rtol * scale:
                raise UnsupportedTree(f"{name} differs from Drake's by {err:.3g} "
                                      f"(scale {scale:.3g}) at q = {np.round(q, 3).tolist()}")
