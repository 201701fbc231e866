"""The simulated world: arms, object and bushing grasps in one MultibodyPlant.

`add_plant(builder, config)` builds the plant and scene graph; `set_initial_state` sets the
paper's initial state (Section VII); `make_controller_plant` builds the controller's own
arm-only model from the same files, as a real robot controller would hold.
"""


import importlib.resources
import pathlib
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.tree import LinearBushingRollPitchYaw

# The SDFormat files: the package `models` (package data of an installed copy, the folder
# models/ of a checkout), found through the import system, not relative to this file.
MODELS = pathlib.Path(str(importlib.resources.files("models")))
GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclass
class BushingParams:
    """Stiffness and damping of each grasp bushing (LinearBushingRollPitchYaw), per axis of
    the bushing frame. A finger contact sets the torque terms to zero (point contact)."""

    force_stiffness_N_per_m: list[float] = field(default_factory=lambda: [1.0e4] * 3)
    force_damping_N_s_per_m: list[float] = field(default_factory=lambda: [1.5e2] * 3)
    torque_stiffness_N_m_per_rad: list[float] = field(default_factory=lambda: [1.0e2] * 3)
    torque_damping_N_m_s_per_rad: list[float] = field(default_factory=lambda: [1.0] * 3)


@dataclass(frozen=True)
class GraspModel:
    """Which model files make the robot and the object, and which frames the bushings join."""

    name: str
    robot_file: str
    object_file: str
    robot_contact_frames: tuple[str, ...]
    object_contact_frames: tuple[str, ...]
    contact_types: tuple[str, ...]
    object_body: str = "object"


TWO_HANDS = GraspModel(
    name="two_hands",
    robot_file="humanoid_two_arm.sdf",
    object_file="object_bar.sdf",
    robot_contact_frames=("right_contact", "left_contact"),
    object_contact_frames=("contact_1", "contact_2"),
    contact_types=("hand", "hand"),
)
THREE_FINGERS = GraspModel(
    name="three_fingers",
    robot_file="three_finger_hand.sdf",
    object_file="object_sphere.sdf",
    robot_contact_frames=("f1_tip", "f2_tip", "f3_tip"),
    object_contact_frames=("contact_1", "contact_2", "contact_3"),
    contact_types=("finger", "finger", "finger"),
)
GRASP_MODELS = {TWO_HANDS.name: TWO_HANDS, THREE_FINGERS.name: THREE_FINGERS}


def grasp_model(name: str) -> GraspModel:
    """The GraspModel of a scenario's `grasp` name (`two_hands` or `three_fingers`)."""
    if name not in GRASP_MODELS:
        raise ValueError(f"unknown grasp {name!r}; expected one of {sorted(GRASP_MODELS)}")
    return GRASP_MODELS[name]


@dataclass
class WorldHandles:
    """What the rest of the diagram needs to know about the simulated world."""

    plant: MultibodyPlant
    scene_graph: object
    grasp: GraspModel
    robot: object  # ModelInstanceIndex
    object_instance: object
    object_body: object
    bushings: list


def _add_models(plant: MultibodyPlant, grasp: GraspModel, with_object: bool):
    parser = Parser(plant)
    robot = parser.AddModels(str(MODELS / grasp.robot_file))[0]
    obj = parser.AddModels(str(MODELS / grasp.object_file))[0] if with_object else None
    return robot, obj


def add_plant(builder, grasp: GraspModel = TWO_HANDS, bushing: BushingParams | None = None,
              plant_config: MultibodyPlantConfig | None = None) -> WorldHandles:
    """Adds the arms, the free object and one bushing per contact to `builder`."""
    bushing = bushing or BushingParams()
    plant_config = plant_config or MultibodyPlantConfig(time_step=5e-4)
    plant, scene_graph = AddMultibodyPlant(plant_config, builder)
    robot, obj = _add_models(plant, grasp, with_object=True)
    plant.mutable_gravity_field().set_gravity_vector(GRAVITY)
    bushings = []
    for frame_a, frame_c, kind in zip(grasp.robot_contact_frames, grasp.object_contact_frames,
                                      grasp.contact_types):
        torque_k = np.asarray(bushing.torque_stiffness_N_m_per_rad, float)
        torque_d = np.asarray(bushing.torque_damping_N_m_s_per_rad, float)
        if kind == "finger":
            torque_k, torque_d = np.zeros(3), np.zeros(3)
        bushings.append(plant.AddForceElement(LinearBushingRollPitchYaw(
            plant.GetFrameByName(frame_a, robot),
            plant.GetFrameByName(frame_c, obj),
            torque_k, torque_d,
            np.asarray(bushing.force_stiffness_N_per_m, float),
            np.asarray(bushing.force_damping_N_s_per_m, float),
        )))
    plant.Finalize()
    return WorldHandles(plant, scene_graph, grasp, robot, obj,
                        plant.GetBodyByName(grasp.object_body, obj), bushings)


def object_grasp_model(plant: MultibodyPlant, grasp: GraspModel, context=None):
    """(p_OC, R_OC): the object's contact frames in its body frame, from the object model.
    This is the controller's model of where it holds the object."""
    context = context or plant.CreateDefaultContext()
    body = plant.GetBodyByName(grasp.object_body)
    p, R = [], []
    for name in grasp.object_contact_frames:
        X_BC = plant.GetFrameByName(name).CalcPose(context, body.body_frame())
        p.append(X_BC.translation())
        R.append(X_BC.rotation().matrix())
    return np.array(p), np.array(R)


def object_model_mass(grasp_name: str) -> float:
    """The object's mass in its model file (kg)."""
    model = grasp_model(grasp_name)
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(MODELS / model.object_file))
    plant.Finalize()
    return plant.GetBodyByName(model.object_body).default_mass()


def make_controller_plant(grasp: GraspModel = TWO_HANDS) -> MultibodyPlant:
    """The controller's own model: the robot alone (no object), continuous, same files."""
    plant = MultibodyPlant(0.0)
    _add_models(plant, grasp, with_object=False)
    plant.mutable_gravity_field().set_gravity_vector(GRAVITY)
    plant.Finalize()
    return plant


@dataclass
class InitialState:
    """The paper's initial state (Section VII): q4 = q11 = 90 deg, the rest 0; the object
    at (0, 0.5, -0.4) m with xyz Euler angles (90, 0, 0) deg.

    preload_weight lowers the object by the sag of the bushings under its weight, so the
    run starts in static equilibrium (interaction force still zero) instead of dropping.
    """

    joint_positions_deg: dict[str, float] = field(
        default_factory=lambda: {"q4": 90.0, "q11": 90.0})
    object_position_m: list[float] = field(default_factory=lambda: [0.0, 0.5, -0.4])
    object_rpy_deg: list[float] = field(default_factory=lambda: [90.0, 0.0, 0.0])
    preload_weight: bool = True


def joint_position_vector(plant: MultibodyPlant, model_instance, values_deg: dict) -> np.ndarray:
    """The robot's joint position vector (rad) with the named joints set, the rest 0."""
    names = robot_joint_names(plant, model_instance)
    q = np.zeros(len(names))
    for name, value in values_deg.items():
        if name not in names:
            raise ValueError(f"unknown joint {name!r}; the robot has joints {names}")
        q[names.index(name)] = np.deg2rad(value)
    return q


def robot_joint_names(plant: MultibodyPlant, model_instance) -> list[str]:
    """The names of the robot's one-DOF joints, in the order of its positions."""
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(model_instance)]
    joints = [j for j in joints if j.num_positions() == 1]
    return [j.name() for j in sorted(joints, key=lambda j: j.position_start())]


def object_pose(initial: InitialState) -> RigidTransform:
    """X_WO of the initial object pose (before the weight preload)."""
    return RigidTransform(
        RollPitchYaw(np.deg2rad(initial.object_rpy_deg)),
        np.asarray(initial.object_position_m, float),
    )


def set_initial_state(world: WorldHandles, plant_context, initial: InitialState | None = None):
    """Sets the arms' joints and the object's pose in the plant's context (zero velocity)."""
    initial = initial or InitialState()
    plant = world.plant
    q_robot = joint_position_vector(plant, world.robot, initial.joint_positions_deg)
    plant.SetPositions(plant_context, world.robot, q_robot)
    plant.SetVelocities(plant_context, world.robot, np.zeros_like(q_robot))
    X_WO = object_pose(initial)
    if initial.preload_weight:
        mass = world.object_body.get_mass(plant_context)
        k_world_z = sum(_world_stiffness(world, plant_context, b)[2, 2] for b in world.bushings)
        X_WO = RigidTransform(X_WO.rotation(),
                              X_WO.translation() + mass * GRAVITY / k_world_z)
    plant.SetFreeBodyPose(plant_context, world.object_body, X_WO)
    plant.SetFreeBodySpatialVelocity(plant_context, world.object_body,
                                     SpatialVelocity(np.zeros(6)))


def _world_stiffness(world, plant_context, bushing):
    """The bushing's translational stiffness matrix in world coordinates (small motion)."""
    R_WA = bushing.frameA().CalcPoseInWorld(plant_context).rotation().matrix()
    K = np.diag(bushing.force_stiffness_constants())
    return R_WA @ K @ R_WA.T

