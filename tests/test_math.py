"""The compiled per-tick functions of systems/math on the branches the closed-loop runs
rarely reach, each against an independent reference: a definition written with matrices,
an identity, numpy's least squares, Drake's AngleAxis."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RotationMatrix

from systems.closed_chain import annihilator, closed_chain, task_selection
from systems.math import annihilator as ann
from systems.math.grasp import grasp_matrix, rigid_body_fit
from systems.math.impedance import (
    _priority_svd, pose_error, task_priority_acceleration, task_priority_accelerations,
)
from systems.math.small_linalg import cholesky
from systems.math.squeeze import internal_other_basis, interaction_forces, \
    squeeze_directions
from systems.math.status import COINCIDENT_CONTACTS, COLLINEAR_CONTACTS, OK

HANDS = np.array([True, True])
FINGERS = np.array([False, False, False])


def _spd(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


@pytest.mark.parametrize("grasp,hand,task", [
    ("two_hands", HANDS, "position_only"), ("two_hands", HANDS, "orientation_only"),
    ("two_hands", HANDS, "full_pose"), ("three_fingers", FINGERS, "position_only"),
    ("three_fingers", FINGERS, "orientation_only")])
@pytest.mark.parametrize("method", ["explicit", "numerical"])
def test_closed_chain_terms_equal_the_matrix_definition(rng, grasp, hand, task, method):
    """(J^, E (h - Jdot qdot), E G S^+ S) without forming E == the products with E."""
    n, nv = hand.shape[0], 9
    r = rng.normal(size=(n, 3)) * 0.2
    G = grasp_matrix(r, hand)
    m = G.shape[0]
    J, Jdv, h = rng.normal(size=(m, nv)), rng.normal(size=m), rng.normal(size=m)
    sel = task_selection(task)
    mode = ann.annihilator_mode(("hand",) * 2 if hand[0] else ("finger",) * 3, task,
                                sel.S_perp.shape[1], method)
    Jh, rhs, G_hat, status = ann.closed_chain_terms(
        mode, J, Jdv, G, sel.S_plus @ sel.S, h, r, np.ascontiguousarray(sel.S_perp))
    assert status == OK
    E = annihilator(grasp, sel, G, r, method)
    cc = closed_chain(E, J, Jdv, G, sel, h)
    np.testing.assert_allclose(Jh, cc.J_hat, atol=1e-12)
    np.testing.assert_allclose(rhs, cc.h_hat - cc.Jdot_v_hat, atol=1e-12)
    np.testing.assert_allclose(G_hat, cc.G_hat, atol=1e-12)


def test_collinear_fingers_are_refused_with_a_status():
    r = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    G = grasp_matrix(r, FINGERS)
    out, status = ann.apply_annihilator(ann.FINGERS_POSITION, r, G, np.zeros((6, 3)),
                                        np.eye(9))
    assert status == COLLINEAR_CONTACTS


@pytest.mark.parametrize("weighted", [False, True])
@pytest.mark.parametrize("lambda2", [0.0, 1e-4])
def test_priority_svd_branch_equals_the_cholesky_branch_when_well_conditioned(
        rng, weighted, lambda2):
    """Both branches of (21) on one well-conditioned J^: the same qdd* and the same
    primary term J^# rhs (which must equal (21) with qdd_ns = 0)."""
    Jh, M = rng.normal(size=(6, 14)), _spd(rng, 14)
    L, ok = cholesky(M)
    assert ok
    rhs, qdd_ns = rng.normal(size=6), rng.normal(size=14)
    primary, a = task_priority_accelerations(Jh, L, weighted, rhs, qdd_ns, lambda2)
    np.testing.assert_array_equal(a, task_priority_acceleration(Jh, L, weighted, rhs,
                                                                qdd_ns, lambda2))
    np.testing.assert_allclose(primary, task_priority_acceleration(
        Jh, L, weighted, rhs, np.zeros(14), lambda2), atol=1e-12)
    b_primary, b = _priority_svd(Jh, L, weighted, rhs, qdd_ns, lambda2)
    np.testing.assert_allclose(a, b, atol=1e-10)
    np.testing.assert_allclose(primary, b_primary, atol=1e-10)


@pytest.mark.parametrize("weighted", [False, True])
def test_singular_closed_chain_jacobian_keeps_the_hierarchy(rng, weighted):
    """A rank-deficient J^ takes the SVD branch: the reachable part of the primary task is
    met (J^ qdd* = the projection of rhs onto J^'s range) and the secondary term stays in
    the null space (changing qdd_ns changes nothing J^ sees)."""
    Jh = rng.normal(size=(6, 14))
    Jh[5] = Jh[4]  # rank 5
    M = _spd(rng, 14)
    L, _ = cholesky(M)
    rhs = rng.normal(size=6)
    q1 = task_priority_acceleration(Jh, L, weighted, rhs, rng.normal(size=14), 0.0)
    q2 = task_priority_acceleration(Jh, L, weighted, rhs, rng.normal(size=14), 0.0)
    U, sv, _ = np.linalg.svd(Jh)
    Ur = U[:, :5]
    np.testing.assert_allclose(Jh @ q1, Ur @ (Ur.T @ rhs), atol=1e-9)
    np.testing.assert_allclose(Jh @ (q2 - q1), 0, atol=1e-9)


@pytest.mark.parametrize("angle", [0.3, np.pi - 1e-3, np.pi - 1e-6])
def test_pose_error_near_pi_matches_drake(rng, angle):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    other = rng.normal(size=3)
    R_des = RotationMatrix(AngleAxis(1.0, other / np.linalg.norm(other))).matrix()
    R = RotationMatrix(AngleAxis(angle, axis)).matrix() @ R_des
    q = RotationMatrix(R_des).ToQuaternion().wxyz()
    dy = pose_error(np.ones(3), np.ascontiguousarray(R), np.concatenate([np.zeros(3), q]))
    np.testing.assert_allclose(dy[:3], 1.0)
    np.testing.assert_allclose(dy[3:], angle * axis, atol=1e-6)


def test_rigid_body_fit_of_a_rank_deficient_grasp_is_least_squares(rng):
    """Two point contacts do not fix the rotation about their line: G has rank 5; the fit
    is numpy's minimum-norm least-squares solution."""
    r = np.array([[0.2, 0.0, 0.0], [-0.2, 0.0, 0.0]])
    G = grasp_matrix(r, np.array([False, False]))
    xdot = rng.normal(size=6)
    ydot, residual = rigid_body_fit(G, xdot)
    np.testing.assert_allclose(ydot, np.linalg.lstsq(G, xdot, rcond=None)[0], atol=1e-12)
    np.testing.assert_allclose(residual, xdot - G @ ydot, atol=1e-12)


def test_internal_other_basis_spans_the_unregulated_internal_wrenches(rng):
    """O is orthonormal, internal (G^T O = 0), orthogonal to the squeezes, and of dimension
    m - 6 - pairs (two hands: 5; three fingers: 0)."""
    for hand, k in ((HANDS, 5), (FINGERS, 0)):
        n = hand.shape[0]
        r = rng.normal(size=(n, 3)) * 0.2
        G = grasp_matrix(r, hand)
        f = rng.normal(size=G.shape[0])
        _, u, status = interaction_forces(f, r, hand)
        assert status == OK
        s = squeeze_directions(u, hand)
        O = internal_other_basis(G, s)
        assert O.shape == (G.shape[0], k)
        np.testing.assert_allclose(O.T @ O, np.eye(k), atol=1e-12)
        np.testing.assert_allclose(G.T @ O, 0, atol=1e-12)
        np.testing.assert_allclose(s @ O, 0, atol=1e-12)


def test_coincident_contacts_are_refused_with_a_status():
    p = np.zeros((2, 3))
    _, _, status = interaction_forces(np.zeros(12), p, HANDS)
    assert status == COINCIDENT_CONTACTS


def test_layout_data_survive_an_abstract_value_copy(rng):
    """Drake clones abstract values (deepcopy): the copy reads the same numbers, and the
    fields are views of the one buffer, in layout.GRASP_ESTIMATE's order."""
    import copy

    from pydrake.common.value import AbstractValue

    from systems.signals import GraspEstimate

    r = rng.normal(size=(2, 3))
    est = GraspEstimate(np.eye(3), rng.normal(size=3), r, grasp_matrix(r, HANDS),
                        rng.normal(size=6), np.zeros((2, 3)), np.zeros((2, 3)))
    np.testing.assert_array_equal(est.quaternion, [1, 0, 0, 0])
    clone = AbstractValue.Make(est).Clone().get_value()
    for a, b in ((est, clone), (est, copy.deepcopy(est))):
        np.testing.assert_array_equal(a.G, b.G)
        np.testing.assert_array_equal(a.buffer, b.buffer)
    est.ydot[0] = 123.0
    assert est.buffer[est.layout.slice("ydot")][0] == 123.0
