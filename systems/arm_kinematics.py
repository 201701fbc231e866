"""ArmKinematics: the robot quantities that every controller-side system needs, once per tick.

From the measured joint state (q, qdot) and the controller's own arm-only model it computes,
in the paper's ordering (linear before angular, ground frame N, contact point as the point):

- p_i, R_i: position and orientation of each contact frame (hand tip or fingertip);
- J (eq. 5): the stacked contact Jacobians, rows [v_i; w_i] for a hand, v_i for a finger;
- Jdot qdot (eq. 5): the matching velocity-product (bias) accelerations;
- M (eq. 16): the joint-space inertia matrix;
- c (eq. 16): Coriolis, centripetal and gravity forces, c = C(q, qdot) qdot - tau_g(q)
  (Drake writes M vdot + C v = tau_g + tau, so c = CalcBiasTerm - CalcGravityGeneralizedForces).

Drake returns spatial vectors as [angular; linear]; they are reordered here, once.

Ports:
- input  ``arm_state_measured``: [q; qdot] of the robot (rad, rad/s), nq + nv.
- output ``arm_kinematics``: an ArmKinematicsData (abstract), depends on that input only.
- output ``contact_positions``: p_i stacked (m, frame N), for logging.

The quantities come from systems/tree_kinematics.py (one compiled call, checked against
Drake's own computation of each of them when the system is built); a robot that module
cannot model uses Drake's calls instead, through a scratch context of the controller plant
held in a cache entry (STYLE pattern 3), never a member context. `backend` says which.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from systems.closed_chain import HAND, num_constraints
from systems.control_kernels import BufferBacked, kin_layout, kin_size
from systems.faults import check_finite
from systems.plant_scratch import declare_plant_scratch
from systems.tree_kinematics import TreeKinematics, UnsupportedTree, drake_kinematics


class ArmKinematicsData(BufferBacked):
    """q, v; p_contacts (n, 3) contact points in N, m; R_contacts (n, 3, 3) contact frame
    orientations R_NCi; J (m, nv), paper ordering; Jdot_v (m,), m/s^2 and rad/s^2;
    M (nv, nv), kg m^2; c (nv,), N m. `buffer`: the same as one flat array
    (control_kernels' layout), or None."""

    FIELDS = ("q", "v", "p_contacts", "R_contacts", "J", "Jdot_v", "M", "c")


class ArmKinematics(LeafSystem):
    def __init__(self, controller_plant, contact_frame_names, contact_types,
                 backend="compiled"):
        super().__init__()
        if backend not in ("compiled", "drake"):
            raise ValueError(f"unknown backend {backend!r}; expected 'compiled' or 'drake'")
        self._plant = controller_plant
        if len(contact_frame_names) != len(contact_types):
            raise ValueError(
                f"{len(contact_frame_names)} contact frames for {len(contact_types)} contact types"
            )
        self._frames = [controller_plant.GetFrameByName(n) for n in contact_frame_names]
        self._types = tuple(contact_types)
        self._world = controller_plant.world_frame()
        nq, nv = controller_plant.num_positions(), controller_plant.num_velocities()
        self._nq, self._nv = nq, nv
        self._m = num_constraints(self._types)
        self._hands = [t == HAND for t in self._types]
        self._tree = None
        self.unsupported_reason = None
        if backend == "compiled":
            try:
                self._tree = TreeKinematics.from_plant(controller_plant, self._frames,
                                                       self._hands)
            except UnsupportedTree as e:
                self.unsupported_reason = str(e)
        self.backend = "compiled" if self._tree is not None else "drake"
        self._size = kin_size(len(self._types), self._m, nv)
        self.arm_state_input = self.DeclareVectorInputPort("arm_state_measured", nq + nv)
        self._scratch = declare_plant_scratch(self, controller_plant, self.arm_state_input,
                                              "arm_state_measured")
        self.arm_kinematics_output = self.DeclareAbstractOutputPort(
            "arm_kinematics",
            alloc=lambda: AbstractValue.Make(self.empty_data()),
            calc=self._calc_kinematics,
            prerequisites_of_calc={self.arm_state_input.ticket()},
        )
        self.contact_positions_output = self.DeclareVectorOutputPort(
            "contact_positions", 3 * len(self._types),
            lambda c, o: o.SetFromVector(
                self.arm_kinematics_output.Eval(c).buffer[:3 * len(self._types)]),
            prerequisites_of_calc={self.arm_kinematics_output.cache_entry().ticket()},
        )

    @property
    def contact_types(self):
        return self._types

    def empty_data(self) -> ArmKinematicsData:
        return self._wrap(np.zeros(self._size))

    def _wrap(self, buf) -> ArmKinematicsData:
        # kin_layout orders (p, R, J, Jdot_v, M, c, q, v); FIELDS start with q, v.
        p, R, J, Jdv, M, c, q, v = kin_layout(len(self._types), self._m, self._nv)
        return ArmKinematicsData.from_buffer(buf, (q, v, p, R, J, Jdv, M, c))

    @property
    def uses_scratch(self) -> bool:
        """True when the quantities come from Drake's calls (needs a plant context)."""
        return self._tree is None

    def compute(self, x, plant_context=None) -> ArmKinematicsData:
        """The kinematics at the measured state x = [q; qdot]; plant_context (a context of
        the controller plant already at x) is needed only when uses_scratch."""
        buf = np.empty(self._size)
        nv = self._nv
        if self._tree is not None:
            self._tree.compute_into(x, buf)  # also copies x to the buffer's end
            return self._wrap(buf)
        else:
            data = self._wrap(buf)
            (data.p_contacts[:], data.R_contacts[:], data.J[:], data.Jdot_v[:], data.M[:],
             data.c[:]) = drake_kinematics(self._plant, plant_context, self._frames,
                                           self._hands)
        buf[self._size - 2 * nv:] = x
        return self._wrap(buf)

    def _calc_kinematics(self, context, output):
        x = check_finite("arm_state_measured", context, self.arm_state_input.Eval(context))
        output.set_value(self.compute(x, None if self._tree is not None
                                      else self._scratch.Eval(context)))
