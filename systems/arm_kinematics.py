"""ArmKinematics: the robot quantities that every controller-side system needs, once per tick.

From the measured joint state (q, qdot) and the controller's own arm-only model it computes,
in the paper's ordering (linear before angular, ground frame N, contact point as the point):

- p_i, R_i: position and orientation of each contact frame (hand tip or fingertip);
- J (eq. 5): the stacked contact Jacobians, rows [v_i; w_i] for a hand, v_i for a finger;
- Jdot qdot (eq. 5): the matching velocity-product (bias) accelerations;
- M (eq. 16): the joint-space inertia matrix;
- c (eq. 16): Coriolis, centripetal and gravity forces, c = C(q, qdot) qdot - tau_g(q)
  (Drake writes M vdot + C v = tau_g + tau, so c = CalcBiasTerm - CalcGravityGeneralizedForces).

Ports:
- input  ``arm_state_measured``: [q; qdot] of the robot (rad, rad/s), nq + nv.
- output ``arm_kinematics``: an ArmKinematicsData (abstract), depends on that input only;
  its buffer has the layout `kinematics_layout` (systems.math.layout.ARM_KINEMATICS).
- output ``contact_positions``: p_i stacked (3 n, frame N), for logging.

Two implementations, chosen by `backend` (the scenario's `kinematics` field):
- "compiled": systems/multibody/tree_kinematics.py, one compiled call; a plant it cannot
  model is refused with UnsupportedPlant (never silently replaced);
- "drake": Drake's own calls (systems/multibody/drake_reference.py) on a scratch context of
  the controller plant held in a cache entry  (the pattern of Drake's JointStiffnessController).
tests/test_multibody.py checks that both give the same outputs.

Parameters: the controller plant is private to the controller, so its DEFAULT parameters
(masses, inertias, frame poses) are the controller's model of the robot; both backends use
them (the compiled one reads them once, when the system is built).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue

from systems.leaf_system import WitnessFreeLeafSystem
from systems.closed_chain import hand_flags, num_constraints
from systems.faults import check_finite
from systems.math.layout import ARM_KINEMATICS
from systems.multibody import check_backend
from systems.multibody.drake_reference import arm_kinematics
from systems.multibody.plant_scratch import declare_plant_scratch
from systems.multibody.tree_kinematics import CompiledTreeKinematics
from systems.signals import ArmKinematicsData


class ArmKinematics(WitnessFreeLeafSystem):
    """Contact poses, J, Jdot qdot, M and c of the controller plant (module docstring).

    controller_plant: the controller's arm-only MultibodyPlant (nq == nv); its default
    parameters are the model, read when the system is built. contact_frame_names: one frame
    per contact, contact_types: "hand" (6 rows) or "finger" (3 rows) each. backend:
    "compiled" or "drake"; "compiled" raises UnsupportedPlant (a ValueError) on a plant it
    cannot model. `tree` is the CompiledTreeKinematics (None for "drake")."""

    def __init__(self, controller_plant, contact_frame_names, contact_types,
                 backend="compiled"):
        super().__init__()
        self.backend = check_backend(backend, "ArmKinematics")
        if len(contact_frame_names) != len(contact_types):
            raise ValueError(
                f"{len(contact_frame_names)} contact frames for {len(contact_types)} contact types"
            )
        nq, nv = controller_plant.num_positions(), controller_plant.num_velocities()
        if nq != nv:
            raise ValueError(f"ArmKinematics: the controller plant has {nq} positions but "
                             f"{nv} velocities; it needs an arm-only plant with nq == nv")
        self._plant = controller_plant
        self._frames = [controller_plant.GetFrameByName(n) for n in contact_frame_names]
        self._types = tuple(contact_types)
        self._hands = hand_flags(self._types)
        self.kinematics_layout = ARM_KINEMATICS.bind(
            n=len(self._types), m=num_constraints(self._types), nv=nv)
        L = self.kinematics_layout
        self.tree = (CompiledTreeKinematics.from_plant(controller_plant, self._frames,
                                                       self._hands)
                     if self.backend == "compiled" else None)
        self.arm_state_input = self.DeclareVectorInputPort("arm_state_measured", nq + nv)
        self._scratch = None
        reads = {self.arm_state_input.ticket()}
        if self.backend == "drake":
            self._scratch = declare_plant_scratch(self, controller_plant,
                                                  self.arm_state_input, "arm_state_measured")
            reads = {self._scratch.ticket()}
        self.arm_kinematics_output = self.DeclareAbstractOutputPort(
            "arm_kinematics",
            alloc=lambda: AbstractValue.Make(self.empty_data()),
            calc=self._calc_kinematics,
            prerequisites_of_calc=reads,
        )
        p = L.slice("p_contacts")
        self.contact_positions_output = self.DeclareVectorOutputPort(
            "contact_positions", p.stop - p.start,
            lambda c, o: o.SetFromVector(self.arm_kinematics_output.Eval(c).buffer[p]),
            prerequisites_of_calc={self.arm_kinematics_output.cache_entry().ticket()},
        )

    @property
    def contact_types(self):
        return self._types

    @property
    def uses_scratch(self) -> bool:
        """True for the "drake" backend (it needs a controller-plant context at x)."""
        return self.backend == "drake"

    def empty_data(self) -> ArmKinematicsData:
        return self._wrap(self.kinematics_layout.new())

    def _wrap(self, buf) -> ArmKinematicsData:
        return ArmKinematicsData.wrap(buf, self.kinematics_layout)

    def compute(self, x, plant_context=None) -> ArmKinematicsData:
        """The kinematics at the measured state x = [q; qdot]; plant_context (a context of
        the controller plant already at x) is needed only when uses_scratch."""
        buf = np.empty(self.kinematics_layout.size)
        if self.tree is not None:
            self.tree.compute_into(x, buf)  # also copies x to q, v
            return self._wrap(buf)
        if plant_context is None:
            raise ValueError("ArmKinematics.compute with backend 'drake' needs plant_context, "
                             "a context of the controller plant at x")
        views = self.kinematics_layout.views(buf)
        (views["p_contacts"][:], views["R_contacts"][:], views["J"][:], views["Jdot_v"][:],
         views["M"][:], views["c"][:]) = arm_kinematics(self._plant, plant_context,
                                                        self._frames, self._hands)
        nv = views["q"].shape[0]
        views["q"][:], views["v"][:] = x[:nv], x[nv:]
        return self._wrap(buf)

    def _calc_kinematics(self, context, output):
        if self._scratch is not None:
            plant_context = self._scratch.Eval(context)  # checks the state finite
            output.set_value(self.compute(self.arm_state_input.Eval(context), plant_context))
            return
        x = check_finite("arm_state_measured", context, self.arm_state_input.Eval(context))
        output.set_value(self.compute(x))
