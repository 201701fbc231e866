"""Tests of systems/closed_chain.py, the closed-chain kinematics of paper Sections III-V.

Conventions checked here (the paper's): object twist ydot = [v; w] (linear first), G rows
[I3, -r_i^x] for a linear constraint and [0, I3] for an angular one, a hand contact has 6
constraints and a finger 3, r_i runs from the object reference point O to contact i (world).

Kinematic identities are checked against independent computations (finite differences of
rigid-body motions written here with their own Rodrigues formula), not against the module's
own formulas.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from systems.closed_chain import (
    FINGER,
    HAND,
    ClosedChainError,
    annihilator,
    annihilator_explicit,
    annihilator_numerical,
    closed_chain,
    contact_pairs,
    contact_types_of,
    grasp_matrix,
    interaction_forces,
    internal_other_components,
    internal_wrench,
    num_constraints,
    rigid_body_fit,
    split_contacts,
    squeeze_directions,
    stack_contacts,
    task_selection,
    velocity_product,
)

SETTINGS = settings(
    max_examples=50, deadline=None, suppress_health_check=[HealthCheck.filter_too_much]
)
NAMED_GRASPS = {"two_hands": (HAND, HAND), "three_fingers": (FINGER, FINGER, FINGER)}
NAMED_TASKS = ("full_pose", "position_only", "orientation_only")
I3 = np.eye(3)

# ----------------------------------------------------------------------------- helpers


def hat(a):
    """a^x, written out here independently of the module's skew()."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def vee(K):
    return np.array([K[2, 1], K[0, 2], K[1, 0]])


def rodrigues(theta):
    """exp(theta^x): the rotation by |theta| about theta / |theta|."""
    phi = np.linalg.norm(theta)
    if phi < 1e-12:
        return I3 + hat(theta)
    K = hat(theta / phi)
    return I3 + np.sin(phi) * K + (1.0 - np.cos(phi)) * K @ K


def min_sv(A):
    return np.linalg.svd(A, compute_uv=False)[-1] if A.size else np.inf


def row_space_projector(E):
    return np.linalg.pinv(E) @ E


def pose_path(p0, R0, v, w, a=np.zeros(3), alpha=np.zeros(3)):
    """A rigid-body motion with p_O(0) = p0, R(0) = R0, velocity [v; w] and acceleration
    [a; alpha] at t = 0: p_O(t) = p0 + v t + a t^2 / 2, R(t) = exp((w t + alpha t^2 / 2)^x) R0."""

    def pose(t):
        return p0 + v * t + 0.5 * a * t * t, rodrigues(w * t + 0.5 * alpha * t * t) @ R0

    return pose


def angular_velocity(R_of_t, t, eps=1e-5):
    """w with Rdot R^T = w^x, from a central difference of R."""
    Rdot = (R_of_t(t + eps) - R_of_t(t - eps)) / (2.0 * eps)
    W = Rdot @ R_of_t(t).T
    return vee(0.5 * (W - W.T))


def constraint_velocities(pose, body_points, types, t, dt):
    """Finite-difference xdot of (4) at time t: contact point velocities and, for hands, the
    angular velocity of the (rigidly attached) hand frame."""
    lin, ang = [], []
    for b, typ in zip(body_points, types):
        pp = pose(t + dt)[0] + pose(t + dt)[1] @ b
        pm = pose(t - dt)[0] + pose(t - dt)[1] @ b
        lin.append((pp - pm) / (2.0 * dt))
        ang.append(angular_velocity(lambda s: pose(s)[1], t) if typ == HAND else np.zeros(3))
    return stack_contacts(np.array(lin), np.array(ang), types)


def random_rotation(theta):
    return rodrigues(theta)


# ----------------------------------------------------------------------------- strategies

coord = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
vec3 = hnp.arrays(np.float64, 3, elements=coord)


def contacts(n):
    return hnp.arrays(np.float64, (n, 3), elements=coord)


@st.composite
def random_grasps(draw, min_n=2, max_n=5):
    """A random mix of hand and finger contacts with a well-conditioned G (full column rank:
    two point contacts alone are excluded, they leave the rotation about their line free)."""
    n = draw(st.integers(min_n, max_n))
    types = tuple(draw(st.lists(st.sampled_from([HAND, FINGER]), min_size=n, max_size=n)))
    assume(not (n == 2 and types == (FINGER, FINGER)))
    r = draw(contacts(n))
    assume(min_sv(grasp_matrix(r, types)) > 0.05)
    return types, r


def well_spread_fingers(r):
    """Three finger contacts far from collinear, with r_1, r_2 far from parallel and not tiny
    (so the explicit eq. (13) E is well conditioned)."""
    if np.min(np.linalg.norm(r, axis=1)) < 0.2:
        return False
    d1, d2 = r[1] - r[0], r[2] - r[0]
    if np.linalg.norm(np.cross(d1, d2)) < 0.1 * np.linalg.norm(d1) * np.linalg.norm(d2) + 1e-3:
        return False
    c = np.cross(r[0], r[1])
    return np.linalg.norm(c) > 0.2 * np.linalg.norm(r[0]) * np.linalg.norm(r[1])


@st.composite
def named_grasps(draw, grasp):
    types = NAMED_GRASPS[grasp]
    r = draw(contacts(len(types)))
    if grasp == "three_fingers":
        assume(well_spread_fingers(r))
    return types, r


@st.composite
def custom_S(draw):
    """A random p x 6 selection, p in 1..5, comfortably of full row rank."""
    p = draw(st.integers(1, 5))
    S = draw(hnp.arrays(np.float64, (p, 6), elements=coord))
    assume(min_sv(S) > 0.1)
    return S


def check_annihilator(E, G, task):
    """E G S_perp = 0 (eq. 8), full row rank, (constraints - (6 - p)) rows."""
    m = G.shape[0]
    assert E.shape == (m - (6 - task.p), m)
    np.testing.assert_allclose(E @ G @ task.S_perp, 0.0, atol=1e-10)
    assert np.linalg.matrix_rank(E) == E.shape[0]
    assert min_sv(E) > 1e-6


# ----------------------------------------------------------------------------- eq. (8)


@pytest.mark.parametrize("task_name", NAMED_TASKS)
@pytest.mark.parametrize("grasp", sorted(NAMED_GRASPS))
@SETTINGS
@given(data=st.data())
def test_annihilator_named_grasp_and_task(grasp, task_name, data):
    """Eq. (8): both the explicit (Section IV) and the numerical E satisfy E G S_perp = 0,
    have full row rank and (constraints - (6 - p)) rows, one per constraint the task leaves
    free."""
    types, r = data.draw(named_grasps(grasp))
    G = grasp_matrix(r, types)
    task = task_selection(task_name)
    for method in ("explicit", "numerical"):
        E = annihilator(grasp, task, G, r, method=method)
        check_annihilator(E, G, task)
    np.testing.assert_array_equal(
        annihilator(grasp, task, G, r, "explicit"), annihilator_explicit(grasp, task_name, r)
    )


@pytest.mark.parametrize("grasp", sorted(NAMED_GRASPS))
@SETTINGS
@given(data=st.data(), S=custom_S())
def test_annihilator_named_grasp_custom_S(grasp, data, S):
    """Eq. (8) for a random custom p x 6 S: no explicit form exists, so annihilator() falls back
    to the numerical E, which annihilates G S_perp with m - (6 - p) independent rows."""
    types, r = data.draw(named_grasps(grasp))
    G = grasp_matrix(r, types)
    task = task_selection("custom", S)
    for method in ("explicit", "numerical"):
        check_annihilator(annihilator(grasp, task, G, r, method=method), G, task)


@SETTINGS
@given(grasp=random_grasps(), S=custom_S(), task_name=st.sampled_from(NAMED_TASKS + ("custom",)))
def test_annihilator_numerical_random_mix(grasp, S, task_name):
    """Eq. (8) for random mixes of 2-5 hands/fingers: the numerical E annihilates G S_perp, has
    orthonormal (so independent) rows, and m - (6 - p) of them (hand rows 6n + p - 6, finger
    rows 3n + p - 6)."""
    types, r = grasp
    G = grasp_matrix(r, types)
    task = task_selection(task_name, S if task_name == "custom" else None)
    E = annihilator(types, task, G, r, method="numerical")
    check_annihilator(E, G, task)
    np.testing.assert_allclose(E @ E.T, np.eye(E.shape[0]), atol=1e-10)
    n_hand, n_finger = types.count(HAND), types.count(FINGER)
    assert E.shape[0] == 6 * n_hand + 3 * n_finger + task.p - 6


# ----------------------------------------------------------------------------- explicit = numerical


@pytest.mark.parametrize("task_name", NAMED_TASKS)
@pytest.mark.parametrize("grasp", sorted(NAMED_GRASPS))
@SETTINGS
@given(data=st.data())
def test_explicit_and_numerical_E_share_row_space(grasp, task_name, data):
    """Section IV vs. III C: E is not unique, but every full-rank annihilator of G S_perp with
    m - (6 - p) rows spans the same row space, the orthogonal complement of range(G S_perp):
    equal row-space projectors and rank(vstack) = rank of each."""
    types, r = data.draw(named_grasps(grasp))
    G = grasp_matrix(r, types)
    task = task_selection(task_name)
    Ee = annihilator_explicit(grasp, task_name, r)
    En = annihilator_numerical(G, task.S_perp)
    np.testing.assert_allclose(row_space_projector(Ee), row_space_projector(En), atol=1e-8)
    k = np.linalg.matrix_rank(Ee)
    assert k == np.linalg.matrix_rank(En) == np.linalg.matrix_rank(np.vstack([Ee, En]))


@SETTINGS
@given(r=contacts(2))
def test_custom_S_equal_to_named_task_gives_same_E(r):
    """A custom S equal to [I3 0] (or [0 I3]) selects the same DOFs as position_only
    (orientation_only), so its numerical E spans the explicit E's row space."""
    types = NAMED_GRASPS["two_hands"]
    G = grasp_matrix(r, types)
    for name, S in (("position_only", np.eye(6)[:3]), ("orientation_only", np.eye(6)[3:])):
        En = annihilator(types, task_selection("custom", S), G, r)
        Ee = annihilator_explicit("two_hands", name, r)
        np.testing.assert_allclose(row_space_projector(Ee), row_space_projector(En), atol=1e-8)


# ----------------------------------------------------------------------------- Section IV literally


def test_explicit_two_hand_orientation_only_is_section_IVA():
    """Section IV A: E = [[I, 0, -I, 0], [0, I, 0, 0], [0, 0, 0, I]] (3x4 blocks of I3)."""
    pattern = np.array([[1, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=float)
    E = annihilator_explicit("two_hands", "orientation_only")
    np.testing.assert_array_equal(E, np.kron(pattern, I3))
    assert E.shape == (9, 12)


def test_explicit_two_hand_position_only_is_section_IVB():
    """Section IV B: E = [[I, r1^x, 0, 0], [0, 0, I, r2^x], [0, I, 0, -I]]."""
    r = np.array([[0.2, -0.3, 0.5], [-0.7, 0.1, 0.4]])
    E = annihilator_explicit("two_hands", "position_only", r)
    expected = np.kron(np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, 1, 0, -1]], float), I3)
    expected[0:3, 3:6] = [[0, -0.5, -0.3], [0.5, 0, -0.2], [0.3, 0.2, 0]]  # r1^x
    expected[3:6, 9:12] = [[0, -0.4, 0.1], [0.4, 0, 0.7], [-0.1, -0.7, 0]]  # r2^x
    np.testing.assert_array_equal(E, expected)


def test_explicit_three_finger_orientation_only_is_section_IVC():
    """Section IV C: E = [[I, -I, 0], [I, 0, -I]] (6 x 9)."""
    E = annihilator_explicit("three_fingers", "orientation_only")
    np.testing.assert_array_equal(E, np.kron(np.array([[1, -1, 0], [1, 0, -1]], float), I3))


def test_explicit_three_finger_position_only_is_eq13():
    """Eq. (12)-(13) with r1 = x, r2 = y, r3 = (2, 3, 4): alpha, beta, gamma = 2, 3, 4 and
    E = [[r1^T 0 0], [0 r2^T 0], [r2^T r1^T 0], [a I - g r2^x, b I + g r1^x, -I]]."""
    r = np.array([[1.0, 0, 0], [0, 1.0, 0], [2.0, 3.0, 4.0]])
    expected = np.array(
        [
            [1, 0, 0, 0, 0, 0, 0, 0, 0],
            [0, 0, 0, 0, 1, 0, 0, 0, 0],
            [0, 1, 0, 1, 0, 0, 0, 0, 0],
            [2, 0, -4, 3, 0, 0, -1, 0, 0],
            [0, 2, 0, 0, 3, -4, 0, -1, 0],
            [4, 0, 2, 0, 4, 3, 0, 0, -1],
        ],
        dtype=float,
    )
    np.testing.assert_allclose(
        annihilator_explicit("three_fingers", "position_only", r), expected, atol=1e-14
    )


def test_explicit_three_finger_position_only_renumbers_parallel_pair():
    """Eq. (12) needs r1 x r2 != 0 'after possibly renumbering': with r1 || r2 the contacts are
    renumbered (1, 3, 2), here r3 = 2 r1 so alpha = 2, beta = gamma = 0, and E still satisfies
    (8) with full rank."""
    r = np.array([[1.0, 0, 0], [2.0, 0, 0], [0, 1.0, 0]])
    E = annihilator_explicit("three_fingers", "position_only", r)
    expected = np.zeros((6, 9))
    expected[0, 0:3] = r[0]                     # r1^T on contact 1
    expected[1, 6:9] = r[2]                     # r2^T (= contact 3) on contact 3
    expected[2, 0:3], expected[2, 6:9] = r[2], r[0]
    expected[3:6, 0:3] = 2.0 * I3               # alpha I on contact 1
    expected[3:6, 3:6] = -I3                    # -I on the renumbered r3 (= contact 2)
    np.testing.assert_allclose(E, expected, atol=1e-14)
    check_annihilator(E, grasp_matrix(r, NAMED_GRASPS["three_fingers"]),
                      task_selection("position_only"))


@SETTINGS
@given(r=contacts(3))
def test_explicit_three_finger_position_only_coefficients(r):
    """Eq. (12): the alpha, beta, gamma read off the last block row of E (diagonal: alpha,
    beta; off-diagonal: gamma r^x) rebuild r3 = alpha r1 + beta r2 + gamma r1 x r2; the first
    three rows are r1^T, r2^T and [r2^T r1^T]."""
    assume(well_spread_fingers(r))
    E = annihilator_explicit("three_fingers", "position_only", r)
    r1, r2, r3 = r
    np.testing.assert_allclose(E[0], np.concatenate([r1, 0 * r1, 0 * r1]), atol=1e-14)
    np.testing.assert_allclose(E[1], np.concatenate([0 * r1, r2, 0 * r1]), atol=1e-14)
    np.testing.assert_allclose(E[2], np.concatenate([r2, r1, 0 * r1]), atol=1e-14)
    alpha, beta = E[3, 0], E[3, 3]
    B1, B2 = E[3:6, 0:3], E[3:6, 3:6]
    gamma = vee(B2 - beta * I3) @ r1 / (r1 @ r1)
    np.testing.assert_allclose(B1, alpha * I3 - gamma * hat(r2), atol=1e-9)
    np.testing.assert_allclose(B2, beta * I3 + gamma * hat(r1), atol=1e-9)
    np.testing.assert_allclose(E[3:6, 6:9], -I3, atol=0)
    np.testing.assert_allclose(alpha * r1 + beta * r2 + gamma * np.cross(r1, r2), r3, atol=1e-9)


# ----------------------------------------------------------------------------- row counts


@pytest.mark.parametrize(
    "grasp, task_name, shape",
    [
        ("three_fingers", "position_only", (6, 9)),
        ("three_fingers", "orientation_only", (6, 9)),
        ("three_fingers", "full_pose", (9, 9)),
        ("two_hands", "position_only", (9, 12)),
        ("two_hands", "orientation_only", (9, 12)),
        ("two_hands", "full_pose", (12, 12)),
    ],
)
def test_annihilator_row_counts(grasp, task_name, shape):
    """Eq. (8): E has (constraints) - (6 - p) rows; full pose E is the identity of the
    constraint size (12 for two hands, 9 for three fingers), not I6."""
    r = np.array([[0.3, 0.1, -0.2], [-0.4, 0.5, 0.1], [0.2, -0.6, 0.4]])[: len(NAMED_GRASPS[grasp])]
    task = task_selection(task_name)
    G = grasp_matrix(r, NAMED_GRASPS[grasp])
    for E in (annihilator_explicit(grasp, task_name, r), annihilator_numerical(G, task.S_perp)):
        assert E.shape == shape
    if task_name == "full_pose":
        np.testing.assert_array_equal(annihilator_explicit(grasp, task_name, r), np.eye(shape[0]))
        np.testing.assert_array_equal(annihilator_numerical(G, task.S_perp), np.eye(shape[0]))


# ----------------------------------------------------------------------------- G and h, eq. (3)-(4)


@SETTINGS
@given(grasp=random_grasps(), p0=vec3, theta0=vec3, v=vec3, w=vec3, a=vec3, alpha=vec3)
def test_grasp_matrix_matches_finite_difference_velocities(grasp, p0, theta0, v, w, a, alpha):
    """Eq. (4) first order, xdot = G ydot: for a rigid body with twist [v; w] at t = 0 (and an
    arbitrary acceleration, to make the motion not a pure screw), central differences of the
    contact positions O + R b_i and of the hand frames' R give G @ [v; w]."""
    types, r_body = grasp
    R0 = random_rotation(theta0)
    pose = pose_path(p0, R0, v, w, a, alpha)
    r_world = r_body @ R0.T
    xdot_fd = constraint_velocities(pose, r_body, types, 0.0, 1e-5)
    np.testing.assert_allclose(
        grasp_matrix(r_world, types) @ np.concatenate([v, w]), xdot_fd, atol=1e-6
    )


@SETTINGS
@given(grasp=random_grasps(), p0=vec3, theta0=vec3, v=vec3, w=vec3)
def test_h_is_centripetal_for_constant_twist(grasp, p0, theta0, v, w):
    """Eq. (3)-(4) with v_rel = a_rel = alpha_rel = 0 under a screw motion with constant v, w
    (p_O = p0 + v t, R = exp(w t) R0, so ydd = 0): the second difference of each contact
    position is w x (w x r_i) = the linear rows of h, and hand angular rows of h are 0."""
    types, r_body = grasp
    R0 = random_rotation(theta0)
    pose = pose_path(p0, R0, v, w)
    r_world = r_body @ R0.T
    dt = 1e-3
    xdd_lin = []
    for b in r_body:
        pos = [pose(t)[0] + pose(t)[1] @ b for t in (-dt, 0.0, dt)]
        xdd_lin.append((pos[0] - 2 * pos[1] + pos[2]) / dt**2)
    xdd = stack_contacts(np.array(xdd_lin), np.zeros((len(types), 3)), types)
    G = grasp_matrix(r_world, types)
    h = velocity_product(w, r_world, types)
    np.testing.assert_allclose(xdd - G @ np.zeros(6), h, atol=1e-5)
    expected = stack_contacts(
        np.array([hat(w) @ hat(w) @ ri for ri in r_world]), np.zeros((len(types), 3)), types
    )
    np.testing.assert_allclose(h, expected, atol=1e-12)


@SETTINGS
@given(grasp=random_grasps(max_n=4), p0=vec3, theta0=vec3, v=vec3, w=vec3, a=vec3, alpha=vec3)
def test_accelerations_match_G_ydd_plus_h(grasp, p0, theta0, v, w, a, alpha):
    """Eq. (4), xdd = G ydd + h, for a general rigid motion with ydd = [a; alpha] != 0:
    second differences of the contact positions and differences of the hands' angular
    velocities equal G @ [a; alpha] + h(w, r)."""
    types, r_body = grasp
    R0 = random_rotation(theta0)
    pose = pose_path(p0, R0, v, w, a, alpha)
    r_world = r_body @ R0.T
    dt = 1e-3
    lin, ang = [], []
    for b, typ in zip(r_body, types):
        pos = [pose(t)[0] + pose(t)[1] @ b for t in (-dt, 0.0, dt)]
        lin.append((pos[0] - 2 * pos[1] + pos[2]) / dt**2)
        if typ == HAND:
            R = lambda s: pose(s)[1]  # noqa: E731
            ang.append((angular_velocity(R, dt) - angular_velocity(R, -dt)) / (2 * dt))
        else:
            ang.append(np.zeros(3))
    xdd = stack_contacts(np.array(lin), np.array(ang), types)
    G = grasp_matrix(r_world, types)
    h = velocity_product(w, r_world, types)
    np.testing.assert_allclose(xdd, G @ np.concatenate([a, alpha]) + h, atol=2e-5)


def test_velocity_product_hand_computed():
    """Eq. (3) rows of h, by hand: w = z, r = x, v_rel = y, a_rel = 2z, alpha_rel = (1, 2, 3):
    w x (w x r) = -x, 2 w x v_rel = -2x, so the linear rows are (-3, 0, 2); a hand's angular rows
    are alpha_rel; a finger has only the linear rows."""
    w = np.array([0.0, 0.0, 1.0])
    r = np.array([[1.0, 0, 0], [0, 2.0, 0]])
    v_rel = np.array([[0, 1.0, 0], [0, 0, 0]])
    a_rel = np.array([[0, 0, 2.0], [1.0, 1.0, 1.0]])
    alpha_rel = np.array([[1.0, 2.0, 3.0], [7.0, 8.0, 9.0]])
    h = velocity_product(w, r, (HAND, FINGER), v_rel, a_rel, alpha_rel)
    # contact 2 (finger): w x (w x 2y) = -2y; + a_rel
    np.testing.assert_allclose(h, [-3, 0, 2, 1, 2, 3, 1, -1, 1], atol=1e-15)
    np.testing.assert_allclose(
        velocity_product(w, r, (HAND, HAND)), [-1, 0, 0, 0, 0, 0, 0, -2, 0, 0, 0, 0], atol=1e-15
    )


@SETTINGS
@given(grasp=random_grasps(max_n=4), theta0=vec3, v=vec3, w=vec3,
       c=contacts(4), d=contacts(4), alpha_rel=contacts(4))
def test_velocity_product_relative_terms_by_finite_difference(grasp, theta0, v, w, c, d, alpha_rel):
    """Eq. (3) relative terms: a contact sliding in the body frame, r_i(t) = R(t)(b + c t +
    d t^2 / 2), on a body in constant screw motion has acceleration w x (w x r) + 2 w x v_rel +
    a_rel with v_rel = R0 c, a_rel = R0 d; a hand frame exp((alpha_rel t^2/2)^x) R(t) has
    angular acceleration alpha_rel. Both are the rows of h (ydd = 0)."""
    types, r_body = grasp
    n = len(types)
    c, d, alpha_rel = c[:n], d[:n], alpha_rel[:n]
    R0 = random_rotation(theta0)
    pose = pose_path(np.zeros(3), R0, v, w)
    dt = 1e-3
    lin, ang = [], []
    for i, typ in enumerate(types):
        def point(t, i=i):
            p, R = pose(t)
            return p + R @ (r_body[i] + c[i] * t + 0.5 * d[i] * t * t)

        lin.append((point(-dt) - 2 * point(0.0) + point(dt)) / dt**2)
        if typ == HAND:
            def Rh(t, i=i):
                return rodrigues(0.5 * alpha_rel[i] * t * t) @ pose(t)[1]

            ang.append((angular_velocity(Rh, dt) - angular_velocity(Rh, -dt)) / (2 * dt))
        else:
            ang.append(np.zeros(3))
    xdd = stack_contacts(np.array(lin), np.array(ang), types)
    h = velocity_product(w, r_body @ R0.T, types, v_rel=c @ R0.T, a_rel=d @ R0.T,
                         alpha_rel=alpha_rel)
    np.testing.assert_allclose(xdd, h, atol=2e-5)


# ----------------------------------------------------------------------------- eq. (9)-(11)


def _chain_setup(types, r, task, rng, method):
    if method == "explicit" and types == NAMED_GRASPS["three_fingers"]:
        # eq. (13)'s rows scale with |r_i|: keep the explicit E well conditioned for J^+
        assume(well_spread_fingers(r))
    m = num_constraints(types)
    nq = m + int(rng.integers(1, 6))
    J = rng.uniform(-1, 1, (m, nq))
    Jdot_v = rng.uniform(-1, 1, m)
    G = grasp_matrix(r, types)
    E = annihilator(types, task, G, r, method=method)
    return J, Jdot_v, G, E


@pytest.mark.parametrize("method", ["explicit", "numerical"])
@SETTINGS
@given(grasp=random_grasps(max_n=4), S=custom_S(),
       task_name=st.sampled_from(NAMED_TASKS + ("custom",)),
       seed=st.integers(0, 2**32 - 1))
def test_closed_chain_relation_eq11(method, grasp, S, task_name, seed):
    """Eq. (11): if J qdd + Jdot qdot = G ydd + h (eq. 5), then J^ qdd + Jdot^ qdot = G^ ydd + h^;
    G^ ignores the free DOFs (G^ (ydd + S_perp mu) = G^ ydd, eq. 6-9); and conversely any qdd
    solving (11) moves the contacts as a rigid object whose selected DOFs S ydd' equal S ydd."""
    types, r = grasp
    rng = np.random.default_rng(seed)
    task = task_selection(task_name, S if task_name == "custom" else None)
    J, Jdot_v, G, E = _chain_setup(types, r, task, rng, method)
    ydd = rng.uniform(-1, 1, 6)
    w = rng.uniform(-1, 1, 3)
    n = len(types)
    h = velocity_product(w, r, types, rng.uniform(-1, 1, (n, 3)), rng.uniform(-1, 1, (n, 3)),
                         rng.uniform(-1, 1, (n, 3)))
    qdd = np.linalg.pinv(J) @ (G @ ydd + h - Jdot_v)
    np.testing.assert_allclose(J @ qdd + Jdot_v, G @ ydd + h, atol=1e-9)  # eq. (5) holds

    cc = closed_chain(E, J, Jdot_v, G, task, h)
    np.testing.assert_allclose(cc.J_hat, E @ J, atol=0)
    np.testing.assert_allclose(cc.J_hat @ qdd + cc.Jdot_v_hat, cc.G_hat @ ydd + cc.h_hat,
                               atol=1e-9)
    mu = rng.uniform(-1, 1, 6 - task.p)
    np.testing.assert_allclose(cc.G_hat @ (ydd + task.S_perp @ mu), cc.G_hat @ ydd, atol=1e-10)

    # Converse: the minimum-norm solution of (11), J^+ (G^ ydd + h^ - Jdot^), gives contact
    # accelerations J qdd + Jdot qdot = G ydd' + h of a rigid object with S ydd' = S ydd.
    qdd2 = np.linalg.pinv(cc.J_hat) @ (cc.G_hat @ ydd + cc.h_hat - cc.Jdot_v_hat)
    x = J @ qdd2 + Jdot_v - h - G @ (task.S_plus @ task.S @ ydd)
    if task.p == 6:
        np.testing.assert_allclose(x, 0.0, atol=1e-8)
    else:
        mu2, *_ = np.linalg.lstsq(G @ task.S_perp, x, rcond=None)
        np.testing.assert_allclose(G @ task.S_perp @ mu2, x, atol=1e-8)
        ydd2 = task.S_plus @ task.S @ ydd + task.S_perp @ mu2
        np.testing.assert_allclose(J @ qdd2 + Jdot_v, G @ ydd2 + h, atol=1e-8)
        np.testing.assert_allclose(task.S @ ydd2, task.S @ ydd, atol=1e-9)


@pytest.mark.parametrize("method", ["explicit", "numerical"])
@SETTINGS
@given(grasp=random_grasps(max_n=4), task_name=st.sampled_from(NAMED_TASKS),
       seed=st.integers(0, 2**32 - 1))
def test_closed_chain_first_order(method, grasp, task_name, seed):
    """First-order form after (11): J qdot = G ydot implies J^ qdot = G^ ydot, and G^ ydot
    depends only on the selected DOFs S ydot."""
    types, r = grasp
    rng = np.random.default_rng(seed)
    task = task_selection(task_name)
    J, Jdot_v, G, E = _chain_setup(types, r, task, rng, method)
    ydot = rng.uniform(-1, 1, 6)
    qdot = np.linalg.pinv(J) @ G @ ydot
    cc = closed_chain(E, J, Jdot_v, G, task, np.zeros(G.shape[0]))
    np.testing.assert_allclose(cc.J_hat @ qdot, cc.G_hat @ ydot, atol=1e-9)
    np.testing.assert_allclose(cc.G_hat, E @ G @ task.S_plus @ task.S, atol=1e-12)
    if task.p < 6:
        ydot2 = ydot + task.S_perp @ rng.uniform(-1, 1, 6 - task.p)
        np.testing.assert_allclose(cc.G_hat @ ydot2, cc.G_hat @ ydot, atol=1e-10)
        # and a twist differing in a selected DOF is seen
        ydot3 = ydot + task.S_plus @ np.ones(task.p)
        assert np.linalg.norm(cc.G_hat @ (ydot3 - ydot)) > 1e-3


# ----------------------------------------------------------------------------- errors


def test_collinear_fingers_raise_for_explicit_position_only():
    """Eq. (13) needs non-collinear contacts: collinear fingers (on a line missing O, or
    through O) raise ClosedChainError naming the finger contacts and 'collinear'."""
    for r in (
        np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 2.0, 0]]),
        np.array([[1.0, 1, 1], [2.0, 2, 2], [-1.0, -1, -1]]),
        np.array([[0.3, 0.2, 0.1], [0.3, 0.2, 0.1], [0.5, -0.4, 0.2]]),  # two coincide
    ):
        with pytest.raises(ClosedChainError, match=r"finger contacts 1, 2, 3 .*collinear"):
            annihilator_explicit("three_fingers", "position_only", r)
        G = grasp_matrix(r, NAMED_GRASPS["three_fingers"])
        with pytest.raises(ClosedChainError, match="collinear"):
            annihilator("three_fingers", task_selection("position_only"), G, r, "explicit")


def test_unknown_names_raise():
    """Unknown grasp, contact type, task and method names raise ClosedChainError naming the
    bad value."""
    with pytest.raises(ClosedChainError, match="'four_hands'"):
        contact_types_of("four_hands")
    with pytest.raises(ClosedChainError, match="'four_hands'"):
        annihilator_explicit("four_hands", "full_pose")
    with pytest.raises(ClosedChainError, match="'palm'"):
        contact_types_of((HAND, "palm"))
    with pytest.raises(ClosedChainError, match="at least 2 contacts"):
        contact_types_of((HAND,))
    with pytest.raises(ClosedChainError, match="'pose'"):
        task_selection("pose")
    with pytest.raises(ClosedChainError, match="'pose'"):
        annihilator_explicit("two_hands", "pose", np.zeros((2, 3)))
    with pytest.raises(ClosedChainError, match="'custom'"):
        annihilator_explicit("two_hands", "custom", np.zeros((2, 3)))
    with pytest.raises(ClosedChainError, match=re.escape("('hand', 'finger')")):
        annihilator_explicit((HAND, FINGER), "position_only", np.zeros((2, 3)))
    task = task_selection("position_only")
    r = np.array([[0.2, 0, 0], [-0.2, 0, 0]])
    with pytest.raises(ClosedChainError, match="'svd'"):
        annihilator("two_hands", task, grasp_matrix(r, (HAND, HAND)), r, method="svd")


def test_bad_selection_matrix_raises():
    """A custom S must be p x 6 with full row rank (Section III C)."""
    with pytest.raises(ClosedChainError, match="full row rank"):
        task_selection("custom", [[1, 0, 0, 0, 0, 0], [2, 0, 0, 0, 0, 0]])
    with pytest.raises(ClosedChainError, match="full row rank"):
        task_selection("custom", np.zeros((1, 6)))
    with pytest.raises(ClosedChainError, match=re.escape("(2, 5)")):
        task_selection("custom", np.ones((2, 5)))
    with pytest.raises(ClosedChainError, match=re.escape("(7, 6)")):
        task_selection("custom", np.vstack([np.eye(6), np.ones((1, 6))]))
    with pytest.raises(ClosedChainError, match="needs a selection matrix"):
        task_selection("custom")
    with pytest.raises(ClosedChainError, match="finite"):
        task_selection("custom", [[np.nan, 0, 0, 0, 0, 1.0]])


def test_bad_contact_shapes_raise():
    """r (and v_rel, a_rel, alpha_rel) must be n x 3 with one row per contact; the error names
    the shape or the contact count."""
    two = (HAND, HAND)
    with pytest.raises(ClosedChainError, match=re.escape("(2, 2)")):
        grasp_matrix(np.zeros((2, 2)), two)
    with pytest.raises(ClosedChainError, match=re.escape("(6,)")):
        grasp_matrix(np.zeros(6), two)
    with pytest.raises(ClosedChainError, match=re.escape("(1, 2, 3)")):
        grasp_matrix(np.zeros((1, 2, 3)), two)
    with pytest.raises(ClosedChainError, match="3 contacts, the grasp has 2"):
        grasp_matrix(np.zeros((3, 3)), two)
    with pytest.raises(ClosedChainError, match=re.escape("(3, 4)")):
        annihilator_explicit("three_fingers", "position_only", np.zeros((3, 4)))
    with pytest.raises(ClosedChainError, match="2 contacts, the grasp has 3"):
        annihilator_explicit("three_fingers", "position_only", np.eye(3)[:2])
    with pytest.raises(ClosedChainError, match=re.escape("(2, 2)")):
        annihilator_explicit("two_hands", "position_only", np.zeros((2, 2)))
    with pytest.raises(ClosedChainError, match=r"v_rel.*\(2, 2\)"):
        velocity_product(np.zeros(3), np.zeros((2, 3)), two, v_rel=np.zeros((2, 2)))
    with pytest.raises(ClosedChainError, match="alpha_rel has 1 contacts"):
        velocity_product(np.zeros(3), np.zeros((2, 3)), two, alpha_rel=np.zeros((1, 3)))


# ----------------------------------------------------------------------------- eq. (14)-(15), (19)


@SETTINGS
@given(grasp=random_grasps(), ydot=hnp.arrays(np.float64, 6, elements=coord),
       seed=st.integers(0, 2**32 - 1))
def test_rigid_body_fit(grasp, ydot, seed):
    """Eq. (19): ydot = G^+ xdot recovers an exact rigid twist with zero residual; adding a
    non-rigid part n (G^T n = 0) leaves the twist unchanged and comes back as the residual."""
    types, r = grasp
    G = grasp_matrix(r, types)
    y, res = rigid_body_fit(G, G @ ydot)
    np.testing.assert_allclose(y, ydot, atol=1e-10)
    np.testing.assert_allclose(res, 0.0, atol=1e-10)
    rng = np.random.default_rng(seed)
    z = rng.uniform(-1, 1, G.shape[0])
    n = z - G @ np.linalg.lstsq(G, z, rcond=None)[0]
    y2, res2 = rigid_body_fit(G, G @ ydot + n)
    np.testing.assert_allclose(y2, ydot, atol=1e-9)
    np.testing.assert_allclose(res2, n, atol=1e-9)
    np.testing.assert_allclose(y2, np.linalg.pinv(G) @ (G @ ydot + n), atol=1e-9)


@SETTINGS
@given(grasp=random_grasps(), seed=st.integers(0, 2**32 - 1))
def test_internal_wrench(grasp, seed):
    """Section V, eq. (14): the internal part of f lies in null(G^T) (it does not move the
    object), the projection is idempotent, and f - f_int lies in range(G)."""
    types, r = grasp
    G = grasp_matrix(r, types)
    f = np.random.default_rng(seed).uniform(-10, 10, G.shape[0])
    f_int = internal_wrench(G, f)
    np.testing.assert_allclose(G.T @ f_int, 0.0, atol=1e-9)
    np.testing.assert_allclose(internal_wrench(G, f_int), f_int, atol=1e-9)
    ext = f - f_int
    np.testing.assert_allclose(G @ np.linalg.lstsq(G, ext, rcond=None)[0], ext, atol=1e-9)
    np.testing.assert_allclose(internal_wrench(G, G @ np.ones(6)), 0.0, atol=1e-9)


def test_interaction_force_sign_is_squeeze():
    """Eq. (15) convention: hands at x = -0.2 and +0.2 pushing 10 N each toward the other ON the
    object give f_12 = +20 (squeeze), u_12 = +x; pulling apart gives -20."""
    p = np.array([[-0.2, 0.5, -0.4], [0.2, 0.5, -0.4]])
    f_lin = np.array([[10.0, 0, 0], [-10.0, 0, 0]])
    f12, u = interaction_forces(f_lin, p, contact_pairs(2))
    np.testing.assert_allclose(f12, [20.0])
    np.testing.assert_allclose(u, [[1.0, 0, 0]])
    np.testing.assert_allclose(interaction_forces(-f_lin, p, [(0, 1)])[0], [-20.0])
    with pytest.raises(ClosedChainError, match="contacts 1 and 2 coincide"):
        interaction_forces(f_lin, np.array([p[0], p[0]]), [(0, 1)])


@SETTINGS
@given(grasp=random_grasps(), origin=vec3, seed=st.integers(0, 2**32 - 1))
def test_squeeze_directions_and_other_components(grasp, origin, seed):
    """Section V / eq. (15): each squeeze direction s_ij is a unit vector in null(G^T) with
    f_ij = sqrt(2) s_ij . f = (f_i - f_j) . u_ij; internal_other_components is internal (zero
    G^T image), has no component along any s_ij, and equals f_int minus its squeeze part."""
    types, r = grasp
    n = len(types)
    p = origin + r  # contact positions with O at `origin`
    pairs = contact_pairs(n)
    assume(min(np.linalg.norm(p[j] - p[i]) for i, j in pairs) > 0.05)
    G = grasp_matrix(r, types)
    f = np.random.default_rng(seed).uniform(-10, 10, G.shape[0])
    f_lin, _ = split_contacts(f, types)
    f_ij, u = interaction_forces(f_lin, p, pairs)
    for k, (i, j) in enumerate(pairs):
        uij = (p[j] - p[i]) / np.linalg.norm(p[j] - p[i])
        np.testing.assert_allclose(f_ij[k], (f_lin[i] - f_lin[j]) @ uij, atol=1e-10)
    s = squeeze_directions(u, pairs, types)
    assert s.shape == (len(pairs), G.shape[0])
    np.testing.assert_allclose(np.linalg.norm(s, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(s @ G, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.sqrt(2.0) * s @ f, f_ij, atol=1e-10)

    other = internal_other_components(G, f, u, pairs, types)
    np.testing.assert_allclose(G.T @ other, 0.0, atol=1e-9)
    # Squeeze directions independent only to ~1e-9 (contacts collinear to 1e-9) are taken as
    # dependent, which leaves components of that order along them: hence 1e-7 here.
    np.testing.assert_allclose(s @ other, 0.0, atol=1e-7)
    rest = internal_wrench(G, f) - other  # must be a combination of squeeze directions
    coeff = np.linalg.lstsq(s.T, rest, rcond=None)[0]
    np.testing.assert_allclose(s.T @ coeff, rest, atol=1e-7)


@SETTINGS
@given(r=contacts(2), origin=vec3, seed=st.integers(0, 2**32 - 1))
def test_other_components_two_hands(r, origin, seed):
    """Two hands: one squeeze direction s, so the unregulated internal part is exactly
    f_int - (s . f_int) s, and f_12 of it is zero."""
    types = NAMED_GRASPS["two_hands"]
    p = origin + r
    assume(np.linalg.norm(p[1] - p[0]) > 0.05)
    G = grasp_matrix(r, types)
    f = np.random.default_rng(seed).uniform(-10, 10, 12)
    pairs = contact_pairs(2)
    _, u = interaction_forces(split_contacts(f, types)[0], p, pairs)
    s = squeeze_directions(u, pairs, types)[0]
    f_int = internal_wrench(G, f)
    other = internal_other_components(G, f, u, pairs, types)
    np.testing.assert_allclose(other, f_int - (s @ f_int) * s, atol=1e-9)
    np.testing.assert_allclose(
        interaction_forces(split_contacts(other, types)[0], p, pairs)[0], 0.0, atol=1e-9
    )


# ----------------------------------------------------------------------------- eq. (6)


@pytest.mark.parametrize("task_name", NAMED_TASKS)
def test_task_selection_named(task_name):
    """Eq. (6) and Section IV items 1-3: S S^+ = I_p, S S_perp = 0, S_perp orthonormal and
    S^+ S + S_perp S_perp^T = I6 (ydd = S^+ zdd + S_perp mu covers all of R^6)."""
    t = task_selection(task_name)
    _check_selection(t)
    expected_p = {"full_pose": 6, "position_only": 3, "orientation_only": 3}[task_name]
    assert t.p == expected_p
    if task_name == "position_only":
        np.testing.assert_array_equal(t.S, np.hstack([I3, 0 * I3]))
    if task_name == "orientation_only":
        np.testing.assert_array_equal(t.S_perp, np.vstack([I3, 0 * I3]))


@SETTINGS
@given(S=custom_S())
def test_task_selection_custom(S):
    """Eq. (6) for a random full-row-rank custom S (p = 1..5)."""
    t = task_selection("custom", S)
    assert t.name == "custom" and t.p == S.shape[0]
    np.testing.assert_array_equal(t.S, S)
    _check_selection(t)


def _check_selection(t):
    p = t.p
    assert t.S.shape == (p, 6) and t.S_plus.shape == (6, p) and t.S_perp.shape == (6, 6 - p)
    np.testing.assert_allclose(t.S @ t.S_plus, np.eye(p), atol=1e-10)
    np.testing.assert_allclose(t.S @ t.S_perp, 0.0, atol=1e-10)
    np.testing.assert_allclose(t.S_perp.T @ t.S_perp, np.eye(6 - p), atol=1e-10)
    np.testing.assert_allclose(t.S_plus @ t.S + t.S_perp @ t.S_perp.T, np.eye(6), atol=1e-10)
