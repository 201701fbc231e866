"""Compiled rigid-body kinematics and dynamics of a robot made of 1-DOF joints, for the
controller's hot path: contact poses, Jacobians J (eq. 5), bias accelerations Jdot qdot,
the inertia matrix M and c = C(q, qdot) qdot - tau_g(q) (eq. 16), in one call.

Why not Drake's own calls: each pydrake call costs a few microseconds of binding overhead,
and the eleven a tick needs (pose, Jacobian and bias acceleration per contact frame, M, the
bias term and gravity) cost about 50 us, most of the controller's budget at 2 kHz. Here the
same quantities come from one numba-compiled function (a few microseconds). Drake's own
calls are the other implementation of the same interface (systems/multibody/
drake_reference.py, ArmKinematics(backend="drake")); tests/test_multibody.py checks the two
against each other at random states.

The model is read from the MultibodyPlant once, by `CompiledTreeKinematics.from_plant`, at
the plant's DEFAULT parameters (masses, inertias, frame poses, gravity): a parameter changed
later in a Context is not seen. A plant it cannot model (a joint other than 1-DOF revolute,
prismatic or weld, nq != nv, a body without an inboard joint, reflected inertia) is refused
with UnsupportedPlant naming the reason.

The algorithms, all in the world frame W:
- forward kinematics along the tree: X_WB = X_WP X_PF X_FM(q) X_MB, with the velocities and
  the bias accelerations (qdd = 0) of each body origin by the forward recursion;
- point Jacobians from the joint axes a_j and origins o_j of the body's ancestors:
  revolute columns [a_j x (p - o_j); a_j], prismatic [a_j; 0];
- M = sum_b m_b Jc_b^T Jc_b + Jw_b^T I_b Jw_b (composite over bodies, COM Jacobians);
- C qdot = sum_b Jc_b^T m_b ac_b + Jw_b^T (I_b alpha_b + w_b x I_b w_b) (Newton-Euler about
  each COM with the bias accelerations), tau_g = sum_b Jc_b^T m_b g.
Outputs use the paper's ordering, [linear; angular] per hand, linear only per finger, in
the layout systems.math.layout.ARM_KINEMATICS (the state [q; v] is copied to its end).

Written with scalar indexing and tuples (systems.math.small_linalg): in numba every array
view (R[b], X[b, 0], ...) costs a reference-count update and every small array a heap
allocation, which cost more than the math in these loops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from systems.math.grasp import contact_rows
from systems.math.layout import (ARM_KINEMATICS, KIN_C, KIN_J, KIN_JDV, KIN_M, KIN_P, KIN_Q,
                                  KIN_R, KIN_V, BoundLayout, Layout, field)
from systems.math.small_linalg import add3, cross3, m33, mm3, mv3, scale3, sub3, v3
from systems.math.so3 import exp3
from systems.multibody import UnsupportedPlant

WELD, REVOLUTE, PRISMATIC = 0, 1, 2

# The packed model: one int64 array `mi` and one float array `mf`. mi starts with a header
# [nb, nv, nf, m, offsets of TREE_INTS' fields, of TREE_FLOATS' fields, of the output
# buffer's (ARM_KINEMATICS) fields]; compiled code cuts every array with layout.field.
_INT_FIELDS = [("parent", ("nb",)), ("jtype", ("nb",)), ("qidx", ("nb",)),
               ("anc", ("nb", "nv")), ("frame_body", ("nf",)), ("frame_hand", ("nf",))]
_FLOAT_FIELDS = [("R_PF", ("nb", 3, 3)), ("p_PF", ("nb", 3)), ("R_MB", ("nb", 3, 3)),
                 ("p_MB", ("nb", 3)), ("axis", ("nb", 3)), ("mass", ("nb",)),
                 ("p_Bcm", ("nb", 3)), ("I_Bo", ("nb", 3, 3)), ("R_BQ", ("nf", 3, 3)),
                 ("p_BQ", ("nf", 3)), ("gravity", (3,))]
H_NB, H_NV, H_NF, H_M = 0, 1, 2, 3
H_INTS = 4
H_FLOATS = H_INTS + 2 * (1 + len(_INT_FIELDS))
H_KIN = H_FLOATS + 2 * len(_FLOAT_FIELDS)
HEADER_SIZE = H_KIN + 2 * len(ARM_KINEMATICS.names)
TREE_INTS = Layout("tree model (integers)", [("header", (HEADER_SIZE,))] + _INT_FIELDS)
TREE_FLOATS = Layout("tree model (floats)", _FLOAT_FIELDS)
(TI_PARENT, TI_JTYPE, TI_QIDX, TI_ANC, TI_FRAME_BODY, TI_FRAME_HAND) = range(1, 7)
(TF_R_PF, TF_P_PF, TF_R_MB, TF_P_MB, TF_AXIS, TF_MASS, TF_P_BCM, TF_I_BO, TF_R_BQ, TF_P_BQ,
 TF_GRAVITY) = range(11)


@numba.njit(cache=True, inline="always")
def _store3(a, i, t):
    a[i, 0], a[i, 1], a[i, 2] = t[0], t[1], t[2]


@numba.njit(cache=True, inline="always")
def _store33(A, i, T):
    for r in range(3):
        A[i, r, 0], A[i, r, 1], A[i, r, 2] = T[3 * r], T[3 * r + 1], T[3 * r + 2]


@numba.njit(cache=True, inline="always")
def axis_rotation(a, angle):
    """R_FM of a revolute joint: the rotation by `angle` about the unit axis a, a row-major
    9-tuple (so3.exp3 of angle * a: the one Rodrigues formula)."""
    return exp3((angle * a[0], angle * a[1], angle * a[2]))


@numba.njit(cache=True)
def forward_kinematics(q, v, parent, jtype, qidx, R_PF, p_PF, R_MB, p_MB, axis,
                       R_WB, p_WB, w_WB, v_WB, al_WB, a_WB, a_W, o_W, jt):
    """Poses, velocities and bias accelerations (qdd = 0) of every body origin Bo in W,
    parent first: R_WB, p_WB, w_WB, v_WB, al_WB, a_WB (index nb: the world, at rest), and
    each dof's joint axis a_W, origin o_W (Mo) in W and joint type jt."""
    nb = parent.shape[0]
    for b in range(nb):
        P = parent[b] if parent[b] >= 0 else nb
        t, k = jtype[b], qidx[b]
        R_WP, p_WP = m33(R_WB, P), v3(p_WB, P)
        w_P, al_P = v3(w_WB, P), v3(al_WB, P)
        R_WF = mm3(R_WP, m33(R_PF, b))
        p_WM = add3(p_WP, mv3(R_WP, v3(p_PF, b)))
        R_WM = mm3(R_WF, axis_rotation(v3(axis, b), q[k])) if t == REVOLUTE else R_WF
        a = mv3(R_WF, v3(axis, b))  # the joint axis in W
        if t == PRISMATIC:
            p_WM = add3(p_WM, scale3(q[k], a))
        if t != WELD:
            _store3(a_W, k, a)
            _store3(o_W, k, p_WM)
            jt[k] = t
        # Mo as a point of P: v_P + w_P x d, a_P + al_P x d + w_P x (w_P x d), d = Mo - Po.
        d = sub3(p_WM, p_WP)
        w_x_d = cross3(w_P, d)
        v_M = add3(v3(v_WB, P), w_x_d)
        a_M = add3(add3(v3(a_WB, P), cross3(al_P, d)), cross3(w_P, w_x_d))
        w, al = w_P, al_P
        if t == REVOLUTE:  # w += a qd, al += (w_P x a) qd
            w = add3(w_P, scale3(v[k], a))
            al = add3(al_P, scale3(v[k], cross3(w_P, a)))
        elif t == PRISMATIC:  # v += a qd, a += 2 qd (w_P x a)
            v_M = add3(v_M, scale3(v[k], a))
            a_M = add3(a_M, scale3(2.0 * v[k], cross3(w_P, a)))
        # Bo from Mo: r = R_WM p_MB.
        _store33(R_WB, b, mm3(R_WM, m33(R_MB, b)))
        r = mv3(R_WM, v3(p_MB, b))
        w_x_r = cross3(w, r)
        _store3(p_WB, b, add3(p_WM, r))
        _store3(v_WB, b, add3(v_M, w_x_r))
        _store3(a_WB, b, add3(add3(a_M, cross3(al, r)), cross3(w, w_x_r)))
        _store3(w_WB, b, w)
        _store3(al_WB, b, al)


@numba.njit(cache=True)
def point_jacobian_columns(b, p, anc, jt, a_W, o_W, cols, Jv, Jw):
    """The Jacobian of the point p of body b, on the dofs that move b: its column jj is
    dof cols[jj], Jv[:, jj] = a_j x (p - o_j), Jw[:, jj] = a_j (revolute), Jv = a_j,
    Jw = 0 (prismatic). Returns the number of those dofs."""
    n = 0
    for j in range(anc.shape[1]):
        if anc[b, j] == 0:
            continue
        a = v3(a_W, j)
        if jt[j] == REVOLUTE:
            Jv[0, n], Jv[1, n], Jv[2, n] = cross3(a, sub3(p, v3(o_W, j)))
            Jw[0, n], Jw[1, n], Jw[2, n] = a
        else:
            Jv[0, n], Jv[1, n], Jv[2, n] = a
            Jw[0, n], Jw[1, n], Jw[2, n] = 0.0, 0.0, 0.0
        cols[n] = j
        n += 1
    return n


@numba.njit(cache=True, inline="always")
def _rotated_entry(RI, R, i, j):
    """(RI R^T)[i, j] for row-major 9-tuples."""
    return RI[3 * i] * R[3 * j] + RI[3 * i + 1] * R[3 * j + 1] + RI[3 * i + 2] * R[3 * j + 2]


@numba.njit(cache=True, inline="always")
def central_inertia_in_world(R_WB, I_Bo_B, m, r):
    """I_cm in W: R_WB I_Bo R_WB^T shifted from Bo to the COM, r = p_BoBcm in W
    (parallel-axis theorem, I_cm = I_Bo - m (r.r I - r r^T)); a row-major 9-tuple."""
    RI = mm3(R_WB, I_Bo_B)
    mrr = m * (r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    return (_rotated_entry(RI, R_WB, 0, 0) + m * r[0] * r[0] - mrr,
            _rotated_entry(RI, R_WB, 0, 1) + m * r[0] * r[1],
            _rotated_entry(RI, R_WB, 0, 2) + m * r[0] * r[2],
            _rotated_entry(RI, R_WB, 1, 0) + m * r[1] * r[0],
            _rotated_entry(RI, R_WB, 1, 1) + m * r[1] * r[1] - mrr,
            _rotated_entry(RI, R_WB, 1, 2) + m * r[1] * r[2],
            _rotated_entry(RI, R_WB, 2, 0) + m * r[2] * r[0],
            _rotated_entry(RI, R_WB, 2, 1) + m * r[2] * r[1],
            _rotated_entry(RI, R_WB, 2, 2) + m * r[2] * r[2] - mrr)


@numba.njit(cache=True)
def add_body_mass_matrix(M, cols, n, m, Jc, Jw, I_cm, IJw):
    """M += m Jc^T Jc + Jw^T I_cm Jw (upper triangle) on the body's dofs cols[:n]."""
    for jj in range(n):
        IJw[0, jj], IJw[1, jj], IJw[2, jj] = mv3(I_cm, (Jw[0, jj], Jw[1, jj], Jw[2, jj]))
    for aa in range(n):
        for bb in range(aa, n):
            s = 0.0
            for i in range(3):
                s += m * Jc[i, aa] * Jc[i, bb] + Jw[i, aa] * IJw[i, bb]
            M[cols[aa], cols[bb]] += s


@numba.njit(cache=True)
def add_body_bias_force(c, cols, n, m, Jc, Jw, I_cm, r, w, al, a_Bo, gravity):
    """c += Jc^T m (a_cm - g) + Jw^T (I_cm al + w x I_cm w): the body's share of
    C(q, v) v - tau_g, with a_cm = a_Bo + al x r + w x (w x r) its COM's bias acceleration
    (Newton-Euler about the COM)."""
    a_cm = add3(add3(a_Bo, cross3(al, r)), cross3(w, cross3(w, r)))
    force = scale3(m, sub3(a_cm, gravity))
    moment = add3(mv3(I_cm, al), cross3(w, mv3(I_cm, w)))
    for jj in range(n):
        s = 0.0
        for i in range(3):
            s += Jc[i, jj] * force[i] + Jw[i, jj] * moment[i]
        c[cols[jj]] += s


@numba.njit(cache=True)
def mass_matrix_and_bias(mass, p_Bcm, I_Bo, anc, gravity, R_WB, p_WB, w_WB, al_WB, a_WB,
                         a_W, o_W, jt, M, c, Jc, Jw, IJw, cols):
    """M (eq. 16) and c = C(q, v) v - tau_g(q), summed over the bodies from their COM
    Jacobians (module docstring), after forward_kinematics. Jc, Jw, IJw (3, nv), cols (nv):
    workspace."""
    nb, nv = anc.shape[0], anc.shape[1]
    M[:, :] = 0.0
    c[:] = 0.0
    g = (gravity[0], gravity[1], gravity[2])
    for b in range(nb):
        R = m33(R_WB, b)
        r = mv3(R, v3(p_Bcm, b))  # Bo to the COM, in W
        n = point_jacobian_columns(b, add3(v3(p_WB, b), r), anc, jt, a_W, o_W, cols, Jc, Jw)
        if n == 0:
            continue
        I_cm = central_inertia_in_world(R, m33(I_Bo, b), mass[b], r)
        add_body_mass_matrix(M, cols, n, mass[b], Jc, Jw, I_cm, IJw)
        add_body_bias_force(c, cols, n, mass[b], Jc, Jw, I_cm, r, v3(w_WB, b),
                            v3(al_WB, b), v3(a_WB, b), g)
    for i in range(nv):
        for j in range(i):
            M[i, j] = M[j, i]


@numba.njit(cache=True)
def contact_kinematics(frame_body, R_BQ, p_BQ, frame_hand, anc, R_WB, p_WB, w_WB, al_WB,
                       a_WB, a_W, o_W, jt, p_out, R_out, J_out, Jdv_out, Jv, Jw, cols):
    """Each contact frame Q's pose (p_out, R_out), Jacobian rows and bias acceleration
    (eq. 5): [v_Q; w_Q] (6 rows) for a hand, v_Q (3) for a finger, after
    forward_kinematics. Jv, Jw (3, nv), cols (nv): workspace."""
    nv = anc.shape[1]
    row = 0
    for f in range(frame_body.shape[0]):
        b = frame_body[f]
        R = m33(R_WB, b)
        r = mv3(R, v3(p_BQ, f))
        p = add3(v3(p_WB, b), r)
        _store3(p_out, f, p)
        _store33(R_out, f, mm3(R, m33(R_BQ, f)))
        w, al = v3(w_WB, b), v3(al_WB, b)
        a_Q = add3(add3(v3(a_WB, b), cross3(al, r)), cross3(w, cross3(w, r)))
        hand = frame_hand[f] != 0
        rows = 6 if hand else 3
        Jdv_out[row], Jdv_out[row + 1], Jdv_out[row + 2] = a_Q
        if hand:
            Jdv_out[row + 3], Jdv_out[row + 4], Jdv_out[row + 5] = al
        for j in range(nv):
            for i in range(rows):
                J_out[row + i, j] = 0.0
        n = point_jacobian_columns(b, p, anc, jt, a_W, o_W, cols, Jv, Jw)
        for jj in range(n):
            for i in range(3):
                J_out[row + i, cols[jj]] = Jv[i, jj]
                if hand:
                    J_out[row + 3 + i, cols[jj]] = Jw[i, jj]
        row += rows


@numba.njit(cache=True)
def tree_kinematics(q, v, parent, jtype, qidx, R_PF, p_PF, R_MB, p_MB, axis, mass, p_Bcm,
                    I_Bo, anc, frame_body, R_BQ, p_BQ, frame_hand, gravity,
                    p_out, R_out, J_out, Jdv_out, M_out, c_out, dynamics=True):
    """Fills p_out (k, 3), R_out (k, 3, 3), J_out (m, nv), Jdv_out (m,), M_out (nv, nv),
    c_out (nv,) for the k frames (body frame_body[i], pose R_BQ[i], p_BQ[i] in that body;
    frame_hand[i] nonzero: 6 rows, else 3). Bodies are in topological order (parent first;
    parent -1 is the world); anc[b, j] is nonzero when dof j moves body b. dynamics False
    skips M and c (the bushing law needs only the frames)."""
    nb, nv = parent.shape[0], v.shape[0]
    R_WB = np.zeros((nb + 1, 3, 3))
    for i in range(3):
        R_WB[nb, i, i] = 1.0
    motion = np.zeros((5, nb + 1, 3))  # p, w, v, alpha, a of each Bo (qdd = 0)
    p_WB, w_WB, v_WB, al_WB, a_WB = motion[0], motion[1], motion[2], motion[3], motion[4]
    joints = np.zeros((2, nv, 3))  # axis and origin of each dof in W
    a_W, o_W = joints[0], joints[1]
    jt = np.zeros(nv, dtype=np.int64)
    cols = np.empty(nv, dtype=np.int64)
    work = np.zeros((3, 3, nv))  # Jacobian columns: linear, angular, I Jw
    Jv, Jw, IJw = work[0], work[1], work[2]
    forward_kinematics(q, v, parent, jtype, qidx, R_PF, p_PF, R_MB, p_MB, axis,
                       R_WB, p_WB, w_WB, v_WB, al_WB, a_WB, a_W, o_W, jt)
    if dynamics:
        mass_matrix_and_bias(mass, p_Bcm, I_Bo, anc, gravity, R_WB, p_WB, w_WB, al_WB,
                             a_WB, a_W, o_W, jt, M_out, c_out, Jv, Jw, IJw, cols)
    else:
        M_out[:, :] = 0.0
        c_out[:] = 0.0
    contact_kinematics(frame_body, R_BQ, p_BQ, frame_hand, anc, R_WB, p_WB, w_WB, al_WB,
                       a_WB, a_W, o_W, jt, p_out, R_out, J_out, Jdv_out, Jv, Jw, cols)


@numba.njit(cache=True, inline="always")
def kinematics_offsets(mi):
    """The ARM_KINEMATICS offsets of the output buffer, from a packed model."""
    return mi[H_KIN:HEADER_SIZE]


@numba.njit(cache=True)
def tree_kinematics_packed(x, mi, mf, out, dynamics=True):
    """tree_kinematics with the model packed in flat arrays (numba checks each argument's
    type on every call, about 0.2 us an array; CompiledTreeKinematics.from_plant packs
    them): x = [q; v]; out: a buffer of the layout ARM_KINEMATICS, whose q and v get x."""
    nb, nv, nf, m = mi[H_NB], mi[H_NV], mi[H_NF], mi[H_M]
    io, fo, ko = mi[H_INTS:H_FLOATS], mi[H_FLOATS:H_KIN], kinematics_offsets(mi)
    field(out, ko, KIN_Q)[:] = x[:nv]
    field(out, ko, KIN_V)[:] = x[nv:2 * nv]
    tree_kinematics(
        x[:nv], x[nv:2 * nv], field(mi, io, TI_PARENT), field(mi, io, TI_JTYPE),
        field(mi, io, TI_QIDX), field(mf, fo, TF_R_PF).reshape((nb, 3, 3)),
        field(mf, fo, TF_P_PF).reshape((nb, 3)), field(mf, fo, TF_R_MB).reshape((nb, 3, 3)),
        field(mf, fo, TF_P_MB).reshape((nb, 3)), field(mf, fo, TF_AXIS).reshape((nb, 3)),
        field(mf, fo, TF_MASS), field(mf, fo, TF_P_BCM).reshape((nb, 3)),
        field(mf, fo, TF_I_BO).reshape((nb, 3, 3)), field(mi, io, TI_ANC).reshape((nb, nv)),
        field(mi, io, TI_FRAME_BODY), field(mf, fo, TF_R_BQ).reshape((nf, 3, 3)),
        field(mf, fo, TF_P_BQ).reshape((nf, 3)), field(mi, io, TI_FRAME_HAND),
        field(mf, fo, TF_GRAVITY), field(out, ko, KIN_P).reshape((nf, 3)),
        field(out, ko, KIN_R).reshape((nf, 3, 3)), field(out, ko, KIN_J).reshape((m, nv)),
        field(out, ko, KIN_JDV), field(out, ko, KIN_M).reshape((nv, nv)),
        field(out, ko, KIN_C), dynamics)


@dataclass(frozen=True, eq=False)
class CompiledTreeKinematics:
    """A plant's tree and contact frames, packed for tree_kinematics_packed.

    mi, mf: the packed model (int64, float); kinematics_layout: the output buffer's layout
    (ARM_KINEMATICS bound to n frames, m rows, nv dofs); hand_flags: 6 rows (hand) or 3
    (finger) per frame. Read at the plant's default parameters when built."""

    mi: np.ndarray
    mf: np.ndarray
    kinematics_layout: BoundLayout
    frame_names: tuple
    hand_flags: tuple

    @property
    def nv(self) -> int:
        return int(self.mi[H_NV])

    @property
    def m(self) -> int:
        return int(self.mi[H_M])

    @staticmethod
    def from_plant(plant, frames, hand_flags) -> "CompiledTreeKinematics":
        """Reads the tree of `plant` (bodies in topological order, 1-DOF revolute or
        prismatic joints and welds) and the contact `frames` (Frame objects of plant);
        raises UnsupportedPlant with the reason for anything else."""
        return _read_tree(plant, list(frames), [bool(h) for h in hand_flags])

    def new_buffer(self) -> np.ndarray:
        """A zeroed output buffer (kinematics_layout)."""
        return self.kinematics_layout.new()

    def compute_into(self, x, buffer, dynamics=True):
        """Fills buffer (kinematics_layout) at the state x = [q; v] (float64, contiguous)."""
        tree_kinematics_packed(x, self.mi, self.mf, buffer, dynamics)

    def compute(self, q, v):
        """(p (n, 3), R (n, 3, 3), J (m, nv), Jdot_v (m,), M, c) at the state (q, v)."""
        buffer = self.new_buffer()
        self.compute_into(np.concatenate([q, v]).astype(float), buffer)
        views = self.kinematics_layout.views(buffer)
        return tuple(views[k] for k in ("p_contacts", "R_contacts", "J", "Jdot_v", "M", "c"))


def _refuse(reason):
    return UnsupportedPlant("compiled tree kinematics", reason, "kinematics")


def _topological_bodies(plant):
    """(bodies parent first, body index -> its inboard joint)."""
    from pydrake.multibody.tree import BodyIndex

    world = plant.world_body().index()
    joint_of = {}
    for j in plant.GetJointIndices():
        joint = plant.get_joint(j)
        joint_of[joint.child_body().index()] = joint
    order, seen = [], {world}
    pending = [BodyIndex(i) for i in range(plant.num_bodies()) if BodyIndex(i) != world]
    while pending:
        progressed = False
        for b in list(pending):
            joint = joint_of.get(b)
            if joint is None:
                raise _refuse(f"body {plant.get_body(b).name()!r} has no inboard joint "
                              "(a floating body)")
            if joint.parent_body().index() in seen:
                order.append(b)
                seen.add(b)
                pending.remove(b)
                progressed = True
        if not progressed:
            raise _refuse("the bodies do not form a tree rooted at the world")
    return order, joint_of


def _joint_type(joint):
    """(type code, axis in F) of a supported joint; UnsupportedPlant otherwise."""
    kind = joint.type_name()
    if kind == "weld":
        return WELD, np.zeros(3)
    if kind == "revolute" and joint.num_velocities() == 1:
        return REVOLUTE, np.asarray(joint.revolute_axis(), float)
    if kind == "prismatic" and joint.num_velocities() == 1:
        return PRISMATIC, np.asarray(joint.translation_axis(), float)
    raise _refuse(f"joint {joint.name()!r} of type {kind!r} (only 1-DOF revolute, "
                  "prismatic and weld)")


def _read_bodies(plant, order, joint_of):
    """The per-body arrays of TREE_INTS and TREE_FLOATS, in the order `order`."""
    world = plant.world_body().index()
    pos = {b: k for k, b in enumerate(order)}
    nb = len(order)
    a = dict(parent=np.full(nb, -1, np.int64), jtype=np.zeros(nb, np.int64),
             qidx=np.zeros(nb, np.int64), R_PF=np.zeros((nb, 3, 3)), p_PF=np.zeros((nb, 3)),
             R_MB=np.zeros((nb, 3, 3)), p_MB=np.zeros((nb, 3)), axis=np.zeros((nb, 3)),
             mass=np.zeros(nb), p_Bcm=np.zeros((nb, 3)), I_Bo=np.zeros((nb, 3, 3)))
    for k, b in enumerate(order):
        joint = joint_of[b]
        P = joint.parent_body().index()
        a["parent"][k] = -1 if P == world else pos[P]
        a["jtype"][k], a["axis"][k] = _joint_type(joint)
        if a["jtype"][k] != WELD:
            if joint.position_start() != joint.velocity_start():
                raise _refuse(f"joint {joint.name()!r}: position and velocity indices "
                              "differ")
            a["qidx"][k] = joint.velocity_start()
        X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        if a["jtype"][k] == WELD:
            # A weld's own fixed pose X_FM (WeldFrames with a pose, a locked joint) folds
            # into X_PF: the forward pass treats a weld's F and M as one frame.
            X_PF = X_PF @ joint.X_FM()
        X_MB = joint.frame_on_child().GetFixedPoseInBodyFrame().inverse()
        a["R_PF"][k], a["p_PF"][k] = X_PF.rotation().matrix(), X_PF.translation()
        a["R_MB"][k], a["p_MB"][k] = X_MB.rotation().matrix(), X_MB.translation()
        M_BBo_B = plant.get_body(b).default_spatial_inertia()
        a["mass"][k] = M_BBo_B.get_mass()
        a["p_Bcm"][k] = M_BBo_B.get_com()
        a["I_Bo"][k] = M_BBo_B.CalcRotationalInertia().CopyToFullMatrix3()
    return a, pos


def _read_tree(plant, frames, hand_flags) -> CompiledTreeKinematics:
    nq, nv = plant.num_positions(), plant.num_velocities()
    if nq != nv:
        raise _refuse(f"num_positions {nq} != num_velocities {nv} (only 1-DOF "
                      "revolute/prismatic joints and welds)")
    for actuator_index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(actuator_index)
        if actuator.default_reflected_inertia() != 0.0:
            raise _refuse(f"actuator {actuator.name()!r} has reflected inertia")
    order, joint_of = _topological_bodies(plant)
    a, pos = _read_bodies(plant, order, joint_of)
    nb, nf = len(order), len(frames)
    anc = np.zeros((nb, nv), np.int64)
    for k in range(nb):
        b = k
        while b >= 0:
            if a["jtype"][b] != WELD:
                anc[k, a["qidx"][b]] = 1
            b = a["parent"][b]
    a["anc"] = anc
    a["frame_body"] = np.array([pos[f.body().index()] for f in frames], np.int64)
    a["frame_hand"] = np.array(hand_flags, np.int64)
    a["R_BQ"] = np.array([f.GetFixedPoseInBodyFrame().rotation().matrix() for f in frames])
    a["p_BQ"] = np.array([f.GetFixedPoseInBodyFrame().translation() for f in frames])
    a["gravity"] = np.array(plant.gravity_field().gravity_vector(), float)
    m = int(contact_rows(np.array(hand_flags, dtype=np.bool_))[1])
    ints = TREE_INTS.bind(nb=nb, nv=nv, nf=nf)
    floats = TREE_FLOATS.bind(nb=nb, nf=nf)
    kin = ARM_KINEMATICS.bind(n=nf, m=m, nv=nv)
    mi, mf = ints.new().astype(np.int64), floats.new()
    mi[:HEADER_SIZE] = np.concatenate([[nb, nv, nf, m], ints.offsets, floats.offsets,
                                       kin.offsets])
    for name in ints.names[1:]:
        ints.view(mi, name)[...] = a[name]
    for name in floats.names:
        floats.view(mf, name)[...] = a[name]
    return CompiledTreeKinematics(mi, mf, kin, tuple(f.name() for f in frames),
                                  tuple(hand_flags))
