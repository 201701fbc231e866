"""The checks of a scenario that need its world built: the robot's joint names, the
object's contact points and the grasp geometry, the initial grasp gap, and the rows of the
table of what needs what (diagrams/scenario/options.py REQUIREMENTS) that ask whether the
compiled kinematics and bushing law model the robot and the world. diagrams/world/
validation.py calls them (and re-exports the public ones)."""

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from diagrams.scenario.fields import Scenario, robot_of
from diagrams.world.plant import (
    controller_joint_names,
    joint_positions,
    make_controller_plant,
    object_pose,
)
from diagrams.world.robot import SHIPPED, RobotDescription, add_robot_models, driven_joints
from systems.closed_chain import FINGER, ClosedChainError, check_not_collinear
from systems.declared import ScenarioError

_JOINT_NAMES = {}

# How far a hand's contact frame may be from the object's contact frame in the initial
# state: the bushings start nearly unstretched (a gap of 1 mm is 10 N at the default
# stiffness).
CONTACT_GAP_M, CONTACT_GAP_DEG = 1e-3, 1.0

# The bounds on the physical magnitudes (MASS_MAX_KG, DURATION_MAX_S, ...) and the reasons
# for them live in systems/declared.py, beside the declarations that use them.


def joint_names_of(robot) -> list[str]:
    """The robot's driven joint names (controller order) of a RobotDescription or a shipped
    grasp name (cached); RobotDescriptionError for a description that does not build."""
    description = robot if isinstance(robot, RobotDescription) else SHIPPED.get(robot)
    if description is None:
        raise ValueError(f"unknown grasp {robot!r}; expected one of {sorted(SHIPPED)}")
    key = repr(description)
    if key not in _JOINT_NAMES:
        plant = make_controller_plant(description)
        _JOINT_NAMES[key] = controller_joint_names(plant, description)
    return _JOINT_NAMES[key]


def _bare_world(description: RobotDescription):
    """(plant, BuiltRobot, context): the robot and the object in a plant without geometry
    or bushings, for the checks of the initial grasp."""
    plant = MultibodyPlant(0.0)
    built = add_robot_models(plant, description, with_object=True)
    plant.Finalize()
    return plant, built, plant.CreateDefaultContext()


def initial_contact_gaps(description: RobotDescription, initial,
                         world=None) -> list[tuple[float, float]]:
    """[(distance m, angle deg)] between each robot contact frame and its object contact
    frame at the initial state (joint angles and object pose, before the weight preload).
    `world`: the description's _bare_world, if already built (its context is set here)."""
    plant, built, context = world or _bare_world(description)
    named = driven_joints(plant, built)
    names, joints = [n for n, _ in named], [j for _, j in named]
    q = plant.GetPositions(context)
    for joint, value in zip(joints, joint_positions(names, joints, initial.joint_positions_deg)):
        q[joint.position_start()] = value
    plant.SetPositions(context, q)
    plant.SetFreeBodyPose(context, built.object_body, object_pose(initial))
    gaps = []
    for A, C in zip(built.contact_frames, built.object_contact_frames):
        X_AC = C.CalcPose(context, A)
        angle = np.degrees(X_AC.rotation().ToAngleAxis().angle())
        gaps.append((float(np.linalg.norm(X_AC.translation())), float(angle)))
    return gaps


def _object_contact_points(world) -> np.ndarray:
    """The object's contact frames' origins in the object frame (a _bare_world)."""
    plant, built, context = world
    return np.array([f.CalcPose(context, built.object_body.body_frame()).translation()
                     for f in built.object_contact_frames])


def check_grasp_geometry(description: RobotDescription, world=None):
    """Finger contacts must span a plane (three or more point contacts on a line cannot
    hold the object's rotation about that line, and eq. 12-13 needs r1 x r2 != 0).
    `world`: the description's _bare_world, if already built."""
    types = description.contact_types
    if types.count(FINGER) < 3:
        return
    p_OC = _object_contact_points(world or _bare_world(description))
    fingers = p_OC[[i for i, t in enumerate(types) if t == FINGER]]
    try:
        check_not_collinear(fingers, f"grasp {description.name or 'robot'!r} "
                                     f"({description.object.file})")
    except ClosedChainError as e:
        raise ScenarioError(str(e)) from None


def _tree_kinematics_models(sc: Scenario, world) -> str:
    """'' when the compiled tree kinematics models the controller's plant, else why not."""
    from systems.closed_chain import hand_flags
    from systems.multibody import UnsupportedPlant
    from systems.multibody.tree_kinematics import CompiledTreeKinematics

    description = robot_of(sc)
    plant = make_controller_plant(description)
    _, built, _ = world
    try:
        frames = [plant.GetFrameByName(f.name()) for f in built.contact_frames]
        CompiledTreeKinematics.from_plant(plant, frames, hand_flags(description.contact_types))
    except UnsupportedPlant as e:
        return str(e)
    return ""


def _bushing_law_models(sc: Scenario, world) -> str:
    """'' when the compiled bushing law models the simulated world, else why not."""
    from pydrake.systems.framework import DiagramBuilder

    from diagrams.world.plant import add_plant
    from systems.closed_chain import hand_flags
    from systems.multibody import UnsupportedPlant
    from systems.multibody.bushing_law import CompiledBushingLaw

    description = robot_of(sc)
    built_world = add_plant(DiagramBuilder(), description, sc.bushing, sc.plant,
                            sc.environment)
    try:
        CompiledBushingLaw.from_world(built_world.plant, built_world.bushings,
                                      make_controller_plant(description),
                                      hand_flags(description.contact_types))
    except UnsupportedPlant as e:
        return str(e)
    return ""


def _torque_limit_set(sc: Scenario, world) -> str:
    if sc.torque_limit_N_m is None and not sc.torque_limits_N_m:
        return "no torque limit is set"
    return ""


def _modular_stack(sc: Scenario, world) -> str:
    if sc.controller_stack != "modular":
        return f"controller_stack is {sc.controller_stack!r}"
    return ""


def _friction_for_point_contacts(sc: Scenario, world) -> str:
    if sc.friction_coefficient is None and "finger" in robot_of(sc).contact_types:
        return "the grasp has point contacts and friction_coefficient is null"
    return ""


def _internal_wrench_controller(sc: Scenario, world) -> str:
    if sc.controller == "admittance":
        return "controller is 'admittance'"
    return ""


# The checks of diagrams/scenario/options.py's REQUIREMENTS, by name: each returns '' when the
# requirement holds, else the reason.
REQUIREMENT_CHECKS = {"tree_kinematics": _tree_kinematics_models,
                      "bushing_law": _bushing_law_models,
                      "torque_limit_set": _torque_limit_set,
                      "modular_stack": _modular_stack,
                      "friction_for_point_contacts": _friction_for_point_contacts,
                      "internal_wrench_controller": _internal_wrench_controller}


def _field_value(sc: Scenario, dotted: str):
    value = sc
    for part in dotted.split("."):
        value = getattr(value, part)
    return value
