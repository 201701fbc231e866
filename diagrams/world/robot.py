"""The robot as a part of the scenario: which model files make it, where they are welded,
which joints the controller drives, where each contact is, and the object it holds.

A `RobotDescription` is plain data (loaded from a scenario's `robot:` field with Drake's
YAML loader, like every other field). `add_robot_models` puts it into a MultibodyPlant,
the simulated world's and the controller's alike, so both are built from the same files by
the same code:

- every model file is parsed (URDF, SDFormat or MJCF; `package://` paths resolved through
  diagrams/world/model_files.py, which converts meshes Drake cannot load), renamed to the model's
  `name`, and welded to the world at its base pose when `base_frame` is given;
- every joint with degrees of freedom that is not in `driven_joints` is LOCKED: replaced by
  a weld at its `locked_joints` position (default 0). A weld, not Drake's joint locking,
  so that the controller's model has exactly the driven joints as its state (nq = nv = the
  number of driven joints) and its compiled kinematics sees a fixed link;
- a driven joint must be revolute or prismatic; one without an actuator gets one (URDF
  files without <transmission> elements declare none);
- each contact is a frame on a robot body: the named frame itself when the offset is zero
  and its name is unique, else a FixedOffsetFrame `robot_contact_<i>` at the offset.

Joint, body and frame names are the model's own; with several models they are scoped as
Drake scopes them, ``model::name`` (e.g. ``left::panda_joint1``), and the controller's
joint names (gains, targets, logs, figures) are those scoped names.

The paper's humanoid and the three-finger hand are two such descriptions (`SHIPPED`), the
defaults of the scenario field `grasp`.
"""


import contextlib
import logging
import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame

from systems.closed_chain import CONTACT_SIZE
from diagrams.scenario.robot_description import (  # noqa: F401 (re-exported)
    SCOPE,
    SHIPPED,
    ContactPoint,
    ModelFile,
    ObjectModel,
    RobotDescription,
    RobotDescriptionError,
    shipped_description,
)

@dataclass
class BuiltRobot:
    """What add_robot_models put into a plant."""

    instances: list  # ModelInstanceIndex per model file, in order
    driven: dict  # joint name (scoped with several models) -> JointIndex of a driven joint
    contact_frames: list  # the contact Frames on the robot, one per contact
    object_instance: object | None
    object_body: object | None
    object_contact_frames: list  # the object's Frames, one per contact


def _resolve(spec: str, visual_meshes: str, where: str):
    from diagrams.world import model_files

    try:
        path = model_files.resolve_model_file(spec)
        return model_files.loadable_model_file(path, visual_meshes=visual_meshes)
    except (ValueError, FileNotFoundError, ImportError) as e:
        raise RobotDescriptionError(where, spec, str(e)) from None


def _parse(plant: MultibodyPlant, spec: str, visual_meshes: str, where: str):
    from diagrams.world import model_files

    path = _resolve(spec, visual_meshes, where)
    parser = Parser(plant)
    parser.SetAutoRenaming(True)
    model_files.register_packages(parser.package_map())
    try:
        with _parser_warnings(spec):
            instances = parser.AddModels(str(path))
    except Exception as e:  # Drake reports parse errors as RuntimeError with the file
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise RobotDescriptionError(where, spec, f"does not parse: {first}") from None
    if len(instances) != 1:
        raise RobotDescriptionError(where, spec, f"expected one model in the file, "
                                                 f"found {len(instances)}")
    return instances[0]


_REPORTED = set()


class _Collect(logging.Filter):
    def __init__(self):
        super().__init__()
        self.messages = []

    def filter(self, record):
        self.messages.append(record.getMessage())
        return False


@contextlib.contextmanager
def _parser_warnings(spec: str):
    """Drake's parser warns once per unsupported element (a Panda URDF: one line per joint
    per parse, and a run parses each file several times): the warnings of one file are
    collected and reported as one line, the first time the file is parsed in the process."""
    drake_log = logging.getLogger("drake")
    collect = _Collect()
    drake_log.addFilter(collect)
    try:
        yield
    finally:
        drake_log.removeFilter(collect)
        if collect.messages and spec not in _REPORTED:
            _REPORTED.add(spec)
            tags = sorted({m.split("The tag '")[1].split("'")[0] for m in collect.messages
                           if "The tag '" in m})
            what = (f"ignored {len(collect.messages)} unsupported elements {tags}" if tags
                    else f"warned {len(collect.messages)} times; the first: "
                         f"{collect.messages[0]}")
            drake_log.warning(f"{spec}: Drake's parser {what}")


def _split(name: str, instances: dict):
    """(instance, local name) of a possibly scoped name `model::local`."""
    if SCOPE in name:
        model, local = name.rsplit(SCOPE, 1)
        return instances.get(model), local
    return None, name


def _frames_named(plant, name, instances: dict):
    """The frames called `name` (scoped or not) among the robot's model instances."""
    inst, local = _split(name, instances)
    pool = [inst] if inst is not None else list(instances.values())
    return [plant.GetFrameByName(local, i) for i in pool if plant.HasFrameNamed(local, i)]


def joint_label(plant, joint, scoped: bool) -> str:
    """The controller's name of `joint`: ``model::joint`` when `scoped` (several models)."""
    return (plant.GetModelInstanceName(joint.model_instance()) + SCOPE + joint.name()
            if scoped else joint.name())


def _joint_pose(joint, value: float) -> RigidTransform:
    """X_FM of a revolute or prismatic joint at `value` (rad or m)."""
    kind = joint.type_name()
    if kind == "revolute":
        return RigidTransform(RotationMatrix(AngleAxis(value, joint.revolute_axis())))
    return RigidTransform(np.asarray(joint.translation_axis(), float) * value)


def _check_vector(where, value, n):
    a = np.asarray(value, dtype=float) if isinstance(value, (list, tuple)) else None
    if a is None or a.shape != (n,) or not np.all(np.isfinite(a)):
        raise RobotDescriptionError(where, value, f"{n} finite numbers")
    return a


def add_robot_models(plant: MultibodyPlant, robot: RobotDescription,
                     with_object: bool = True) -> BuiltRobot:
    """Adds the robot (and the object, if with_object) of `robot` to `plant`, which must
    not be finalized; locks the non-driven joints and adds the contact frames. Raises
    RobotDescriptionError naming the field, the value and what was expected. The steps:
    the model files welded at their bases, the files' constraints, the driven and locked
    joints checked, the locks, the actuators, the contact frames, the object."""
    if not robot.models:
        raise RobotDescriptionError("models", robot.models, "at least one model file")
    if not robot.contacts:
        raise RobotDescriptionError("contacts", robot.contacts, "at least one contact")
    instances = _add_model_files(plant, robot)
    _apply_constraints_choice(plant, robot)
    labels = _moving_joints(plant, instances)
    driven = _check_joint_choice(robot, labels)
    _lock_joints(plant, robot, labels, driven)
    _actuate(plant, [labels[name] for name in driven])
    contact_frames = _contact_frames(plant, robot, instances)
    obj, body, object_frames = (_add_object(plant, robot) if with_object
                                else (None, None, []))
    return BuiltRobot(list(instances.values()), {n: labels[n].index() for n in driven},
                      contact_frames, obj, body, object_frames)


def _add_model_files(plant: MultibodyPlant, robot: RobotDescription) -> dict:
    """Each model file parsed, renamed and welded to the world at its base pose; returns
    model instance name -> instance."""
    instances = {}
    for k, m in enumerate(robot.models):
        inst = _parse(plant, m.file, robot.visual_meshes, f"models[{k}].file")
        if m.name:
            if plant.HasModelInstanceNamed(m.name):
                raise RobotDescriptionError(f"models[{k}].name", m.name,
                                            "a model name not used twice")
            plant.RenameModelInstance(inst, m.name)
        name = plant.GetModelInstanceName(inst)
        if name in instances:
            raise RobotDescriptionError(f"models[{k}].name", m.name,
                                        f"a model name not used twice ({name!r})")
        instances[name] = inst
        p = _check_vector(f"models[{k}].base_position_m", m.base_position_m, 3)
        rpy = _check_vector(f"models[{k}].base_rpy_deg", m.base_rpy_deg, 3)
        if m.base_frame:
            if not plant.HasFrameNamed(m.base_frame, inst):
                raise RobotDescriptionError(f"models[{k}].base_frame", m.base_frame,
                                            f"a frame of model {name!r}")
            plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(m.base_frame, inst),
                             RigidTransform(RollPitchYaw(np.deg2rad(rpy)), p))
    return instances


def _apply_constraints_choice(plant: MultibodyPlant, robot: RobotDescription):
    """The files' constraints (a URDF <mimic> is one): refused, or removed."""
    if plant.num_constraints() == 0:
        return
    if robot.constraints == "refuse":
        raise RobotDescriptionError(
            "constraints", robot.constraints,
            f"the model files declare {plant.num_constraints()} constraints (a URDF "
            "<mimic> is one), which the controller does not model: set "
            "robot.constraints to 'remove' to drop them (when the joints they couple "
            "are locked)")
    if robot.constraints != "remove":
        raise RobotDescriptionError("constraints", robot.constraints, "'refuse' or 'remove'")
    for cid in plant.GetConstraintIds():
        plant.RemoveConstraint(cid)


def _moving_joints(plant: MultibodyPlant, instances: dict) -> dict:
    """label -> joint of every joint with degrees of freedom (scoped labels with several
    models)."""
    scoped = len(instances) > 1
    moving = [plant.get_joint(j) for i in instances.values()
              for j in plant.GetJointIndices(i) if plant.get_joint(j).num_velocities() > 0]
    return {joint_label(plant, j, scoped): j for j in moving}


def _check_joint_choice(robot: RobotDescription, labels: dict) -> list:
    """The driven joints' labels, after checking driven_joints and locked_joints."""
    driven = list(robot.driven_joints) or list(labels)
    for name in driven:
        if name not in labels:
            raise RobotDescriptionError("driven_joints", name,
                                        f"a joint of the robot, one of {sorted(labels)}")
    for name, value in robot.locked_joints.items():
        if name not in labels:
            raise RobotDescriptionError(f"locked_joints.{name}", value,
                                        f"a joint of the robot, one of {sorted(labels)}")
        if name in driven:
            raise RobotDescriptionError(f"locked_joints.{name}", value,
                                        "a joint not in driven_joints")
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise RobotDescriptionError(f"locked_joints.{name}", value, "a finite number")
    for name in driven:
        joint = labels[name]
        if joint.type_name() not in ("revolute", "prismatic") or joint.num_velocities() != 1:
            raise RobotDescriptionError(
                "driven_joints", name, f"a revolute or prismatic joint (it is "
                f"{joint.type_name()!r}); lock it by leaving it out of driven_joints")
    return driven


def _lock_joints(plant: MultibodyPlant, robot: RobotDescription, labels: dict, driven):
    """Every joint not driven replaced by a weld at its locked_joints value (default 0),
    its actuator removed."""
    for name, joint in labels.items():
        if name in driven:
            continue
        if joint.type_name() not in ("revolute", "prismatic"):
            raise RobotDescriptionError("driven_joints", robot.driven_joints,
                                        f"joint {name!r} ({joint.type_name()}) cannot be "
                                        "locked: only revolute and prismatic joints can")
        value = float(robot.locked_joints.get(name, 0.0))
        value = math.radians(value) if joint.type_name() == "revolute" else value
        F, M = joint.frame_on_parent(), joint.frame_on_child()
        for a in list(plant.GetJointActuatorIndices()):
            if plant.get_joint_actuator(a).joint().index() == joint.index():
                plant.RemoveJointActuator(plant.get_joint_actuator(a))
        X_FM = _joint_pose(joint, value)
        plant.RemoveJoint(joint)
        plant.WeldFrames(F, M, X_FM)


def _actuate(plant: MultibodyPlant, joints):
    """An actuator for each driven joint that has none (URDFs without <transmission>)."""
    actuated = {plant.get_joint_actuator(a).joint().index()
                for a in plant.GetJointActuatorIndices()}
    for joint in joints:
        if joint.index() not in actuated:
            plant.AddJointActuator(f"{joint.name()}_actuator", joint)


def _contact_frames(plant: MultibodyPlant, robot: RobotDescription, instances: dict) -> list:
    """Each contact's frame on the robot: the named frame, or a FixedOffsetFrame at the
    offset (or when its name is not unique)."""
    contact_frames = []
    for i, c in enumerate(robot.contacts):
        where = f"contacts[{i}]"
        if c.type not in CONTACT_SIZE:
            raise RobotDescriptionError(f"{where}.type", c.type,
                                        f"one of {sorted(CONTACT_SIZE)}")
        found = _frames_named(plant, c.frame, instances)
        if len(found) != 1:
            expected = ("a frame or body of the robot" if not found else
                        "a name that is unique among the robot's models (scope it as "
                        "model::name)")
            raise RobotDescriptionError(f"{where}.frame", c.frame, expected)
        offset = _check_vector(f"{where}.offset_m", c.offset_m, 3)
        rpy = _check_vector(f"{where}.rpy_deg", c.rpy_deg, 3)
        frame = found[0]
        # The controller looks its contact frames up by name: a frame whose name another
        # model also has (two copies of one robot) gets a uniquely named twin.
        shared = sum(plant.HasFrameNamed(frame.name(), i) for i in instances.values()) > 1
        if np.any(offset != 0) or np.any(rpy != 0) or shared:
            frame = plant.AddFrame(FixedOffsetFrame(
                f"robot_contact_{i + 1}", frame,
                RigidTransform(RollPitchYaw(np.deg2rad(rpy)), offset)))
        contact_frames.append(frame)
    return contact_frames


def _add_object(plant: MultibodyPlant, robot: RobotDescription):
    """(the object's model instance, its body, its contact frames)."""
    obj = _parse(plant, robot.object.file, robot.visual_meshes, "object.file")
    if not plant.HasBodyNamed(robot.object.body, obj):
        raise RobotDescriptionError("object.body", robot.object.body,
                                    f"a body of the object model {robot.object.file!r}")
    body = plant.GetBodyByName(robot.object.body, obj)
    object_frames = []
    for i, c in enumerate(robot.contacts):
        if not plant.HasFrameNamed(c.object_frame, obj):
            raise RobotDescriptionError(f"contacts[{i}].object_frame", c.object_frame,
                                        f"a frame of the object model {robot.object.file!r}")
        object_frames.append(plant.GetFrameByName(c.object_frame, obj))
    return obj, body, object_frames


def driven_joints(plant: MultibodyPlant, built: BuiltRobot) -> list[tuple[str, object]]:
    """[(name, Joint)] of the driven joints in the order of their positions in the
    finalized `plant` (the controller's joint order)."""
    joints = [(n, plant.get_joint(j)) for n, j in built.driven.items()]
    return sorted(joints, key=lambda nj: nj[1].position_start())
