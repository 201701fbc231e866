"""ObjectStateEstimator: the object pose from the hands' kinematics and the object velocity
of eq. (19), as a controller sees them (no access to the true object).

Pose: each contact frame C_i is held at its nominal place on the object, so R_NO follows
from the contact orientations (two hands: the geodesic midpoint of R_NCi R_OCi^T; fingers,
which carry no orientation: the Kabsch fit of the model points p_OCi to the measured p_i);
O is the mean of p_i - R_NO p_OCi (math.estimation.object_pose_from_contacts).

Velocity, eq. (19): ydot_est = G^+ J qdot, G = G(r_i), r_i = p_i - p_O (eq. 4), ydot =
[v; w] in N. The residual xdot - G ydot_est is the contacts' velocity relative to a rigid
object: its linear rows are v_rel_i of eq. (3), which feed the 2 w x v_rel_i term of h
(left at zero it drives an internal shear).

One call a tick: math.estimation.estimate_grasp, into the output port's own cache.

Ports:
- input  ``arm_kinematics``: ArmKinematicsData (abstract).
- output ``grasp_estimate``: GraspEstimate (abstract): R_NO, p_NO, r_i, G, ydot, v_rel,
  w_rel, quaternion.
- output ``object_pose_estimated``: [p_NO (m); quaternion wxyz of R_NO], 7.
- output ``object_velocity_estimated``: ydot_est = [v (m/s); w (rad/s)] in N, 6.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue

from systems.leaf_system import WitnessFreeLeafSystem
from systems.closed_chain import hand_flags, num_constraints
from systems.math.estimation import estimate_grasp, object_pose_from_contacts
from systems.math.layout import GRASP_ESTIMATE
from systems.signals import ArmKinematicsData, GraspEstimate  # noqa: F401 (re-exported)


def estimate_object_pose(p, R, p_OC, R_OC, contact_types):
    """(R_NO, p_NO) from contact positions p (n, 3), orientations R (n, 3, 3; ignored for
    fingers) and the grasp model p_OC (n, 3), R_OC (n, 3, 3)."""
    n = len(contact_types)
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    as_rotations = lambda A: np.ascontiguousarray(eye if A is None else A, float)  # noqa
    return object_pose_from_contacts(np.ascontiguousarray(p, float), as_rotations(R),
                                     np.ascontiguousarray(p_OC, float), as_rotations(R_OC),
                                     hand_flags(contact_types))


def checked_grasp_model(p_OC, R_OC, contact_types) -> tuple[np.ndarray, np.ndarray]:
    """(p_OC (n, 3), R_OC (n, 3, 3)) as contiguous float arrays: each contact frame's pose
    in the object frame O; ValueError naming the shapes unless they fit the n contacts."""
    p_OC, R_OC = np.ascontiguousarray(p_OC, float), np.ascontiguousarray(R_OC, float)
    n = len(tuple(contact_types))
    if p_OC.shape != (n, 3) or R_OC.shape != (n, 3, 3):
        raise ValueError(f"grasp model shapes p_OC {p_OC.shape}, R_OC {R_OC.shape}; "
                         f"expected ({n}, 3) and ({n}, 3, 3) for {n} contacts")
    return p_OC, R_OC


class ObjectStateEstimator(WitnessFreeLeafSystem):
    """Estimates the object's pose and twist (19) from the arm kinematics (module doc)."""

    def __init__(self, p_OC, R_OC, contact_types):
        super().__init__()
        self._p_OC, self._R_OC = checked_grasp_model(p_OC, R_OC, contact_types)
        self._types = tuple(contact_types)
        n = len(self._types)
        self._hand = hand_flags(self._types)
        self._layout = GRASP_ESTIMATE.bind(n=n, m=num_constraints(self._types))
        self._pose = slice(self._layout.slice("p_NO").start, self._layout.slice("quaternion").stop)
        self._ydot = self._layout.slice("ydot")
        self.arm_kinematics_input = self.DeclareAbstractInputPort(
            "arm_kinematics", AbstractValue.Make(ArmKinematicsData.empty(self._types, 1)))
        # The output port's own cache holds the estimate (one Python callback a tick).
        self.grasp_estimate_output = self.DeclareAbstractOutputPort(
            "grasp_estimate", lambda: AbstractValue.Make(self.empty_estimate()),
            self._calc_estimate,
            prerequisites_of_calc={self.arm_kinematics_input.ticket()})
        deps = {self.grasp_estimate_output.cache_entry().ticket()}
        self.object_pose_output = self.DeclareVectorOutputPort(
            "object_pose_estimated", 7, self._calc_pose, prerequisites_of_calc=deps)
        self.object_velocity_output = self.DeclareVectorOutputPort(
            "object_velocity_estimated", 6, self._calc_velocity, prerequisites_of_calc=deps)

    def empty_estimate(self) -> GraspEstimate:
        return GraspEstimate.empty(self._types)

    def compute(self, kin: ArmKinematicsData) -> GraspEstimate:
        """The estimate for one sample (what the output port holds)."""
        # A new buffer each tick: a context's clone shares Python values, so values are
        # replaced, never written in place.
        est = GraspEstimate.wrap(self._layout.new(), self._layout)
        estimate_grasp(kin.buffer, kin.layout.offsets, est.buffer, self._layout.offsets,
                       self._hand, kin.num_joints, self._p_OC, self._R_OC)
        return est

    def _calc_estimate(self, context, value):
        value.set_value(self.compute(self.arm_kinematics_input.Eval(context)))

    def _calc_pose(self, context, output):
        output.SetFromVector(self.grasp_estimate_output.Eval(context).buffer[self._pose])

    def _calc_velocity(self, context, output):
        output.SetFromVector(self.grasp_estimate_output.Eval(context).buffer[self._ydot])
