"""The simulated world: arms, object and bushing grasps in one MultibodyPlant.

`add_plant(builder, config)` builds the plant and scene graph; `set_initial_state` sets the
paper's initial state (Section VII); `make_controller_plant` builds the controller's own
arm-only model from the same files, as a real robot controller would hold.
"""


import copy
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.tree import LinearBushingRollPitchYaw
from pydrake.systems.primitives import MatrixGain

from diagrams.world.environment import Environment, add_environment, filter_grasp_collisions
from diagrams.scenario.plant_fields import BushingParams, InitialState  # noqa: F401 (re-exported)
from diagrams.world.model_files import MODELS  # noqa: F401 (re-exported: it lived here)
from diagrams.world.robot import (
    SHIPPED,
    RobotDescription,
    add_robot_models,
    driven_joints,
    joint_label,
    shipped_description,
)

GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclass(frozen=True)
class GraspModel:
    """The grasp as the plants hold it: the contact frames' names on the robot (unique in
    the controller's plant), the object's contact frames, the contact types, and the
    object's model instance and body names. Built from a RobotDescription
    (diagrams/world/robot.py) by `grasp_of`; TWO_HANDS and THREE_FINGERS are the shipped ones."""

    name: str
    robot_file: str
    object_file: str
    robot_contact_frames: tuple[str, ...]
    object_contact_frames: tuple[str, ...]
    contact_types: tuple[str, ...]
    object_body: str = "object"
    object_model: str = ""  # the object's model instance name ("" : found by body name)


def grasp_of(description: RobotDescription, robot_contact_frames,
             object_model: str = "") -> GraspModel:
    """The GraspModel of a description whose robot contact frames are named
    `robot_contact_frames` in the plants (the frames add_robot_models made)."""
    return GraspModel(
        name=description.name or "robot", robot_file=description.models[0].file,
        object_file=description.object.file,
        robot_contact_frames=tuple(robot_contact_frames),
        object_contact_frames=tuple(c.object_frame for c in description.contacts),
        contact_types=description.contact_types, object_body=description.object.body,
        object_model=object_model)


# The shipped descriptions' contacts sit on named frames with no offset: the plants use
# those frames themselves (diagrams/world/robot.py), so their names are known without building.
TWO_HANDS = grasp_of(SHIPPED["two_hands"], [c.frame for c in SHIPPED["two_hands"].contacts])
THREE_FINGERS = grasp_of(SHIPPED["three_fingers"],
                         [c.frame for c in SHIPPED["three_fingers"].contacts])
GRASP_MODELS = {TWO_HANDS.name: TWO_HANDS, THREE_FINGERS.name: THREE_FINGERS}


def _description(robot) -> RobotDescription:
    """A RobotDescription from a description, a shipped grasp name or a GraspModel."""
    if isinstance(robot, RobotDescription):
        return robot
    if isinstance(robot, GraspModel):
        return shipped_description(robot.name)
    return shipped_description(robot)


@dataclass
class WorldHandles:
    """What the rest of the diagram needs to know about the simulated world.

    robot: the first (often the only) robot model instance; robot_instances: all of them.
    joint_names: the driven joints in the controller's order. robot_state_output: the
    robot's state [q; v] in that order (the plant's instance port when its order already
    is that, else a selection MatrixGain "robot_state_selector");
    robot_actuation_input: where the controller's torque (that order) goes."""

    plant: MultibodyPlant
    scene_graph: object
    grasp: GraspModel
    robot: object  # ModelInstanceIndex
    object_instance: object
    object_body: object
    bushings: list
    description: RobotDescription | None = None
    robot_instances: list = field(default_factory=list)
    joint_names: list = field(default_factory=list)
    joints: list = field(default_factory=list)  # the driven Joints of `plant`, same order
    robot_state_output: object = None
    robot_actuation_input: object = None
    environment_bodies: list = field(default_factory=list)  # diagrams/world/environment.py


def _build(plant: MultibodyPlant, description: RobotDescription, with_object: bool):
    built = add_robot_models(plant, description, with_object)
    plant.mutable_gravity_field().set_gravity_vector(GRAVITY)
    return built


def add_plant(builder, grasp=TWO_HANDS, bushing: BushingParams | None = None,
              plant_config: MultibodyPlantConfig | None = None,
              environment: Environment | None = None) -> WorldHandles:
    """Adds the robot, the free object, one bushing per contact and the environment's
    bodies to `builder`. `grasp`: a RobotDescription, a shipped grasp name or GraspModel.
    With environment bodies, the plant's contact model is the environment's; the robot's
    collisions with the object and with itself are filtered either way."""
    description = _description(grasp)
    bushing = bushing or BushingParams()
    plant_config = plant_config or MultibodyPlantConfig(time_step=5e-4)
    environment = environment or Environment()
    if environment.bodies:
        plant_config = copy.copy(plant_config)
        plant_config.contact_model = environment.contact_model
    plant, scene_graph = AddMultibodyPlant(plant_config, builder)
    built = _build(plant, description, with_object=True)
    environment_bodies = add_environment(plant, environment)
    bushings = []
    for frame_a, frame_c, kind in zip(built.contact_frames, built.object_contact_frames,
                                      description.contact_types):
        torque_k = np.asarray(bushing.torque_stiffness_N_m_per_rad, float)
        torque_d = np.asarray(bushing.torque_damping_N_m_s_per_rad, float)
        if kind == "finger":
            torque_k, torque_d = np.zeros(3), np.zeros(3)
        bushings.append(plant.AddForceElement(LinearBushingRollPitchYaw(
            frame_a, frame_c, torque_k, torque_d,
            np.asarray(bushing.force_stiffness_N_per_m, float),
            np.asarray(bushing.force_damping_N_s_per_m, float),
        )))
    plant.Finalize()
    filter_grasp_collisions(plant, scene_graph, built.instances, built.object_body)
    named = driven_joints(plant, built)
    world = WorldHandles(plant, scene_graph, grasp_of(
        description, [f.name() for f in built.contact_frames],
        plant.GetModelInstanceName(built.object_instance)),
                         built.instances[0], built.object_instance, built.object_body,
                         bushings, description, list(built.instances),
                         [n for n, _ in named], [j for _, j in named])
    world.environment_bodies = environment_bodies
    world.robot_state_output, world.robot_actuation_input = _robot_ports(builder, world)
    return world


def _robot_ports(builder, world: WorldHandles):
    """(the robot state output in the controller's joint order, the actuation input that
    takes the controller's torque): the plant's own instance ports when one instance's
    order is already the controller's, else selection MatrixGains."""
    plant, joints = world.plant, world.joints
    nq, nv = plant.num_positions(), plant.num_velocities()
    n = len(joints)
    actuators = [plant.get_joint_actuator(a) for a in plant.GetJointActuatorIndices()]
    act_of = {a.joint().index(): a for a in actuators}
    if len(world.robot_instances) == 1:
        inst = world.robot_instances[0]
        own = sorted((plant.get_joint(j) for j in plant.GetJointIndices(inst)
                      if plant.get_joint(j).num_velocities() > 0),
                     key=lambda j: j.position_start())
        inst_actuators = [a for a in actuators if a.model_instance() == inst]
        if ([j.index() for j in own] == [j.index() for j in joints]
                and [a.joint().index() for a in inst_actuators] == [j.index() for j in joints]):
            return plant.get_state_output_port(inst), plant.get_actuation_input_port(inst)
    S = np.zeros((2 * n, nq + nv))
    for i, j in enumerate(joints):
        S[i, j.position_start()] = 1.0
        S[n + i, nq + j.velocity_start()] = 1.0
    A = np.zeros((len(actuators), n))
    for i, j in enumerate(joints):
        A[actuators.index(act_of[j.index()]), i] = 1.0
    state = builder.AddNamedSystem("robot_state_selector", MatrixGain(S))
    builder.Connect(plant.get_state_output_port(), state.get_input_port())
    torque = builder.AddNamedSystem("robot_torque_to_actuation", MatrixGain(A))
    builder.Connect(torque.get_output_port(), plant.get_actuation_input_port())
    return state.get_output_port(), torque.get_input_port()


def object_grasp_model(plant: MultibodyPlant, grasp: GraspModel, context=None):
    """(p_OC, R_OC): the object's contact frames in its body frame, from the object model.
    This is the controller's model of where it holds the object."""
    context = context or plant.CreateDefaultContext()
    if grasp.object_model:
        obj = plant.GetModelInstanceByName(grasp.object_model)
        body = plant.GetBodyByName(grasp.object_body, obj)
        frames = [plant.GetFrameByName(n, obj) for n in grasp.object_contact_frames]
    else:
        body = plant.GetBodyByName(grasp.object_body)
        frames = [plant.GetFrameByName(n) for n in grasp.object_contact_frames]
    p, R = [], []
    for frame in frames:
        X_BC = frame.CalcPose(context, body.body_frame())
        p.append(X_BC.translation())
        R.append(X_BC.rotation().matrix())
    return np.array(p), np.array(R)


def object_model_mass(grasp) -> float:
    """The object's mass in its model file (kg); `grasp` as for add_plant."""
    description = _description(grasp)
    plant = MultibodyPlant(0.0)
    built = add_robot_models(plant, description, with_object=True)
    return built.object_body.default_mass()


def make_controller_plant(grasp=TWO_HANDS) -> MultibodyPlant:
    """The controller's own model: the robot alone (no object), continuous, same files,
    the same joints locked; `grasp` as for add_plant."""
    plant = MultibodyPlant(0.0)
    _build(plant, _description(grasp), with_object=False)
    plant.Finalize()
    return plant


def controller_joint_names(controller_plant: MultibodyPlant, grasp=TWO_HANDS) -> list[str]:
    """The driven joints' names in the controller plant's position order (scoped
    ``model::joint`` when the robot has several models)."""
    scoped = len(_description(grasp).models) > 1
    joints = sorted((controller_plant.get_joint(j) for j in controller_plant.GetJointIndices()
                     if controller_plant.get_joint(j).num_velocities() > 0),
                    key=lambda j: j.position_start())
    return [joint_label(controller_plant, j, scoped) for j in joints]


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


def joint_positions(joint_names, joints, values_deg: dict, field="joint_positions_deg"):
    """The position vector (rad; m for a prismatic joint) of `joints` (named `joint_names`)
    with the named ones set from `values_deg` (deg; m for a prismatic joint), the rest 0."""
    q = np.zeros(len(joint_names))
    for name, value in values_deg.items():
        if name not in joint_names:
            raise ValueError(f"unknown joint {name!r} in {field}; the robot has joints "
                             f"{list(joint_names)}")
        i = list(joint_names).index(name)
        q[i] = value if joints[i].type_name() == "prismatic" else np.deg2rad(value)
    return q


def set_initial_state(world: WorldHandles, plant_context, initial: InitialState | None = None):
    """Sets the robot's joints and the object's pose in the plant's context (zero
    velocity)."""
    initial = initial or InitialState()
    plant = world.plant
    q_robot = joint_positions(world.joint_names, world.joints, initial.joint_positions_deg,
                              "initial_state.joint_positions_deg")
    q, v = plant.GetPositions(plant_context), plant.GetVelocities(plant_context)
    for joint, value in zip(world.joints, q_robot):
        q[joint.position_start()] = value
        v[joint.velocity_start()] = 0.0
    plant.SetPositions(plant_context, q)
    plant.SetVelocities(plant_context, v)
    X_WO = object_pose(initial)
    if initial.preload_weight:
        mass = world.object_body.get_mass(plant_context)
        k_world_z = sum(_world_stiffness(world, plant_context, b)[2, 2] for b in world.bushings)
        X_WO = RigidTransform(X_WO.rotation(),
                              X_WO.translation() + mass * GRAVITY / k_world_z)
    plant.SetFreeBodyPose(plant_context, world.object_body, X_WO)
    plant.SetFreeBodySpatialVelocity(plant_context, world.object_body,
                                     SpatialVelocity(np.zeros(6)))
    if initial.preload_squeeze_N is not None:
        preload_squeeze(world, plant_context, initial.preload_squeeze_N)


def bushing_wrenches_on_object(world: WorldHandles, plant_context) -> np.ndarray:
    """(n, 6): each bushing's wrench on the object [moment about A_o; force], frame N (minus
    Drake's F_A_A rotated to N, as HandWrenchSensor reports it)."""
    out = []
    for b in world.bushings:
        R_WA = b.frameA().CalcPoseInWorld(plant_context).rotation().matrix()
        F = b.CalcBushingSpatialForceOnFrameA(plant_context)
        out.append(np.concatenate([-R_WA @ F.rotational(), -R_WA @ F.translational()]))
    return np.array(out)


def squeeze_internal_forces(p, f_star) -> np.ndarray:
    """(n, 3): the smallest internal contact forces (on the object, frame N) whose
    squeezes (15) f_ij = (f_i - f_j) . u_ij are f_star (one per pair i < j, or one for
    all), p (n, 3) the contact points: f = U lam with U's column ij +u_ij at i and -u_ij at
    j (forces along the lines between the contacts: no net force or moment), lam solving
    U^T U lam = f_star."""
    from systems.math.squeeze import squeeze_matrix

    U = squeeze_matrix(p)
    f_star = np.broadcast_to(np.asarray(f_star, float), (U.shape[1],))
    return (U @ np.linalg.solve(U.T @ U, f_star)).reshape(len(p), 3)


def preload_squeeze(world: WorldHandles, plant_context, f_star, iterations: int = 8,
                    tol_N: float = 1e-9):
    """Moves the robot's driven joints (from the state in `plant_context`) so that the
    bushings' wrenches on the object become their present values plus the internal forces
    of `squeeze_internal_forces` at the contacts (moments unchanged): Newton steps, the
    least-squares solution of the forces' Jacobian in the joints (central differences).
    Raises ValueError when the robot's joints cannot reach it to tol_N."""
    plant = world.plant
    starts = [j.position_start() for j in world.joints]
    p = np.array([b.frameA().CalcPoseInWorld(plant_context).translation()
                  for b in world.bushings])
    target = bushing_wrenches_on_object(world, plant_context)
    target[:, 3:] += squeeze_internal_forces(p, f_star)
    target = target.ravel()

    def residual(q):
        plant.SetPositions(plant_context, q)
        return bushing_wrenches_on_object(world, plant_context).ravel() - target

    q = plant.GetPositions(plant_context).copy()
    r = residual(q)
    for _ in range(iterations):
        if np.max(np.abs(r)) <= tol_N:
            break
        J = np.zeros((r.size, len(starts)))
        for k, s in enumerate(starts):
            e = np.zeros_like(q)
            e[s] = 1e-6
            J[:, k] = (residual(q + e) - residual(q - e)) / 2e-6
        q[starts] -= np.linalg.lstsq(J, r, rcond=None)[0]
        r = residual(q)
    if np.max(np.abs(r)) > tol_N:
        raise ValueError(f"initial_state.preload_squeeze_N = {list(np.atleast_1d(f_star))}: "
                         f"the robot's joints do not reach it (residual "
                         f"{np.max(np.abs(r)):.3g} N after {iterations} Newton steps)")
    plant.SetPositions(plant_context, q)


def _world_stiffness(world, plant_context, bushing):
    """The bushing's translational stiffness matrix in world coordinates (small motion)."""
    R_WA = bushing.frameA().CalcPoseInWorld(plant_context).rotation().matrix()
    K = np.diag(bushing.force_stiffness_constants())
    return R_WA @ K @ R_WA.T

