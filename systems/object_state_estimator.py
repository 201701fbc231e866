"""ObjectStateEstimator: the object pose from the hands' kinematics and the object velocity
of eq. (19), as a controller sees them (no access to the true object).

Pose. Each contact frame C_i is held at its nominal place on the object (the bushing's
nominal relative pose is identity), so the grasp model gives the object pose from the
contact poses: for hands, each hand gives R_NO = R_NCi R_OCi^T and the estimate is their
chordal mean (projected back onto SO(3)); for fingers, which carry no orientation, R_NO is
the least-squares (Kabsch) fit of the model contact points p_OCi to the measured p_i.
The reference point O is then the mean of p_i - R_NO p_OCi.

Velocity, eq. (19): ydot_est = G^+ J qdot = G^+ xdot, with G = G(r_i), r_i = p_i - p_O
(eq. 4), ydot = [v; w] in N. The residual xdot - G ydot_est is the contacts' velocity
relative to a rigid object: its linear rows are v_rel_i of eq. (3), which feed the
2 w x v_rel_i term of h (READING-NOTES: left at zero it drives an internal shear).

Ports:
- input  ``arm_kinematics``: ArmKinematicsData (abstract).
- output ``object_pose_estimated``: [p_NO (m); quaternion wxyz of R_NO], 7.
- output ``object_velocity_estimated``: ydot_est = [v (m/s); w (rad/s)] in N, 6.
- output ``grasp_estimate``: GraspEstimate (abstract): R, p, r_i, G, ydot, v_rel, w_rel.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RotationMatrix
from pydrake.systems.framework import LeafSystem

from systems.arm_kinematics import ArmKinematicsData
from systems.closed_chain import (
    HAND,
    grasp_matrix,
    num_constraints,
    rigid_body_fit,
    split_contacts,
)
from systems.control_kernels import (
    BufferBacked,
    est_layout,
    est_size,
    est_views,
    estimate_kernel,
    kin_joints,
    run,
)
from systems.rotations import midpoint_rotation


class GraspEstimate(BufferBacked):
    """R_NO (3, 3); p_NO (3,) m; r (n, 3) O -> contact i, in N, m; G (m, 6); ydot (6,)
    [v; w]; v_rel (n, 3) m/s; w_rel (n, 3) rad/s; quaternion (4,) wxyz of R_NO (None
    when built from fields: computed on demand). `buffer`: the same as one flat array
    (control_kernels' layout), or None."""

    FIELDS = ("R_NO", "p_NO", "r", "G", "ydot", "v_rel", "w_rel", "quaternion")


def project_to_rotation(A) -> np.ndarray:
    """The rotation matrix nearest to A in the Frobenius norm."""
    U, _, Vt = np.linalg.svd(A)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def estimate_object_pose(p, R, p_OC, R_OC, contact_types):
    """(R_NO, p_NO) from contact positions p (n x 3), contact orientations R (n x 3 x 3)
    and the grasp model p_OC (n x 3), R_OC (n x 3 x 3)."""
    hands = [i for i, t in enumerate(contact_types) if t == HAND]
    if len(hands) == 2:
        a, b = hands
        R_NO = midpoint_rotation(R[a] @ R_OC[a].T, R[b] @ R_OC[b].T)
    elif hands:
        R_NO = project_to_rotation(sum(R[i] @ R_OC[i].T for i in hands))
    else:
        a = p_OC - p_OC.mean(axis=0)
        b = p - p.mean(axis=0)
        R_NO = project_to_rotation(b.T @ a)
    p_NO = (p - p_OC @ R_NO.T).sum(axis=0) * (1.0 / len(p))
    return R_NO, p_NO


class ObjectStateEstimator(LeafSystem):
    def __init__(self, p_OC, R_OC, contact_types):
        super().__init__()
        self._p_OC = np.asarray(p_OC, float)
        self._R_OC = np.asarray(R_OC, float)
        self._types = tuple(contact_types)
        n = len(self._types)
        if self._p_OC.shape != (n, 3) or self._R_OC.shape != (n, 3, 3):
            raise ValueError(
                f"grasp model shapes p_OC {self._p_OC.shape}, R_OC {self._R_OC.shape}; "
                f"expected ({n}, 3) and ({n}, 3, 3) for {n} contacts")
        self._m = num_constraints(self._types)
        self._dims = np.array([n, self._m] + [t == HAND for t in self._types],
                              dtype=np.int64)
        self.arm_kinematics_input = self.DeclareAbstractInputPort(
            "arm_kinematics", AbstractValue.Make(ArmKinematicsData(*([None] * 8))))
        # The output port's own cache holds the estimate (no separate cache entry: one
        # Python callback less per tick).
        self.grasp_estimate_output = self.DeclareAbstractOutputPort(
            "grasp_estimate", lambda: AbstractValue.Make(self._empty()),
            self._calc_estimate,
            prerequisites_of_calc={self.arm_kinematics_input.ticket()})
        self._estimate = self.grasp_estimate_output
        deps = {self.grasp_estimate_output.cache_entry().ticket()}
        self.object_pose_output = self.DeclareVectorOutputPort(
            "object_pose_estimated", 7, self._calc_pose, prerequisites_of_calc=deps)
        self.object_velocity_output = self.DeclareVectorOutputPort(
            "object_velocity_estimated", 6, self._calc_velocity, prerequisites_of_calc=deps)

    def _empty(self):
        n = len(self._types)
        est = np.zeros(est_size(n, self._m))
        views = est_views(est, n, self._m)
        views[0][:] = np.eye(3)
        return GraspEstimate(*views, buffer=est)

    def compute(self, kin: ArmKinematicsData) -> GraspEstimate:
        """The estimate for one sample: the compiled kernel on a buffer-backed input,
        else (or when the kernel declines a sample) compute_reference."""
        buf = kin.buffer
        n = len(self._types)
        nv = None if buf is None else kin_joints(n, self._m, buf.shape[0])
        if nv is not None:
            est = np.empty(est_size(n, self._m))
            if run(estimate_kernel, buf, est, self._dims, nv, self._p_OC, self._R_OC):
                return GraspEstimate.from_buffer(est, est_layout(n, self._m))
        return self.compute_reference(kin)

    def compute_reference(self, kin: ArmKinematicsData) -> GraspEstimate:
        """The plain-numpy estimate (the readable reference the kernel is tested against)."""
        R_NO, p_NO = estimate_object_pose(
            kin.p_contacts, kin.R_contacts, self._p_OC, self._R_OC, self._types)
        r = kin.p_contacts - p_NO
        G = grasp_matrix(r, self._types)
        ydot, residual = rigid_body_fit(G, kin.J @ kin.v)
        v_rel, w_rel = split_contacts(residual, self._types)
        quat = RotationMatrix(R_NO).ToQuaternion().wxyz()
        est = np.concatenate([R_NO.ravel(), p_NO, r.ravel(), G.ravel(), ydot,
                              v_rel.ravel(), w_rel.ravel(), quat])
        return GraspEstimate.from_buffer(est, est_layout(len(self._types), self._m))

    def _calc_estimate(self, context, value):
        value.set_value(self.compute(self.arm_kinematics_input.Eval(context)))

    def _calc_pose(self, context, output):
        est = self._estimate.Eval(context)
        quat = est.quaternion
        if quat is None:
            quat = RotationMatrix(est.R_NO).ToQuaternion().wxyz()
        output.SetFromVector(np.concatenate([est.p_NO, quat]))

    def _calc_velocity(self, context, output):
        output.SetFromVector(self._estimate.Eval(context).ydot)
