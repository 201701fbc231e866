"""The robot and object models (docs/robots.md "The robot (Fig. 2 is missing from the paper)"):
Table I, the initial state, joint signs."""


import numpy as np
import pytest

from diagrams.world.plant import MODELS, InitialState, robot_joint_names, set_initial_state
from models import generate_models

TABLE_I = {
    # body: (mass kg, inertia about COM kg m^2 (transverse, transverse, long axis))
    "upper_arm": (7.0, (0.1, 0.1, 0.001)),
    "lower_arm": (7.0, (0.1, 0.1, 0.001)),
    "hand": (2.0, (0.008, 0.008, 0.008)),
}
P = np.diag([-1.0, 1.0, 1.0])  # mirror in the plane x = 0


def _inertia_about_com(body):
    M = body.default_spatial_inertia()
    return M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()


@pytest.mark.parametrize("side", ["right", "left"])
@pytest.mark.parametrize("link", sorted(TABLE_I))
def test_link_mass_and_inertia_match_table_i(world_diagram, side, link):
    plant = world_diagram[0].plant
    body = plant.GetBodyByName(f"{side}_{link}")
    mass, inertia = TABLE_I[link]
    assert body.default_mass() == pytest.approx(mass)
    np.testing.assert_allclose(_inertia_about_com(body), np.diag(inertia), atol=1e-12)
    # Symmetric mass distribution, centre of mass at the link's centre (Section VII A).
    length = {"upper_arm": 0.4, "lower_arm": 0.4, "hand": 0.1}[link]
    np.testing.assert_allclose(body.default_com(), [0, 0, -length / 2], atol=1e-12)


def test_object_mass_inertia(world_diagram):
    body = world_diagram[0].object_body
    assert body.default_mass() == pytest.approx(2.0)
    np.testing.assert_allclose(_inertia_about_com(body), 0.008 * np.eye(3), atol=1e-12)
    assert body.is_floating_base_body()


def test_joint_names_order(world_diagram, controller_plant):
    plant = world_diagram[0].plant
    names = robot_joint_names(plant, world_diagram[0].robot)
    assert names == [f"q{k}" for k in range(1, 15)]
    assert controller_plant.num_positions() == 14 and controller_plant.num_velocities() == 14
    assert controller_plant.num_actuators() == 14
    # Actuation u maps one-to-one onto the joints: B = I.
    np.testing.assert_array_equal(controller_plant.MakeActuationMatrix(), np.eye(14))
    # The controller's own model has no object, and the same arm inertias.
    assert not controller_plant.HasBodyNamed("object")
    for name in ["right_upper_arm", "left_hand"]:
        assert controller_plant.GetBodyByName(name).default_mass() == \
            plant.GetBodyByName(name).default_mass()


def test_initial_state_is_the_papers(world_context):
    world, pc = world_context
    plant = world.plant
    for name, x in [("right_contact", 0.2), ("left_contact", -0.2)]:
        p = plant.GetFrameByName(name).CalcPoseInWorld(pc).translation()
        np.testing.assert_allclose(p, [x, 0.5, -0.4], atol=1e-12)
    X = plant.EvalBodyPoseInWorld(pc, world.object_body)
    np.testing.assert_allclose(X.translation(), [0, 0.5, -0.4], atol=1e-12)
    from pydrake.math import RollPitchYaw

    np.testing.assert_allclose(np.rad2deg(RollPitchYaw(X.rotation()).vector()), [90, 0, 0],
                               atol=1e-10)
    q = plant.GetPositions(pc, world.robot)
    expected = np.zeros(14)
    expected[[3, 10]] = np.pi / 2
    np.testing.assert_allclose(q, expected)


def test_bushings_unstretched_at_initial_state(world_context):
    world, pc = world_context
    for b in world.bushings:
        for F in (b.CalcBushingSpatialForceOnFrameA(pc), b.CalcBushingSpatialForceOnFrameC(pc)):
            np.testing.assert_allclose(F.get_coeffs(), np.zeros(6), atol=1e-12)
        # Nominal relative rotation is identity (away from the bushing's gimbal lock).
        X_AC = b.frameC().CalcPose(pc, b.frameA())
        np.testing.assert_allclose(X_AC.GetAsMatrix4(), np.eye(4), atol=1e-12)


def test_preload_holds_the_weight(world_diagram):
    """With preload, the bushings carry the object's weight at t = 0 (static equilibrium)."""
    world, diagram = world_diagram
    context = diagram.CreateDefaultContext()
    pc = world.plant.GetMyMutableContextFromRoot(context)
    set_initial_state(world, pc, InitialState(preload_weight=True))
    total = np.zeros(3)
    for b in world.bushings:
        F = b.CalcBushingSpatialForceOnFrameC(pc)
        total += b.frameC().CalcPoseInWorld(pc).rotation().matrix() @ F.translational()
    np.testing.assert_allclose(total, [0, 0, 2.0 * 9.81], atol=1e-9)


def _hand_poses(plant, pc, q):
    plant.SetPositions(pc, plant.GetModelInstanceByName("humanoid"), q)
    return [plant.GetFrameByName(n).CalcPoseInWorld(pc) for n in ("right_contact", "left_contact")]


def test_arms_mirror_each_other(world_context, rng):
    world, pc = world_context
    for _ in range(5):
        q_arm = rng.uniform(-1.5, 1.5, 7)
        X_r, X_l = _hand_poses(world.plant, pc, np.concatenate([q_arm, q_arm]))
        np.testing.assert_allclose(X_l.translation(), P @ X_r.translation(), atol=1e-12)
        np.testing.assert_allclose(X_l.rotation().matrix(),
                                   P @ X_r.rotation().matrix() @ P, atol=1e-12)


def test_joint_signs_mean_what_the_paper_says(world_context):
    world, pc = world_context
    plant = world.plant

    def at(values_deg, frame):
        q = np.zeros(14)
        for k, v in values_deg.items():
            q[k - 1] = np.deg2rad(v)
        plant.SetPositions(pc, world.robot, q)
        return plant.GetFrameByName(frame).CalcPoseInWorld(pc).translation()

    # +q1 swings the right arm forward (+y); arms hang down at q = 0.
    np.testing.assert_allclose(at({}, "right_contact"), [0.2, 0, -0.9], atol=1e-12)
    assert at({1: 30}, "right_contact")[1] > 0.3
    # q4 = q11 = 90 deg points the lower arms forward.
    np.testing.assert_allclose(at({4: 90}, "right_contact"), [0.2, 0.5, -0.4], atol=1e-12)
    np.testing.assert_allclose(at({11: 90}, "left_contact"), [-0.2, 0.5, -0.4], atol=1e-12)
    # q9 = -10 deg moves the left elbow out (away from the torso, -x).
    elbow = plant.GetBodyByName("left_lower_arm")
    plant.SetPositions(pc, world.robot, np.zeros(14))
    x0 = plant.EvalBodyPoseInWorld(pc, elbow).translation()[0]
    q = np.zeros(14)
    q[8] = np.deg2rad(-10)
    plant.SetPositions(pc, world.robot, q)
    x1 = plant.EvalBodyPoseInWorld(pc, elbow).translation()[0]
    assert x0 == pytest.approx(-0.2)
    assert x1 < x0 - 0.05
    # and +q2 moves the right elbow in (toward the torso), the mirror of q9.
    q = np.zeros(14)
    q[1] = np.deg2rad(10)
    plant.SetPositions(pc, world.robot, q)
    assert plant.EvalBodyPoseInWorld(pc, plant.GetBodyByName("right_lower_arm")).translation()[0] < 0.2


def test_committed_models_match_generator():
    for name, make in generate_models.FILES.items():
        assert (MODELS / name).read_text() == make(), (
            f"models/{name} differs from models/generate_models.py: rerun it")
