"""The task-priority QP (systems/task_priority_qp_controller.py, math/task_priority_qp.py):
alone, with Drake contexts and fixed inputs, against independent references: the law
(20)-(22) when no constraint binds, the KKT conditions at the solution, a second solver
(quadprog), the hierarchy's null-space property, the hard torque limits, the friction
pyramids."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue

from diagrams.experiment.build import object_grasp_model
from diagrams.world.plant import TWO_HANDS
from systems.arm_kinematics import ArmKinematics
from systems.closed_chain import grasp_matrix, interaction_forces, task_selection
from systems.closed_chain_impedance_controller import (
    ClosedChainImpedanceController,
    ImpedanceGains,
    control_params,
)
from systems.math import task_priority_qp as T
from systems.object_state_estimator import ObjectStateEstimator
from systems.task_priority_qp_controller import TaskPriorityQPController, qp_params

TYPES = TWO_HANDS.contact_types
NV = 14
Q0 = np.zeros(NV)
Q0[[3, 10]] = np.pi / 2
FREE = np.full(NV, np.inf)


@pytest.fixture(scope="module")
def kinematics(controller_plant):
    kin = ArmKinematics(controller_plant, TWO_HANDS.robot_contact_frames, TYPES)
    return kin, kin.CreateDefaultContext()


@pytest.fixture(scope="module")
def estimator(world_diagram):
    world, _ = world_diagram
    p_OC, R_OC = object_grasp_model(world.plant, TWO_HANDS)
    est = ObjectStateEstimator(p_OC, R_OC, TYPES)
    return est, est.CreateDefaultContext()


def _gains(K_j_scale=1.0, B_j=20.0):
    K_j = np.zeros((NV, NV))
    K_j[0, 0] = K_j[8, 8] = 600.0 * K_j_scale
    return ImpedanceGains(
        M_o=np.eye(6), B_o=np.diag([30.0] * 3 + [3.0] * 3),
        K_o=np.diag([200.0] * 3 + [5.0] * 3), B_j=B_j * np.eye(NV), K_j=K_j,
        F_star=np.array([1.0, -2.0, 0.5, 0.1, 0.2, -0.3]))


class Sample:
    """Consistent random inputs at a random configuration near the paper's start."""

    def __init__(self, kinematics, estimator, rng, scale=1.0):
        kin_sys, kin_ctx = kinematics
        est_sys, est_ctx = estimator
        self.q = Q0 + rng.uniform(-0.2, 0.2, NV)
        self.v = rng.normal(size=NV) * 0.3
        kin_sys.arm_state_input.FixValue(kin_ctx, np.concatenate([self.q, self.v]))
        self.kin = kin_sys.arm_kinematics_output.Eval(kin_ctx)
        est_sys.arm_kinematics_input.FixValue(est_ctx, AbstractValue.Make(self.kin))
        self.est = est_sys.grasp_estimate_output.Eval(est_ctx)
        self.F = rng.normal(size=6) * scale
        self.f = rng.normal(size=12) * 5 * scale
        self.a_rel = rng.normal(size=6) * scale
        self.alpha_rel = np.zeros(6)
        self.pose_des = np.concatenate([self.est.p_NO + rng.normal(size=3) * 0.01 * scale,
                                        self.est.quaternion])
        self.q_des = self.q + rng.normal(size=NV) * 0.1 * scale

    def args(self):
        return (self.kin, self.est, self.F, self.f, self.a_rel, self.pose_des, self.q_des)


def _controllers(task="position_only", projector="plain", limit=None, gains=None,
                 lower=FREE, upper=FREE, solver="daqp"):
    sel = task_selection(task)
    # The QP's regulariser eps = max(primary_damping^2, EPS_MIN): the law with the same
    # damping is its unconstrained reference.
    control = control_params(TYPES, sel, gains or _gains(), NV, "explicit", projector,
                             math.sqrt(T.EPS_MIN), limit, "clip")
    qp = qp_params(TYPES, NV, -lower, upper, 0.2, [20.0], solver=solver)
    return (TaskPriorityQPController(TYPES, control, qp),
            ClosedChainImpedanceController.from_params(TYPES, sel, control))


def _fix(system, context, s: Sample):
    system.arm_kinematics_input.FixValue(context, AbstractValue.Make(s.kin))
    system.grasp_estimate_input.FixValue(context, AbstractValue.Make(s.est))
    system.external_wrench_input.FixValue(context, s.F)
    system.hand_wrench_input.FixValue(context, s.f)
    system.relative_acceleration_input.FixValue(context, s.a_rel)
    system.relative_angular_acceleration_input.FixValue(context, s.alpha_rel)
    system.object_pose_desired_input.FixValue(context, s.pose_des)
    system.joint_position_desired_input.FixValue(context, s.q_des)


def _terms(qp: TaskPriorityQPController, s: Sample):
    p = qp.params
    return T.task_terms(s.kin.buffer, s.kin.layout.offsets, s.est.buffer,
                        s.est.layout.offsets, p.hand, NV, s.F, s.f, s.a_rel.reshape(2, 3),
                        s.alpha_rel.reshape(2, 3), s.pose_des, s.q_des, p.M_o_inv, p.F_star,
                        p.B_o, p.K_o, p.SpS, p.S_perp, p.B_j, p.K_j, p.M_j_inv, p.has_M_j,
                        p.mode)


@pytest.mark.parametrize("task", ["position_only", "full_pose", "orientation_only"])
@pytest.mark.parametrize("projector", ["plain", "inertia_weighted"])
def test_unconstrained_qp_is_the_law(kinematics, estimator, rng, task, projector):
    """No limits: the cascade is eq. (21) with (20), the law's own output (Drake
    contexts of both systems, the same inputs)."""
    qp, law = _controllers(task, projector)
    s = Sample(kinematics, estimator, rng)
    for system in (qp, law):
        ctx = system.CreateDefaultContext()
        _fix(system, ctx, s)
        system.ctx = ctx
    tau_qp, tau_law = (sys.joint_torque_output.Eval(sys.ctx) for sys in (qp, law))
    qdd_qp = qp.joint_acceleration_output.Eval(qp.ctx)
    qdd_law = law.joint_acceleration_output.Eval(law.ctx)
    np.testing.assert_allclose(qdd_qp, qdd_law, atol=1e-6 * max(1.0, np.abs(qdd_law).max()))
    np.testing.assert_allclose(tau_qp, tau_law, atol=1e-5 * max(1.0, np.abs(tau_law).max()))
    assert qp.torque_saturated_output.Eval(qp.ctx)[0] == 0.0
    # the system takes the closed form when nothing binds; DAQP's cascade is the same
    Jh, rhs, qdd_ns, M, b, *_ = _terms(qp, s)
    W = M if projector == "inertia_weighted" else np.eye(NV)
    free = np.full(NV, T.INF)
    qdd_daqp, _, code, _ = T.cascade(Jh, rhs, qdd_ns, M, b, W, qp.eps, -FREE, FREE,
                                     -free, free)
    assert code == 0
    np.testing.assert_allclose(qdd_daqp, qdd_law, atol=1e-5 * max(1.0, np.abs(qdd_law).max()))


def _limited_problem(kinematics, estimator, rng, limit=20.0, gains=None):
    qp, _ = _controllers("position_only", "inertia_weighted", limit=limit, gains=gains)
    s = Sample(kinematics, estimator, rng, scale=3.0)
    Jh, rhs, qdd_ns, M, b, _, _, _, status = _terms(qp, s)
    assert status == 0
    lim = np.full(NV, limit)
    return qp, s, (Jh, rhs, qdd_ns, M, b, M, qp.eps, -lim, lim, np.full(NV, -T.INF),
                   np.full(NV, T.INF))


def _kkt_residuals(H, g, A, lo, hi, x, n_eq_rows=()):
    """Independent KKT check of min 1/2 x'Hx + g'x s.t. lo <= A x <= hi (rows in
    n_eq_rows equalities): primal feasibility, then the active rows found from x and the
    best multipliers OF THE RIGHT SIGN (non-negative least squares, scipy's NNLS: an upper
    bound pushes with lam >= 0, a lower one with lam <= 0, an equality either way) in
    H x + g + A_act^T lam = 0. Returns (the stationarity residual left, the active rows).
    A KKT point has a zero residual (a degenerate active set may have many multipliers;
    NNLS finds one if any exists)."""
    from scipy.optimize import nnls

    Ax = A @ x
    scale = np.maximum(1.0, np.abs(Ax))
    assert np.all(Ax <= hi + 1e-6 * scale) and np.all(Ax >= lo - 1e-6 * scale)
    upper = np.abs(Ax - hi) <= 1e-6 * scale
    lower = (np.abs(Ax - lo) <= 1e-6 * scale) & ~upper
    cols = []
    for k in range(A.shape[0]):
        if k in n_eq_rows:
            cols += [A[k], -A[k]]
        elif upper[k]:
            cols.append(A[k])
        elif lower[k]:
            cols.append(-A[k])
    grad = H @ x + g
    act = np.flatnonzero(upper | lower)
    if not cols:
        return np.abs(grad).max(), act
    C = np.array(cols).T
    lam, _ = nnls(C, -grad, maxiter=5000)
    return np.abs(grad + C @ lam).max(), act


def test_kkt_conditions_at_both_solutions(kinematics, estimator, rng):
    """Torque limits that bind: QP1 and QP2 each satisfy the KKT conditions (stationarity,
    feasibility, multipliers of the right sign), checked from scratch. At 40 N m one
    torque bound is active and the secondary task still has room (qdd != qdd_1)."""
    qp, s, args = _limited_problem(kinematics, estimator, rng, limit=40.0)
    Jh, rhs, qdd_ns, M, b, W, eps, tlo, thi, qlo, qhi = args
    qdd, qdd1, code, _ = T.cascade(*args)
    assert code == 0
    A1 = np.vstack([np.eye(NV), M])
    lo1, hi1 = np.concatenate([qlo, tlo - b]), np.concatenate([qhi, thi - b])
    H1, g1 = Jh.T @ Jh + eps * W, -Jh.T @ rhs
    stat1, act1 = _kkt_residuals(H1, g1, A1, lo1, hi1, qdd1)
    assert act1.size > 0, "the sample should make a torque limit bind"
    assert stat1 < 1e-6 * max(1.0, np.abs(g1).max())
    t1 = Jh @ qdd1
    A2 = np.vstack([Jh, A1])
    lo2, hi2 = np.concatenate([t1, lo1]), np.concatenate([t1, hi1])
    stat2, _ = _kkt_residuals(W, -W @ qdd_ns, A2, lo2, hi2, qdd,
                              n_eq_rows=set(range(Jh.shape[0])))
    assert stat2 < 1e-6 * max(1.0, np.abs(W @ qdd_ns).max())
    # and a point that is not QP2's optimum (QP1's, feasible for QP2) fails the same check
    assert np.abs(qdd - qdd1).max() > 1.0
    stat_wrong, _ = _kkt_residuals(W, -W @ qdd_ns, A2, lo2, hi2, qdd1,
                                   n_eq_rows=set(range(Jh.shape[0])))
    assert stat_wrong > 1e-3


def test_second_solver_agrees(kinematics, estimator, rng):
    """DAQP and quadprog (Goldfarb-Idnani, an independent implementation; equalities
    eliminated first) give the same cascade with binding torque limits and joint-limit
    bounds: QP1 always; QP2 where it has room (qdd != qdd_1: where QP1's optimum is a
    vertex that leaves QP2 a single feasible point, quadprog calls the equalities
    "inconsistent" at DAQP's 1e-6 feasibility, and there is nothing to compare)."""
    compared = 0
    for _ in range(6):
        _, s, args = _limited_problem(kinematics, estimator, rng, limit=40.0)
        args = list(args)
        args[9], args[10] = T.joint_limit_bounds(s.q, s.v, s.q - 0.3, s.q + 0.2, 0.1, 0.0)
        a, a1, code_a, _ = T.cascade(*args, solver="daqp")
        b, b1, code_b, _ = T.cascade(*args, solver="quadprog")
        assert code_a == 0
        np.testing.assert_allclose(a1, b1, atol=1e-5 * max(1.0, np.abs(b1).max()))
        if np.abs(a - a1).max() > 1e-3:
            assert code_b == 0
            np.testing.assert_allclose(a, b, atol=1e-5 * max(1.0, np.abs(b).max()))
            compared += 1
    assert compared >= 2


def test_secondary_never_changes_the_primary_acceleration(kinematics, estimator, rng):
    """The strict hierarchy with binding torque limits: other secondary gains and targets
    (K_j, B_j, q*) change qdd but never J~ qdd (the primary task's acceleration)."""
    s = Sample(kinematics, estimator, rng, scale=3.0)
    out = []
    for k_scale, b_j, dq in ((1.0, 20.0, 0.0), (0.0, 0.0, 0.0), (5.0, 80.0, 0.3)):
        qp, _ = _controllers("position_only", "inertia_weighted", limit=40.0,
                             gains=_gains(k_scale, b_j))
        q_des = s.q_des + dq
        ctx = qp.CreateDefaultContext()
        _fix(qp, ctx, s)
        qp.joint_position_desired_input.FixValue(ctx, q_des)
        qdd = qp.joint_acceleration_output.Eval(ctx)
        Jh = _terms(qp, s)[0]
        out.append((qdd, Jh @ qdd, qp.torque_saturated_output.Eval(ctx)[0]))
    assert any(code == T.QP_TORQUE_BOUND for *_, code in out)
    for qdd, task, _ in out[1:]:
        assert np.abs(qdd - out[0][0]).max() > 1e-3  # the secondary did change qdd
        np.testing.assert_allclose(task, out[0][1], atol=1e-6 * max(1.0, np.abs(task).max()))


@pytest.mark.parametrize("limit", [5.0, 20.0, 50.0])
def test_torque_limits_never_exceeded(kinematics, estimator, rng, limit):
    qp, _ = _controllers("position_only", "inertia_weighted", limit=limit)
    for _ in range(5):
        s = Sample(kinematics, estimator, rng, scale=3.0)
        tau, qdd, code = qp.compute(*s.args())
        assert np.all(np.abs(tau) <= limit)
        assert code in (0, T.QP_TORQUE_BOUND, T.QP_FALLBACK)


def test_joint_limit_bounds_keep_the_predicted_position():
    q, v = np.array([0.0, 1.0, -1.0]), np.array([1.0, 0.0, -3.0])
    lo, hi = T.joint_limit_bounds(q, v, np.array([-1.0, -np.inf, -1.2]),
                                  np.array([1.0, 1.05, np.inf]), 0.1, 0.01)
    T_ = 0.1
    np.testing.assert_allclose((q + v * T_ + 0.5 * hi * T_ ** 2)[:2], [0.99, 1.04])
    assert hi[2] == T.INF and lo[1] == -T.INF
    # joint 3 is heading past its lower limit: the bound pushes back (lo > 0)
    assert q[2] + v[2] * T_ + 0.5 * lo[2] * T_ ** 2 == pytest.approx(-1.19)


# ---------------------------------------------------------------- friction cones
def _fingers(rng, mu=0.5):
    angles = np.deg2rad([90.0, 210.0, 330.0])
    p = 0.05 * np.stack([np.cos(angles), np.sin(angles), np.zeros(3)], axis=1)
    r = p.copy()
    G = grasp_matrix(r, ("finger",) * 3)
    return p, G


def test_force_distribution_stays_in_the_pyramids_and_keeps_the_net_wrench(rng):
    """A 0.3 kg sphere's weight shared by three fingers with a low squeeze target: the
    cones bind, the planned squeeze rises above the target, every planned force is inside
    its exact cone, and G^T f_c is the measured net wrench."""
    p, G = _fingers(rng)
    mu = 0.5
    frames = T.contact_frames(p)
    # measured: each finger pushes inward 1 N and carries a third of 2.94 N upward
    f = np.concatenate([frames[i, 0] * 1.0 + np.array([0, 0, 0.98]) for i in range(3)])
    assert T.cone_violation(f.reshape(3, 3), frames, mu) > 0  # outside: mu f_n = 0.5 < 0.98
    f_c, ok = T.force_distribution(G, f, p, [0.5, 0.5, 0.5], mu)
    assert ok
    np.testing.assert_allclose(G.T @ f_c, G.T @ f, atol=1e-7)
    assert T.cone_violation(f_c.reshape(3, 3), frames, mu) <= 1e-7
    f_ij, _ = interaction_forces(f_c.reshape(3, 3), p)
    assert np.all(f_ij > 0.5 + 0.1)  # more squeeze than the target: the cones bound
    # a target the cones allow is met exactly
    f_c2, ok = T.force_distribution(G, f, p, [5.0, 5.0, 5.0], mu)
    np.testing.assert_allclose(interaction_forces(f_c2.reshape(3, 3), p)[0], 5.0, atol=1e-4)


def test_active_set_solution_is_the_optimum_for_the_true_active_set_only(rng):
    """The force distribution's closed form for a guessed active set (the tick's way
    around the solver): with the active set quadprog's optimum binds, it returns that
    optimum (a second, independent solver); a guess that is not the optimal active set is
    refused (ok False) rather than returned as the answer."""
    p, G = _fingers(rng)
    mu = 0.5
    frames = T.contact_frames(p)
    A_c, lo_c = T.pyramid_rows(frames, mu, T.F_N_MIN)
    checked = refused = 0
    for trial in range(30):
        f = np.concatenate([frames[i, 0] * rng.uniform(0.2, 3.0)
                            + np.array([0, 0, 0.98]) + 0.3 * rng.normal(size=3)
                            for i in range(3)])
        target = rng.uniform(0.3, 6.0, size=3)
        H, g, A, lo, hi = T.distribution_problem(G, f, T.pair_matrix(p), target, A_c, lo_c,
                                                 T.DISTRIBUTION_WEIGHT)
        x_ref, ok, _ = T.solve_qp(H, g, A, lo, hi, 0, 6, "quadprog")
        assert ok
        act = np.zeros(A.shape[0], bool)
        act[6:] = A[6:] @ x_ref - lo[6:] < 1e-7  # the rows quadprog's optimum binds
        x, ok = T.active_set_solution(H, g, A, lo, 6, act)
        assert ok, trial
        np.testing.assert_allclose(x, x_ref, atol=1e-6)
        checked += 1
        wrong = act.copy()
        wrong[6:] = ~act[6:] & (rng.uniform(size=A.shape[0] - 6) < 0.3) | act[6:]
        wrong[6 + int(np.flatnonzero(~act[6:])[0])] = True  # one more row held: not optimal
        x_w, ok_w = T.active_set_solution(H, g, A, lo, 6, wrong)
        if ok_w:  # only acceptable if it is the optimum all the same (degenerate rows)
            np.testing.assert_allclose(x_w, x_ref, atol=1e-6)
        else:
            refused += 1
    assert checked == 30 and refused > 0


def test_pyramid_is_inside_the_cone(rng):
    """Every force the linearised pyramid admits is inside the exact cone (inscribed)."""
    p, _ = _fingers(rng)
    frames = T.contact_frames(p)
    A, lo = T.pyramid_rows(frames, 0.7)
    for _ in range(2000):
        f = rng.normal(size=9)
        if np.all(A @ f >= lo):
            assert T.cone_violation(f.reshape(3, 3), frames, 0.7) <= 1e-12


def test_bad_inputs_give_clear_errors():
    with pytest.raises(ValueError, match="friction_coefficient is required"):
        qp_params(("finger",) * 3, 12, -FREE[:12], FREE[:12], 2.0, [5, 5, 5])
    with pytest.raises(ValueError, match="friction_coefficient = -0.1"):
        qp_params(("finger",) * 3, 12, -FREE[:12], FREE[:12], 2.0, [5, 5, 5], -0.1)
    with pytest.raises(ValueError, match="solver = 'osqp'"):
        qp_params(TYPES, NV, -FREE, FREE, 0.2, [20.0], solver="osqp")
    with pytest.raises(ValueError, match=r"expected \(14,\)"):
        qp_params(TYPES, NV, -FREE[:3], FREE, 0.2, [20.0])
    with pytest.raises(ValueError, match="horizon_s = 0"):
        qp_params(TYPES, NV, -FREE, FREE, 0.2, [20.0], horizon_s=0)
    with pytest.raises(ValueError, match="mu = nan"):
        T.pyramid_rows(np.zeros((3, 3, 3)), float("nan"))
    with pytest.raises(ValueError, match="at the contacts' centroid"):
        T.contact_frames(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="unknown solver 'x'"):
        T.solve_qp(np.eye(2), np.zeros(2), np.zeros((0, 2)), -np.ones(2), np.ones(2), 2,
                   solver="x")


def test_validation_refuses_point_contacts_without_a_friction_coefficient():
    """In one line, naming the field and what is missing (never a traceback)."""
    from diagrams.world.validation import ScenarioError, load_runs, validate

    (name, sc), = load_runs(names=["three_finger_position_only"],
                            config=_three_finger_file())
    sc = dataclasses.replace(sc, controller="qp")
    with pytest.raises(ScenarioError) as e:
        validate(sc, name)
    message = str(e.value)
    assert "\n" not in message
    assert "controller = 'qp'" in message and "friction_coefficient" in message
    validate(dataclasses.replace(sc, friction_coefficient=0.5), name)  # then accepted


def _three_finger_file():
    from diagrams.scenario.fields import SCENARIOS_DIR
    return SCENARIOS_DIR / "three_finger.yaml"
