"""Scenario: one dataclass describes a whole run.

Loaded from YAML with Drake's ``yaml_load_typed``; unknown keys fail loudly; maps (joint
dictionaries) replace the defaults instead of merging with them. The defaults are the
paper's experiment (Table II, Section VII). Every field is documented in the README
("Scenario fields").
"""


import copy
import importlib.resources
import math
import pathlib
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_file, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

from diagrams.environment import Environment
from diagrams.plant import BushingParams, InitialState
from diagrams.robot import RobotDescription, shipped_description
from systems.hand_wrench_sensor import SensorNoise
from systems.sensor_faults import SensorFault
from systems.interaction_force_pi import InternalWrenchGains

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


@dataclass
class Gains:
    """Table II. Matrices are full 6 x 6 (row lists); joint gains are per joint name."""

    M_o: list[list[float]] = field(default_factory=lambda: _diag([1.0] * 6))
    B_o: list[list[float]] = field(default_factory=lambda: _diag([30.0] * 3 + [3.0] * 3))
    K_o: list[list[float]] = field(default_factory=lambda: _diag([200.0] * 3 + [5.0] * 3))
    F_star: list[float] = field(default_factory=lambda: [0.0] * 6)
    # M_j: "M" is the joint-space inertia matrix (Table II); else a per-joint diagonal.
    M_j: str = "M"
    M_j_diagonal: dict[str, float] = field(default_factory=dict)
    B_j_all: float = 20.0
    B_j: dict[str, float] = field(default_factory=dict)
    K_j: dict[str, float] = field(default_factory=lambda: {"q1": 600.0, "q9": 600.0})
    k_P: float = 0.2
    k_I: float = 0.0
    integral_limit_N_s: float = 100.0


@dataclass
class ObjectReferenceStep:
    """A step of the object reference y* at time_s: position offset (m, frame N) and
    rotation offset (xyz Euler angles, deg, applied in N) from the initial estimate; with
    ramp_duration_s > 0 the reference moves to it at constant speed over that time instead
    (position linearly, orientation along the shortest rotation)."""

    time_s: float = 1.0
    position_offset_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rotation_offset_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    ramp_duration_s: float = 0.0


@dataclass
class ExternalWrench:
    """A wrench [force (N); moment (N m)] on the object, about its origin O, from start_time_s
    for duration_s (inf: stays on), expressed in frame 'world' or 'object'."""

    start_time_s: float = 1.0
    duration_s: float = math.inf
    wrench: list[float] = field(default_factory=lambda: [10.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    frame: str = "world"


@dataclass
class OutputOptions:
    """What a run writes besides log.npz and summary.json, and how often it logs."""

    replay: bool = True
    figures: bool = True
    log_period_s: float = 0.0  # 0: log every controller tick


@dataclass
class Scenario:
    """Everything one run needs (README "Scenario fields" documents every field). The string
    options take the values listed in `diagrams/options.py`; `diagrams/validation.py`
    checks a loaded scenario before anything runs."""

    description: str = "Section VII: two-hand grasp, position-only task, q1 -> 30, q9 -> -10"
    grasp: str = "two_hands"
    # The robot and the object (diagrams/robot.py); None: the shipped description of `grasp`.
    robot: Optional[RobotDescription] = None
    task: str = "position_only"
    selection_matrix: list[list[float]] = field(default_factory=list)  # task: custom
    annihilator: str = "explicit"
    projector: str = "inertia_weighted"
    primary_damping: float = 0.0
    gains: Gains = field(default_factory=Gains)
    joint_targets_deg: dict[str, float] = field(
        default_factory=lambda: {"q1": 30.0, "q9": -10.0})
    joint_target_time_s: float = 0.0
    interaction_force_target_N: list[float] = field(default_factory=lambda: [20.0])
    internal_wrench: InternalWrenchGains = field(default_factory=InternalWrenchGains)
    object_reference_step: Optional[ObjectReferenceStep] = None
    external_wrench: Optional[ExternalWrench] = None
    initial_state: InitialState = field(default_factory=InitialState)
    duration_s: float = 10.0
    controller_rate_hz: float = 2000.0
    # Bodies the object can touch, and Drake's contact model (diagrams/environment.py).
    environment: Environment = field(default_factory=Environment)
    plant: MultibodyPlantConfig = field(
        default_factory=lambda: MultibodyPlantConfig(
            time_step=5e-4))
    bushing: BushingParams = field(default_factory=BushingParams)
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)
    # Faults of the hands' F/T sensors and what the controller does about them
    # (systems/sensor_faults.py): stop, hold_last (at most sensor_fault_hold_max_s), or
    # safe_hold; a sample jumping by more than sensor_fault_jump_limit_N is a spike.
    sensor_faults: list[SensorFault] = field(default_factory=list)
    on_sensor_fault: str = "stop"
    sensor_fault_hold_max_s: float = 0.05
    sensor_fault_jump_limit_N: float = 200.0
    object_mass_kg: Optional[float] = None  # true mass; None: the model file's (2 kg)
    controller_object_mass_kg: Optional[float] = None  # believed mass; None: true mass
    torque_limit_N_m: Optional[float] = None
    # Per-joint torque limits (N m; N for a prismatic joint), beside torque_limit_N_m (the
    # smaller one applies).
    torque_limits_N_m: dict[str, float] = field(default_factory=dict)
    # When the limits bind: "clip" each joint on its own, or keep the task "priority"
    # (the secondary task scaled down first, then the primary: math/impedance.py).
    torque_limit_mode: str = "clip"
    output: OutputOptions = field(default_factory=OutputOptions)
    # "modular": one system per equation (the reference); "fused": the same computations
    # in one ControlStack system (faster; systems/control_stack.py).
    controller_stack: str = "modular"
    # Which implementation of the arm kinematics (J, Jdot qdot, M, c, contact poses)
    # ArmKinematics uses: "compiled" (systems/multibody/tree_kinematics.py) or "drake" (Drake's calls).
    kinematics: str = "compiled"
    # Which implementation of the bushing force law HandWrenchSensor uses: "compiled"
    # (systems/multibody/bushing_law.py) or "drake" (CalcBushingSpatialForceOnFrameA).
    bushing_model: str = "compiled"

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
    `diagrams.validation.validate`."""
    return yaml_load_typed(schema=Scenario, data=text, child_name=name,
                           retain_map_defaults=False)


def scenario_names(path: str | pathlib.Path = SCENARIOS_FILE) -> list[str]:
    """The scenario names (top-level keys) of a scenario file."""
    return [k for k in yaml_load_file(str(path), private=True) if not k.startswith("_")]


def load_scenario(name: str | None = None, path: str | pathlib.Path | None = None) -> Scenario:
    """The scenario `name` of a scenario file (default: the shipped scenarios/paper.yaml),
    or, with name None, the whole file as one scenario. Unknown keys fail; maps replace the
    defaults. Not validated: `diagrams.validation.load_runs` loads and validates."""
    path = pathlib.Path(path) if path is not None else SCENARIOS_FILE
    return yaml_load_typed(schema=Scenario, filename=str(path), child_name=name,
                           retain_map_defaults=False)


def as_matrix(rows, name, shape=(6, 6)) -> np.ndarray:
    """`rows` as a float array of `shape`, or a ValueError naming the field `name`."""
    A = np.asarray(rows, dtype=float)
    if A.shape != shape:
        raise ValueError(f"{name} must be {shape[0]} x {shape[1]}, got shape {A.shape}")
    return A
