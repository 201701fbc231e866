"""The scenario's string options, each a closed set of values, written once.

The controller's choices a scenario makes by name are listed here as `typing.Literal` types
and the tuples of their values (the grasp and task names are the library's own,
`systems.closed_chain.GRASP_TYPES` and `TASK_TYPES`, checked with the grasp geometry). Each
scenario field that takes one declares these values as its bound (`Choices`, in
diagrams/scenario/fields.py), which the validation checks and the field reference prints; the code
that dispatches on a choice compares against these names only.

=================== ==================================== ==========================================
field               values                               what it picks
=================== ==================================== ==========================================
``controller_stack`` ``modular`` | ``fused``              one LeafSystem per equation, or the same
                                                          functions in one compiled tick
``annihilator``     ``explicit`` | ``numerical``          Section IV's closed forms of E (where they
                                                          exist) or the SVD of eqs. (7)-(9)
``projector``       ``plain`` | ``inertia_weighted``      N = I - J^+ J (the paper's) or the
                                                          dynamically consistent projector
``kinematics``      ``compiled`` | ``drake``              ArmKinematics from the compiled tree
                                                          kinematics or from Drake's own calls
``bushing_model``   ``compiled`` | ``drake``              HandWrenchSensor's bushing law compiled or
                                                          Drake's ``CalcBushingSpatialForceOnFrameA``
``estimator``       ``fit`` | ``ekf``                     the paper's estimates (19), (18), or the
                                                          error-state Kalman filter of the object
``controller``      ``paper`` | ``qp`` | ``admittance``   the paper's law (20)-(22), a task-priority
                                                          QP, or an object admittance (docs/controllers.md)
=================== ==================================== ==========================================
"""

from dataclasses import dataclass
from typing import Literal, get_args

from systems.declared import describe_choices  # noqa: F401 (describe_choices re-exported)
from systems import closed_chain_impedance_controller as _controller
from systems import multibody as _multibody
from systems import object_state_filter as _object_state_filter
from systems import sensor_faults as _sensor_faults
from systems.math import annihilator as _annihilator

ControllerStack = Literal["modular", "fused"]
Annihilator = Literal["explicit", "numerical"]
Projector = Literal["plain", "inertia_weighted"]
Backend = Literal["compiled", "drake"]
TorqueLimitMode = Literal["clip", "priority"]
SensorFaultAction = Literal["stop", "hold_last", "safe_hold"]
Estimator = Literal["fit", "ekf"]
Controller = Literal["paper", "qp", "admittance"]

CONTROLLER_STACKS: tuple[str, ...] = get_args(ControllerStack)
ANNIHILATORS: tuple[str, ...] = get_args(Annihilator)
PROJECTORS: tuple[str, ...] = get_args(Projector)
KINEMATICS_BACKENDS: tuple[str, ...] = get_args(Backend)
BUSHING_MODELS: tuple[str, ...] = get_args(Backend)
TORQUE_LIMIT_MODES: tuple[str, ...] = get_args(TorqueLimitMode)
SENSOR_FAULT_ACTIONS: tuple[str, ...] = get_args(SensorFaultAction)
ESTIMATORS: tuple[str, ...] = get_args(Estimator)
CONTROLLERS: tuple[str, ...] = get_args(Controller)

MODULAR, FUSED = CONTROLLER_STACKS

# The systems that take these options define them too; they must be the same values (an
# import-time check, so the two cannot drift apart).
for _ours, _theirs, _what in ((ANNIHILATORS, _annihilator.METHODS, "annihilator"),
                              (PROJECTORS, _controller.PROJECTORS, "projector"),
                              (TORQUE_LIMIT_MODES, _controller.TORQUE_LIMIT_MODES,
                               "torque_limit_mode"),
                              (SENSOR_FAULT_ACTIONS, _sensor_faults.ACTIONS,
                               "on_sensor_fault"),
                              (KINEMATICS_BACKENDS, _multibody.BACKENDS, "kinematics"),
                              (ESTIMATORS, _object_state_filter.ESTIMATORS, "estimator")):
    if tuple(_ours) != tuple(_theirs):
        raise ImportError(f"diagrams/scenario/options.py lists {_what} values {_ours}, the systems "
                          f"take {_theirs}")

# Scenario field -> its allowed values (the fields' Choices bounds in diagrams/scenario/fields.py).
STRING_OPTIONS: dict[str, tuple[str, ...]] = {
    "controller_stack": CONTROLLER_STACKS,
    "annihilator": ANNIHILATORS,
    "projector": PROJECTORS,
    "kinematics": KINEMATICS_BACKENDS,
    "bushing_model": BUSHING_MODELS,
    "torque_limit_mode": TORQUE_LIMIT_MODES,
    "on_sensor_fault": SENSOR_FAULT_ACTIONS,
    "estimator": ESTIMATORS,
    "controller": CONTROLLERS,
}


# What needs what: every combination of options that cannot work by construction, in one
# table that diagrams/world/validation.py checks before anything is built (each row's `check`
# names a function there). Both controller stacks run every feature of the paper's law; the
# other controllers (`controller`) run on the modular stack only.
@dataclass(frozen=True)
class Requirement:
    field: str  # the scenario field (dotted)
    value: object  # the value that needs something
    needs: str  # what it needs, as the refusal says it
    check: str  # the check in diagrams/world/validation.py (REQUIREMENT_CHECKS)


REQUIREMENTS: tuple[Requirement, ...] = (
    Requirement("kinematics", "compiled",
                "a robot the compiled tree kinematics models (revolute, prismatic and "
                "fixed joints in a tree; else kinematics: 'drake')", "tree_kinematics"),
    Requirement("bushing_model", "compiled",
                "a world the compiled bushing law models (the robot, one free object, one "
                "bushing per contact; else bushing_model: 'drake')", "bushing_law"),
    Requirement("torque_limit_mode", "priority",
                "a torque limit to keep the priority under (torque_limit_N_m or "
                "torque_limits_N_m)", "torque_limit_set"),
    Requirement("controller", "qp",
                "controller_stack: 'modular' (the QP is not in the fused tick)",
                "modular_stack"),
    Requirement("controller", "admittance",
                "controller_stack: 'modular' (the admittance is not in the fused tick)",
                "modular_stack"),
    Requirement("controller", "qp",
                "a friction_coefficient for the point contacts' friction cones",
                "friction_for_point_contacts"),
    Requirement("internal_wrench.enabled", True,
                "controller 'paper' or 'qp' (the admittance commands the squeeze alone, as "
                "relative velocity)", "internal_wrench_controller"),
)
