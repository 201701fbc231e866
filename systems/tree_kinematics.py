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


@numba.njit(cache=True, inline="always")
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@numba.njit(cache=True)
def _axis_rotation(axis, angle, R):
    x, y, z = axis[0], axis[1], axis[2]
    c, s = np.cos(angle), np.sin(angle)
    t = 1.0 - c
    R[0, 0] = c + t * x * x
    R[0, 1] = t * x * y - s * z
    R[0, 2] = t * x * z + s * y
    R[1, 0] = t * x * y + s * z
    R[1, 1] = c + t * y * y
    R[1, 2] = t * y * z - s * x
    R[2, 0] = t * x * z - s * y
    R[2, 1] = t * y * z + s * x
    R[2, 2] = c + t * z * z


@numba.njit(cache=True, inline="always")
def _mv(R, x, out):
    """out = R x for 3 x 3 R (explicit: BLAS calls on 3 x 3 cost more than the math)."""
    for i in range(3):
        out[i] = R[i, 0] * x[0] + R[i, 1] * x[1] + R[i, 2] * x[2]


@numba.njit(cache=True, inline="always")
def _mm(A, B, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@numba.njit(cache=True)
def tree_kinematics(q, v, parent, jtype, qidx, R_PF, p_PF, R_MB, p_MB, axis, mass, p_Bcm,
                    I_Bo, anc, frame_body, R_BQ, p_BQ, frame_hand, gravity,
                    p_out, R_out, J_out, Jdv_out, M_out, c_out):
    """Fills p_out (k, 3), R_out (k, 3, 3), J_out (m, nv), Jdv_out (m,), M_out (nv, nv),
    c_out (nv,) for the k frames (body frame_body[i], pose R_BQ[i], p_BQ[i] in that body;
    frame_hand[i] true: 6 rows, else 3). Bodies are in topological order (parent first;
    parent -1 is the world); anc[b, j] is true when dof j moves body b."""
    nb = parent.shape[0]
    nv = v.shape[0]
    # Per body: R_WB, p_WB, w, v of Bo, and the bias (qdd = 0) alpha, a of Bo.
    R_WB = np.empty((nb + 1, 3, 3))
    X = np.zeros((nb + 1, 5, 3))  # rows: p, w, v, alpha, a; index nb is the world
    R_WB[nb] = np.eye(3)
    a_W = np.zeros((nv, 3))  # joint axis in W, by dof
    o_W = np.zeros((nv, 3))  # joint origin (Mo) in W, by dof
    jt = np.zeros(nv, dtype=np.int64)
    R_FM = np.empty((3, 3))
    R_WF = np.empty((3, 3))
    R_WM = np.empty((3, 3))
    t3 = np.empty(3)
    u3 = np.empty(3)
    d = np.empty(3)
    aw = np.empty(3)
    p_WM = np.empty(3)
    v_M = np.empty(3)
    a_M = np.empty(3)
    w = np.empty(3)
    al = np.empty(3)
    r = np.empty(3)
    for b in range(nb):
        P = parent[b] if parent[b] >= 0 else nb
        R_WP = R_WB[P]
        p_WP, w_P, v_P, al_P, a_P = X[P, 0], X[P, 1], X[P, 2], X[P, 3], X[P, 4]
        _mm(R_WP, R_PF[b], R_WF)
        _mv(R_WP, p_PF[b], t3)
        t = jtype[b]
        k = qidx[b]
        for i in range(3):
            p_WM[i] = p_WP[i] + t3[i]
            w[i] = w_P[i]
            al[i] = al_P[i]
        if t == REVOLUTE:
            _axis_rotation(axis[b], q[k], R_FM)
            _mm(R_WF, R_FM, R_WM)
        else:
            R_WM[:, :] = R_WF
        if t != WELD:
            _mv(R_WF, axis[b], aw)
            if t == PRISMATIC:
                for i in range(3):
                    p_WM[i] += aw[i] * q[k]
            for i in range(3):
                a_W[k, i] = aw[i]
                o_W[k, i] = p_WM[i]
            jt[k] = t
        # Velocity and bias acceleration of Mo, as a point of P, then the joint's own terms.
        for i in range(3):
            d[i] = p_WM[i] - p_WP[i]
        _cross(w_P, d, t3)
        _cross(w_P, t3, u3)
        _cross(al_P, d, t3)
        for i in range(3):
            v_M[i] = v_P[i]
            a_M[i] = a_P[i] + t3[i] + u3[i]
        _cross(w_P, d, t3)
        for i in range(3):
            v_M[i] += t3[i]
        if t == REVOLUTE:
            _cross(w_P, aw, t3)
            for i in range(3):
                w[i] += aw[i] * v[k]
                al[i] += t3[i] * v[k]
        elif t == PRISMATIC:
            _cross(w_P, aw, t3)
            for i in range(3):
                v_M[i] += aw[i] * v[k]
                a_M[i] += 2.0 * v[k] * t3[i]
        _mm(R_WM, R_MB[b], R_WB[b])
        _mv(R_WM, p_MB[b], r)
        _cross(w, r, t3)
        _cross(w, t3, u3)
        for i in range(3):
            X[b, 0, i] = p_WM[i] + r[i]
            X[b, 2, i] = v_M[i] + t3[i]
        _cross(al, r, t3)
        for i in range(3):
            X[b, 4, i] = a_M[i] + t3[i] + u3[i]
            X[b, 1, i] = w[i]
            X[b, 3, i] = al[i]

    # M, C qdot and gravity from each body's COM Jacobian.
    M_out[:, :] = 0.0
    c_out[:] = 0.0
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
    for b in range(nb):
        m = mass[b]
        R = R_WB[b]
        _mv(R, p_Bcm[b], rc)
        n = 0
        for j in range(nv):
            if anc[b, j]:
                cols[n] = j
                n += 1
        if n == 0:
            continue
        for i in range(3):
            pc[i] = X[b, 0, i] + rc[i]
        for jj in range(n):
            j = cols[jj]
            if jt[j] == REVOLUTE:
                for i in range(3):
                    t3[i] = pc[i] - o_W[j, i]
                _cross(a_W[j], t3, u3)
                for i in range(3):
                    Jc[i, jj] = u3[i]
                    Jw[i, jj] = a_W[j, i]
            else:
                for i in range(3):
                    Jc[i, jj] = a_W[j, i]
                    Jw[i, jj] = 0.0
        # Rotational inertia about the COM, in W (parallel-axis from Bo).
        _mm(R, I_Bo[b], RI)
        rr = rc[0] * rc[0] + rc[1] * rc[1] + rc[2] * rc[2]
        for i in range(3):
            for j in range(3):
                I_cm[i, j] = (RI[i, 0] * R[j, 0] + RI[i, 1] * R[j, 1] + RI[i, 2] * R[j, 2]
                              + m * rc[i] * rc[j])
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
        wb = X[b, 1]
        alb = X[b, 3]
        _cross(wb, rc, t3)
        _cross(wb, t3, u3)
        _cross(alb, rc, t3)
        for i in range(3):
            force[i] = m * (X[b, 4, i] + t3[i] + u3[i] - gravity[i])
        _mv(I_cm, wb, t3)
        _cross(wb, t3, u3)
        _mv(I_cm, alb, t3)
        for i in range(3):
            moment[i] = t3[i] + u3[i]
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
        R = R_WB[b]
        _mv(R, p_BQ[f], r)
        for i in range(3):
            pc[i] = X[b, 0, i] + r[i]
            p_out[f, i] = pc[i]
        _mm(R, R_BQ[f], R_out[f])
        wb = X[b, 1]
        _cross(wb, r, t3)
        _cross(wb, t3, u3)
        _cross(X[b, 3], r, t3)
        hand = frame_hand[f]
        for i in range(3):
            Jdv_out[row + i] = X[b, 4, i] + t3[i] + u3[i]
            if hand:
                Jdv_out[row + 3 + i] = X[b, 3, i]
        rows = 6 if hand else 3
        for j in range(nv):
            for i in range(rows):
                J_out[row + i, j] = 0.0
            if anc[b, j]:
                if jt[j] == REVOLUTE:
                    for i in range(3):
                        t3[i] = pc[i] - o_W[j, i]
                    _cross(a_W[j], t3, u3)
                    for i in range(3):
                        J_out[row + i, j] = u3[i]
                        if hand:
                            J_out[row + 3 + i, j] = a_W[j, i]
                else:
                    for i in range(3):
                        J_out[row + i, j] = a_W[j, i]
        row += rows


@numba.njit(cache=True)
def tree_kinematics_packed(x, mi, mf, out):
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
    anc = mi[o:o + nb * nv].reshape((nb, nv)) != 0
    o += nb * nv
    frame_body = mi[o:o + nf]
    frame_hand = mi[o + nf:o + 2 * nf] != 0
    m = 0
    for f in range(nf):
        m += 6 if frame_hand[f] else 3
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
                    p_out, R_out, J_out, Jdv_out, M_out, c_out)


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
