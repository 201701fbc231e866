"""systems/multibody: the compiled tree kinematics and bushing law against Drake's own calls
(the randomized equivalence checks, which no longer run when a system is built), the
refusals of what the compiled forms cannot model or take, the two backends of ArmKinematics
and HandWrenchSensor through their ports, and the scratch plant context."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PrismaticJoint,
    RevoluteJoint,
    RotationalInertia,
    SpatialInertia,
    UnitInertia,
    UniversalJoint,
)
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from diagrams.world.plant import (
    GRASP_MODELS,
    BushingParams,
    InitialState,
    add_plant,
    make_controller_plant,
    set_initial_state,
)
from systems.arm_kinematics import ArmKinematics
from systems.closed_chain import HAND
from systems.faults import NonFiniteSignal
from systems.hand_wrench_sensor import HandWrenchSensor
from systems.math.status import BUSHING_OUT_OF_RANGE
from systems.multibody import UnsupportedPlant
from systems.multibody.bushing_law import BushingOutOfRange, CompiledBushingLaw
from systems.multibody.drake_reference import arm_kinematics, bushing_wrenches_on_object
from systems.multibody.plant_scratch import declare_plant_scratch
from systems.multibody.tree_kinematics import CompiledTreeKinematics

GRASPS = ["two_hands", "three_fingers"]
NOMINAL_DEG = {  # the scenarios' initial postures (well away from singular ones)
    "two_hands": {"q4": 90.0, "q11": 90.0},
    "three_fingers": {"f1_q3": -30.0, "f1_q4": 30.0, "f2_q3": -30.0, "f2_q4": 30.0,
                      "f3_q3": -30.0, "f3_q4": 30.0},
}
NOMINAL_OBJECT = {
    "two_hands": InitialState(),
    "three_fingers": InitialState(joint_positions_deg=NOMINAL_DEG["three_fingers"],
                                  object_position_m=[0.0, 0.0, 0.11464101615137755],
                                  object_rpy_deg=[0.0, 0.0, 0.0]),
}
# Non-uniform stiffness and damping on every axis, so that a swapped axis shows.
PARAMS = BushingParams(force_stiffness_N_per_m=[1e4, 2e4, 3e4],
                       force_damping_N_s_per_m=[150, 100, 50],
                       torque_stiffness_N_m_per_rad=[100, 200, 300],
                       torque_damping_N_m_s_per_rad=[1, 2, 3])
NAMES = ["p", "R", "J", "Jdot v", "M", "c"]


def _assert_same(ours, drake, rtol=1e-10):
    for name, a, b in zip(NAMES, ours, drake):
        np.testing.assert_allclose(a, b, rtol=0, atol=rtol * max(1.0, np.abs(b).max()),
                                   err_msg=name)


@pytest.fixture(scope="module", params=GRASPS)
def arm(request):
    """(grasp model, controller plant, contact frames, hand flags)."""
    model = GRASP_MODELS[request.param]
    plant = make_controller_plant(model)
    frames = [plant.GetFrameByName(n) for n in model.robot_contact_frames]
    return model, plant, frames, [t == HAND for t in model.contact_types]


@pytest.fixture(scope="module", params=GRASPS)
def world(request):
    """The simulated world with PARAMS bushings, and its robot-only plant."""
    model = GRASP_MODELS[request.param]
    return request.param, add_plant(DiagramBuilder(), model, PARAMS), make_controller_plant(model)


# ------------------------------------------------------------------- tree kinematics
def test_tree_kinematics_equals_drake(arm):
    """Every output (contact poses, J, Jdot v, M, c = Cv - tau_g) equals Drake's own
    computation at random states, to rounding."""
    model, plant, frames, hands = arm
    tree = CompiledTreeKinematics.from_plant(plant, frames, hands)
    rng = np.random.default_rng(7)
    context = plant.CreateDefaultContext()
    for _ in range(20):
        x = np.concatenate([rng.uniform(-np.pi, np.pi, plant.num_positions()),
                            rng.uniform(-2.0, 2.0, plant.num_velocities())])
        plant.SetPositionsAndVelocities(context, x)
        nv = plant.num_velocities()
        _assert_same(tree.compute(x[:nv], x[nv:]), arm_kinematics(plant, context, frames, hands))


def test_tree_kinematics_buffer_follows_the_layout(arm):
    model, plant, frames, hands = arm
    tree = CompiledTreeKinematics.from_plant(plant, frames, hands)
    L = tree.kinematics_layout
    assert L.size == tree.new_buffer().size
    assert L.view(tree.new_buffer(), "J").shape == (tree.m, tree.nv)
    x = np.random.default_rng(1).uniform(-1, 1, 2 * tree.nv)
    buf = tree.new_buffer()
    tree.compute_into(x, buf)
    np.testing.assert_array_equal(np.concatenate([L.view(buf, "q"), L.view(buf, "v")]), x)


def _three_body_plant(middle_joint="prismatic"):
    """Revolute, then `middle_joint` on an offset frame, then revolute."""
    plant = MultibodyPlant(0.0)
    inertia = SpatialInertia.MakeFromCentralInertia(1.3, [0.05, 0.02, -0.1],
                                                    RotationalInertia(0.02, 0.03, 0.04))
    bodies = [plant.AddRigidBody(f"b{i}", inertia) for i in range(3)]
    axis = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    X = RigidTransform(RotationMatrix(AngleAxis(0.4, axis)), [0.1, -0.2, 0.3])
    plant.AddJoint(RevoluteJoint("j0", plant.world_frame(), bodies[0].body_frame(), [0, 0, 1]))
    offset = plant.AddFrame(FixedOffsetFrame("f1", bodies[0].body_frame(), X))
    if middle_joint == "prismatic":
        plant.AddJoint(PrismaticJoint("j1", offset, bodies[1].body_frame(), [1, 0, 0]))
    else:
        plant.AddJoint(UniversalJoint("j1", offset, bodies[1].body_frame()))
    plant.AddJoint(RevoluteJoint("j2", bodies[1].body_frame(), bodies[2].body_frame(),
                                 [0, 1, 0]))
    plant.AddFrame(FixedOffsetFrame("tip", bodies[2].body_frame(),
                                    RigidTransform([0.0, 0.1, 0.2])))
    plant.Finalize()
    return plant


def test_tree_kinematics_prismatic_joint_equals_drake():
    """A prismatic joint between two revolute ones (not in the shipped robots)."""
    plant = _three_body_plant("prismatic")
    frames = [plant.GetFrameByName("tip")]
    tree = CompiledTreeKinematics.from_plant(plant, frames, [True])
    rng = np.random.default_rng(3)
    context = plant.CreateDefaultContext()
    for _ in range(10):
        q, v = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-2, 2, 3)
        plant.SetPositionsAndVelocities(context, np.concatenate([q, v]))
        _assert_same(tree.compute(q, v), arm_kinematics(plant, context, frames, [True]))


def test_tree_kinematics_refuses_a_floating_body_with_the_reason():
    plant = MultibodyPlant(0.0)
    body = plant.AddRigidBody("free", SpatialInertia(1.0, [0, 0, 0], UnitInertia(1, 1, 1)))
    plant.Finalize()
    with pytest.raises(UnsupportedPlant, match="num_positions 7 != num_velocities 6") as e:
        CompiledTreeKinematics.from_plant(plant, [body.body_frame()], [True])
    assert "use backend 'drake'" in str(e.value) and "kinematics: drake" in str(e.value)


def test_arm_kinematics_refuses_an_unsupported_joint_and_drake_serves_it():
    """A universal joint (2 dofs, nq == nv): backend 'compiled' is refused with the joint's
    name; backend 'drake' builds and runs."""
    plant = _three_body_plant("universal")
    with pytest.raises(UnsupportedPlant, match="joint 'j1' of type 'universal'") as e:
        ArmKinematics(plant, ["tip"], [HAND])
    assert isinstance(e.value, ValueError) and "kinematics: drake" in str(e.value)
    kin = ArmKinematics(plant, ["tip"], [HAND], backend="drake")
    assert kin.backend == "drake" and kin.tree is None
    ctx = kin.CreateDefaultContext()
    kin.arm_state_input.FixValue(ctx, np.full(8, 0.1))
    assert kin.arm_kinematics_output.Eval(ctx).J.shape == (6, 4)


def test_unknown_backend_is_refused_by_name(arm, world):
    model, plant, _, _ = arm
    allowed = r"unknown backend 'numpy'.*\['compiled', 'drake'\]"
    with pytest.raises(ValueError, match=allowed):
        ArmKinematics(plant, model.robot_contact_frames, model.contact_types, "numpy")
    name, w, robot = world
    with pytest.raises(ValueError, match=allowed):
        HandWrenchSensor(w.plant, w.bushings, GRASP_MODELS[name].contact_types,
                         robot_plant=robot, backend="numpy")


# ----------------------------------------------------------------------- bushing law
def _perturbed_state(w, context, rng):
    """A random posture with the object placed so that the first bushing is stretched and
    twisted a little (the others are wherever the posture puts them), random velocities."""
    plant = w.plant
    plant.SetPositions(context, rng.uniform(-0.5, 0.5, plant.num_positions()))
    X_WA = w.bushings[0].frameA().CalcPoseInWorld(context)
    X_AC = RigidTransform(RollPitchYaw(rng.uniform(-0.2, 0.2, 3)), rng.uniform(-0.01, 0.01, 3))
    X_OC = w.bushings[0].frameC().GetFixedPoseInBodyFrame()
    plant.SetFreeBodyPose(context, w.object_body, X_WA @ X_AC @ X_OC.inverse())
    plant.SetVelocities(context, rng.uniform(-1, 1, plant.num_velocities()))
    return plant.GetPositionsAndVelocities(context)


def test_bushing_law_equals_drakes_bushing_force(world):
    """The compiled wrenches against Drake's CalcBushingSpatialForceOnFrameA, rotated and
    negated as the sensor reports them, at random perturbed states (a sample out of the
    law's range is refused, not compared) and at the scenario's initial state."""
    name, w, robot = world
    hands = [t == HAND for t in GRASP_MODELS[name].contact_types]
    law = CompiledBushingLaw.from_world(w.plant, w.bushings, robot, hands)
    context = w.plant.CreateDefaultContext()
    rng = np.random.default_rng(2024)
    compared = 0
    for _ in range(30):
        x = _perturbed_state(w, context, rng)
        try:
            ours = law.wrenches(x)
        except BushingOutOfRange:
            continue
        drake = bushing_wrenches_on_object(w.bushings, hands, context)
        np.testing.assert_allclose(ours, drake, rtol=0, atol=1e-9 * max(1, np.abs(drake).max()))
        compared += 1
    assert compared >= 20
    set_initial_state(w, context, NOMINAL_OBJECT[name])
    w.plant.SetVelocities(context, rng.uniform(-0.3, 0.3, w.plant.num_velocities()))
    np.testing.assert_allclose(law.wrenches(w.plant.GetPositionsAndVelocities(context)),
                               bushing_wrenches_on_object(w.bushings, hands, context), atol=1e-9)


def test_bushing_law_into_buffers_reports_finiteness(world):
    """wrenches_into: the same wrenches as wrenches(), True for a finite sample, False (not a
    raise) for a NaN velocity, which the sensor then names."""
    name, w, robot = world
    hands = [t == HAND for t in GRASP_MODELS[name].contact_types]
    law = CompiledBushingLaw.from_world(w.plant, w.bushings, robot, hands)
    context = w.plant.CreateDefaultContext()
    set_initial_state(w, context, NOMINAL_OBJECT[name])
    x = w.plant.GetPositionsAndVelocities(context)
    f = np.full(law.wrenches(x).size, np.nan)
    assert law.wrenches_into(x, f, law.tree.new_buffer()) is True
    np.testing.assert_array_equal(f, law.wrenches(x))
    x[-1] = np.nan
    assert law.wrenches_into(x, f, law.tree.new_buffer()) is False


@pytest.mark.parametrize("R_AC", [RollPitchYaw(0.1, np.pi / 2, 0.2).ToRotationMatrix(),
                                  RotationMatrix.MakeZRotation(np.pi)],
                         ids=["pitch_90_deg", "rotation_pi"])
def test_bushing_law_refuses_a_sample_out_of_range(world, R_AC):
    name, w, robot = world
    hands = [t == HAND for t in GRASP_MODELS[name].contact_types]
    law = CompiledBushingLaw.from_world(w.plant, w.bushings, robot, hands)
    context = w.plant.CreateDefaultContext()
    set_initial_state(w, context, NOMINAL_OBJECT[name])
    b = w.bushings[0]  # the first refused (moving the object moves every bushing)
    X_WA = b.frameA().CalcPoseInWorld(context)
    X_OC = b.frameC().GetFixedPoseInBodyFrame()
    w.plant.SetFreeBodyPose(context, w.object_body,
                            X_WA @ RigidTransform(R_AC, [0, 0, 0]) @ X_OC.inverse())
    with pytest.raises(BushingOutOfRange, match="near pi or its pitch near") as e:
        law.wrenches(w.plant.GetPositionsAndVelocities(context))
    assert e.value.code == BUSHING_OUT_OF_RANGE
    assert e.value.bushing == law.bushing_names[0]
    assert repr(b.frameA().name()) in str(e.value)
    assert isinstance(e.value, RuntimeError)
    # the kernel's contract: NaN from the refused bushing's rows on
    rows = 6 if hands[0] else 3
    f = np.concatenate([np.zeros(rows), np.full(law.m - rows, np.nan)])
    assert law.failed_bushing(f) == 1


def test_bushing_law_refuses_an_unsupported_world(world):
    name, w, robot = world
    types = GRASP_MODELS[name].contact_types
    with pytest.raises(UnsupportedPlant, match="no robot_plant given") as e:
        HandWrenchSensor(w.plant, w.bushings, types)
    assert "bushing_model: drake" in str(e.value)
    other = make_controller_plant(GRASP_MODELS[GRASPS[1 - GRASPS.index(name)]])
    with pytest.raises(UnsupportedPlant, match="not in robot_plant|not in the plant"):
        HandWrenchSensor(w.plant, w.bushings, types, robot_plant=other)
    assert HandWrenchSensor(w.plant, w.bushings, types, backend="drake").backend == "drake"


# -------------------------------------------------------- the systems, both backends
@pytest.fixture(scope="module")
def kinematics_pair(arm):
    model, plant, _, _ = arm
    return [ArmKinematics(plant, model.robot_contact_frames, model.contact_types, backend=b)
            for b in ("compiled", "drake")]


@pytest.fixture
def kinematics_contexts(kinematics_pair):
    return [kin.CreateDefaultContext() for kin in kinematics_pair]


def test_arm_kinematics_backends_give_the_same_outputs(arm, kinematics_pair,
                                                       kinematics_contexts):
    plant = arm[1]
    assert [k.backend for k in kinematics_pair] == ["compiled", "drake"]
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = np.concatenate([rng.uniform(-np.pi, np.pi, plant.num_positions()),
                            rng.uniform(-2, 2, plant.num_velocities())])
        data, positions = [], []
        for kin, ctx in zip(kinematics_pair, kinematics_contexts):
            kin.arm_state_input.FixValue(ctx, x)
            data.append(kin.arm_kinematics_output.Eval(ctx))
            positions.append(kin.contact_positions_output.Eval(ctx))
        np.testing.assert_allclose(data[0].buffer, data[1].buffer, atol=1e-10)
        np.testing.assert_allclose(positions[0], positions[1], atol=1e-12)
        np.testing.assert_array_equal(data[1].q, x[:plant.num_positions()])


@pytest.fixture(scope="module")
def sensor_pair(world):
    name, w, robot = world
    types = GRASP_MODELS[name].contact_types
    return w, [HandWrenchSensor(w.plant, w.bushings, types, robot_plant=robot, backend=b)
               for b in ("compiled", "drake")]


@pytest.fixture
def sensor_contexts(sensor_pair):
    return [s.CreateDefaultContext() for s in sensor_pair[1]]


def test_hand_wrench_sensor_backends_give_the_same_outputs(sensor_pair, sensor_contexts):
    w, sensors = sensor_pair
    assert [s.backend for s in sensors] == ["compiled", "drake"]
    assert sensors[1].bushing_law is None
    context = w.plant.CreateDefaultContext()
    rng = np.random.default_rng(5)
    compared = 0
    for _ in range(10):
        x = _perturbed_state(w, context, rng)
        try:
            sensors[0].bushing_law.wrenches(x)
        except BushingOutOfRange:
            continue
        out = []
        for sensor, ctx in zip(sensors, sensor_contexts):
            sensor.plant_state_input.FixValue(ctx, x)
            out.append(sensor.hand_wrench_output.Eval(ctx))
        np.testing.assert_allclose(out[0], out[1], atol=1e-9 * max(1, np.abs(out[1]).max()))
        compared += 1
    assert compared >= 5


def test_hand_wrench_sensor_names_the_bushing_out_of_range(sensor_pair, sensor_contexts):
    w, sensors = sensor_pair
    context = w.plant.CreateDefaultContext()
    b = w.bushings[0]
    X_WA = b.frameA().CalcPoseInWorld(context)
    R = RollPitchYaw(0.0, np.pi / 2, 0.0).ToRotationMatrix()
    w.plant.SetFreeBodyPose(context, w.object_body, X_WA @ RigidTransform(R, [0, 0, 0])
                            @ b.frameC().GetFixedPoseInBodyFrame().inverse())
    sensors[0].plant_state_input.FixValue(sensor_contexts[0],
                                          w.plant.GetPositionsAndVelocities(context))
    sensor_contexts[0].SetTime(0.25)
    with pytest.raises(BushingOutOfRange, match=r"bushing 0 .* at t = 0\.2500 s"):
        sensors[0].hand_wrench_output.Eval(sensor_contexts[0])


def test_check_plant_parameters_refuses_a_changed_constant(sensor_pair):
    w, sensors = sensor_pair
    context = w.plant.CreateDefaultContext()
    for sensor in sensors:
        sensor.check_plant_parameters(context)  # the defaults: accepted
    b = w.bushings[-1]
    b.SetForceDampingConstants(context, [1.0, 2.0, 3.0])
    for sensor in sensors:
        with pytest.raises(ValueError, match=r"force_damping is \[1\.0, 2\.0, 3\.0\]") as e:
            sensor.check_plant_parameters(context)
        assert sensor.bushing_names[-1] in str(e.value)


# ---------------------------------------------------------------- the scratch context
class _ScratchUser(LeafSystem):
    """Outputs the plant's positions read back from the scratch context."""

    def __init__(self, plant):
        super().__init__()
        self.plant = plant
        self.state_input = self.DeclareVectorInputPort("plant_state",
                                                       plant.num_multibody_states())
        self.scratch = declare_plant_scratch(self, plant, self.state_input, "plant_state")
        self.calls = 0
        self.positions_output = self.DeclareVectorOutputPort(
            "positions", plant.num_positions(), self._calc,
            prerequisites_of_calc={self.scratch.ticket()})

    def _calc(self, context, output):
        self.calls += 1
        output.SetFromVector(self.plant.GetPositions(self.scratch.Eval(context)))


def test_plant_scratch_sets_the_state_in_its_calc(arm):
    plant = arm[1]
    system = _ScratchUser(plant)
    ctx = system.CreateDefaultContext()
    n = plant.num_positions()
    for value in (0.1, -0.3):
        x = np.concatenate([np.full(n, value), np.zeros(n)])
        system.state_input.FixValue(ctx, x)
        np.testing.assert_array_equal(system.positions_output.Eval(ctx), x[:n])
        assert system.scratch.Eval(ctx) is system.scratch.Eval(ctx)
    calls = system.calls
    system.positions_output.Eval(ctx)
    assert system.calls == calls  # cached: the input did not change
    x[0] = np.nan
    system.state_input.FixValue(ctx, x)
    with pytest.raises(NonFiniteSignal, match="plant_state"):
        system.positions_output.Eval(ctx)


def test_experiment_uses_the_compiled_backends():
    from diagrams.experiment.build import build_diagram
    from diagrams.scenario.fields import load_scenario

    exp = build_diagram(load_scenario("paper_position_only"))
    assert exp.systems["hand_wrench_sensor"].backend == "compiled"
    assert exp.systems["arm_kinematics"].backend == "compiled"
    assert exp.controller_config.kinematics == "compiled"
