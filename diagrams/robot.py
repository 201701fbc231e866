"""The robot as a part of the scenario: which model files make it, where they are welded,
which joints the controller drives, where each contact is, and the object it holds.

A `RobotDescription` is plain data (loaded from a scenario's `robot:` field with Drake's
YAML loader, like every other field). `add_robot_models` puts it into a MultibodyPlant,
the simulated world's and the controller's alike, so both are built from the same files by
the same code:

- every model file is parsed (URDF, SDFormat or MJCF; `package://` paths resolved through
  diagrams/model_files.py, which converts meshes Drake cannot load), renamed to the model's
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

from diagrams.model_files import VISUAL_MESH_OPTIONS
from systems.declared import Choices, Free, JointMap, Nested, ScenarioError, Shape, spec
from systems.closed_chain import CONTACT_SIZE

SCOPE = "::"


class RobotDescriptionError(ScenarioError):
    """A robot description that cannot be built, with the field (below `robot`), the value
    and what is expected: a ScenarioError (the one error class of a refused scenario)
    whose path is robot.<field>."""

    def __init__(self, field: str, value, expected: str):
        self.field, self.expected = field, expected
        super().__init__(f"robot.{field} = {value!r}: {expected}", path=f"robot.{field}",
                         value=value, allowed=expected)



@dataclass
class ModelFile:
    """One model file of the robot and where it is welded to the world.

    file: a path relative to the shipped models/ folder, an absolute path, or a
    ``package://<package>/<path>`` URI (diagrams/model_files.py). name: the model instance
    name ("" keeps the file's). base_frame: the model's frame welded to the world at
    (base_position_m, base_rpy_deg) ("": the file welds the model itself)."""

    file: str = spec(default="", unit="-", bound=Free("a model file: a path or a URI"),
                     doc="the model file (URDF, SDFormat or MJCF): relative to models/, "
                         "absolute, or package://<package>/<path>")
    name: str = spec(default="", unit="-", bound=Free("a model name"),
                     doc="the model instance name (\"\": the file's), unique among the models")
    base_frame: str = spec(default="", unit="-", bound=Free("a frame name of the model"),
                           doc="the model's frame welded to the world (\"\": the file welds "
                               "the model itself)")
    base_position_m: list[float] = spec(
        default_factory=lambda: [0.0, 0.0, 0.0], unit="m", bound=Shape(3),
        doc="where base_frame is welded: its position in the world")
    base_rpy_deg: list[float] = spec(
        default_factory=lambda: [0.0, 0.0, 0.0], unit="deg", bound=Shape(3),
        doc="base_frame's orientation in the world (xyz Euler angles)")


@dataclass
class ContactPoint:
    """One contact between the robot and the object: the robot frame (or body) `frame`
    and the contact frame's pose in it (offset_m, rpy_deg); `type` "hand" (6-D wrench) or
    "finger" (point contact, force only); `object_frame`, the object model's frame that
    the contact frame is joined to by the bushing (the two coincide when the grasp is
    at rest)."""

    frame: str = spec(default="", unit="-", bound=Free("a frame or body name of the robot"),
                      doc="the robot frame or body the contact is on (scoped model::name "
                          "with several models)")
    offset_m: list[float] = spec(default_factory=lambda: [0.0, 0.0, 0.0], unit="m",
                                 bound=Shape(3),
                                 doc="the contact frame's position in `frame`")
    rpy_deg: list[float] = spec(default_factory=lambda: [0.0, 0.0, 0.0], unit="deg",
                                bound=Shape(3),
                                doc="the contact frame's orientation in `frame` (xyz Euler)")
    type: str = spec(default="hand", unit="-", bound=Choices(tuple(sorted(CONTACT_SIZE))),
                     doc="'hand' (a 6-D wrench) or 'finger' (a point contact, force only)")
    object_frame: str = spec(default="", unit="-", bound=Free("a frame name of the object"),
                             doc="the object model's frame the contact frame is joined to "
                                 "by the bushing")


@dataclass
class ObjectModel:
    """The held object: a model file with one free body `body`, which carries the
    contacts' object frames."""

    file: str = spec(default="object_bar.sdf", unit="-",
                     bound=Free("a model file: a path or a URI"),
                     doc="the object's model file (as robot.models[i].file)")
    body: str = spec(default="object", unit="-", bound=Free("a body name of the object"),
                     doc="the object's free body, which carries the contacts' object frames")


@dataclass
class RobotDescription:
    """The robot of a scenario (module docstring). driven_joints: the joints the
    controller drives, by name ([]: every joint with degrees of freedom); locked_joints:
    the positions of the other joints (deg for revolute, m for prismatic; default 0).
    visual_meshes: how meshes Drake cannot load are shown (diagrams/model_files.py):
    "decimated", "full" or "collision"."""

    name: str = spec(default="", unit="-", bound=Free("a text"),
                     doc="the name summary.json reports as `grasp`")
    models: list[ModelFile] = spec(default_factory=list, unit="-", bound=Nested(),
                                   doc="the model files of the robot (at least one)")
    driven_joints: list[str] = spec(
        default_factory=list, unit="-", bound=Free("joint names", many=True),
        doc="the joints the controller drives, by name ([]: every joint with degrees of "
            "freedom); the others are locked (welded)")
    locked_joints: dict[str, float] = spec(
        default_factory=dict, unit="deg", bound=JointMap(),
        doc="the positions of the locked joints by name (default 0; m for a prismatic joint)")
    contacts: list[ContactPoint] = spec(default_factory=list, unit="-", bound=Nested(),
                                        doc="the contacts with the object (two or more)")
    object: ObjectModel = spec(default_factory=ObjectModel, unit="-", bound=Nested(),
                               doc="the held object")
    visual_meshes: str = spec(
        default="decimated", unit="-", bound=Choices(VISUAL_MESH_OPTIONS),
        doc="how meshes Drake cannot load are shown (diagrams/model_files.py)")
    # Constraints the model files declare (a URDF <mimic> becomes a coupler constraint):
    # the controller models none, so "refuse" (the default) refuses such a model and
    # "remove" drops them; use it only when the joints they couple are locked.
    constraints: str = spec(
        default="refuse", unit="-", bound=Choices(("refuse", "remove")),
        doc="the model files' constraints (a URDF <mimic>), which the controller does not "
            "model: 'refuse' such a model, or 'remove' them (when the joints they couple "
            "are locked)")

    @property
    def contact_types(self) -> tuple:
        return tuple(c.type for c in self.contacts)


SHIPPED = {
    "two_hands": RobotDescription(
        name="two_hands",
        models=[ModelFile(file="humanoid_two_arm.sdf")],
        contacts=[ContactPoint(frame="right_contact", type="hand", object_frame="contact_1"),
                  ContactPoint(frame="left_contact", type="hand", object_frame="contact_2")],
        object=ObjectModel(file="object_bar.sdf")),
    "three_fingers": RobotDescription(
        name="three_fingers",
        models=[ModelFile(file="three_finger_hand.sdf")],
        contacts=[ContactPoint(frame=f"f{i}_tip", type="finger", object_frame=f"contact_{i}")
                  for i in (1, 2, 3)],
        object=ObjectModel(file="object_sphere.sdf")),
}


def shipped_description(grasp: str) -> RobotDescription:
    """The shipped RobotDescription of a `grasp` name."""
    if grasp not in SHIPPED:
        raise ValueError(f"unknown grasp {grasp!r}; expected one of {sorted(SHIPPED)} "
                         "(or a robot description in the scenario's `robot` field)")
    return SHIPPED[grasp]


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
    from diagrams import model_files

    try:
        path = model_files.resolve_model_file(spec)
        return model_files.loadable_model_file(path, visual_meshes=visual_meshes)
    except (ValueError, FileNotFoundError, ImportError) as e:
        raise RobotDescriptionError(where, spec, str(e)) from None


def _parse(plant: MultibodyPlant, spec: str, visual_meshes: str, where: str):
    from diagrams import model_files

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
    RobotDescriptionError naming the field, the value and what was expected."""
    if not robot.models:
        raise RobotDescriptionError("models", robot.models, "at least one model file")
    if not robot.contacts:
        raise RobotDescriptionError("contacts", robot.contacts, "at least one contact")
    instances = {}
    for k, m in enumerate(robot.models):
        where = f"models[{k}].file"
        inst = _parse(plant, m.file, robot.visual_meshes, where)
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
    if plant.num_constraints() > 0:
        if robot.constraints == "refuse":
            raise RobotDescriptionError(
                "constraints", robot.constraints,
                f"the model files declare {plant.num_constraints()} constraints (a URDF "
                "<mimic> is one), which the controller does not model: set "
                "robot.constraints to 'remove' to drop them (when the joints they couple "
                "are locked)")
        if robot.constraints != "remove":
            raise RobotDescriptionError("constraints", robot.constraints,
                                        "'refuse' or 'remove'")
        for cid in plant.GetConstraintIds():
            plant.RemoveConstraint(cid)
    scoped = len(instances) > 1
    moving = [plant.get_joint(j) for i in instances.values()
              for j in plant.GetJointIndices(i) if plant.get_joint(j).num_velocities() > 0]
    labels = {joint_label(plant, j, scoped): j for j in moving}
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
    actuated = {plant.get_joint_actuator(a).joint().index()
                for a in plant.GetJointActuatorIndices()}
    for name in driven:
        joint = labels[name]
        if joint.index() not in actuated:
            plant.AddJointActuator(f"{joint.name()}_actuator", joint)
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
    obj = body = None
    object_frames = []
    if with_object:
        obj = _parse(plant, robot.object.file, robot.visual_meshes, "object.file")
        if not plant.HasBodyNamed(robot.object.body, obj):
            raise RobotDescriptionError("object.body", robot.object.body,
                                        f"a body of the object model {robot.object.file!r}")
        body = plant.GetBodyByName(robot.object.body, obj)
        for i, c in enumerate(robot.contacts):
            if not plant.HasFrameNamed(c.object_frame, obj):
                raise RobotDescriptionError(f"contacts[{i}].object_frame", c.object_frame,
                                            f"a frame of the object model "
                                            f"{robot.object.file!r}")
            object_frames.append(plant.GetFrameByName(c.object_frame, obj))
    return BuiltRobot(list(instances.values()), {n: labels[n].index() for n in driven},
                      contact_frames, obj, body, object_frames)


def driven_joints(plant: MultibodyPlant, built: BuiltRobot) -> list[tuple[str, object]]:
    """[(name, Joint)] of the driven joints in the order of their positions in the
    finalized `plant` (the controller's joint order)."""
    joints = [(n, plant.get_joint(j)) for n, j in built.driven.items()]
    return sorted(joints, key=lambda nj: nj[1].position_start())
