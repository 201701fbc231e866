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
corners of a flat face: measured at the 0.5 ms step (docs/contact.md "Contact with the environment"),
`press_force`'s normal force oscillates between 9.88 and 10.12 N under point contact and
stays at 10.000 N under hydroelastic contact; in `slide` point contact gives 7.9 to 11.3 N
and a friction force of 7.3 N (mu N = 5 N), hydroelastic 10.000 N and 5.00 N.
"""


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

from diagrams.scenario.environment_fields import (  # noqa: F401 (re-exported)
    COMPLIANCE,
    CONTACT_MODELS,
    Environment,
    EnvironmentBody,
    EnvironmentConfigError,
    check_environment,
)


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
