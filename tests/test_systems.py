"""Each LeafSystem alone: build its context, fix its inputs, compare its outputs with an
independent computation."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.tree import MultibodyForces
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.common.value import AbstractValue

from diagrams.experiment.build import object_grasp_model
from diagrams.world.plant import TWO_HANDS, BushingParams
from systems.arm_kinematics import ArmKinematics
from systems.closed_chain import (
    annihilator,
    closed_chain,
    grasp_matrix,
    task_selection,
    velocity_product,
)
from systems.closed_chain_impedance_controller import (
    ClosedChainImpedanceController,
    ImpedanceGains,
)
from systems.hand_wrench_sensor import HandWrenchSensor, SensorNoise
from systems.interaction_force_pi import InteractionForcePI
from systems.object_state_estimator import (
    GraspEstimate,
    ObjectStateEstimator,
    estimate_object_pose,
)
from systems.wrench_estimator import WrenchEstimator

TYPES = TWO_HANDS.contact_types
Q0 = np.zeros(14)
Q0[[3, 10]] = np.pi / 2
K_FORCE = BushingParams().force_stiffness_N_per_m[0]
K_TORQUE = BushingParams().torque_stiffness_N_m_per_rad[0]


# ---------------------------------------------------------------- hand wrench sensing
@pytest.fixture
def sensor_and_context(world_context):
    world, pc = world_context
    sensor = HandWrenchSensor(world.plant, world.bushings, TYPES, backend="drake")
    return world, pc, sensor, sensor.CreateDefaultContext()


def _shift_object(world, pc, X_new):
    world.plant.SetFreeBodyPose(pc, world.object_body, X_new)
    return world.plant.GetPositionsAndVelocities(pc)


def test_sensor_force_of_a_bushing_stretched_along_x(sensor_and_context):
    """Object moved +d along x (= each bushing frame's x): each hand pulls it back with
    f_i = -k d x, and the moment about the hand point is zero (force along the line)."""
    world, pc, sensor, ctx = sensor_and_context
    X = world.plant.EvalBodyPoseInWorld(pc, world.object_body)
    d = 1e-3
    x = _shift_object(world, pc, RigidTransform(X.rotation(), X.translation() + [d, 0, 0]))
    sensor.plant_state_input.FixValue(ctx, x)
    f = sensor.hand_wrench_output.Eval(ctx)
    expected = np.array([-K_FORCE * d, 0, 0, 0, 0, 0] * 2)
    np.testing.assert_allclose(f, expected, atol=1e-9)


def test_sensor_torque_of_a_bushing_rolled_about_x(sensor_and_context):
    """Object rolled by theta about the bar axis x (contacts stay put): each hand applies the
    restoring moment -k_t theta about x and no force."""
    world, pc, sensor, ctx = sensor_and_context
    X = world.plant.EvalBodyPoseInWorld(pc, world.object_body)
    theta = 0.01
    R = RotationMatrix.MakeXRotation(theta) @ X.rotation()
    x = _shift_object(world, pc, RigidTransform(R, X.translation()))
    sensor.plant_state_input.FixValue(ctx, x)
    f = sensor.hand_wrench_output.Eval(ctx)
    np.testing.assert_allclose(f, [0, 0, 0, -K_TORQUE * theta, 0, 0] * 2, atol=1e-9)


def test_sensor_equals_the_bushing_wrench_on_the_object(sensor_and_context, rng):
    """Independent cross-check at a random stretch and velocity: the sensed wrench equals
    Drake's wrench on the object frame C, rotated to N and shifted from Co to Ao."""
    world, pc, sensor, ctx = sensor_and_context
    X = world.plant.EvalBodyPoseInWorld(pc, world.object_body)
    R = RotationMatrix(RollPitchYaw(rng.uniform(-0.05, 0.05, 3))) @ X.rotation()
    x = _shift_object(world, pc, RigidTransform(R, X.translation() + rng.uniform(-3e-3, 3e-3, 3)))
    world.plant.SetVelocities(pc, world.plant.GetVelocities(pc) * 0 + rng.normal(size=20) * 0.1)
    x = world.plant.GetPositionsAndVelocities(pc)
    sensor.plant_state_input.FixValue(ctx, x)
    f = sensor.hand_wrench_output.Eval(ctx)
    for i, b in enumerate(world.bushings):
        F_C_C = b.CalcBushingSpatialForceOnFrameC(pc)
        X_WC = b.frameC().CalcPoseInWorld(pc)
        p_WAo = b.frameA().CalcPoseInWorld(pc).translation()
        F_Ao_W = F_C_C.Rotate(X_WC.rotation()).Shift(p_WAo - X_WC.translation())
        np.testing.assert_allclose(f[6 * i:6 * i + 3], F_Ao_W.translational(), atol=1e-9)
        np.testing.assert_allclose(f[6 * i + 3:6 * i + 6], F_Ao_W.rotational(), atol=1e-9)
    assert np.linalg.norm(f) > 1.0  # the case is not trivial


def test_sensor_noise_and_bias_are_seeded(world_context):
    world, pc = world_context
    noise = SensorNoise(force_std_N=0.5, torque_std_N_m=0.05, force_bias_N=[1.0, 0, 0], seed=7)
    sensor = HandWrenchSensor(world.plant, world.bushings, TYPES, noise, period_s=1e-3,
                              backend="drake")
    ctx = sensor.CreateDefaultContext()
    sensor.plant_state_input.FixValue(ctx, world.plant.GetPositionsAndVelocities(pc))
    samples = []
    for k in range(400):
        ctx.SetTime(k * 1e-3)
        samples.append(sensor.hand_wrench_output.Eval(ctx).copy())
    samples = np.array(samples)
    ctx.SetTime(0.0)
    np.testing.assert_array_equal(sensor.hand_wrench_output.Eval(ctx), samples[0])
    assert np.mean(samples[:, 0]) == pytest.approx(1.0, abs=0.1)
    assert np.std(samples[:, 1]) == pytest.approx(0.5, rel=0.15)
    assert np.std(samples[:, 4]) == pytest.approx(0.05, rel=0.15)


# ---------------------------------------------------------------- kinematics and estimator
@pytest.fixture(scope="module")
def kinematics(controller_plant):
    kin = ArmKinematics(controller_plant, TWO_HANDS.robot_contact_frames, TYPES)
    return kin, kin.CreateDefaultContext()


def _kin_at(kinematics, q, v):
    kin, ctx = kinematics
    kin.arm_state_input.FixValue(ctx, np.concatenate([q, v]))
    return kin.arm_kinematics_output.Eval(ctx)


def test_arm_kinematics_against_finite_differences(kinematics, controller_plant, rng):
    """J qdot is the finite difference of the contact positions; c at v = 0 is -tau_g."""
    q = Q0 + rng.uniform(-0.3, 0.3, 14)
    v = rng.normal(size=14)
    k0 = _kin_at(kinematics, q, v)
    dt = 1e-6
    kp = _kin_at(kinematics, q + dt * v, v)
    km = _kin_at(kinematics, q - dt * v, v)
    for i in range(2):
        fd = (kp.p_contacts[i] - km.p_contacts[i]) / (2 * dt)
        np.testing.assert_allclose(k0.J[6 * i:6 * i + 3] @ v, fd, atol=1e-6)
        # Angular rows: dR/dt R^T = skew(w).
        W = (kp.R_contacts[i] - km.R_contacts[i]) / (2 * dt) @ k0.R_contacts[i].T
        w = np.array([W[2, 1], W[0, 2], W[1, 0]])
        np.testing.assert_allclose(k0.J[6 * i + 3:6 * i + 6] @ v, w, atol=1e-6)
    # Jdot qdot: d/dt (J v) along the motion with constant v.
    fd_bias = (kp.J @ v - km.J @ v) / (2 * dt)
    np.testing.assert_allclose(k0.Jdot_v, fd_bias, atol=1e-5)
    k_rest = _kin_at(kinematics, q, np.zeros(14))
    pc = controller_plant.CreateDefaultContext()
    controller_plant.SetPositions(pc, q)
    np.testing.assert_allclose(k_rest.c, -controller_plant.CalcGravityGeneralizedForces(pc),
                               atol=1e-10)


@pytest.fixture(scope="module")
def estimator(world_diagram):
    world, _ = world_diagram
    p_OC, R_OC = object_grasp_model(world.plant, TWO_HANDS)
    est = ObjectStateEstimator(p_OC, R_OC, TYPES)
    return est, est.CreateDefaultContext()


def test_estimator_pose_at_initial_state(kinematics, estimator):
    est, ctx = estimator
    est.arm_kinematics_input.FixValue(ctx, AbstractValue.Make(_kin_at(kinematics, Q0, np.zeros(14))))
    pose = est.object_pose_output.Eval(ctx)
    np.testing.assert_allclose(pose[:3], [0, 0.5, -0.4], atol=1e-12)
    R = RotationMatrix(Quaternion(pose[3:])).matrix()
    np.testing.assert_allclose(R, RotationMatrix.MakeXRotation(np.pi / 2).matrix(), atol=1e-12)


def test_velocity_estimate_is_exact_for_rigid_motion(kinematics, estimator, rng):
    """Eq. (19): for joint velocities built from an object twist (J qdot = G ydot), the
    estimate returns that twist and the relative velocities vanish."""
    est, ctx = estimator
    for _ in range(5):
        q = Q0 + rng.uniform(-0.2, 0.2, 14)
        k_rest = _kin_at(kinematics, q, np.zeros(14))
        p_OC, R_OC = est._p_OC, est._R_OC
        R_NO, p_NO = estimate_object_pose(k_rest.p_contacts, k_rest.R_contacts, p_OC, R_OC,
                                          TYPES)
        G = grasp_matrix(k_rest.p_contacts - p_NO, TYPES)
        ydot = rng.normal(size=6)
        qdot = np.linalg.pinv(k_rest.J) @ (G @ ydot)
        est.arm_kinematics_input.FixValue(ctx, AbstractValue.Make(_kin_at(kinematics, q, qdot)))
        np.testing.assert_allclose(est.object_velocity_output.Eval(ctx), ydot, atol=1e-9)
        g = est.grasp_estimate_output.Eval(ctx)
        np.testing.assert_allclose(g.v_rel, 0, atol=1e-9)


def test_finger_pose_fit_recovers_a_rigid_transform(rng):
    """Fingers carry no orientation: the Kabsch fit recovers R, p from three points."""
    p_OC = rng.normal(size=(3, 3)) * 0.05
    R = RotationMatrix(RollPitchYaw(rng.uniform(-3, 3, 3))).matrix()
    p = rng.normal(size=3)
    R_est, p_est = estimate_object_pose(p + p_OC @ R.T, None, p_OC, None, ("finger",) * 3)
    np.testing.assert_allclose(R_est, R, atol=1e-10)
    np.testing.assert_allclose(p_est, p, atol=1e-10)


# ---------------------------------------------------------------- wrench estimator
def _true_grasp(world, pc):
    X = world.plant.EvalBodyPoseInWorld(pc, world.object_body)
    p = np.array([b.frameA().CalcPoseInWorld(pc).translation() for b in world.bushings])
    r = p - X.translation()
    return GraspEstimate(X.rotation().matrix(), X.translation(), r, grasp_matrix(r, TYPES),
                         np.zeros(6), np.zeros((2, 3)), np.zeros((2, 3)))


def _static_equilibrium(world, pc, sensor, sctx, F_ext, iters=8):
    """Object pose where the bushings balance gravity plus F_ext (Newton on Drake's forces)."""
    plant, body = world.plant, world.object_body
    m, g = body.default_mass(), np.array([0, 0, -9.81])

    def residual(X):
        plant.SetFreeBodyPose(pc, body, X)
        sensor.plant_state_input.FixValue(sctx, plant.GetPositionsAndVelocities(pc))
        est = _true_grasp(world, pc)
        f = sensor.hand_wrench_output.Eval(sctx)
        return est.G.T @ f + m * np.concatenate([g, np.zeros(3)]) + F_ext

    def moved(X, dx):
        return RigidTransform(RotationMatrix(RollPitchYaw(dx[3:])) @ X.rotation(),
                              X.translation() + dx[:3])

    X = plant.EvalBodyPoseInWorld(pc, body)
    for _ in range(iters):
        r0 = residual(X)
        Jr = np.column_stack([(residual(moved(X, 1e-7 * e)) - r0) / 1e-7 for e in np.eye(6)])
        X = moved(X, np.linalg.solve(Jr, -r0))
    assert np.linalg.norm(residual(X)) < 1e-6
    return X


@pytest.mark.parametrize("F_ext", [np.zeros(6), np.array([3.0, -2.0, 5.0, 0.2, -0.1, 0.3])])
def test_wrench_estimate_at_static_equilibrium(world_context, F_ext):
    """Eq. (18): held still in gravity the estimate is zero; with an external wrench it is
    that wrench. The equilibrium comes from Drake's bushing forces, not from (18)."""
    world, pc = world_context
    sensor = HandWrenchSensor(world.plant, world.bushings, TYPES, backend="drake")
    sctx = sensor.CreateDefaultContext()
    _static_equilibrium(world, pc, sensor, sctx, F_ext)
    estimator = WrenchEstimator(12, world.object_body.default_mass())
    ctx = estimator.CreateDefaultContext()
    estimator.hand_wrench_input.FixValue(ctx, sensor.hand_wrench_output.Eval(sctx))
    estimator.grasp_estimate_input.FixValue(ctx, AbstractValue.Make(_true_grasp(world, pc)))
    np.testing.assert_allclose(estimator.external_wrench_output.Eval(ctx), F_ext, atol=1e-6)


def test_wrench_estimate_with_wrong_believed_mass(world_context):
    """A controller that believes 3 kg for a 2 kg object sees -1 kg of weight as a push up."""
    world, pc = world_context
    sensor = HandWrenchSensor(world.plant, world.bushings, TYPES, backend="drake")
    sctx = sensor.CreateDefaultContext()
    _static_equilibrium(world, pc, sensor, sctx, np.zeros(6))
    estimator = WrenchEstimator(12, 3.0)
    ctx = estimator.CreateDefaultContext()
    estimator.hand_wrench_input.FixValue(ctx, sensor.hand_wrench_output.Eval(sctx))
    estimator.grasp_estimate_input.FixValue(ctx, AbstractValue.Make(_true_grasp(world, pc)))
    np.testing.assert_allclose(estimator.external_wrench_output.Eval(ctx)[:3], [0, 0, 9.81],
                               atol=1e-6)


# ---------------------------------------------------------------- interaction-force PI
def _grasp_two_points():
    p = np.array([[0.2, 0.5, -0.4], [-0.2, 0.5, -0.4]])
    p_O = p.mean(axis=0)
    r = p - p_O
    return GraspEstimate(np.eye(3), p_O, r, grasp_matrix(r, TYPES), np.zeros(6),
                         np.zeros((2, 3)), np.zeros((2, 3)))


def _pi(k_P=0.2, k_I=0.0, limit=np.inf, target=20.0, h=5e-4):
    pi = InteractionForcePI(TYPES, target, k_P, k_I, limit, h)
    ctx = pi.CreateDefaultContext()
    pi.grasp_estimate_input.FixValue(ctx, AbstractValue.Make(_grasp_two_points()))
    return pi, ctx


def _squeeze_wrench(F_each):
    """Each hand pushes toward the other with F_each (N): f12 = 2 F_each."""
    return np.array([-F_each, 0, 0, 0, 0, 0, F_each, 0, 0, 0, 0, 0], float)


def test_pi_interaction_force_and_proportional_response():
    pi, ctx = _pi()
    pi.hand_wrench_input.FixValue(ctx, _squeeze_wrench(4.0))
    assert pi.interaction_force_output.Eval(ctx)[0] == pytest.approx(8.0)
    a = pi.relative_acceleration_output.Eval(ctx).reshape(2, 3)
    # u12 points from contact 1 (x = +0.2) to contact 2 (x = -0.2): -x. Error 12 N.
    np.testing.assert_allclose(a[0], 0.2 * 12.0 * np.array([-1, 0, 0]), atol=1e-12)
    np.testing.assert_allclose(a[1], -a[0], atol=1e-12)
    # Shear and torques do not change the squeeze.
    f = _squeeze_wrench(4.0) + np.array([0, 3, 1, 0.5, 0.2, 0.1, 0, -3, -1, 0.1, 0.3, 0.2])
    pi.hand_wrench_input.FixValue(ctx, f)
    assert pi.interaction_force_output.Eval(ctx)[0] == pytest.approx(8.0)


def test_pi_integral_one_discrete_step_and_limit():
    h = 1e-3
    pi, ctx = _pi(k_P=0.0, k_I=2.0, limit=0.05, h=h)
    pi.hand_wrench_input.FixValue(ctx, _squeeze_wrench(0.0))
    z1 = pi.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value()
    np.testing.assert_allclose(z1, [h * 20.0])
    ctx.SetDiscreteState(z1)
    a = pi.relative_acceleration_output.Eval(ctx).reshape(2, 3)
    np.testing.assert_allclose(a[0], 2.0 * h * 20.0 * np.array([-1, 0, 0]), atol=1e-12)
    ctx.SetDiscreteState([0.049])
    z2 = pi.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value()
    np.testing.assert_allclose(z2, [0.05])  # clipped at the limit
    ctx.SetDiscreteState([0.0])
    pi.hand_wrench_input.FixValue(ctx, _squeeze_wrench(20.0))  # f12 = 40 > 20: unwinds
    assert pi.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value()[0] < 0


# ---------------------------------------------------------------- the controller
def _gains(K_j_scale=1.0):
    K_j = np.zeros((14, 14))
    K_j[0, 0] = K_j[8, 8] = 600.0 * K_j_scale
    # Not Table II's identities: a full M_o and a nonzero F* so (22a) is really checked.
    A = np.random.default_rng(11).normal(size=(6, 6))
    return ImpedanceGains(
        M_o=np.eye(6) + 0.1 * A @ A.T, B_o=np.diag([30.0] * 3 + [3.0] * 3),
        K_o=np.diag([200.0] * 3 + [5.0] * 3), B_j=20.0 * np.eye(14), K_j=K_j,
        F_star=np.array([1.0, -2.0, 0.5, 0.1, 0.2, -0.3]))


class Bench:
    """A controller with every input fixed at a random, consistent sample."""

    def __init__(self, kinematics, estimator, rng, task="position_only", projector="plain",
                 method="explicit", q=None, v=None, zero_inputs=False, gains=None):
        est_sys, est_ctx = estimator
        self.q = Q0 + rng.uniform(-0.2, 0.2, 14) if q is None else q
        self.v = rng.normal(size=14) * 0.3 if v is None else v
        self.kin = _kin_at(kinematics, self.q, self.v)
        est_sys.arm_kinematics_input.FixValue(est_ctx, AbstractValue.Make(self.kin))
        self.est = est_sys.grasp_estimate_output.Eval(est_ctx)
        self.task = task_selection(task)
        self.ctrl = ClosedChainImpedanceController("two_hands", self.task, gains or _gains(),
                                                   14, method, projector)
        self.ctx = self.ctrl.CreateDefaultContext()
        z = 0.0 if zero_inputs else 1.0
        self.F = rng.normal(size=6) * z
        self.f = rng.normal(size=12) * 5 * z
        self.a_rel = rng.normal(size=6) * z
        self.alpha_rel = rng.normal(size=6) * z
        # The desired pose is off in position and by 0.3 rad about a random axis.
        axis = rng.normal(size=3)
        R_off = RotationMatrix(AngleAxis(0.3 * z, axis / np.linalg.norm(axis))).matrix()
        self.pose_des = np.concatenate([
            self.est.p_NO + z * rng.normal(size=3) * 0.01,
            RotationMatrix(R_off @ self.est.R_NO).ToQuaternion().wxyz()])
        self.q_des = self.q + z * rng.normal(size=14) * 0.1
        self.fix()

    def fix(self):
        c = self.ctrl
        c.arm_kinematics_input.FixValue(self.ctx, AbstractValue.Make(self.kin))
        c.grasp_estimate_input.FixValue(self.ctx, AbstractValue.Make(self.est))
        c.external_wrench_input.FixValue(self.ctx, self.F)
        c.hand_wrench_input.FixValue(self.ctx, self.f)
        c.relative_acceleration_input.FixValue(self.ctx, self.a_rel)
        c.relative_angular_acceleration_input.FixValue(self.ctx, self.alpha_rel)
        c.object_pose_desired_input.FixValue(self.ctx, self.pose_des)
        c.joint_position_desired_input.FixValue(self.ctx, self.q_des)

    def out(self, port):
        return getattr(self.ctrl, port).Eval(self.ctx)


@pytest.mark.parametrize("projector", ["plain", "inertia_weighted"])
def test_torque_equals_drake_inverse_dynamics(kinematics, estimator, controller_plant, rng,
                                              projector):
    """Eq. (20): tau = M qdd* + c - tau_f equals CalcInverseDynamics of qdd* with the
    hands loaded by -f (the object's reaction) as external spatial forces."""
    b = Bench(kinematics, estimator, rng, projector=projector)
    tau, qdd = b.out("joint_torque_output"), b.out("joint_acceleration_output")
    pc = controller_plant.CreateDefaultContext()
    controller_plant.SetPositions(pc, b.q)
    controller_plant.SetVelocities(pc, b.v)
    forces = MultibodyForces(controller_plant)
    # CalcInverseDynamics leaves gravity out unless it is given as an applied force.
    controller_plant.CalcForceElementsContribution(pc, forces)
    for i, name in enumerate(TWO_HANDS.robot_contact_frames):
        frame = controller_plant.GetFrameByName(name)
        body = frame.body()
        X_WB = body.body_frame().CalcPoseInWorld(pc)
        p_W_contact = frame.CalcPoseInWorld(pc).translation()
        F_contact = SpatialForce(-b.f[6 * i + 3:6 * i + 6], -b.f[6 * i:6 * i + 3])
        F_Bo = F_contact.Shift(X_WB.translation() - p_W_contact)
        body.AddInForce(pc, np.zeros(3), F_Bo, controller_plant.world_frame(), forces)
    tau_id = controller_plant.CalcInverseDynamics(pc, qdd, forces)
    np.testing.assert_allclose(tau, tau_id, atol=1e-8)


@pytest.mark.parametrize("task", ["full_pose", "position_only", "orientation_only"])
@pytest.mark.parametrize("projector", ["plain", "inertia_weighted"])
def test_qdd_satisfies_closed_chain_relation(kinematics, estimator, rng, task, projector):
    """Eq. (11): J^ qdd* + (E Jdot) qdot = G^ ydd* + h^ with the controller's own ydd*."""
    b = Bench(kinematics, estimator, rng, task=task, projector=projector)
    qdd, ydd = b.out("joint_acceleration_output"), b.out("object_acceleration_output")
    h = velocity_product(b.est.ydot[3:], b.est.r, TYPES, b.est.v_rel, b.a_rel.reshape(2, 3),
                         b.alpha_rel.reshape(2, 3))
    E = annihilator("two_hands", b.task, b.est.G, b.est.r)
    cc = closed_chain(E, b.kin.J, b.kin.Jdot_v, b.est.G, b.task, h)
    np.testing.assert_allclose(cc.J_hat @ qdd + cc.Jdot_v_hat, cc.G_hat @ ydd + cc.h_hat,
                               atol=1e-8)
    # And ydd* is the impedance law (22a) with the angle-axis orientation error of the
    # rotation R R*^T (from desired to actual), computed here with Drake's AngleAxis.
    R_des = RotationMatrix(Quaternion(b.pose_des[3:] / np.linalg.norm(b.pose_des[3:]))).matrix()
    aa = RotationMatrix(b.est.R_NO @ R_des.T).ToAngleAxis()
    assert aa.angle() == pytest.approx(0.3, abs=1e-9)
    dy = np.concatenate([b.est.p_NO - b.pose_des[:3], aa.angle() * aa.axis()])
    g = _gains()
    np.testing.assert_allclose(
        ydd, np.linalg.solve(g.M_o, b.F - g.F_star - g.B_o @ b.est.ydot - g.K_o @ dy),
        atol=1e-10)


@pytest.mark.parametrize("projector", ["plain", "inertia_weighted"])
def test_secondary_term_lies_in_the_null_space(kinematics, estimator, rng, projector):
    """Changing only the joint targets changes qdd* by N_j (...): J^ times the change is 0."""
    b = Bench(kinematics, estimator, rng, projector=projector)
    qdd1 = b.out("joint_acceleration_output").copy()
    b.q_des = b.q_des + rng.normal(size=14)
    b.fix()
    qdd2 = b.out("joint_acceleration_output")
    E = annihilator("two_hands", b.task, b.est.G, b.est.r)
    J_hat = E @ b.kin.J
    assert np.linalg.norm(qdd2 - qdd1) > 1e-3
    np.testing.assert_allclose(J_hat @ (qdd2 - qdd1), 0, atol=1e-9)


def test_gravity_compensation_at_rest(kinematics, estimator, controller_plant, rng):
    """No errors, no motion, no contact force: tau = -tau_g(q)."""
    q = Q0 + rng.uniform(-0.2, 0.2, 14)
    g = _gains()
    g.F_star = np.zeros(6)
    b = Bench(kinematics, estimator, rng, q=q, v=np.zeros(14), zero_inputs=True, gains=g)
    np.testing.assert_allclose(b.out("joint_acceleration_output"), 0, atol=1e-12)
    pc = controller_plant.CreateDefaultContext()
    controller_plant.SetPositions(pc, q)
    np.testing.assert_allclose(b.out("joint_torque_output"),
                               -controller_plant.CalcGravityGeneralizedForces(pc), atol=1e-9)


def test_explicit_and_numerical_annihilator_give_the_same_control(kinematics, estimator):
    """E is not unique (Section III C), but the control law must not depend on the choice."""
    for task in ["position_only", "orientation_only", "full_pose"]:
        outs = []
        for method in ["explicit", "numerical"]:
            b = Bench(kinematics, estimator, np.random.default_rng(5), task=task, method=method)
            outs.append(b.out("joint_torque_output").copy())
        np.testing.assert_allclose(outs[0], outs[1], atol=1e-8)


def test_controller_rejects_bad_options():
    task = task_selection("position_only")
    with pytest.raises(ValueError, match="projector"):
        ClosedChainImpedanceController("two_hands", task, _gains(), 14, projector="weird")
    with pytest.raises(ValueError, match="annihilator"):
        ClosedChainImpedanceController("two_hands", task, _gains(), 14, annihilator_method="x")
    with pytest.raises(ValueError, match="grasp"):
        ClosedChainImpedanceController("two_paws", task, _gains(), 14)


# ---------------------------------------------------------------- external wrench source
@pytest.mark.parametrize("frame", ["world", "object"])
def test_external_wrench_source(world_context, frame):
    """The push is on only inside its window, about the object origin, and an 'object'
    frame wrench is rotated into the world by the object's orientation."""
    from systems.external_wrench_source import ExternalWrenchSource

    world, pc = world_context
    w = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    src = ExternalWrenchSource(world.plant, world.object_body, w, 0.5, 1.0, frame)
    ctx = src.CreateDefaultContext()
    src.plant_state_input.FixValue(ctx, world.plant.GetPositionsAndVelocities(pc))
    R = world.plant.EvalBodyPoseInWorld(pc, world.object_body).rotation().matrix()
    expected = w if frame == "world" else np.concatenate([R @ w[:3], R @ w[3:]])
    for t, on in [(0.4, False), (0.5, True), (1.2, True), (1.5, False)]:
        ctx.SetTime(t)
        (force,) = src.wrench_output.Eval(ctx)
        F = force.F_Bq_W
        got = np.concatenate([F.translational(), F.rotational()])
        np.testing.assert_allclose(got, expected if on else 0.0, atol=1e-12)
        assert force.body_index == world.object_body.index()
        np.testing.assert_array_equal(force.p_BoBq_B, 0.0)
