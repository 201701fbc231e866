"""ControllerConfig: everything the object impedance controller is built from, in one typed
value. Both implementations of the controller (`stack`: the modular diagram of one
LeafSystem per equation, or the fused compiled tick) take their parameters from it and from
nothing else, so the two cannot be configured differently.

A robot of the user's own needs no Scenario: build the controller plant (arm only, nq ==
nv), name its contact frames, and fill the parameter objects with their factories
(`systems.interaction_force_pi.squeeze_params`,
`systems.closed_chain_impedance_controller.control_params`,
`systems.sensor_faults.monitor_params`); `diagrams.experiment.controller.controller_config` is the one
translation of a scenario's fields into this.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from systems.closed_chain import TaskSelection, num_constraints
from systems.closed_chain_impedance_controller import ControlParams
from systems.interaction_force_pi import SqueezeParams
from systems.multibody import BACKENDS

STACKS = ("modular", "fused")
# The control law in the modular stack: the paper's (20)-(22), the task-priority QP
# (systems/task_priority_qp_controller.py) or the object admittance
# (systems/object_admittance_controller.py).
LAWS = ("paper", "qp", "admittance")


@dataclass(frozen=True)
class ControllerConfig:
    """The controller's parameters (module docstring). Units SI, frames: N the ground.

    - ``controller_plant``: the controller's own arm-only MultibodyPlant (finalized,
      nq == nv); its default parameters are the controller's model of the robot.
    - ``contact_frame_names``, ``contact_types``: one frame of the controller plant and
      ``"hand"`` / ``"finger"`` per contact, in the order of the hand wrench input.
    - ``p_OC`` (n, 3), ``R_OC`` (n, 3, 3): the grasp model, each contact frame's pose in
      the object frame O (the estimates (19) fit the object to them).
    - ``object_mass_kg``, ``com_in_object_m``, ``gravity``: the believed object and g (18).
    - ``task``: the primary task's selection S (Section III C); ``squeeze``: the PI (15)
      and the optional internal-wrench PI; ``control``: the law (20)-(22) with its torque
      limits.
    - ``period_s``: the controller's tick (s).
    - ``kinematics``: ``"compiled"`` or ``"drake"`` (ArmKinematics' backend).
    - ``monitor``: the F/T fault monitor's MonitorParams, or None for no monitor.
    - ``stack``: ``"modular"`` or ``"fused"`` (STACKS).
    - ``object_filter``: the object-state filter's ObjectFilterParams
      (systems/object_state_filter.py; ``estimator: ekf``), or None for the paper's
      estimates (19) and (18) (``estimator: fit``).
    - ``law``: ``"paper"``, ``"qp"`` or ``"admittance"`` (LAWS; the last two on the modular
      stack only); ``qp``: the QP's QPParams (systems.task_priority_qp_controller) for
      ``"qp"``; ``admittance``: the AdmittanceParams for ``"admittance"``.
    """

    controller_plant: object
    contact_frame_names: tuple
    contact_types: tuple
    p_OC: np.ndarray
    R_OC: np.ndarray
    object_mass_kg: float
    com_in_object_m: np.ndarray
    gravity: np.ndarray
    task: TaskSelection
    squeeze: SqueezeParams
    control: ControlParams
    period_s: float
    kinematics: str = "compiled"
    monitor: object = None  # systems.sensor_faults.MonitorParams | None
    stack: str = "modular"
    object_filter: object = None  # systems.object_state_filter.ObjectFilterParams | None
    law: str = "paper"
    qp: object = None  # systems.task_priority_qp_controller.QPParams | None
    admittance: object = None  # systems.object_admittance_controller.AdmittanceParams | None

    def __post_init__(self):
        n = len(self.contact_types)
        if len(self.contact_frame_names) != n:
            raise ValueError(f"ControllerConfig: {len(self.contact_frame_names)} contact "
                             f"frames for {n} contact types")
        if self.stack not in STACKS:
            raise ValueError(f"ControllerConfig.stack = {self.stack!r}: expected one of "
                             f"{list(STACKS)}")
        if self.law not in LAWS:
            raise ValueError(f"ControllerConfig.law = {self.law!r}: expected one of "
                             f"{list(LAWS)}")
        if self.law != "paper" and self.stack != "modular":
            raise ValueError(f"ControllerConfig.law = {self.law!r} runs on the modular stack "
                             f"only; got stack {self.stack!r}")
        if self.law == "qp" and self.qp is None:
            raise ValueError("ControllerConfig.law = 'qp' needs its QPParams (qp)")
        if self.law == "admittance" and self.admittance is None:
            raise ValueError("ControllerConfig.law = 'admittance' needs its AdmittanceParams "
                             "(admittance)")
        if self.kinematics not in BACKENDS:
            raise ValueError(f"ControllerConfig.kinematics = {self.kinematics!r}: expected "
                             f"one of {list(BACKENDS)}")
        if not self.period_s > 0:
            raise ValueError(f"ControllerConfig.period_s = {self.period_s!r}: expected > 0")
        nq = self.controller_plant.num_positions()
        if nq != self.control.nv:
            raise ValueError(f"ControllerConfig: the controller plant has {nq} positions, "
                             f"the control law's parameters {self.control.nv} joints")
        for name, shape in (("p_OC", (n, 3)), ("R_OC", (n, 3, 3)), ("com_in_object_m", (3,)),
                            ("gravity", (3,))):
            value = np.asarray(getattr(self, name))
            if value.shape != shape:
                raise ValueError(f"ControllerConfig.{name} has shape {value.shape}; "
                                 f"expected {shape}")

    @property
    def estimator(self) -> str:
        """``"ekf"`` with an object-state filter, else ``"fit"`` ((19) and (18))."""
        return "fit" if self.object_filter is None else "ekf"

    @property
    def num_joints(self) -> int:
        return int(self.control.nv)

    @property
    def num_contacts(self) -> int:
        return len(self.contact_types)

    @property
    def wrench_size(self) -> int:
        """Rows of the hand wrench input: 6 per hand, 3 per finger."""
        return num_constraints(self.contact_types)

    def with_stack(self, stack: str) -> "ControllerConfig":
        """The same parameters for the other implementation."""
        return replace(self, stack=stack)
