"""The object admittance (systems/object_admittance_controller.py, math/admittance.py)
alone, with a Drake context and fixed inputs: the reference follows the closed-form step
response of eq. (1), the joint command satisfies the first-order closed-chain relation
J~ qdot = G~ ydot_r + E x_rel (matrices from systems/closed_chain.py, formed explicitly),
the joint task never changes the object's, bad gains are refused."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue

from diagrams.experiment.build import object_grasp_model
from diagrams.world.plant import TWO_HANDS
from systems.arm_kinematics import ArmKinematics
from systems.closed_chain import (
    annihilator,
    closed_chain,
    interaction_forces,
    stack_contacts,
    task_selection,
)
from systems.closed_chain_impedance_controller import ImpedanceGains, control_params
from systems.math import admittance as A
from systems.object_admittance_controller import (
    AdmittanceGains,
    ObjectAdmittanceController,
    admittance_params,
)
from systems.object_state_estimator import ObjectStateEstimator

TYPES = TWO_HANDS.contact_types
NV = 14
Q0 = np.zeros(NV)
Q0[[3, 10]] = np.pi / 2
H = 5e-4


@pytest.fixture(scope="module")
def sample(controller_plant, world_diagram):
    kin = ArmKinematics(controller_plant, TWO_HANDS.robot_contact_frames, TYPES)
    kc = kin.CreateDefaultContext()
    rng = np.random.default_rng(7)
    q = Q0 + rng.uniform(-0.1, 0.1, NV)
    kin.arm_state_input.FixValue(kc, np.concatenate([q, np.zeros(NV)]))
    k = kin.arm_kinematics_output.Eval(kc)
    world, _ = world_diagram
    p_OC, R_OC = object_grasp_model(world.plant, TWO_HANDS)
    est_sys = ObjectStateEstimator(p_OC, R_OC, TYPES)
    ec = est_sys.CreateDefaultContext()
    est_sys.arm_kinematics_input.FixValue(ec, AbstractValue.Make(k))
    return q, k, est_sys.grasp_estimate_output.Eval(ec)


def _system(task="position_only", K_j_q1=600.0, gains=None, B_o=30.0, target=20.0):
    K_j = np.zeros((NV, NV))
    K_j[0, 0] = K_j_q1
    g = ImpedanceGains(M_o=np.eye(6), B_o=np.diag([B_o] * 3 + [3.0] * 3),
                       K_o=np.diag([200.0] * 3 + [5.0] * 3), B_j=20.0 * np.eye(NV), K_j=K_j,
                       F_star=np.zeros(6))
    sel = task_selection(task)
    control = control_params(TYPES, sel, g, NV, "explicit", "inertia_weighted")
    params = admittance_params(control, gains or AdmittanceGains(), [target], H)
    return ObjectAdmittanceController(TYPES, control, params), sel


def _fix(system, ctx, q, k, est, F, f, q_des=None):
    system.arm_kinematics_input.FixValue(ctx, AbstractValue.Make(k))
    system.grasp_estimate_input.FixValue(ctx, AbstractValue.Make(est))
    system.external_wrench_input.FixValue(ctx, F)
    system.hand_wrench_input.FixValue(ctx, f)
    system.relative_acceleration_input.FixValue(ctx, np.zeros(6))
    system.relative_angular_acceleration_input.FixValue(ctx, np.zeros(6))
    system.object_pose_desired_input.FixValue(ctx, np.concatenate([est.p_NO, est.quaternion]))
    system.joint_position_desired_input.FixValue(ctx, q if q_des is None else q_des)


def _squeeze_wrench(est, f12):
    """Hand wrenches with interaction force f12 (each hand pushes toward the other)."""
    p = est.p_NO + est.r
    u = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
    lin = np.stack([u * f12 / 2, -u * f12 / 2])
    return stack_contacts(lin, np.zeros((2, 3)), TYPES)


@pytest.mark.parametrize("B_o", [30.0, 2 * np.sqrt(200.0), 5.0])
def test_reference_follows_the_closed_form_step_response(sample, B_o):
    """A constant 10 N along x from t = 0: the reference position p_d(t) - p_d(0) follows
    M x'' + B x' + K x = F (under-, critically and over-damped) to the Euler step's
    error, O(h)."""
    q, k, est = sample
    system, _ = _system(B_o=B_o)
    ctx = system.CreateDefaultContext()
    F = np.array([10.0, 0, 0, 0, 0, 0])
    _fix(system, ctx, q, k, est, F, _squeeze_wrench(est, 20.0))
    xs = []
    for _ in range(2000):
        state = system.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value().copy()
        ctx.SetDiscreteState(state)
        xs.append(state[A.ADM_P] - est.p_NO[0])
    t = H * np.arange(1, 2001)
    ref = A.admittance_closed_form(1.0, B_o, 200.0, 10.0, t)
    assert np.max(np.abs(np.array(xs) - ref)) < 0.02 * 0.05  # 2 % of the final 50 mm
    # the unselected rotation is not commanded (position only): R_d stays
    np.testing.assert_allclose(state[A.ADM_R:A.ADM_R + 9], est.R_NO.ravel(), atol=1e-12)


def test_closed_form_is_the_ode():
    """admittance_closed_form against a fine RK-free check: x'' from finite differences."""
    t = np.linspace(0, 2, 20001)
    for B in (5.0, 2 * np.sqrt(200.0), 60.0):
        x = A.admittance_closed_form(1.0, B, 200.0, 10.0, t)
        dt = t[1] - t[0]
        xd, xdd = np.gradient(x, dt), np.gradient(np.gradient(x, dt), dt)
        res = xdd + B * xd + 200.0 * x - 10.0
        assert np.max(np.abs(res[5:-5])) < 1e-2 * 10.0
        assert x[0] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("task", ["position_only", "full_pose"])
def test_joint_command_satisfies_the_first_order_closed_chain(sample, task):
    """J~ qdot_c = G~ ydot_r + E x_rel, with E, J~, G~ formed as matrices
    (closed_chain.annihilator / closed_chain): after a few steps with a push and a squeeze
    error, the command moves the object as the reference says and the hands relatively as
    the squeeze says."""
    q, k, est = sample
    system, sel = _system(task)
    ctx = system.CreateDefaultContext()
    F = np.array([3.0, -2.0, 1.0, 0.1, 0.0, 0.0])
    f = _squeeze_wrench(est, 12.0)
    _fix(system, ctx, q, k, est, F, f)
    for _ in range(5):
        ctx.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value())
    state = ctx.get_discrete_state_vector().value().copy()
    new, qdot = system.step(state, k, est, F, f, np.concatenate([est.p_NO, est.quaternion]), q)
    # the reference twist as the step forms it
    from systems.math.impedance import pose_error
    from systems.math.so3 import rotation_to_quaternion

    ydot_d = new[A.ADM_YD:A.ADM_YD + 6]
    pose_d = np.concatenate([new[A.ADM_P:A.ADM_P + 3],
                             rotation_to_quaternion(new[A.ADM_R:A.ADM_R + 9].reshape(3, 3))])
    SpS = sel.S_plus @ sel.S
    ydot_r = ydot_d - 20.0 * SpS @ pose_error(est.p_NO, est.R_NO, pose_d)
    p = est.p_NO + est.r
    f_ij, u = interaction_forces(f.reshape(2, 6)[:, :3], p)
    v_rel = np.stack([u[0], -u[0]]) * AdmittanceGains().squeeze_gain_m_per_s_per_N * (20.0 - f_ij[0])
    x_rel = stack_contacts(v_rel, np.zeros((2, 3)), TYPES)
    E = annihilator("two_hands", sel, est.G, est.r)
    cc = closed_chain(E, k.J, np.zeros(12), est.G, sel, x_rel)
    np.testing.assert_allclose(cc.J_hat @ qdot, cc.G_hat @ ydot_r + cc.h_hat, atol=1e-9)
    assert np.abs(cc.h_hat).max() > 1e-4  # the squeeze did command relative motion


def test_joint_task_never_changes_the_object_task(sample):
    """Other joint stiffness or targets change qdot_c but not J~ qdot_c."""
    q, k, est = sample
    outs = []
    for K_j_q1, dq in ((600.0, 0.3), (0.0, 0.0), (3000.0, -0.5)):
        system, sel = _system(K_j_q1=K_j_q1)
        ctx = system.CreateDefaultContext()
        f = _squeeze_wrench(est, 20.0)
        F = np.array([2.0, 0, 0, 0, 0, 0])
        _fix(system, ctx, q, k, est, F, f, q_des=q + dq)
        ctx.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value())
        state = ctx.get_discrete_state_vector().value().copy()
        _, qdot = system.step(state, k, est, F, f, np.concatenate([est.p_NO, est.quaternion]),
                              q + dq)
        E = annihilator("two_hands", sel, est.G, est.r)
        outs.append((qdot, E @ k.J @ qdot))
    for qdot, task in outs[1:]:
        assert np.abs(qdot - outs[0][0]).max() > 1e-4
        np.testing.assert_allclose(task, outs[0][1], atol=1e-10)


def test_command_before_the_first_update_holds_the_measured_position(sample):
    q, k, est = sample
    system, _ = _system()
    ctx = system.CreateDefaultContext()
    _fix(system, ctx, q, k, est, np.zeros(6), _squeeze_wrench(est, 20.0))
    np.testing.assert_allclose(system.joint_state_commanded_output.Eval(ctx),
                               np.concatenate([q, np.zeros(NV)]))
    np.testing.assert_allclose(system.joint_torque_output.Eval(ctx), np.zeros(NV))


def test_bad_gains_are_refused():
    with pytest.raises(ValueError, match=r"admittance.tracking_gain_per_s = -1.0"):
        _system(gains=AdmittanceGains(tracking_gain_per_s=-1.0))
    with pytest.raises(ValueError, match=r"squeeze_gain_m_per_s_per_N = nan"):
        _system(gains=AdmittanceGains(squeeze_gain_m_per_s_per_N=float("nan")))


def test_squeeze_gain_for_time_constant_two_contacts_and_three_equal_fingers(rng):
    """squeeze_gain_for_time_constant against the loops worked by hand: two contacts with
    isotropic springs k_1, k_2 in series with servo springs s_1, s_2 have the one mode
    df/dt = -k_v (K_1 + K_2) (f - f*), K_i = 1 / (1/k_i + 1/s_i); three equal fingers at
    120 deg (springs K) have the common squeeze at 3 k_v K and the two others at 1.5 k_v K;
    and a step of the linear loop it states reaches 1 - 1/e at the time constant."""
    from systems.math.squeeze import squeeze_matrix

    p = rng.normal(size=(2, 3))
    U = squeeze_matrix(p)
    s, k = [3e4, 1e4], [1e5, 2e5]
    k_v, lam = A.squeeze_gain_for_time_constant(0.2, U, [np.eye(3) / x for x in s],
                                                [np.eye(3) / x for x in k])
    K = [1 / (1 / a + 1 / b) for a, b in zip(s, k)]
    assert lam[-1] == pytest.approx(K[0] + K[1], rel=1e-12)
    assert k_v == pytest.approx(1 / (0.2 * (K[0] + K[1])), rel=1e-12)
    ang = np.deg2rad([0.0, 120.0, 240.0])
    p3 = np.column_stack([np.cos(ang), np.sin(ang), np.zeros(3)]) * 0.04
    Kf = 110.0
    k_v3, lam3 = A.squeeze_gain_for_time_constant(0.5, squeeze_matrix(p3),
                                                  [np.eye(3) / (2 * Kf)] * 3,
                                                  [np.eye(3) / (2 * Kf)] * 3)
    np.testing.assert_allclose(lam3, [1.5 * Kf, 1.5 * Kf, 3 * Kf], rtol=1e-12)
    assert k_v3 == pytest.approx(1 / (0.5 * 3 * Kf), rel=1e-12)
    # the loop it states, dt f = -k_v L (f - f*), from f = 0 (the fastest mode)
    L = 3 * Kf
    f, t, h = 0.0, 0.0, 1e-5
    while t < 0.5 - 1e-12:
        f += h * (-k_v3 * L * (f - 5.0))
        t += h
    assert f == pytest.approx(5.0 * (1 - np.exp(-1)), rel=1e-4)
    with pytest.raises(ValueError, match="time_constant_s = 0"):
        A.squeeze_gain_for_time_constant(0, U, [np.eye(3)] * 2, [np.eye(3)] * 2)
