"""Scenario: one dataclass describes a whole run.

Loaded from YAML with Drake's ``yaml_load_typed``; unknown keys fail loudly; maps (joint
dictionaries) replace the defaults instead of merging with them. The defaults are the
paper's experiment (Table II, Section VII). Every field is declared once, beside it
(`spec` of systems/declared.py: meaning, unit, default, bound); the validation checks
those bounds and docs/reference/scenario-fields.md is generated from them.
"""


import copy
import importlib.resources
import math
import pathlib
from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_file, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

from diagrams.scenario.environment_fields import Environment
from diagrams.scenario.options import (
    ANNIHILATORS,
    BUSHING_MODELS,
    CONTROLLER_STACKS,
    ESTIMATORS,
    CONTROLLERS,
    KINEMATICS_BACKENDS,
    PROJECTORS,
    SENSOR_FAULT_ACTIONS,
    TORQUE_LIMIT_MODES,
)
from diagrams.scenario.plant_fields import BushingParams, InitialState
from diagrams.scenario.robot_description import SHIPPED, RobotDescription, shipped_description
from systems.declared import (
    CONTROLLER_RATE_HZ,
    DURATION_MAX_S,
    FORCE_DAMPING_MAX,
    FORCE_GAIN_MAX,
    FORCE_STIFFNESS_MAX,
    MASS_MAX_KG,
    MOMENT_MIN_S,
    PENETRATION_ALLOWANCE_MAX_M,
    PRIMARY_DAMPING_MAX,
    STICTION_TOLERANCE_MAX_M_PER_S,
    TIME_STEP_S,
    TORQUE_DAMPING_MAX,
    TORQUE_STIFFNESS_MAX,
    Choices,
    DrakeConfig,
    FieldSpec,
    Flag,
    Free,
    JointMap,
    Nested,
    OrNull,
    Range,
    Rows,
    Shape,
    SymMatrix,
    spec,
)
from systems.hand_wrench_sensor import SensorNoise
from systems.object_state_filter import ObjectFilterNoise
from systems.sensor_faults import SensorFault
from systems.interaction_force_pi import InternalWrenchGains
from systems.object_admittance_controller import AdmittanceGains
from systems.closed_chain import TASK_TYPES
from systems.external_wrench_source import FRAMES

# The shipped scenario files: the package `scenarios` (package data of an installed copy, the
# folder scenarios/ of a checkout), found through the import system.
SCENARIOS_DIR = pathlib.Path(str(importlib.resources.files("scenarios")))
SCENARIOS_FILE = SCENARIOS_DIR / "paper.yaml"


def shipped_scenario_files() -> list[pathlib.Path]:
    """The scenario files shipped in scenarios/, the paper's first."""
    return [SCENARIOS_FILE] + sorted(p for p in SCENARIOS_DIR.glob("*.yaml")
                                     if p != SCENARIOS_FILE)


def _diag(values):
    return [[float(values[i]) if i == j else 0.0 for j in range(len(values))]
            for i in range(len(values))]


def _positive(hi=None, allow_zero=False, finite=True):
    """A number > 0 (>= 0 with allow_zero), at most hi."""
    return Range(0.0, hi, lo_open=not allow_zero, finite=finite)


# A time of a step (a joint target, an object reference step or its ramp): 0, or a knot of
# a trajectory Drake can make (systems.declared.MOMENT_MIN_S).
MOMENT = Range(MOMENT_MIN_S, DURATION_MAX_S, or_zero=True)


@dataclass
class Gains:
    """Table II. Matrices are full 6 x 6 (row lists); joint gains are per joint name."""

    M_o: list[list[float]] = spec(
        default_factory=lambda: _diag([1.0] * 6), unit="kg, kg m^2",
        bound=SymMatrix(6, definite=True, hi=MASS_MAX_KG),
        doc="object inertia M_o of the impedance (1) (rows 1-3: force, 4-6: moment), "
            "6 x 6 symmetric positive definite (Table II: I6)")
    B_o: list[list[float]] = spec(
        default_factory=lambda: _diag([30.0] * 3 + [3.0] * 3), unit="N s/m, N m s/rad",
        bound=SymMatrix(6, definite=True, hi=FORCE_DAMPING_MAX),
        doc="object damping B_o of the impedance (1), 6 x 6 symmetric positive definite")
    K_o: list[list[float]] = spec(
        default_factory=lambda: _diag([200.0] * 3 + [5.0] * 3), unit="N/m, N m/rad",
        bound=SymMatrix(6, definite=False, hi=FORCE_STIFFNESS_MAX),
        doc="object stiffness K_o of the impedance (1), 6 x 6 symmetric positive "
            "semi-definite (0: force control along that direction)")
    F_star: list[float] = spec(
        default_factory=lambda: [0.0] * 6, unit="N, N m", bound=Shape(6),
        doc="desired external wrench F* on the object [force; moment about O] (frame N)")
    M_j: str = spec(
        default="M", unit="-", bound=Choices(("M", "diagonal")),
        doc="the joint-space inertia of the secondary task: 'M' (the joint-space inertia "
            "matrix, Table II) or 'diagonal' (gains.M_j_diagonal)")
    M_j_diagonal: dict[str, float] = spec(
        default_factory=dict, unit="kg m^2", bound=JointMap(_positive(MASS_MAX_KG)),
        doc="per-joint inertia when M_j is 'diagonal' (every driven joint; empty otherwise)")
    B_j_all: float = spec(
        default=20.0, unit="N m s/rad", bound=_positive(TORQUE_DAMPING_MAX),
        doc="joint damping of the secondary task on every joint")
    B_j: dict[str, float] = spec(
        default_factory=dict, unit="N m s/rad", bound=JointMap(_positive(TORQUE_DAMPING_MAX)),
        doc="per-joint damping overrides of B_j_all, by joint name")
    K_j: dict[str, float] = spec(
        default_factory=lambda: {"q1": 600.0, "q9": 600.0}, unit="N m/rad",
        bound=JointMap(_positive(TORQUE_STIFFNESS_MAX, allow_zero=True)),
        doc="per-joint stiffness of the secondary task (the other joints 0: no position "
            "reference)")
    k_P: float = spec(
        default=0.2, unit="(m/s^2)/N", bound=_positive(FORCE_GAIN_MAX, allow_zero=True),
        doc="proportional gain of the interaction-force PI (15)")
    k_I: float = spec(
        default=0.0, unit="(m/s^3)/N", bound=_positive(FORCE_GAIN_MAX, allow_zero=True),
        doc="integral gain of the interaction-force PI (15)")
    integral_limit_N_s: float = spec(
        default=100.0, unit="N s", bound=_positive(finite=False),
        doc="clamp on the PI integral of the force error (.inf: none)")


@dataclass
class ObjectReferenceStep:
    """A step of the object reference y* at time_s: position offset (m, frame N) and
    rotation offset (xyz Euler angles, deg, applied in N) from the initial estimate; with
    ramp_duration_s > 0 the reference moves to it at constant speed over that time instead
    (position linearly, orientation along the shortest rotation)."""

    time_s: float = spec(default=1.0, unit="s", bound=MOMENT,
                         doc="when the step (or the ramp) starts")
    position_offset_m: list[float] = spec(
        default_factory=lambda: [0.0, 0.0, 0.0], unit="m", bound=Shape(3),
        doc="position offset of y* from the initial estimate (frame N)")
    rotation_offset_deg: list[float] = spec(
        default_factory=lambda: [0.0, 0.0, 0.0], unit="deg", bound=Shape(3),
        doc="rotation offset of y* (xyz Euler angles, applied in N)")
    ramp_duration_s: float = spec(
        default=0.0, unit="s", bound=MOMENT,
        doc="0: a step; else the time the reference takes to move there at constant speed")


@dataclass
class ExternalWrench:
    """A wrench [force (N); moment (N m)] on the object, about its origin O, from start_time_s
    for duration_s (inf: stays on), expressed in frame 'world' or 'object'."""

    start_time_s: float = spec(default=1.0, unit="s", bound=_positive(allow_zero=True),
                               doc="when the push starts")
    duration_s: float = spec(default=math.inf, unit="s", bound=_positive(finite=False),
                             doc="how long it lasts (.inf: stays on)")
    wrench: list[float] = spec(
        default_factory=lambda: [10.0, 0.0, 0.0, 0.0, 0.0, 0.0], unit="N, N m",
        bound=Shape(6), doc="the wrench [force; moment about the object's origin O]")
    frame: str = spec(default="world", unit="-", bound=Choices(FRAMES),
                      doc="the frame the wrench is expressed in")


@dataclass
class OutputOptions:
    """What a run writes besides log.npz and summary.json, and how often it logs."""

    replay: bool = spec(default=True, unit="-", bound=Flag(),
                        doc="write replay.html (the Meshcat replay)")
    figures: bool = spec(default=True, unit="-", bound=Flag(), doc="write the figures")
    log_period_s: float = spec(
        default=0.0, unit="s", bound=_positive(allow_zero=True),
        doc="logger period: 0 logs every controller tick; else at least plant.time_step")


# The plant field is Drake's MultibodyPlantConfig: Drake documents it; these are the fields
# the project checks (Drake aborts the process, a failed C++ condition, on some of them).
PLANT_CONFIG = DrakeConfig(
    url="https://drake.mit.edu/doxygen_cxx/structdrake_1_1multibody_1_1_multibody_plant_"
        "config.html",
    checked={
        "time_step": FieldSpec(
            "the discrete plant's step; the controller's period is a whole multiple of it",
            "s", Range(*TIME_STEP_S)),
        "penetration_allowance": FieldSpec(
            "point contact: the penetration Drake sizes the contact stiffness for", "m",
            _positive(PENETRATION_ALLOWANCE_MAX_M)),
        "stiction_tolerance": FieldSpec(
            "the slip speed below which friction is regularized as stiction", "m/s",
            _positive(STICTION_TOLERANCE_MAX_M_PER_S)),
        "sap_near_rigid_threshold": FieldSpec(
            "SAP's near-rigid regime threshold (0: off)", "1", _positive(allow_zero=True)),
        "contact_model": FieldSpec(
            "Drake's contact model (environment.contact_model sets it when there are "
            "environment bodies)", "-",
            Choices(("point", "hydroelastic", "hydroelastic_with_fallback"))),
        "discrete_contact_approximation": FieldSpec(
            "the discrete solver's contact approximation ('': Drake's default)", "-",
            Choices(("", "tamsi", "sap", "similar", "lagged"))),
        "contact_surface_representation": FieldSpec(
            "hydroelastic contact surfaces as triangles or polygons", "-",
            Choices(("triangle", "polygon"))),
    })


@dataclass
class Scenario:
    """Everything one run needs (docs/reference/scenario-fields.md lists every field, from
    the declarations below). The string options take the values listed in
    `diagrams/scenario/options.py`; `diagrams/world/validation.py` checks a loaded scenario before
    anything runs."""

    description: str = spec(
        default="Section VII: two-hand grasp, position-only task, q1 -> 30, q9 -> -10",
        unit="-", bound=Free("a text"), doc="one line shown when the run starts")
    grasp: str = spec(
        default="two_hands", unit="-", bound=Choices(tuple(SHIPPED)),
        doc="the shipped robot description used when `robot` is null: 'two_hands' "
            "(Section VII) or 'three_fingers'")
    robot: Optional[RobotDescription] = spec(
        default=None, unit="-", bound=Nested(),
        doc="the robot and the object (diagrams/world/robot.py); null: the shipped description "
            "`grasp` names")
    task: str = spec(default="position_only", unit="-", bound=Choices(TASK_TYPES),
                     doc="the primary task: which object directions the impedance controls")
    selection_matrix: list[list[float]] = spec(
        default_factory=list, unit="1", bound=Rows(6),
        doc="the p x 6 selection matrix S for task 'custom' (rows; full row rank); empty "
            "otherwise")
    annihilator: str = spec(
        default="explicit", unit="-", bound=Choices(ANNIHILATORS),
        doc="'explicit' (Section IV's closed forms where they exist) or 'numerical' (SVD, "
            "eqs. (7)-(9))")
    projector: str = spec(
        default="inertia_weighted", unit="-", bound=Choices(PROJECTORS),
        doc="the null-space projector: 'plain' (the paper's N = I - J^+ J) or "
            "'inertia_weighted' (dynamically consistent)")
    primary_damping: float = spec(
        default=0.0, unit="m, 1", bound=_positive(PRIMARY_DAMPING_MAX, allow_zero=True),
        doc="lambda of the damped least-squares J^+ of the primary task (0: none), in the "
            "units of J's entries (m on position rows, 1 on orientation rows)")
    gains: Gains = spec(default_factory=Gains, unit="-", bound=Nested(),
                        doc="the controller's gains (Table II)")
    joint_targets_deg: dict[str, float] = spec(
        default_factory=lambda: {"q1": 30.0, "q9": -10.0}, unit="deg", bound=JointMap(),
        doc="q* of the joints, by name (the others keep their initial angle)")
    joint_target_time_s: float = spec(default=0.0, unit="s", bound=MOMENT,
                                      doc="when the joint targets step in")
    interaction_force_target_N: list[float] = spec(
        default_factory=lambda: [20.0], unit="N", bound=Shape(),
        doc="f_ij*, one squeeze force per contact pair (or one for all)")
    internal_wrench: InternalWrenchGains = spec(
        default_factory=InternalWrenchGains, unit="-", bound=Nested(),
        doc="the optional PI on the internal wrench other than the squeeze")
    object_reference_step: Optional[ObjectReferenceStep] = spec(
        default=None, unit="-", bound=Nested(),
        doc="null, or a step (or ramp) of the object reference y*")
    external_wrench: Optional[ExternalWrench] = spec(
        default=None, unit="-", bound=Nested(), doc="null, or a push on the object")
    initial_state: InitialState = spec(default_factory=InitialState, unit="-",
                                       bound=Nested(), doc="the initial joint angles and "
                                                           "object pose")
    duration_s: float = spec(default=10.0, unit="s", bound=_positive(DURATION_MAX_S),
                             doc="simulated time")
    controller_rate_hz: float = spec(
        default=2000.0, unit="Hz", bound=Range(*CONTROLLER_RATE_HZ),
        doc="the controller's rate; its period must be a whole multiple of plant.time_step")
    environment: Environment = spec(
        default_factory=Environment, unit="-", bound=Nested(),
        doc="bodies the object can touch, and Drake's contact model (diagrams/world/environment.py)")
    plant: MultibodyPlantConfig = spec(
        default_factory=lambda: MultibodyPlantConfig(time_step=5e-4), unit="-",
        bound=PLANT_CONFIG, doc="Drake's MultibodyPlantConfig of the simulated plant")
    bushing: BushingParams = spec(default_factory=BushingParams, unit="-", bound=Nested(),
                                  doc="stiffness and damping of the grasp bushings")
    sensor_noise: SensorNoise = spec(default_factory=SensorNoise, unit="-", bound=Nested(),
                                     doc="errors of the F/T sensors and joint velocities")
    sensor_faults: list[SensorFault] = spec(
        default_factory=list, unit="-", bound=Nested(),
        doc="faults of the hands' F/T sensors (systems/sensor_faults.py)")
    on_sensor_fault: str = spec(
        default="stop", unit="-", bound=Choices(SENSOR_FAULT_ACTIONS),
        doc="what the controller does about a sensor fault: stop, hold_last (at most "
            "sensor_fault_hold_max_s) or safe_hold")
    sensor_fault_hold_max_s: float = spec(
        default=0.05, unit="s", bound=_positive(),
        doc="the longest hold_last holds the last good sample before it stops")
    sensor_fault_jump_limit_N: float = spec(
        default=200.0, unit="N", bound=_positive(),
        doc="a sample jumping by more than this from the last good one is a spike (N m "
            "on torque rows)")
    object_mass_kg: Optional[float] = spec(
        default=None, unit="kg", bound=OrNull(_positive(MASS_MAX_KG)),
        doc="the true object mass (null: the model file's, 2 kg bar or 0.3 kg sphere)")
    controller_object_mass_kg: Optional[float] = spec(
        default=None, unit="kg", bound=OrNull(_positive(MASS_MAX_KG)),
        doc="the mass the wrench estimator (18) believes (null: the true one)")
    torque_limit_N_m: Optional[float] = spec(
        default=None, unit="N m", bound=OrNull(_positive()),
        doc="per-joint torque saturation on every joint (null: none); the summary counts "
            "saturated ticks")
    torque_limits_N_m: dict[str, float] = spec(
        default_factory=dict, unit="N m", bound=JointMap(_positive()),
        doc="per-joint torque limits by joint name (N for a prismatic joint), beside "
            "torque_limit_N_m (the smaller one applies)")
    torque_limit_mode: str = spec(
        default="clip", unit="-", bound=Choices(TORQUE_LIMIT_MODES),
        doc="when the limits bind: 'clip' each joint on its own, or keep the task "
            "'priority' (the secondary task scaled down first, then the primary)")
    output: OutputOptions = spec(default_factory=OutputOptions, unit="-", bound=Nested(),
                                 doc="what a run writes, and how often it logs")
    controller_stack: str = spec(
        default="modular", unit="-", bound=Choices(CONTROLLER_STACKS),
        doc="'modular': one system per equation (the reference); 'fused': the same "
            "functions in one compiled tick (FusedControllerTick, systems/control_stack.py; "
            "faster); every feature runs on both")
    controller: str = spec(
        default="paper", unit="-", bound=Choices(CONTROLLERS),
        doc="the control law: 'paper' (eqs. (20)-(22)), 'qp' (a task-priority QP on the "
            "same closed-chain J~: torque limits, joint limits and friction cones as "
            "constraints) or 'admittance' (motion-based: the object admittance integrated "
            "to joint velocities through J~, followed by a joint servo); docs/controllers.md")
    admittance: AdmittanceGains = spec(
        default_factory=AdmittanceGains, unit="-", bound=Nested(),
        doc="controller 'admittance': its tracking and squeeze gains and the world side's "
            "joint servo (the object admittance itself is gains.M_o, B_o, K_o)")
    friction_coefficient: Optional[float] = spec(
        default=None, unit="1", bound=OrNull(_positive()),
        doc="the Coulomb friction coefficient of the point (finger) contacts, which "
            "controller 'qp' keeps the planned contact forces within (linearised pyramid); "
            "null: none (refused for 'qp' with point contacts)")
    kinematics: str = spec(
        default="compiled", unit="-", bound=Choices(KINEMATICS_BACKENDS),
        doc="the arm kinematics (J, Jdot qdot, M, c, contact poses) ArmKinematics uses: "
            "'compiled' (systems/multibody/tree_kinematics.py) or 'drake' (Drake's calls)")
    bushing_model: str = spec(
        default="compiled", unit="-", bound=Choices(BUSHING_MODELS),
        doc="the bushing force law HandWrenchSensor uses: 'compiled' "
            "(systems/multibody/bushing_law.py) or 'drake' (CalcBushingSpatialForceOnFrameA)")

    estimator: str = spec(
        default="fit", unit="-", bound=Choices(ESTIMATORS),
        doc="the object's estimates: 'fit' (the paper's: the rigid fit of the hands' poses, "
            "its twist (19) and the quasi-static wrench (18)) or 'ekf' (an error-state Kalman "
            "filter of the pose, twist and external wrench, systems/object_state_filter.py; "
            "its noise model: object_filter; docs/estimators.md)")
    object_filter: ObjectFilterNoise = spec(
        default_factory=ObjectFilterNoise, unit="-", bound=Nested(),
        doc="the noise model of the estimator 'ekf' (unused by 'fit'); defaults derived "
            "from the sweep's sensor noise and the grasp's compliance (docs/estimators.md)")

    @property
    def controller_period_s(self) -> float:
        """The controller's sampling period, 1 / controller_rate_hz (s)."""
        return 1.0 / self.controller_rate_hz


def robot_of(sc: Scenario) -> RobotDescription:
    """The scenario's robot: its `robot` description, else the shipped one of `grasp`."""
    return sc.robot if sc.robot is not None else shipped_description(sc.grasp)


def resolved_scenario_yaml(sc: Scenario, name: str) -> str:
    """The scenario as it runs, in the shipped files' format (a file of one scenario
    `name`), its robot description expanded (the shipped one of `grasp` written out) and
    every field explicit: Drake's typed YAML dump, which loads back to the same scenario
    (`load_runs(config=path)`)."""
    sc = copy.deepcopy(sc)
    sc.robot = robot_of(sc)
    return (f"# The resolved scenario {name!r} as it ran (every field explicit). Run it again:\n"
            f"#   python scripts/run_experiment.py --config scenario.yaml\n"
            + yaml_dump_typed(sc, child_name=name))


def load_scenario_text(text: str, name: str | None = None) -> Scenario:
    """The scenario `name` (a top-level key) of a YAML text, or, with name None, the text
    as one scenario. Unknown keys fail; maps replace the defaults. Not validated: see
    `diagrams.world.validation.validate`."""
    return yaml_load_typed(schema=Scenario, data=text, child_name=name,
                           retain_map_defaults=False)


def scenario_names(path: str | pathlib.Path = SCENARIOS_FILE) -> list[str]:
    """The scenario names (top-level keys) of a scenario file."""
    return [k for k in yaml_load_file(str(path), private=True) if not k.startswith("_")]


def load_scenario(name: str | None = None, path: str | pathlib.Path | None = None) -> Scenario:
    """The scenario `name` of a scenario file (default: the shipped scenarios/paper.yaml),
    or, with name None, the whole file as one scenario. Unknown keys fail; maps replace the
    defaults. Not validated: `diagrams.world.validation.load_runs` loads and validates."""
    path = pathlib.Path(path) if path is not None else SCENARIOS_FILE
    return yaml_load_typed(schema=Scenario, filename=str(path), child_name=name,
                           retain_map_defaults=False)


def as_matrix(rows, name, shape=(6, 6)) -> np.ndarray:
    """`rows` as a float array of `shape`, or a ValueError naming the field `name`."""
    A = np.asarray(rows, dtype=float)
    if A.shape != shape:
        raise ValueError(f"{name} must be {shape[0]} x {shape[1]}, got shape {A.shape}")
    return A
