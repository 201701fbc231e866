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

Plant math goes through a scratch context of the controller plant held in a cache entry
(STYLE pattern 3), never a member context.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from systems.closed_chain import CONTACT_SIZE, HAND, num_constraints
from systems.plant_scratch import declare_plant_scratch


@dataclass
class ArmKinematicsData:
    q: np.ndarray
    v: np.ndarray
    p_contacts: np.ndarray  # (n, 3) contact points in N, m
    R_contacts: np.ndarray  # (n, 3, 3) contact frame orientations R_NCi
    J: np.ndarray  # (m, nv), paper ordering
    Jdot_v: np.ndarray  # (m,), m/s^2 and rad/s^2
    M: np.ndarray  # (nv, nv), kg m^2
    c: np.ndarray  # (nv,), N m


class ArmKinematics(LeafSystem):
    def __init__(self, controller_plant, contact_frame_names, contact_types):
        super().__init__()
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
        self.arm_state_input = self.DeclareVectorInputPort("arm_state_measured", nq + nv)
        self._scratch = declare_plant_scratch(self, controller_plant, self.arm_state_input,
                                              "arm_state_measured")
        self.arm_kinematics_output = self.DeclareAbstractOutputPort(
            "arm_kinematics",
            alloc=lambda: AbstractValue.Make(self.empty_data()),
            calc=self._calc_kinematics,
            prerequisites_of_calc={self._scratch.ticket()},
        )
        self.contact_positions_output = self.DeclareVectorOutputPort(
            "contact_positions", 3 * len(self._types),
            lambda c, o: o.SetFromVector(
                self.arm_kinematics_output.Eval(c).p_contacts.ravel()),
            prerequisites_of_calc={self._scratch.ticket()},
        )

    @property
    def contact_types(self):
        return self._types

    def empty_data(self) -> ArmKinematicsData:
        n, m, nv = len(self._types), self._m, self._nv
        return ArmKinematicsData(
            q=np.zeros(self._nq), v=np.zeros(nv), p_contacts=np.zeros((n, 3)),
            R_contacts=np.zeros((n, 3, 3)), J=np.zeros((m, nv)), Jdot_v=np.zeros(m),
            M=np.zeros((nv, nv)), c=np.zeros(nv))

    def _calc_kinematics(self, context, output):
        plant = self._plant
        pc = self._scratch.Eval(context)
        x = self.arm_state_input.Eval(context)
        data = self.empty_data()
        data.q[:] = x[: self._nq]
        data.v[:] = x[self._nq:]
        row = 0
        zero = np.zeros(3)
        for i, (frame, kind) in enumerate(zip(self._frames, self._types)):
            X = frame.CalcPoseInWorld(pc)
            data.p_contacts[i] = X.translation()
            data.R_contacts[i] = X.rotation().matrix()
            Jw = plant.CalcJacobianSpatialVelocity(
                pc, JacobianWrtVariable.kV, frame, zero, self._world, self._world)
            bias = plant.CalcBiasSpatialAcceleration(
                pc, JacobianWrtVariable.kV, frame, zero, self._world, self._world)
            data.J[row:row + 3] = Jw[3:]
            data.Jdot_v[row:row + 3] = bias.translational()
            if kind == HAND:
                data.J[row + 3:row + 6] = Jw[:3]
                data.Jdot_v[row + 3:row + 6] = bias.rotational()
            row += CONTACT_SIZE[kind]
        data.M[:] = plant.CalcMassMatrix(pc)
        data.c[:] = plant.CalcBiasTerm(pc) - plant.CalcGravityGeneralizedForces(pc)
        output.set_value(data)
