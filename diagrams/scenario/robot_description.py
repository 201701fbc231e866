"""The robot as a part of the scenario: plain data, loaded from a scenario's `robot:` field
with Drake's YAML loader like every other field. Which model files make it (URDF,
SDFormat or MJCF; `package://` paths), where they are welded, which joints the controller
drives (every other joint is locked at `locked_joints`), where each contact is, and the
object it holds. diagrams/world/robot.py puts a description into a MultibodyPlant.

The paper's humanoid and the three-finger hand are two such descriptions (`SHIPPED`), the
defaults of the scenario field `grasp`.
"""

from dataclasses import dataclass

from systems.closed_chain import CONTACT_SIZE
from systems.declared import Choices, Free, JointMap, Nested, ScenarioError, Shape, spec

# How the robot's visual meshes are shown (diagrams/world/model_files.py converts them).
VISUAL_MESH_OPTIONS = ("full", "decimated", "collision")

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
    ``package://<package>/<path>`` URI (diagrams/world/model_files.py). name: the model instance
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
    visual_meshes: how meshes Drake cannot load are shown (diagrams/world/model_files.py):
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
        doc="how meshes Drake cannot load are shown (diagrams/world/model_files.py)")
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
