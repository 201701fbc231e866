"""ObjectContactWrench: the true contact wrench on the object from the plant's contact results.

Four levels: the accumulation against hand-computed wrenches (with hand-built
PointPairContactInfo; pydrake binds only the empty ContactResults() and no constructor of
HydroelasticContactInfo, so ContactResults cannot be filled by hand); the system at a fixed
penetrating, sliding state against Drake's own generalized contact forces on the free
object (an independent computation, both contact models); a box at rest on a table against
statics (weight, offset origin, a push below the friction limit); and the robot-force
output with a second box as the "robot".
"""

from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    GeometryId,
    PenetrationAsPointPair,
    ProximityProperties,
    Sphere,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    ContactResults,
    CoulombFriction,
    ExternallyAppliedSpatialForce,
    MultibodyPlantConfig,
    PointPairContactInfo,
)
from pydrake.multibody.tree import BodyIndex, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource
from pydrake.common.value import AbstractValue

from systems.object_contact_wrench import (
    ContactTerm,
    ObjectContactWrench,
    contact_wrench_about,
    point_pair_terms,
)

G = 9.81
MU = 0.5
TIME_STEP = 5e-4
MODELS = ("point", "hydroelastic_with_fallback")
SIZE = np.array([0.2, 0.1, 0.05])  # the box, m
RADIUS = 0.01                      # its four bottom corner spheres, m
OBJECT_MASS, ROBOT_MASS = 2.0, 1.0
OFFSET = np.array([0.05, 0.0, 0.1])  # body origin O from the box centre (= its COM), box frame


# ---------------------------------------------------------------- the test world
def _props(compliant, resolution_hint=0.1):
    props = ProximityProperties()
    AddContactMaterial(dissipation=5.0, point_stiffness=1e5,
                       friction=CoulombFriction(MU, MU), properties=props)
    if compliant:
        AddCompliantHydroelasticProperties(resolution_hint=resolution_hint,
                                           hydroelastic_modulus=1e6, properties=props)
    else:
        AddRigidHydroelasticProperties(resolution_hint=resolution_hint, properties=props)
    return props


def _add_box(plant, name, mass, origin_offset, compliant=False):
    """A free box of `mass` (COM at its centre) whose body origin is `origin_offset` from
    that centre; it stands on four corner spheres, and a shorter box above them (clear of
    the table) is what another box can rest on. Hydroelastic: rigid, or compliant."""
    instance = plant.AddModelInstance(name)
    p_BoG = -np.asarray(origin_offset, float)  # the centre G in the body frame
    body = plant.AddRigidBody(name, instance,
                              SpatialInertia.SolidBoxWithMass(mass, *SIZE).Shift(-p_BoG))
    props = _props(compliant, resolution_hint=0.005)
    for sx in (-1, 1):
        for sy in (-1, 1):
            corner = [sx * (SIZE[0] / 2 - RADIUS), sy * (SIZE[1] / 2 - RADIUS),
                      -SIZE[2] / 2 + RADIUS]
            plant.RegisterCollisionGeometry(body, RigidTransform(p_BoG + corner),
                                            Sphere(RADIUS), f"{name}_foot_{sx}_{sy}", props)
    plant.RegisterCollisionGeometry(body, RigidTransform(p_BoG + [0, 0, 0.01]),
                                    Box(SIZE[0], SIZE[1], 0.03), f"{name}_top", props)
    return body, instance


def build_world(contact_model, origin_offset=(0, 0, 0), robot=False, push_N=None,
                sampled=True):
    """Table (compliant, top at z = 0) + object box [+ robot box] + ObjectContactWrench."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=TIME_STEP, contact_model=contact_model,
                             use_sampled_output_ports=sampled), builder)
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0, 0, -0.05]),
                                    Box(1.0, 1.0, 0.1), "table", _props(compliant=True))
    obj, obj_instance = _add_box(plant, "object", OBJECT_MASS, origin_offset)
    rob = _add_box(plant, "robot", ROBOT_MASS, (0, 0, 0), compliant=True)[0] if robot else None
    plant.Finalize()
    system = builder.AddNamedSystem("contact_wrench", ObjectContactWrench(
        plant, obj, plant.GetCollisionGeometriesForBody(obj),
        robot_body_indices=[rob.index()] if robot else ()))
    builder.Connect(plant.get_contact_results_output_port(), system.contact_results_input)
    builder.Connect(plant.get_state_output_port(), system.plant_state_input)
    if push_N is not None:
        push = ExternallyAppliedSpatialForce()
        push.body_index = obj.index()
        push.p_BoBq_B = -np.asarray(origin_offset, float)  # at the COM
        push.F_Bq_W = SpatialForce(np.zeros(3), np.asarray(push_N, float))
        source = builder.AddSystem(ConstantValueSource(AbstractValue.Make([push])))
        builder.Connect(source.get_output_port(), plant.get_applied_spatial_force_input_port())
    return SimpleNamespace(diagram=builder.Build(), plant=plant, model=contact_model,
                           object=obj, object_instance=obj_instance, robot=rob, system=system,
                           offset=np.asarray(origin_offset, float))


def _standing_pose(world, x=0.0):
    """X_WO with the box centre at (x, 0) and its feet just touching the table."""
    return RigidTransform(world.offset + [x, 0.0, SIZE[2] / 2])


def settle(world, duration_s=1.0):
    """Simulates from the box standing on the table (the robot box beside it); returns
    (system context, plant context) at the end."""
    simulator = Simulator(world.diagram)
    root = simulator.get_mutable_context()
    pc = world.plant.GetMyMutableContextFromRoot(root)
    x = -0.2 if world.robot is not None else 0.0
    world.plant.SetFreeBodyPose(pc, world.object, _standing_pose(world, x))
    if world.robot is not None:
        world.plant.SetFreeBodyPose(pc, world.robot, RigidTransform([0.25, 0.0, SIZE[2] / 2]))
    simulator.AdvanceTo(duration_s)
    return world.system.GetMyContextFromRoot(root), pc


def _com_from_origin(world, pc):
    """r_OG: the COM from the body origin, world frame."""
    X_WO = world.plant.EvalBodyPoseInWorld(pc, world.object)
    return X_WO.rotation().multiply(-world.offset)


# ---------------------------------------------------------------- 1. hand-built contacts
def _pair(a, b, f_Bc_W, p_WC):
    return PointPairContactInfo(BodyIndex(a), BodyIndex(b), np.asarray(f_Bc_W, float),
                                np.asarray(p_WC, float), 0.0, 0.0, PenetrationAsPointPair())


def test_point_pair_sign_object_as_a_and_as_b():
    """f_Bc_W is the force on B: the object (body 2) gets +f as B, -f as A; a pair not
    touching it is left out."""
    f = np.array([1.0, -2.0, 3.0])
    p = np.array([0.1, 0.2, 0.3])
    as_b, as_a, other = _pair(1, 2, f, p), _pair(2, 1, f, p), _pair(1, 3, f, p)
    terms = point_pair_terms([as_b, as_a, other], BodyIndex(2))
    assert len(terms) == 2
    np.testing.assert_array_equal(terms[0].force_W, f)
    np.testing.assert_array_equal(terms[1].force_W, -f)
    for term in terms:
        np.testing.assert_array_equal(term.point_W, p)
        np.testing.assert_array_equal(term.moment_W, np.zeros(3))


def test_wrench_about_origin_by_hand():
    """Two point contacts on the object (as B, then as A) and one hydroelastic-like term
    with a torque, about O = (1, 0, 0): worked out component by component."""
    p_WO = np.array([1.0, 0.0, 0.0])
    terms = point_pair_terms([_pair(0, 5, [0, 0, 10], [1.0, 0.5, 0.0]),    # object is B
                              _pair(5, 0, [4, 0, 0], [1.0, 0.0, 2.0])],    # object is A
                             5)
    terms.append(ContactTerm(np.array([0.0, 1.0, 0.0]), np.array([3.0, 0.0, 0.0]),
                             np.array([0.0, 0.0, 0.7])))
    # forces on the object: (0,0,10) at r=(0,.5,0); (-4,0,0) at r=(0,0,2); (0,1,0) at
    # r=(2,0,0) with 0.7 about z. Moments r x f: (5,0,0); (0,-8,0); (0,0,2) + (0,0,.7).
    expected = np.array([-4.0, 1.0, 10.0, 5.0, -8.0, 2.7])
    np.testing.assert_allclose(contact_wrench_about(p_WO, terms), expected, atol=1e-14)


def test_no_contact_gives_zero_wrench():
    np.testing.assert_array_equal(contact_wrench_about(np.ones(3), []), np.zeros(6))


# ---------------------------------------------------------------- construction errors
@pytest.fixture(scope="module")
def point_world():
    return build_world("point", robot=True)


def test_empty_geometry_ids_named(point_world):
    with pytest.raises(ValueError, match="object_geometry_ids is empty"):
        ObjectContactWrench(point_world.plant, point_world.object, [])


def test_geometry_ids_of_another_body_named(point_world):
    plant = point_world.plant
    robot_ids = plant.GetCollisionGeometriesForBody(point_world.robot)
    with pytest.raises(ValueError, match="not on it"):
        ObjectContactWrench(plant, point_world.object,
                            plant.GetCollisionGeometriesForBody(point_world.object)
                            + robot_ids[:1])
    with pytest.raises(ValueError, match="on it but not given"):
        ObjectContactWrench(plant, point_world.object,
                            plant.GetCollisionGeometriesForBody(point_world.object)[:2])
    with pytest.raises(ValueError, match="not on it"):
        ObjectContactWrench(plant, point_world.object, [GeometryId.get_new_id()])


@pytest.mark.parametrize("bad", [0, 99, "arm"])
def test_bad_robot_body_index_named(point_world, bad):
    ids = point_world.plant.GetCollisionGeometriesForBody(point_world.object)
    with pytest.raises(ValueError, match="robot_body_indices holds"):
        ObjectContactWrench(point_world.plant, point_world.object, ids,
                            robot_body_indices=[bad])


def test_object_as_robot_body_refused(point_world):
    ids = point_world.plant.GetCollisionGeometriesForBody(point_world.object)
    with pytest.raises(ValueError, match="not the object's"):
        ObjectContactWrench(point_world.plant, point_world.object, ids,
                            robot_body_indices=[point_world.object.index()])


# ---------------------------------------------------------------- 2. fixed state vs Drake
@pytest.fixture(params=MODELS)
def penetrating_context(request):
    """Unsampled ports, no step taken: the object tilted, sunk 1 mm into the table and
    sliding, its origin offset; the robot box sunk 1 mm into the object's top, sliding the
    other way. Returns (world, root context)."""
    world = build_world(request.param, origin_offset=OFFSET, robot=True, sampled=False)
    root = world.diagram.CreateDefaultContext()
    pc = world.plant.GetMyMutableContextFromRoot(root)
    R = RollPitchYaw(0.01, -0.005, 0.3).ToRotationMatrix()
    p_WG = np.array([0.02, -0.01, SIZE[2] / 2 - 1e-3])
    world.plant.SetFreeBodyPose(pc, world.object, RigidTransform(R, p_WG + R.multiply(OFFSET)))
    world.plant.SetFreeBodySpatialVelocity(pc, world.object,
                                           SpatialVelocity([0, 0, 0.3], [0.1, 0.05, -0.02]))
    top = p_WG[2] + 0.025  # the object's top surface (tilt neglected)
    world.plant.SetFreeBodyPose(pc, world.robot,
                                RigidTransform(R, [0.02, -0.01, top + SIZE[2] / 2 - 1e-3]))
    world.plant.SetFreeBodySpatialVelocity(pc, world.robot,
                                           SpatialVelocity([0, 0, -0.2], [-0.05, 0.0, 0.0]))
    return world, root


def test_wrench_matches_generalized_contact_forces(penetrating_context):
    """For a free body the generalized forces of its floating joint (v = [w_WB; v_WBo]) are
    [moment about Bo; force], world frame: Drake's J^T of the same contact forces.
    Both models; in each the object is body A of four contacts (id_M of four surfaces)
    and body B (id_N) of the other four: table below, robot box above."""
    world, root = penetrating_context
    pc = world.plant.GetMyContextFromRoot(root)
    results = world.plant.get_contact_results_output_port().Eval(pc)
    if world.model == "point":
        assert results.num_point_pair_contacts() == 8
        assert results.num_hydroelastic_contacts() == 0
    else:  # rigid feet on the compliant table, compliant robot feet on the rigid top
        assert results.num_hydroelastic_contacts() == 8
        assert results.num_point_pair_contacts() == 0
    ctx = world.system.GetMyContextFromRoot(root)
    port = world.plant.get_generalized_contact_forces_output_port(world.object_instance)
    tau = port.Eval(pc)
    expected = np.concatenate([tau[3:], tau[:3]])
    assert np.linalg.norm(expected[:3]) > 2 and np.linalg.norm(expected[3:]) > 0.1  # not trivial
    np.testing.assert_allclose(world.system.object_wrench_output.Eval(ctx), expected,
                               rtol=0, atol=1e-9 * np.abs(expected).max())
    assert world.system.object_contact_count_output.Eval(ctx)[0] == 8


def test_system_reads_its_inputs_only(penetrating_context):
    """The system on a context of its own with fixed inputs (the same contact results and
    state) gives the same wrench; an empty ContactResults gives zeros and no contacts."""
    world, root = penetrating_context
    pc = world.plant.GetMyContextFromRoot(root)
    results = world.plant.get_contact_results_output_port().Eval(pc)
    ctx = world.system.CreateDefaultContext()
    world.system.plant_state_input.FixValue(ctx, world.plant.GetPositionsAndVelocities(pc))
    world.system.contact_results_input.FixValue(ctx, results)
    in_diagram = world.system.object_wrench_output.Eval(world.system.GetMyContextFromRoot(root))
    np.testing.assert_array_equal(world.system.object_wrench_output.Eval(ctx), in_diagram)
    world.system.contact_results_input.FixValue(ctx, ContactResults())
    np.testing.assert_array_equal(world.system.object_wrench_output.Eval(ctx), np.zeros(6))
    assert world.system.object_contact_count_output.Eval(ctx)[0] == 0
    assert world.system.robot_force_output.Eval(ctx)[0] == 0


# ---------------------------------------------------------------- 3. at rest on a table
@pytest.fixture(params=[(m, o) for m in MODELS for o in ("centred", "offset")],
                ids=lambda p: f"{p[0]}-{p[1]}")
def resting(request):
    model, origin = request.param
    world = build_world(model, origin_offset=OFFSET if origin == "offset" else (0, 0, 0))
    return (world, *settle(world))


def _assert_contact_kind(world, pc):
    results = world.plant.get_contact_results_output_port().Eval(pc)
    if world.model == "point":
        assert results.num_point_pair_contacts() > 0
        assert results.num_hydroelastic_contacts() == 0
    else:
        assert results.num_hydroelastic_contacts() > 0
        assert results.num_point_pair_contacts() == 0


def test_box_at_rest_carries_its_weight(resting):
    """Statics: the table holds m g up, and about O the contact moment cancels gravity's:
    M = r_OG x (0, 0, m g), zero when O is the centre, (0, 0.05 m g, 0) for the offset."""
    world, ctx, pc = resting
    _assert_contact_kind(world, pc)
    assert np.linalg.norm(world.plant.GetVelocities(pc)) < 1e-3  # at rest
    wrench = world.system.object_wrench_output.Eval(ctx)
    weight = np.array([0.0, 0.0, OBJECT_MASS * G])
    np.testing.assert_allclose(wrench[:3], weight, atol=0.005 * OBJECT_MASS * G)
    moment = np.cross(_com_from_origin(world, pc), weight)
    np.testing.assert_allclose(wrench[3:], moment, atol=1e-3 * OBJECT_MASS * G * 0.1)
    assert world.system.object_contact_count_output.Eval(ctx)[0] == 4
    assert world.system.robot_force_output.Eval(ctx)[0] == 0


@pytest.mark.parametrize("model", MODELS)
def test_push_below_friction_limit_is_held_by_friction(model):
    """A push P = 0.4 mu m g along x at the COM: at rest friction is -P, and the whole
    contact wrench cancels push and gravity about O: M = -r_OG x (P, 0, -m g)."""
    push = np.array([0.4 * MU * OBJECT_MASS * G, 0.0, 0.0])
    world = build_world(model, origin_offset=OFFSET, push_N=push)
    ctx, pc = settle(world)
    _assert_contact_kind(world, pc)
    assert np.linalg.norm(world.plant.GetVelocities(pc)) < 1e-3
    wrench = world.system.object_wrench_output.Eval(ctx)
    np.testing.assert_allclose(wrench[0], -push[0], rtol=0.01)
    assert abs(wrench[1]) < 0.01 * push[0]
    loads = push + [0.0, 0.0, -OBJECT_MASS * G]
    np.testing.assert_allclose(wrench[3:], -np.cross(_com_from_origin(world, pc), loads),
                               atol=0.01 * push[0] * 0.1)


# ---------------------------------------------------------------- 4. the robot's contacts
@pytest.mark.parametrize("model", MODELS)
def test_robot_box_force_is_robot_force_only(model):
    """A second box (the "robot") on the table beside the object: its weight shows in
    robot_contact_force_N (sum |f|, friction ~0 at rest) and not in the object's wrench."""
    world = build_world(model, robot=True)
    ctx, pc = settle(world)
    _assert_contact_kind(world, pc)
    robot_force = world.system.robot_force_output.Eval(ctx)[0]
    np.testing.assert_allclose(robot_force, ROBOT_MASS * G, rtol=0.005)
    wrench = world.system.object_wrench_output.Eval(ctx)
    np.testing.assert_allclose(wrench[:3], [0, 0, OBJECT_MASS * G],
                               atol=0.005 * OBJECT_MASS * G)
    assert world.system.object_contact_count_output.Eval(ctx)[0] == 4
