"""The compiled hot path (issue 5) against its references: each kernel of
systems/control_kernels.py against the plain-numpy function or method it replaces, at random samples and in the cases where a
kernel must decline and hand the sample to the reference."""

import zlib

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RotationMatrix

from diagrams.experiment import object_grasp_model
from diagrams.plant import GRASP_MODELS, make_controller_plant
from systems import control_kernels as ck
from systems.arm_kinematics import ArmKinematics, ArmKinematicsData
from systems.closed_chain import (
    HAND,
    annihilator,
    closed_chain,
    grasp_matrix,
    internal_other_projector,
    squeeze_directions,
    task_selection,
    velocity_product,
)
from systems.closed_chain_impedance_controller import (
    ClosedChainImpedanceController,
    ImpedanceGains,
)
from systems.interaction_force_pi import InteractionForcePI, InternalWrenchGains
from systems.object_state_estimator import GraspEstimate, ObjectStateEstimator
from systems.wrench_estimator import WrenchEstimator, external_wrench


@pytest.fixture(scope="module", params=["two_hands", "three_fingers"])
def grasp(request):
    """(grasp model, controller plant, ArmKinematics, ObjectStateEstimator)."""
    from diagrams.plant import add_plant
    from pydrake.systems.framework import DiagramBuilder

    model = GRASP_MODELS[request.param]
    plant = make_controller_plant(model)
    kin = ArmKinematics(plant, model.robot_contact_frames, model.contact_types)
    builder = DiagramBuilder()
    world = add_plant(builder, model)
    p_OC, R_OC = object_grasp_model(world.plant, model)
    est = ObjectStateEstimator(p_OC, R_OC, model.contact_types)
    return model, plant, kin, est


NOMINAL_DEG = {  # the scenarios' initial postures (well away from singular ones)
    "two_hands": {"q4": 90.0, "q11": 90.0},
    "three_fingers": {"f1_q3": -30.0, "f1_q4": 30.0, "f2_q3": -30.0, "f2_q4": 30.0,
                      "f3_q3": -30.0, "f3_q4": 30.0},
}


def _random_state(plant, rng, spread=np.pi, grasp_name=None):
    """Uniform in +-spread (around the scenario's posture when grasp_name is given)."""
    n = plant.num_positions()
    q0 = np.zeros(n)
    if grasp_name is not None:
        from diagrams.plant import joint_position_vector

        q0 = joint_position_vector(plant, plant.GetModelInstanceByName(
            plant.GetModelInstanceName(plant.get_joint(
                plant.GetJointIndices()[1]).model_instance())), NOMINAL_DEG[grasp_name])
    return q0 + rng.uniform(-spread, spread, n), rng.uniform(-2.0, 2.0, n)


def _kin(kin, x):
    ctx = kin.CreateDefaultContext()
    kin.arm_state_input.FixValue(ctx, x)
    return kin.arm_kinematics_output.Eval(ctx)


def _unbuffered(data, cls):
    """The same data as a plain field-built instance (no buffer): the reference path."""
    return cls(*[np.array(getattr(data, name)) for name in cls.FIELDS
                 if name != "quaternion"])


def test_estimate_kernel_equals_reference(grasp):
    model, plant, kin, est = grasp
    rng = np.random.default_rng(5)
    for _ in range(10):
        x = np.concatenate(_random_state(plant, rng, 0.5))
        data = _kin(kin, x)
        fast = est.compute(data)
        assert fast.buffer is not None and fast.quaternion is not None
        ref = est.compute_reference(_unbuffered(data, ArmKinematicsData))
        for name in ("R_NO", "p_NO", "r", "G", "ydot", "v_rel", "w_rel"):
            np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), atol=1e-11,
                                       err_msg=name)
        np.testing.assert_allclose(
            fast.quaternion, RotationMatrix(fast.R_NO).ToQuaternion().wxyz(), atol=1e-12)


def test_quaternion_equals_drake_everywhere():
    """All four branches (largest of w, x, y, z) and Drake's sign convention."""
    rng = np.random.default_rng(2)
    q = np.empty(4)
    cases = list(rng.normal(size=(300, 4))) + [np.eye(4)[k] for k in range(4)]
    for c in cases:
        R = RotationMatrix(Quaternion(c / np.linalg.norm(c))).matrix()
        ck.rotation_to_quaternion(R, q)
        np.testing.assert_allclose(q, RotationMatrix(R).ToQuaternion().wxyz(), atol=1e-12)


def _gains(n_joints, rng):
    A = rng.normal(size=(6, 6))
    K_j = np.diag(rng.uniform(0, 50, n_joints))
    return ImpedanceGains(
        M_o=np.eye(6) + 0.1 * A @ A.T, B_o=np.diag([30.0] * 3 + [3.0] * 3),
        K_o=np.diag([200.0] * 3 + [5.0] * 3), B_j=2.0 * np.eye(n_joints), K_j=K_j,
        F_star=rng.normal(size=6))


def _reference_condition(ctrl, kin_data, est, method, grasp_name, task):
    """The 1-norm condition number of J^ W J^^T that the reference uses to pick its branch."""
    sel = task_selection(task)
    E = np.eye(kin_data.J.shape[0]) if task == "full_pose" else annihilator(
        grasp_name, sel, est.G, est.r, method)
    Jh = E @ kin_data.J
    W_JT = Jh.T if ctrl._projector == "plain" else np.linalg.solve(kin_data.M, Jh.T)
    A = Jh @ W_JT
    return np.abs(A).sum(axis=0).max() * np.abs(np.linalg.inv(A)).sum(axis=0).max()


@pytest.mark.parametrize("task", ["full_pose", "position_only", "orientation_only"])
@pytest.mark.parametrize("projector", ["plain", "inertia_weighted"])
@pytest.mark.parametrize("method", ["explicit", "numerical"])
def test_control_kernel_equals_reference(grasp, task, projector, method):
    """Random samples near the scenario's posture, with and without damping, torque limits
    and a diagonal M_j. The kernel may decline only a sample the reference also treats as
    ill-conditioned (its SVD branch); every other sample must match the reference."""
    model, plant, kin, est_sys = grasp
    rng = np.random.default_rng(zlib.crc32(f"{model.name}{task}{projector}{method}".encode()))
    nq = plant.num_positions()
    n = len(model.contact_types)
    m = sum(6 if t == HAND else 3 for t in model.contact_types)
    compared = 0
    for k in range(8):
        damping, limit, M_j = [(0.0, None, None), (0.05, 30.0, "diag")][k % 2]
        gains = _gains(nq, rng)
        if M_j:
            gains.M_j = np.diag(rng.uniform(0.5, 2.0, nq))
        ctrl = ClosedChainImpedanceController(model.name, task_selection(task), gains, nq,
                                              method, projector, damping, limit)
        x = np.concatenate(_random_state(plant, rng, 0.2, model.name))
        kin_data = _kin(kin, x)
        est = est_sys.compute(kin_data)
        axis = rng.normal(size=3)
        R_off = RotationMatrix(AngleAxis(0.3, axis / np.linalg.norm(axis))).matrix()
        pose_des = np.concatenate([est.p_NO + rng.normal(size=3) * 0.01,
                                   RotationMatrix(R_off @ est.R_NO).ToQuaternion().wxyz()])
        args = (rng.normal(size=6), rng.normal(size=m) * 5, rng.normal(size=3 * n), pose_des,
                x[:nq] + rng.normal(size=nq) * 0.1, rng.normal(size=3 * n))
        fast = ctrl._compute_compiled(kin_data, est, *args)
        if fast is None:
            cond = _reference_condition(ctrl, kin_data, est, method, model.name, task)
            assert cond >= 1e6, f"the kernel declined a sample with condition {cond:.3g}"
            continue
        ref = ctrl.compute_reference(_unbuffered(kin_data, ArmKinematicsData),
                                     _unbuffered(est, GraspEstimate), *args)
        scale = max(1.0, np.abs(ref.tau).max())
        np.testing.assert_allclose(fast.tau, ref.tau, atol=1e-9 * scale)
        np.testing.assert_allclose(fast.qdd, ref.qdd, atol=1e-9 * max(1, np.abs(ref.qdd).max()))
        np.testing.assert_allclose(fast.ydd, ref.ydd, atol=1e-10)
        np.testing.assert_allclose(fast.dy, ref.dy, atol=1e-12)
        assert fast.saturated == ref.saturated
        compared += 1
    assert compared >= 4


def test_control_kernel_declines_a_singular_arm_and_the_reference_takes_it():
    """Both elbows straight (q4 = q11 = 0): J^ loses rank, the kernel declines and compute()
    returns the reference's SVD-branch result."""
    model = GRASP_MODELS["two_hands"]
    plant = make_controller_plant(model)
    kin = ArmKinematics(plant, model.robot_contact_frames, model.contact_types)
    from diagrams.plant import add_plant
    from pydrake.systems.framework import DiagramBuilder

    world = add_plant(DiagramBuilder(), model)
    est_sys = ObjectStateEstimator(*object_grasp_model(world.plant, model), model.contact_types)
    rng = np.random.default_rng(0)
    ctrl = ClosedChainImpedanceController("two_hands", task_selection("full_pose"),
                                          _gains(14, rng), 14, "explicit", "plain")
    q = np.zeros(14)
    kin_data = _kin(kin, np.concatenate([q, np.zeros(14)]))
    est = est_sys.compute(kin_data)
    args = (np.zeros(6), np.zeros(12), np.zeros(6),
            np.concatenate([est.p_NO, [1, 0, 0, 0]]), q, np.zeros(6))
    assert ctrl._compute_compiled(kin_data, est, *args) is None
    out = ctrl.compute(kin_data, est, *args)
    ref = ctrl.compute_reference(_unbuffered(kin_data, ArmKinematicsData),
                                 _unbuffered(est, GraspEstimate), *args)
    np.testing.assert_allclose(out.tau, ref.tau, atol=1e-12)
    assert np.all(np.isfinite(out.tau))


@pytest.mark.parametrize("internal", [False, True])
def test_interaction_kernel_equals_reference(grasp, internal):
    model, plant, kin, est_sys = grasp
    rng = np.random.default_rng(9)
    types = model.contact_types
    pi = InteractionForcePI(types, 20.0, 0.2, 3.0, 100.0, 5e-4,
                            InternalWrenchGains(enabled=True) if internal else None)
    m = sum(6 if t == HAND else 3 for t in types)
    for _ in range(5):
        est = est_sys.compute(_kin(kin, np.concatenate(_random_state(plant, rng, 0.4))))
        f = rng.normal(size=m) * 10
        z = rng.normal(size=len(pi.pairs) + pi._n_other * (internal and pi._n_other > 0))
        fast = pi.command(f, est, z)
        ref_est = _unbuffered(est, GraspEstimate)
        assert ref_est.buffer is None
        f_ref, u = pi.forces(f, ref_est)
        a_ref, alpha_ref = pi.command_reference(f, ref_est, z, f_ref, u)
        np.testing.assert_allclose(fast[0], f_ref, atol=1e-11)
        np.testing.assert_allclose(fast[1], a_ref, atol=1e-10)
        np.testing.assert_allclose(fast[2], alpha_ref, atol=1e-10)
        if internal and pi._n_other:
            # the projector the kernel applies is internal_other_projector's
            s = squeeze_directions(u, pi.pairs, types)
            P = internal_other_projector(ref_est.G, s)
            assert np.allclose(P @ P, P, atol=1e-10)


def test_wrench_kernel_equals_eq_18(grasp):
    model, plant, kin, est_sys = grasp
    rng = np.random.default_rng(4)
    m = sum(6 if t == HAND else 3 for t in model.contact_types)
    w = WrenchEstimator(m, 1.7, (0.01, -0.02, 0.03))
    est = est_sys.compute(_kin(kin, np.concatenate(_random_state(plant, rng, 0.4))))
    f = rng.normal(size=m)
    np.testing.assert_allclose(
        w.estimate(est, f),
        external_wrench(est.G, f, 1.7, est.R_NO @ np.array([0.01, -0.02, 0.03]), w._g),
        atol=1e-12)


@pytest.mark.parametrize("grasp_name,task,mode", [
    ("two_hands", "full_pose", ck.E_IDENTITY),
    ("two_hands", "position_only", ck.E_TWO_HANDS_POSITION),
    ("two_hands", "orientation_only", ck.E_TWO_HANDS_ORIENTATION),
    ("three_fingers", "position_only", ck.E_FINGERS_POSITION),
    ("three_fingers", "orientation_only", ck.E_FINGERS_ORIENTATION),
    ("two_hands", "position_only", ck.E_NUMERICAL),
    ("three_fingers", "orientation_only", ck.E_NUMERICAL),
])
def test_closed_chain_transform_equals_reference(grasp_name, task, mode):
    """Eq. (10) from the kernel equals closed_chain() with annihilator(); for the numerical
    E (whose rows are any basis) the invariant is the row space: compare projectors."""
    types = GRASP_MODELS[grasp_name].contact_types
    rng = np.random.default_rng(1)
    n, m = len(types), sum(6 if t == HAND else 3 for t in types)
    sel = task_selection(task)
    for _ in range(10):
        r = rng.normal(size=(n, 3)) * 0.2
        J, Jdv, w = rng.normal(size=(m, 14)), rng.normal(size=m), rng.normal(size=3)
        hand = np.array([t == HAND for t in types])
        Jh, rhs, GS, status = ck.closed_chain_transform(
            mode, r, hand, J, Jdv, w, sel.S_plus @ sel.S, np.ascontiguousarray(sel.S_perp))
        assert status == ck.OK
        G = grasp_matrix(r, types)
        method = "numerical" if mode == ck.E_NUMERICAL else "explicit"
        E = annihilator(grasp_name, sel, G, r, method)
        ref = closed_chain(E, J, Jdv, G, sel, velocity_product(w, r, types))
        if mode == ck.E_NUMERICAL:
            # same row space: [J^ | rhs | G^] = T [ref] for an orthogonal T
            A = np.hstack([Jh, rhs[:, None], GS])
            B = np.hstack([ref.J_hat, (ref.h_hat - ref.Jdot_v_hat)[:, None], ref.G_hat])
            T = A @ np.linalg.pinv(B)
            np.testing.assert_allclose(T @ B, A, atol=1e-10)
            np.testing.assert_allclose(T @ T.T, np.eye(len(T)), atol=1e-10)
        else:
            np.testing.assert_allclose(Jh, ref.J_hat, atol=1e-12)
            np.testing.assert_allclose(rhs, ref.h_hat - ref.Jdot_v_hat, atol=1e-12)
            np.testing.assert_allclose(GS, ref.G_hat, atol=1e-12)


def test_fingers_position_kernel_declines_collinear_contacts():
    """Collinear contacts: the kernel declines, so the reference raises its descriptive
    error."""
    r = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]])
    hand = np.zeros(3, dtype=bool)
    sel = task_selection("position_only")
    *_, status = ck.closed_chain_transform(ck.E_FINGERS_POSITION, r, hand, np.ones((9, 12)),
                                           np.zeros(9), np.zeros(3), sel.S_plus @ sel.S,
                                           np.ascontiguousarray(sel.S_perp))
    assert status == ck.NEEDS_REFERENCE


def test_buffer_backed_data_survive_an_abstract_value_copy(grasp):
    """Drake clones abstract values (deepcopy): the copy must read the same numbers."""
    import copy

    model, plant, kin, est_sys = grasp
    data = _kin(kin, np.concatenate(_random_state(plant, np.random.default_rng(0), 0.3)))
    clone = AbstractValue.Make(data).Clone().get_value()
    for a, b in ((data, clone), (data, copy.deepcopy(data))):
        np.testing.assert_array_equal(a.J, b.J)
        np.testing.assert_array_equal(a.buffer, b.buffer)
