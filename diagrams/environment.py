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

import math
from dataclasses import dataclass, field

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

    name: str = "table"
    size_m: list[float] = field(default_factory=lambda: [1.0, 1.0, 0.05])
    position_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    friction: float = 0.5
    compliance: str = "compliant"
    hydroelastic_modulus_Pa: float = 1.0e7
    dissipation_s_per_m: float = 5.0
    color_rgba: list[float] = field(default_factory=lambda: [0.55, 0.45, 0.35, 1.0])


@dataclass
class Environment:
    """The scenario's environment: the bodies ([]: none, the object touches nothing),
    Drake's contact model (set on the plant when there are bodies), and the direction
    called normal."""

    contact_model: str = "hydroelastic_with_fallback"
    bodies: list[EnvironmentBody] = field(default_factory=list)
    # The world direction the figures and summary.json call "normal" (the table's up).
    normal: list[float] = field(default_factory=lambda: [0.0, 0.0, 1.0])


class EnvironmentError(ValueError):
    """An environment entry that cannot be built, naming the field and the value."""

    def __init__(self, field: str, value, expected: str):
        self.field, self.value, self.expected = field, value, expected
        super().__init__(f"environment.{field} = {value!r}: {expected}")


def check_environment(env: Environment):
    """Raises EnvironmentError for a bad entry: unknown contact model or compliance, a size
    that is not three positive numbers, friction < 0, non-finite poses, a non-positive
    modulus, negative dissipation, duplicate names."""
    if env.contact_model not in CONTACT_MODELS:
        raise EnvironmentError("contact_model", env.contact_model,
                               f"one of {list(CONTACT_MODELS)}")
    normal = _vector("normal", env.normal, 3)
    if np.linalg.norm(normal) == 0:
        raise EnvironmentError("normal", env.normal, "a non-zero direction")
    names = set()
    for i, b in enumerate(env.bodies):
        where = f"bodies[{i}]"
        if not b.name or b.name in names:
            raise EnvironmentError(f"{where}.name", b.name, "a name not used twice")
        names.add(b.name)
        size = _vector(f"{where}.size_m", b.size_m, 3)
        if np.any(size <= 0):
            raise EnvironmentError(f"{where}.size_m", b.size_m, "three sizes > 0")
        _vector(f"{where}.position_m", b.position_m, 3)
        _vector(f"{where}.rpy_deg", b.rpy_deg, 3)
        color = _vector(f"{where}.color_rgba", b.color_rgba, 4)
        if np.any(color < 0) or np.any(color > 1):
            raise EnvironmentError(f"{where}.color_rgba", b.color_rgba,
                                   "four numbers in [0, 1]")
        if not _number(b.friction) or b.friction < 0:
            raise EnvironmentError(f"{where}.friction", b.friction, "a number >= 0")
        if b.compliance not in COMPLIANCE:
            raise EnvironmentError(f"{where}.compliance", b.compliance,
                                   f"one of {list(COMPLIANCE)}")
        if not _number(b.hydroelastic_modulus_Pa) or b.hydroelastic_modulus_Pa <= 0:
            raise EnvironmentError(f"{where}.hydroelastic_modulus_Pa",
                                   b.hydroelastic_modulus_Pa, "a number > 0")
        if not _number(b.dissipation_s_per_m) or b.dissipation_s_per_m < 0:
            raise EnvironmentError(f"{where}.dissipation_s_per_m", b.dissipation_s_per_m,
                                   "a number >= 0")


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _vector(where, value, n):
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise EnvironmentError(where, value, f"{n} numbers") from None
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise EnvironmentError(where, value, f"{n} finite numbers")
    return a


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
