"""The abstract signals passed between the controller's systems, each one flat buffer in a
layout of systems/math/layout.py (so compiled code and Python read the same numbers)."""

from __future__ import annotations

import numpy as np

from systems.closed_chain import num_constraints
from systems.math.layout import ARM_KINEMATICS, GRASP_ESTIMATE, LayoutData
from systems.math.so3 import rotation_to_quaternion


class ArmKinematicsData(LayoutData):
    """q, v (nv,); p_contacts (n, 3) contact points in N, m; R_contacts (n, 3, 3) contact
    frame orientations R_NCi; J (m, nv), paper ordering; Jdot_v (m,), m/s^2 and rad/s^2;
    M (nv, nv), kg m^2; c (nv,), N m. `buffer`: all of them in layout.ARM_KINEMATICS."""

    LAYOUT = ARM_KINEMATICS
    POSITIONAL = ("q", "v", "p_contacts", "R_contacts", "J", "Jdot_v", "M", "c")

    @staticmethod
    def dims_of(fields):
        n = fields["p_contacts"].shape[0]
        m, nv = fields["J"].shape
        return {"n": n, "m": m, "nv": nv}

    @classmethod
    def empty(cls, contact_types, nv: int) -> "ArmKinematicsData":
        bound = ARM_KINEMATICS.bind(n=len(contact_types), m=num_constraints(contact_types),
                                    nv=nv)
        return cls.wrap(bound.new(), bound)

    @property
    def num_joints(self) -> int:
        return self.layout.shapes[ARM_KINEMATICS.names.index("q")][0]


class GraspEstimate(LayoutData):
    """R_NO (3, 3); p_NO (3,) m; r (n, 3) O -> contact i, in N, m; G (m, 6); ydot (6,)
    [v; w]; v_rel (n, 3) m/s; w_rel (n, 3) rad/s; quaternion (4,) wxyz of R_NO (computed
    from R_NO when built from fields without it). `buffer`: layout.GRASP_ESTIMATE."""

    LAYOUT = GRASP_ESTIMATE
    POSITIONAL = ("R_NO", "p_NO", "r", "G", "ydot", "v_rel", "w_rel", "quaternion")

    @staticmethod
    def dims_of(fields):
        return {"n": fields["r"].shape[0], "m": fields["G"].shape[0]}

    def complete_fields(self, given):
        if "quaternion" not in given:
            self.quaternion[:] = rotation_to_quaternion(np.ascontiguousarray(self.R_NO))

    @classmethod
    def empty(cls, contact_types) -> "GraspEstimate":
        bound = GRASP_ESTIMATE.bind(n=len(contact_types), m=num_constraints(contact_types))
        est = cls.wrap(bound.new(), bound)
        est.R_NO[:] = np.eye(3)
        est.quaternion[0] = 1.0
        return est
