"""The world the held object can touch: boxes (a table top, a box, a wall) welded to the
world, with Drake's own contact between them and the object.

An `Environment` is plain data (the scenario's `environment:` field). `add_environment`
welds each body to the world with a collision box (friction, and a compliant or rigid
hydroelastic representation) and a visual; `filter_grasp_collisions` excludes the contacts
between the robot's bodies and the object and among the robot's bodies: the grasp stays the
bushings, and only the object (and a robot link that hits the environment) touches the
world.

The contact model. Drake's `hydroelastic_with_fallback` is the default: the table top is
compliant-hydroelastic (a pressure field p = E e over the overlap volume), the object
rigid-hydroelastic, so the bar's flat face on the table gets a contact patch (0.02 m^2,
43 faces in `press_force`) and the force varies smoothly with the penetration. Point
contact between two boxes is one point at the deepest penetration, which jumps between the
corners of a flat face: measured at the 0.5 ms step (README "Contact with the environment"),
`press_force`'s normal force oscillates between 9.88 and 10.12 N under point contact and
stays at 10.000 N under hydroelastic contact; in `slide` point contact gives 7.9 to 11.3 N
and a friction force of 7.3 N (mu N = 5 N), hydroelastic 10.000 N and 5.00 N.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    CollisionFilterDeclaration,
    ProximityProperties,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia

from systems.declared import (
    BODY_SIZE_M,
    DISSIPATION_MAX_S_PER_M,
    HYDROELASTIC_MODULUS_MAX_PA,
    Choices,
    Free,
    Nested,
    Range,
    ScenarioError,
    Shape,
    check_fields,
    spec,
)

# Drake's contact models (MultibodyPlantConfig.contact_model) that an environment may use.
CONTACT_MODELS = ("hydroelastic_with_fallback", "point", "hydroelastic")
COMPLIANCE = ("compliant", "rigid")


@dataclass
class EnvironmentBody:
    """A box welded to the world: its centre's pose, size, Coulomb friction (static =
    dynamic), and contact compliance. `compliance`: "compliant" (a compliant-hydroelastic
    box of modulus `hydroelastic_modulus_Pa`) or "rigid". `dissipation_s_per_m`: Hunt-
    Crossley dissipation of the contact. Under `point` contact the hydroelastic properties
    are not used; the point stiffness is Drake's (from plant.penetration_allowance)."""

    name: str = spec(default="table", unit="-", bound=Free("a name"),
                     doc="the body's name (not used twice)")
    size_m: list[float] = spec(default_factory=lambda: [1.0, 1.0, 0.05], unit="m",
                               bound=Shape(3, Range(*BODY_SIZE_M)),
                               doc="the box's sides along its x, y, z")
    position_m: list[float] = spec(default_factory=lambda: [0.0, 0.0, 0.0], unit="m",
                                   bound=Shape(3), doc="the box centre's position in the world")
    rpy_deg: list[float] = spec(default_factory=lambda: [0.0, 0.0, 0.0], unit="deg",
                                bound=Shape(3),
                                doc="the box's orientation in the world (xyz Euler angles)")
    friction: float = spec(default=0.5, unit="1", bound=Range(0.0),
                           doc="Coulomb friction coefficient (static = dynamic)")
    compliance: str = spec(default="compliant", unit="-", bound=Choices(COMPLIANCE),
                           doc="'compliant' (compliant-hydroelastic, of modulus "
                               "hydroelastic_modulus_Pa) or 'rigid' (rigid-hydroelastic)")
    hydroelastic_modulus_Pa: float = spec(
        default=1.0e7, unit="Pa",
        bound=Range(0.0, HYDROELASTIC_MODULUS_MAX_PA, lo_open=True),
        doc="the hydroelastic modulus of a compliant box")
    dissipation_s_per_m: float = spec(
        default=5.0, unit="s/m", bound=Range(0.0, DISSIPATION_MAX_S_PER_M),
        doc="Hunt-Crossley dissipation of the contact")
    color_rgba: list[float] = spec(default_factory=lambda: [0.55, 0.45, 0.35, 1.0],
                                   unit="1", bound=Shape(4, Range(0.0, 1.0)),
                                   doc="the visual's colour (red, green, blue, alpha)")


@dataclass
class Environment:
    """The scenario's environment: the bodies ([]: none, the object touches nothing),
    Drake's contact model (set on the plant when there are bodies), and the direction
    called normal."""

    contact_model: str = spec(
        default="hydroelastic_with_fallback", unit="-", bound=Choices(CONTACT_MODELS),
        doc="Drake's contact model, set on the plant when there are bodies")
    bodies: list[EnvironmentBody] = spec(
        default_factory=list, unit="-", bound=Nested(),
        doc="boxes welded to the world ([]: none, the object touches nothing)")
    # The world direction the figures and summary.json call "normal" (the table's up).
    normal: list[float] = spec(
        default_factory=lambda: [0.0, 0.0, 1.0], unit="1", bound=Shape(3),
        doc="the world direction the figures and summary.json call normal (non-zero; the "
            "table's up)")


class EnvironmentConfigError(ScenarioError):
    """An environment entry that cannot be built: a ScenarioError whose `field` is the
    path below `environment` (path: environment.<field>)."""

    def __init__(self, field: str, value, expected: str):
        self.field, self.expected = field, expected
        super().__init__(f"environment.{field} = {value!r}: expected {expected}",
                         path=f"environment.{field}", value=value, allowed=expected)

    @classmethod
    def of_field(cls, path, value, allowed, scenario=None):
        return cls(path.removeprefix("environment."), value, allowed)


def check_environment(env: Environment):
    """Raises EnvironmentConfigError for a bad entry: a field outside its declared bound
    (an unknown contact model or compliance, sizes, friction, modulus, dissipation, colour,
    non-finite poses), a zero normal, a name used twice."""
    check_fields(env, "environment", error=EnvironmentConfigError)
    if np.linalg.norm(np.asarray(env.normal, float)) == 0:
        raise EnvironmentConfigError("normal", env.normal, "a non-zero direction")
    names = set()
    for i, b in enumerate(env.bodies):
        if not b.name or b.name in names:
            raise EnvironmentConfigError(f"bodies[{i}].name", b.name, "a name not used twice")
        names.add(b.name)


def contact_properties(friction: float, compliance: str, modulus_Pa: float,
                       dissipation_s_per_m: float, size_m) -> ProximityProperties:
    """Drake proximity properties of one box: friction, Hunt-Crossley dissipation, and a
    compliant (modulus) or rigid hydroelastic representation."""
    props = ProximityProperties()
    AddContactMaterial(dissipation=dissipation_s_per_m, point_stiffness=None,
                       friction=CoulombFriction(friction, friction), properties=props)
    if compliance == "compliant":
        AddCompliantHydroelasticProperties(resolution_hint=float(min(size_m)),
                                           hydroelastic_modulus=modulus_Pa, properties=props)
    else:
        AddRigidHydroelasticProperties(resolution_hint=float(min(size_m)), properties=props)
    return props


def add_environment(plant: MultibodyPlant, env: Environment) -> list:
    """Welds every body of `env` to the world of `plant` (not finalized), with a collision
    box and a visual; returns the bodies."""
    check_environment(env)
    instance = plant.AddModelInstance("environment") if env.bodies else None
    bodies = []
    for b in env.bodies:
        body = plant.AddRigidBody(b.name, instance, SpatialInertia(
            1.0, np.zeros(3), UnitInertia.SolidBox(*b.size_m)))
        X_WB = RigidTransform(RollPitchYaw(np.deg2rad(b.rpy_deg)), np.asarray(b.position_m, float))
        plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WB)
        shape = Box(*b.size_m)
        plant.RegisterCollisionGeometry(body, RigidTransform(), shape, f"{b.name}_collision",
                                        contact_properties(b.friction, b.compliance,
                                                           b.hydroelastic_modulus_Pa,
                                                           b.dissipation_s_per_m, b.size_m))
        plant.RegisterVisualGeometry(body, RigidTransform(), shape, f"{b.name}_visual",
                                     np.asarray(b.color_rgba, float))
        bodies.append(body)
    return bodies


def filter_grasp_collisions(plant: MultibodyPlant, scene_graph, robot_instances,
                            object_body):
    """Excludes every contact among the robot's bodies and the object: the grasp is the
    bushings, not contact geometry (the hands hold the object's faces, which their collision
    shapes overlap)."""
    bodies = [plant.get_body(i) for inst in robot_instances for i in plant.GetBodyIndices(inst)]
    geometries = plant.CollectRegisteredGeometries(bodies + [object_body])
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(geometries))
    return geometries
