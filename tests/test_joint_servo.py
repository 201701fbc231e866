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
