"""JointServo (systems/joint_servo.py) alone: gravity compensation equals Drake's gravity
forces, the PD law, the clip at the torque limits, the gains from M_ii, bad gains."""

import numpy as np
import pytest

from systems.joint_servo import JointServo, servo_gains

NV = 14


@pytest.fixture
def servo(controller_plant):
    K_p, K_d = np.full(NV, 100.0), np.full(NV, 10.0)
    s = JointServo(controller_plant, K_p, K_d, torque_limit=40.0)
    return s, s.CreateDefaultContext()


def test_at_the_command_the_servo_holds_the_arm_against_gravity(servo, controller_plant, rng):
    s, ctx = servo
    q = rng.uniform(-0.5, 0.5, NV)
    s.arm_state_input.FixValue(ctx, np.concatenate([q, np.zeros(NV)]))
    s.joint_state_commanded_input.FixValue(ctx, np.concatenate([q, np.zeros(NV)]))
    s.feedforward_input.FixValue(ctx, np.zeros(NV))
    pc = controller_plant.CreateDefaultContext()
    controller_plant.SetPositions(pc, q)
    expected = np.clip(-controller_plant.CalcGravityGeneralizedForces(pc), -40, 40)
    np.testing.assert_allclose(s.torque_output.Eval(ctx), expected, atol=1e-10)


def test_pd_law_and_torque_clip(servo, controller_plant, rng):
    s, ctx = servo
    q, v = rng.uniform(-0.5, 0.5, NV), rng.normal(size=NV)
    dq, dv, ff = rng.normal(size=NV) * 0.01, rng.normal(size=NV) * 0.1, rng.normal(size=NV)
    s.arm_state_input.FixValue(ctx, np.concatenate([q, v]))
    s.joint_state_commanded_input.FixValue(ctx, np.concatenate([q + dq, v + dv]))
    s.feedforward_input.FixValue(ctx, ff)
    pc = controller_plant.CreateDefaultContext()
    controller_plant.SetPositions(pc, q)
    g = -controller_plant.CalcGravityGeneralizedForces(pc)
    np.testing.assert_allclose(s.torque_output.Eval(ctx),
                               np.clip(100 * dq + 10 * dv + g + ff, -40, 40), atol=1e-10)
    s.joint_state_commanded_input.FixValue(ctx, np.concatenate([q + 10.0, v]))
    assert np.all(np.abs(s.torque_output.Eval(ctx)) <= 40.0)
    assert np.any(np.abs(s.torque_output.Eval(ctx)) == 40.0)


def test_gains_from_the_inertia_diagonal(controller_plant):
    q0 = np.zeros(NV)
    K_p, K_d = servo_gains(controller_plant, q0, 10.0, 0.7)
    pc = controller_plant.CreateDefaultContext()
    m = np.diag(controller_plant.CalcMassMatrix(pc))
    w = 2 * np.pi * 10.0
    np.testing.assert_allclose(K_p, w * w * m)
    np.testing.assert_allclose(K_d, 2 * 0.7 * w * m)


def test_bad_gains_are_refused(controller_plant):
    with pytest.raises(ValueError, match="frequency_hz = 0"):
        servo_gains(controller_plant, np.zeros(NV), 0, 1.0)
    with pytest.raises(ValueError, match="gains must be >= 0"):
        JointServo(controller_plant, -1.0, 1.0)


def test_matrix_gains_are_the_inertia_matrix(controller_plant, rng):
    q0 = rng.uniform(-0.5, 0.5, NV)
    K_p, K_d = servo_gains(controller_plant, q0, 10.0, 0.7, inertia="matrix")
    pc = controller_plant.CreateDefaultContext()
    controller_plant.SetPositions(pc, q0)
    M = controller_plant.CalcMassMatrix(pc)
    w = 2 * np.pi * 10.0
    np.testing.assert_allclose(K_p, w * w * M)
    np.testing.assert_allclose(K_d, 2 * 0.7 * w * M)
    # the PD law with matrices, on a fresh context
    s = JointServo(controller_plant, K_p, K_d)
    ctx = s.CreateDefaultContext()
    q, v = rng.uniform(-0.5, 0.5, NV), rng.normal(size=NV)
    dq, dv = rng.normal(size=NV) * 0.01, rng.normal(size=NV) * 0.1
    s.arm_state_input.FixValue(ctx, np.concatenate([q, v]))
    s.joint_state_commanded_input.FixValue(ctx, np.concatenate([q + dq, v + dv]))
    s.feedforward_input.FixValue(ctx, np.zeros(NV))
    controller_plant.SetPositions(pc, q)
    g = -controller_plant.CalcGravityGeneralizedForces(pc)
    np.testing.assert_allclose(s.torque_output.Eval(ctx), K_p @ dq + K_d @ dv + g, atol=1e-9)


def test_matrix_servo_gives_every_joint_the_stated_second_order_response(controller_plant):
    """The free arms (no gravity) under the matrix servo, continuous time, from a small
    joint error e0 at rest: e(t) = e0 (1 + w t) exp(-w t) (zeta = 1) on every joint at once,
    the closed form of e'' + 2 w e' + w^2 e = 0, to the inertia's change over the motion."""
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from diagrams.world.plant import _build
    from diagrams.world.plant import TWO_HANDS, _description

    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(0.0))
    _build(plant, _description(TWO_HANDS), with_object=False)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    q0 = np.deg2rad(np.r_[0, 0, 0, 90, 0, 0, 0, 0, 0, 0, 90, 0, 0, 0.0])
    f = 5.0
    w = 2 * np.pi * f
    K_p, K_d = servo_gains(plant, q0, f, 1.0, inertia="matrix")
    servo = builder.AddSystem(JointServo(plant, K_p, K_d))
    builder.Connect(plant.get_state_output_port(), servo.arm_state_input)
    builder.Connect(servo.torque_output, plant.get_actuation_input_port())
    cmd = builder.AddSystem(ConstantVectorSource(np.concatenate([q0, np.zeros(NV)])))
    builder.Connect(cmd.get_output_port(), servo.joint_state_commanded_input)
    ff = builder.AddSystem(ConstantVectorSource(np.zeros(NV)))
    builder.Connect(ff.get_output_port(), servo.feedforward_input)
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    e0 = np.deg2rad(0.05) * np.sin(np.arange(NV) + 1.0)
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), q0 + e0)
    sim.get_mutable_integrator().set_target_accuracy(1e-9)
    for t in (0.02, 0.05, 0.1, 0.2):
        sim.AdvanceTo(t)
        e = plant.GetPositions(plant.GetMyContextFromRoot(ctx)) - q0
        np.testing.assert_allclose(e, e0 * (1 + w * t) * np.exp(-w * t),
                                   atol=2e-3 * np.abs(e0).max())


def test_spectral_radius_is_the_one_joint_closed_form():
    """servo_spectral_radius on one joint against the roots of the explicit step's
    characteristic polynomial z^2 - (2 - a - b) z + (1 - a), a = h K_d / m, b = h^2 K_p / m."""
    from systems.joint_servo import servo_spectral_radius

    h, m = 5e-4, 0.3
    for K_d, K_p in ((50.0, 1e4), (1500.0, 1e5), (2500.0, 3e5), (1.0, 5e6)):
        a, b = h * K_d / m, h * h * K_p / m
        expected = max(abs(np.roots([1.0, -(2 - a - b), 1 - a])))
        assert servo_spectral_radius(np.array([[m]]), [K_p], [K_d], h) == pytest.approx(
            expected, rel=1e-9)


def test_the_diagonal_servo_is_refused_on_the_panda_and_the_matrix_one_is_stable():
    """On the Panda pair's initial posture (joints 1 and 3 nearly parallel) the diagonal
    gains' explicit step is unstable at 15 Hz (the chatter it gave: the spectral radius
    3.47); the matrix gains' is below 1. Validation refuses the first in one line."""
    import dataclasses

    from diagrams.world.validation import load_runs, validate
    from systems.declared import ScenarioError

    (_, sc), = load_runs(names=["panda_position_only"])
    sc = dataclasses.replace(sc, controller="admittance", internal_wrench=dataclasses.replace(
        sc.internal_wrench, enabled=False))
    validate(sc, "panda")  # matrix, the default
    bad = dataclasses.replace(sc, admittance=dataclasses.replace(sc.admittance,
                                                                 servo_inertia="diagonal"))
    with pytest.raises(ScenarioError, match=r"spectral radius .* is 3\.4\d >= 1"):
        validate(bad, "panda")
