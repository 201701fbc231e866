"""The object-state filter (estimator: ekf), against references written here:

- the SE(3) error-state algebra: boxplus / boxminus round trips (hypothesis);
- the prediction against an RK4 integration of the rigid body's Newton-Euler equations
  written about the centre of mass (the filter writes them about O), converging at first
  order in the period;
- the transition matrix against finite differences of the nominal prediction;
- the measurement update against the stacked Kalman update (numpy, H by finite
  differences of a measurement function written here);
- consistency: the NEES over seeded noisy runs of a simulated object within its 95%
  chi-square bounds (on average; the filter is slightly conservative), for the rigid
  model and for the compliant one against a simulated bushing truth;
- the zero-noise limit: at rest it converges to the fit (19) and the wrench (18); with
  the LeafSystem on a Drake context (fixed inputs, one discrete step at a time);
- divergence reported as a sensor fault (by the LeafSystem, and by a whole run on both
  stacks); bad parameters refused with their names.
"""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.linalg import expm
from scipy.stats import chi2

from systems.closed_chain import hand_flags
from systems.math import object_filter as OF
from systems.math.estimation import external_wrench
from systems.math.grasp import grasp_matrix
from systems.math.layout import ARM_KINEMATICS
from systems.object_state_filter import (
    ObjectFilterDiverged, ObjectFilterNoise, ObjectStateFilter, object_filter_params,
)
from systems.signals import ArmKinematicsData

TYPES = ("hand", "hand")
HAND = hand_flags(TYPES)
MASS = 2.0
P_OG = np.array([0.01, 0.02, -0.015])
I_G = np.array([[0.03, 0.002, 0.0], [0.002, 0.004, 0.001], [0.0, 0.001, 0.028]])
GRAVITY = np.array([0.0, 0.0, -9.81])
H = 5e-4
P_OC = np.array([[0.2, 0.0, 0.0], [-0.2, 0.0, 0.0]])


def _skew(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def _rot(v):
    return expm(_skew(v))


R_OC = np.stack([_rot([0.1, -0.2, 0.3]), _rot([-0.3, 0.1, 0.2])])


# The rigid grasp model (the contact frames' poses and velocities as the measurements),
# which most tests below check; the compliant one (the default) has its own tests.
RIGID = ObjectFilterNoise(grasp_model="rigid")


def _params(noise=None, period=H, p_OG=P_OG, inertia=I_G):
    return object_filter_params(TYPES, noise or RIGID, MASS, p_OG, inertia,
                                GRAVITY, period)


def _nominal(R, p, v, w, F):
    return np.concatenate([np.asarray(R).ravel(), p, v, w, F]).astype(float)


def _view(x):
    return x[0:9].reshape(3, 3), x[9:12], x[12:15], x[15:18], x[18:24]


# --- the error-state algebra --------------------------------------------------------------
vec = st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3).map(np.array)
small = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array)
rest = st.lists(st.floats(-10.0, 10.0), min_size=15, max_size=15).map(np.array)


@settings(max_examples=100, deadline=None)
@given(rot=vec, other=rest, dth=small, dother=rest)
def test_boxplus_then_boxminus_gives_the_error_back(rot, other, dth, dother):
    x = _nominal(_rot(rot), other[0:3], other[3:6], other[6:9], other[9:15])
    dx = np.concatenate([dother[0:3], dth, dother[3:15]])
    y = np.empty(24)
    OF.boxplus(x, dx, y)
    back = np.empty(18)
    OF.boxminus(y, x, back)
    np.testing.assert_allclose(back, dx, atol=1e-9)
    R = y[0:9].reshape(3, 3)  # still a rotation
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R, _rot(dth) @ _rot(rot), atol=1e-12)  # exp(dth^) R


@settings(max_examples=100, deadline=None)
@given(rot_a=vec, rot_b=vec, a=rest, b=rest)
def test_boxminus_then_boxplus_gives_the_state_back(rot_a, rot_b, a, b):
    xa = _nominal(_rot(rot_a), a[0:3], a[3:6], a[6:9], a[9:15])
    xb = _nominal(_rot(rot_b), b[0:3], b[3:6], b[6:9], b[9:15])
    dx = np.empty(18)
    OF.boxminus(xa, xb, dx)
    y = np.empty(24)
    OF.boxplus(xb, dx, y)
    np.testing.assert_allclose(y, xa, atol=1e-9)


# --- the process model ---------------------------------------------------------------------
def _reference_derivative(R, p, v, w, F, f, p_contacts):
    """The rigid body's equations written about its centre of mass G (independent of the
    filter's form about O): m a_G = sum of forces; I w' + w x I w = moment about G."""
    c = R @ P_OG
    I = R @ I_G @ R.T
    force = F[0:3] + MASS * GRAVITY
    moment_O = F[3:6].copy()
    for i in range(len(p_contacts)):
        fi, ti = f[6 * i:6 * i + 3], f[6 * i + 3:6 * i + 6]
        force = force + fi
        moment_O = moment_O + ti + np.cross(p_contacts[i] - p, fi)
    moment_O = moment_O + np.cross(c, MASS * GRAVITY)
    a_G = force / MASS
    moment_G = moment_O - np.cross(c, force)  # the same forces about G
    alpha = np.linalg.solve(I, moment_G - np.cross(w, I @ w))
    a_O = a_G - np.cross(alpha, c) - np.cross(w, np.cross(w, c))
    return _skew(w) @ R, v, a_O, alpha


def _rk4(x, f, p_contacts, T, steps):
    R, p, v, w, F = (a.copy() for a in _view(x))
    dt = T / steps

    def d(R, p, v, w):
        return _reference_derivative(R, p, v, w, F, f, p_contacts)

    for _ in range(steps):
        k1 = d(R, p, v, w)
        k2 = d(R + dt / 2 * k1[0], p + dt / 2 * k1[1], v + dt / 2 * k1[2], w + dt / 2 * k1[3])
        k3 = d(R + dt / 2 * k2[0], p + dt / 2 * k2[1], v + dt / 2 * k2[2], w + dt / 2 * k2[3])
        k4 = d(R + dt * k3[0], p + dt * k3[1], v + dt * k3[2], w + dt * k3[3])
        R = R + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        p = p + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        v = v + dt / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        w = w + dt / 6 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
        U, _, Vt = np.linalg.svd(R)
        R = U @ Vt
    return _nominal(R, p, v, w, F)


def _scene(seed=0):
    rng = np.random.default_rng(seed)
    x = _nominal(_rot(rng.normal(size=3) * 0.5), rng.normal(size=3) * 0.1,
                 rng.normal(size=3) * 0.2, rng.normal(size=3) * 1.5, rng.normal(size=6))
    f = rng.normal(size=12) * 3.0
    f[2] += MASS * 9.81 / 2
    f[8] += MASS * 9.81 / 2
    p_contacts = x[9:12] + (x[0:9].reshape(3, 3) @ P_OC.T).T
    return x, f, p_contacts


def _filter_steps(x, f, p_contacts, T, h):
    for _ in range(int(round(T / h))):
        nxt = np.empty(24)
        OF.predict_nominal(x, f, p_contacts, HAND, MASS, P_OG, I_G, GRAVITY, h, nxt)
        x = nxt
    return x


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_prediction_converges_to_a_numerical_integration_of_the_same_dynamics(seed):
    x0, f, p_contacts = _scene(seed)
    T = 0.05
    ref = _rk4(x0, f, p_contacts, T, 400)
    errors = []
    for h in (5e-4, 2.5e-4):
        dx = np.empty(18)
        OF.boxminus(_filter_steps(x0, f, p_contacts, T, h), ref, dx)
        errors.append(np.linalg.norm(dx[:12]))
    # first order (v+ = v + h a), the error halves with the step ...
    assert 1.7 < errors[0] / errors[1] < 2.3, errors
    # ... and it is an integration error of this size, not a different model
    motion = np.linalg.norm(ref[9:18] - x0[9:18])
    assert errors[0] < 0.02 * motion, (errors, motion)


def test_transition_matrix_matches_finite_differences_of_the_prediction():
    x, f, p_contacts = _scene(3)
    prm = _params()
    A, Q = OF.transition_and_noise(x, f, p_contacts, HAND, prm.packed, prm.offsets)
    base = np.empty(24)
    OF.predict_nominal(x, f, p_contacts, HAND, MASS, P_OG, I_G, GRAVITY, H, base)
    A_fd = np.empty((18, 18))
    for j in range(18):
        cols = []
        for eps in (1e-6, -1e-6):
            dx = np.zeros(18)
            dx[j] = eps
            xp, out, d = np.empty(24), np.empty(24), np.empty(18)
            OF.boxplus(x, dx, xp)
            OF.predict_nominal(xp, f, p_contacts, HAND, MASS, P_OG, I_G, GRAVITY, H, out)
            OF.boxminus(out, base, d)
            cols.append(d)
        A_fd[:, j] = (cols[0] - cols[1]) / 2e-6
    np.testing.assert_allclose(A, A_fd, atol=2e-6 * H * 1e3)
    # the twist's rows are h times the accelerations' Jacobian, which the prediction holds
    # exactly over the period: there the closed form meets the differences to theirs
    np.testing.assert_allclose(A[6:12], A_fd[6:12], atol=1e-8)
    np.testing.assert_allclose(Q, Q.T, atol=0)
    assert np.all(Q[:6] == 0)  # the pose moves only through the twist
    assert np.linalg.eigvalsh(Q[6:, 6:]).min() > 0


# --- the measurement update -----------------------------------------------------------------
def _measurements(x, J, qdot):
    """The contacts' poses of the object state x and a velocity J qdot."""
    R, p = x[0:9].reshape(3, 3), x[9:12]
    p_c = p + (R @ P_OC.T).T
    R_c = np.stack([R @ R_OC[i] for i in range(2)])
    return p_c, R_c, J @ qdot


def _residual(x, p_c, R_c, xdot):
    """The measurement residual written here: [p_i - p - R p_OCi; log(R_i R_OCi^T R^T);
    xdot_i - G_i(r_i) [v; w]] contact by contact (r_i = p_i - p)."""
    R, p, v, w = x[0:9].reshape(3, 3), x[9:12], x[12:15], x[15:18]
    out = []
    for i in range(2):
        out.append(p_c[i] - p - R @ P_OC[i])
        E = R_c[i] @ R_OC[i].T @ R.T
        ang = np.arccos(np.clip((np.trace(E) - 1) / 2, -1, 1))
        axis = np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
        out.append(axis * (0.5 if ang < 1e-12 else ang / (2 * np.sin(ang))))
    G = grasp_matrix(p_c - p, HAND)
    nu_v = xdot - G @ np.concatenate([v, w])
    return np.concatenate(out[0:2] + [nu_v[0:6]] + out[2:4] + [nu_v[6:12]])


def _covariance(J, noise):
    blocks = []
    for i in range(2):
        pose = np.diag([noise.contact_position_std_m ** 2] * 3
                       + [noise.contact_rotation_std_rad ** 2] * 3)
        Ji = J[6 * i:6 * i + 6]
        vel = noise.joint_velocity_std_rad_per_s ** 2 * Ji @ Ji.T + np.diag(
            [noise.contact_velocity_std_m_per_s ** 2] * 3
            + [noise.contact_angular_velocity_std_rad_per_s ** 2] * 3)
        blocks += [pose, vel]
    n = sum(b.shape[0] for b in blocks)
    Rm = np.zeros((n, n))
    k = 0
    for b in blocks:
        Rm[k:k + b.shape[0], k:k + b.shape[0]] = b
        k += b.shape[0]
    return Rm


def test_update_equals_the_stacked_kalman_update():
    rng = np.random.default_rng(7)
    x_true, _, _ = _scene(4)
    J = rng.normal(size=(12, 14)) * 0.3
    J[0:6, 7:] = 0
    J[6:12, :7] = 0
    qdot = rng.normal(size=14) * 0.5
    p_c, R_c, xdot = _measurements(x_true, J, qdot)
    A = rng.normal(size=(18, 18))
    P = 1e-4 * (A @ A.T + 18 * np.eye(18))
    d0 = rng.multivariate_normal(np.zeros(18), P)
    x = np.empty(24)
    OF.boxplus(x_true, d0, x)  # a prior off the truth by a sample of P
    noise = RIGID
    prm = _params(noise)
    x_post, P_post = np.empty(24), np.empty((18, 18))
    nis, nis_innovation, ok = OF.update(x, P, p_c, R_c, xdot, J, HAND, P_OC, R_OC,
                                        prm.packed, prm.offsets, x_post, P_post,
                                        np.zeros((6, 7)))
    assert ok
    # the stacked update in numpy, H = -d(residual)/d(dx) by central differences
    nu = _residual(x, p_c, R_c, xdot)
    Hm = np.empty((24, 18))
    for j in range(18):
        cols = []
        for eps in (1e-6, -1e-6):
            dx = np.zeros(18)
            dx[j] = eps
            xp = np.empty(24)
            OF.boxplus(x, dx, xp)
            cols.append(_residual(xp, p_c, R_c, xdot))
        Hm[:, j] = -(cols[0] - cols[1]) / 2e-6
    S = Hm @ P @ Hm.T + _covariance(J, noise)
    K = P @ Hm.T @ np.linalg.inv(S)
    np.testing.assert_allclose(P_post, P - K @ S @ K.T, atol=1e-9 * np.abs(P).max())
    x_ref = np.empty(24)
    OF.boxplus(x, K @ nu, x_ref)
    np.testing.assert_allclose(x_post, x_ref, atol=1e-7)
    assert nis == pytest.approx(nu @ np.linalg.solve(S, nu), rel=1e-6)
    # the innovation's part: the prediction against the least-squares fit of the contacts
    Rm = _covariance(J, noise)
    W = np.linalg.inv(Rm)
    Ha = Hm[:, :12]
    z = np.linalg.solve(Ha.T @ W @ Ha, Ha.T @ W @ nu)
    S_a = P[:12, :12] + np.linalg.inv(Ha.T @ W @ Ha)
    assert nis_innovation == pytest.approx(z @ np.linalg.solve(S_a, z), rel=1e-6)


# --- the compliant grasp model ------------------------------------------------------------
K_GRASP = ObjectFilterNoise()  # the compliant model, the default


def _log(E):
    ang = np.arccos(np.clip((np.trace(E) - 1) / 2, -1, 1))
    axis = np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    return axis * (0.5 if ang < 1e-12 else ang / (2 * np.sin(ang)))


def _bushing_residual(x, p_c, R_c, xdot, f, noise):
    """f - the spring-damper law written here, contact by contact: [f_i - k (p_i - p -
    R p_OCi) - d (pdot_i - v - w x R p_OCi); t_i - k_t log(R_i R_OCi^T R^T) - d_t (w_i - w)]."""
    R, p, v, w = x[0:9].reshape(3, 3), x[9:12], x[12:15], x[15:18]
    k, d = noise.grasp_stiffness_N_per_m, noise.grasp_damping_N_s_per_m
    kt, dt = noise.grasp_torque_stiffness_N_m_per_rad, noise.grasp_torque_damping_N_m_s_per_rad
    out = []
    for i in range(2):
        rO = R @ P_OC[i]
        lin = k * (p_c[i] - p - rO) + d * (xdot[6 * i:6 * i + 3] - v - np.cross(w, rO))
        ang = kt * _log(R_c[i] @ R_OC[i].T @ R.T) + dt * (xdot[6 * i + 3:6 * i + 6] - w)
        out.append(f[6 * i:6 * i + 6] - np.concatenate([lin, ang]))
    return np.concatenate(out)


def _bushing_covariance(J, noise):
    C = np.diag([noise.grasp_damping_N_s_per_m] * 3
                + [noise.grasp_torque_damping_N_m_s_per_rad] * 3)
    s_f = np.diag([noise.force_std_N ** 2] * 3 + [noise.torque_std_N_m ** 2] * 3)
    Rm = np.zeros((12, 12))
    for i in range(2):
        Ji = J[6 * i:6 * i + 6]
        Rm[6 * i:6 * i + 6, 6 * i:6 * i + 6] = (
            s_f + noise.joint_velocity_std_rad_per_s ** 2 * C @ Ji @ Ji.T @ C)
    return Rm


def _deflected(x, rng, scale=1.0):
    """Contacts off their nominal places by about a millimetre and a degree (a loaded
    compliant grasp)."""
    R, p = x[0:9].reshape(3, 3), x[9:12]
    p_c = p + (R @ P_OC.T).T + 1e-3 * scale * rng.normal(size=(2, 3))
    R_c = np.stack([_rot(0.02 * scale * rng.normal(size=3)) @ R @ R_OC[i] for i in range(2)])
    return p_c, R_c


def _sensor_law(x, p_c, R_c, noise):
    """The wrenches the simulated sensor reads at rest (bushing_force_on_A, isotropic)."""
    from systems.multibody.bushing_law import bushing_force_on_A

    R, p = x[0:9].reshape(3, 3), x[9:12]
    k3 = (noise.grasp_stiffness_N_per_m,) * 3
    d3 = (noise.grasp_damping_N_s_per_m,) * 3
    kt3 = (noise.grasp_torque_stiffness_N_m_per_rad,) * 3
    dt3 = (noise.grasp_torque_damping_N_m_s_per_rad,) * 3
    f = np.empty(12)
    for i in range(2):
        RA = R_c[i]
        R_AC = RA.T @ R @ R_OC[i]
        d = p + R @ P_OC[i] - p_c[i]
        torque, force, code = bushing_force_on_A(
            tuple(R_AC.ravel()), tuple(RA.T @ d), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
            kt3, dt3, k3, d3)
        assert code == 0
        f[6 * i:6 * i + 3] = -RA @ np.array(force)
        f[6 * i + 3:6 * i + 6] = -RA @ np.array(torque)
    return f


def test_compliant_update_equals_the_stacked_kalman_update():
    rng = np.random.default_rng(11)
    x_true, _, _ = _scene(5)
    J = rng.normal(size=(12, 14)) * 0.3
    J[0:6, 7:] = 0
    J[6:12, :7] = 0
    # contacts on their places to 1e-7 and moving with the object to 1e-6 (the law is its
    # small-deflection limit there, the one written above, to 1e-9 N), readings off the
    # law by a few newtons
    R, v, w = x_true[0:9].reshape(3, 3), x_true[12:15], x_true[15:18]
    xdot = np.concatenate([np.concatenate([v + np.cross(w, R @ P_OC[i]), w])
                           for i in range(2)]) + 1e-6 * rng.normal(size=12)
    p_c, R_c = _deflected(x_true, rng, scale=1e-4)
    f = rng.normal(size=12) * 5.0
    A = rng.normal(size=(18, 18))
    P = 1e-4 * (A @ A.T + 18 * np.eye(18))
    x = np.empty(24)
    # the prior near the contacts too (1e-4 of a sample of P), so that the law's Jacobian
    # there is the small-deflection one the filter uses
    OF.boxplus(x_true, 1e-4 * rng.multivariate_normal(np.zeros(18), P), x)
    prm = object_filter_params(TYPES, K_GRASP, MASS, P_OG, I_G, GRAVITY, H)
    x_post, P_post = np.empty(24), np.empty((18, 18))
    wrench = np.zeros((6, 7))
    nis, gate_nis, ok = OF.compliant_update(x, P, p_c, R_c, xdot, J, HAND, P_OC, R_OC, f,
                                            prm.packed, prm.offsets, x_post, P_post, wrench)
    assert ok
    nu = _bushing_residual(x, p_c, R_c, xdot, f, K_GRASP)
    Hm = np.empty((12, 18))
    for j in range(18):
        cols = []
        for eps in (1e-6, -1e-6):
            dx = np.zeros(18)
            dx[j] = eps
            xp = np.empty(24)
            OF.boxplus(x, dx, xp)
            cols.append(_bushing_residual(xp, p_c, R_c, xdot, f, K_GRASP))
        Hm[:, j] = -(cols[0] - cols[1]) / 2e-6
    assert np.all(Hm[:, 12:] == 0)  # the wrench state is not measured directly
    S = Hm @ P @ Hm.T + _bushing_covariance(J, K_GRASP)
    K = P @ Hm.T @ np.linalg.inv(S)
    # (the posterior is 1e4 times tighter than the prior: P - K S K^T cancels 4 digits)
    np.testing.assert_allclose(P_post, P - K @ S @ K.T, atol=1e-5 * np.abs(P).max())
    dx = np.empty(18)
    OF.boxminus(x_post, x, dx)
    np.testing.assert_allclose(dx, K @ nu, atol=1e-5 * np.abs(K @ nu).max())
    assert nis == pytest.approx(nu @ np.linalg.solve(S, nu), rel=1e-6)
    # the jump test's wrench correction and its covariance: K's dF rows
    np.testing.assert_allclose(wrench[:, 0], (K @ nu)[12:], atol=1e-5 * np.abs(K @ nu).max())
    np.testing.assert_allclose(wrench[:, 1:], (K @ S @ K.T)[12:, 12:],
                               atol=1e-6 * np.abs(K @ S @ K.T)[12:, 12:].max())
    # the gate's NIS with the stiffness's uncertainty: nu^T (S + b b^T)^-1 nu, b the
    # springs' share of the law written here times the relative std (the law without its
    # damping, at the prior); the std large here, for the term to show beside this case's
    # large S with its contacts 1e-7 m off their places
    s_k = 3e5
    prm_k = object_filter_params(TYPES, ObjectFilterNoise(grasp_stiffness_relative_std=s_k),
                                 MASS, P_OG, I_G, GRAVITY, H)
    nis_k, gate_k, ok = OF.compliant_update(x, P, p_c, R_c, xdot, J, HAND, P_OC, R_OC, f,
                                            prm_k.packed, prm_k.offsets, np.empty(24),
                                            np.empty((18, 18)), np.zeros((6, 7)))
    assert ok and nis_k == nis
    R, p = x[0:9].reshape(3, 3), x[9:12]
    b = []
    for i in range(2):
        b.append(K_GRASP.grasp_stiffness_N_per_m * (p_c[i] - p - R @ P_OC[i]))
        b.append(K_GRASP.grasp_torque_stiffness_N_m_per_rad
                 * _log(R_c[i] @ R_OC[i].T @ R.T))
    b = s_k * np.concatenate(b)
    want = nu @ np.linalg.solve(S + np.outer(b, b), nu)
    assert want < 0.99 * nis  # a term that shows (3% here, against the 1e-6 below)
    assert gate_k == pytest.approx(want, rel=1e-6)
    # with the default std the same formula (the term small in this case)
    b *= K_GRASP.grasp_stiffness_relative_std / s_k
    assert gate_nis == pytest.approx(nu @ np.linalg.solve(S + np.outer(b, b), nu), rel=1e-6)


def test_compliant_at_rest_it_finds_the_object_behind_deflected_contacts():
    """The object at rest, its contacts deflected (hands a millimetre and a degree off
    their nominal places) and the hand wrenches the spring law gives for it: the
    compliant filter converges to the true object, where the rigid fit (19) and the rigid
    filter see the contacts' average; its F to the balance (18) of those wrenches."""
    rng = np.random.default_rng(8)
    sys_ = ObjectStateFilter(P_OC, R_OC, TYPES, object_filter_params(
        TYPES, K_GRASP, MASS, P_OG, I_G, GRAVITY, H))
    context = sys_.CreateDefaultContext()
    x_rest = _nominal(_rot([1.2, 0.1, -0.3]), [0.0, 0.5, -0.4], np.zeros(3), np.zeros(3),
                      np.zeros(6))
    R, p = x_rest[0:9].reshape(3, 3), x_rest[9:12]
    p_c, R_c = _deflected(x_rest, rng, scale=2.0)
    # the readings: the simulated sensor's law (multibody.bushing_law, checked against
    # Drake's LinearBushingRollPitchYaw in tests/test_multibody.py) at the true object
    f = _sensor_law(x_rest, p_c, R_c, K_GRASP)
    # the small-deflection law is close to it but not it (second order)
    f_lin = -_bushing_residual(x_rest, p_c, R_c, np.zeros(12), np.zeros(12), K_GRASP)
    assert 0 < np.abs(f - f_lin).max() < 0.05 * np.abs(f).max()
    kin = ArmKinematicsData(p_contacts=p_c, R_contacts=R_c, J=np.zeros((12, 14)),
                            Jdot_v=np.zeros(12), M=np.eye(14), c=np.zeros(14),
                            q=np.zeros(14), v=np.zeros(14))
    sys_.arm_kinematics_input.FixValue(context, kin)
    sys_.hand_wrench_input.FixValue(context, f)
    for _ in range(4000):  # 2 s
        _step(sys_, context)
    est = sys_.grasp_estimate_output.Eval(context)
    np.testing.assert_allclose(est.p_NO, p, atol=1e-8)
    np.testing.assert_allclose(est.R_NO, R, atol=1e-8)
    np.testing.assert_allclose(sys_.object_velocity_output.Eval(context), 0, atol=1e-8)
    # the fit sits off by the deflection (what the compliant model removes)
    assert np.linalg.norm(est.p_NO - (p_c - (R @ P_OC.T).T).mean(axis=0)) > 5e-4
    F18 = external_wrench(grasp_matrix(p_c - p, HAND), f, MASS, R @ P_OG, GRAVITY)
    np.testing.assert_allclose(sys_.external_wrench_output.Eval(context), F18, atol=1e-6)


# --- consistency --------------------------------------------------------------------------
def _nees_noise(noise):
    """(q_F, s_f): the wrench random walk's intensities and the F/T noise, per axis."""
    q_F = np.array([noise.external_force_rate_N_per_sqrt_s] * 3
                   + [noise.external_torque_rate_N_m_per_sqrt_s] * 3)
    s_f = np.array([noise.force_std_N] * 3 + [noise.torque_std_N_m] * 3)
    return q_F, s_f


def _nees_case(rng):
    """A seeded case: the two arms' contact Jacobian (7 joints each) and the true state."""
    J = rng.normal(size=(12, 14)) * 0.3
    J[0:6, 7:] = 0
    J[6:12, :7] = 0
    x_true = _nominal(_rot(rng.normal(size=3) * 0.3), [0.0, 0.5, -0.4],
                      rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.3,
                      rng.normal(size=6) * np.repeat([1.0, 0.1], 3))
    return J, x_true


def _deflected_contacts(rng, x_true):
    """The hands' contact poses (p_c (2, 3), R_c (2, 3, 3)) of the object at x_true,
    deflected by about 1 mm and 1 deg: the grasp's springs under load."""
    R0, p0 = x_true[0:9].reshape(3, 3), x_true[9:12]
    p_c = p0 + (R0 @ P_OC.T).T + 1e-3 * rng.normal(size=(2, 3))
    R_c = np.stack([_rot(0.02 * rng.normal(size=3)) @ R0 @ R_OC[i] for i in range(2)])
    return p_c, R_c


def _process_noise(x_true, noise, q_F, rng):
    """The model's process noise on the truth over one period, in place."""
    x_true[12:15] += np.sqrt(H) * noise.acceleration_density * rng.normal(size=3)
    x_true[15:18] += np.sqrt(H) * noise.angular_acceleration_density * rng.normal(size=3)
    x_true[18:24] += np.sqrt(H) * q_F * rng.normal(size=6)


def _tick_on(x_post, P_post, f_meas, p_c, prm, x_true, f_true, p_truth, noise, q_F, rng):
    """One period on, for the seeded consistency cases: the filter's prediction from its
    update (the hand wrenches f_meas, the contacts p_c it measured) and the truth's (RK4
    under f_true at its contacts p_truth, then the model's process noise). Returns (x, P,
    x_true) of the next tick."""
    x_pred, P_pred = np.empty(24), np.empty((18, 18))
    OF.predict(x_post, P_post, f_meas, p_c, HAND, prm.packed, prm.offsets, x_pred, P_pred)
    x_true = _rk4(x_true, f_true, p_truth, H, 2)
    _process_noise(x_true, noise, q_F, rng)
    return x_pred, P_pred, x_true


def _assert_nees_consistent(nees):
    """The NEES (runs x ticks) averaged over the runs, over the second half of the ticks:
    its time average inside the 95% two-sided chi-square interval of one run-average, and
    the run-average inside that interval at more than 3/4 of the ticks."""
    runs, ticks = nees.shape
    mean = nees[:, ticks // 2:].mean(axis=0)  # over the runs, at each tick
    lo, hi = chi2.ppf([0.025, 0.975], 18 * runs) / runs
    assert lo < mean.mean() < hi, (lo, hi, mean.mean())
    inside = np.mean((mean > lo) & (mean < hi))
    assert inside > 0.75, (inside, lo, hi, mean.min(), mean.mean(), mean.max())


def test_nees_over_seeded_noisy_runs_lies_within_its_95_percent_bounds():
    """A simulated object (the RK4 reference, truth with the model's process noise: F a
    random walk, white accelerations), noisy contact poses, velocities and F/T readings as
    the noise model says; the filter's NEES averaged over the runs, at every tick of the
    second half, against the 95% two-sided chi-square interval of the average."""
    noise = RIGID
    prm = _params(noise)
    runs, ticks = 24, 240
    nees = np.zeros((runs, ticks))
    q_F, s_f = _nees_noise(noise)
    for run in range(runs):
        rng = np.random.default_rng(100 + run)
        J, x_true = _nees_case(rng)
        P = np.diag(OF_INITIAL_STD() ** 2)
        x = np.empty(24)
        OF.boxplus(x_true, rng.multivariate_normal(np.zeros(18), P), x)
        f_true = np.zeros(12)
        f_true[2] = f_true[8] = MASS * 9.81 / 2
        for k in range(ticks):
            # measurements of the truth
            qdot_true = np.linalg.lstsq(J, grasp_matrix(
                (x_true[0:9].reshape(3, 3) @ P_OC.T).T, HAND) @ x_true[12:18], rcond=None)[0]
            p_c, R_c, xdot = _measurements(x_true, J, qdot_true)
            # the contact frames' compliance and the sensors' noise
            for i in range(2):
                p_c[i] += noise.contact_position_std_m * rng.normal(size=3)
                R_c[i] = _rot(noise.contact_rotation_std_rad * rng.normal(size=3)) @ R_c[i]
            xdot = xdot + J @ (noise.joint_velocity_std_rad_per_s * rng.normal(size=14))
            floor = np.array([noise.contact_velocity_std_m_per_s] * 3
                             + [noise.contact_angular_velocity_std_rad_per_s] * 3)
            xdot = xdot + np.tile(floor, 2) * rng.normal(size=12)
            x_post, P_post = np.empty(24), np.empty((18, 18))
            _, _, ok = OF.update(x, P, p_c, R_c, xdot, J, HAND, P_OC, R_OC, prm.packed,
                                 prm.offsets, x_post, P_post, np.zeros((6, 7)))
            assert ok
            e = np.empty(18)
            OF.boxminus(x_true, x_post, e)
            nees[run, k] = e @ np.linalg.solve(P_post, e)
            # the truth one tick on (contacts where the truth's frames are)
            p_contacts = x_true[9:12] + (x_true[0:9].reshape(3, 3) @ P_OC.T).T
            f_meas = f_true + np.tile(s_f, 2) * rng.normal(size=12)
            x, P, x_true = _tick_on(x_post, P_post, f_meas, p_c, prm, x_true, f_true,
                                    p_contacts, noise, q_F, rng)
    # measured: time average 16.7 of 18 (a slightly conservative filter), 83% of the ticks
    # inside (neighbouring ticks are correlated, so a few excursions come together)
    _assert_nees_consistent(nees)


def _moving_sensor_law(x, p_c, R_c, xdot, noise):
    """The simulated sensor's reading (bushing_force_on_A, isotropic, its damping too)
    between the hands' frames (p_c, R_c, velocities xdot) and the object's contact frames
    of the state x."""
    from systems.multibody.bushing_law import bushing_force_on_A

    R, p, v, w = x[0:9].reshape(3, 3), x[9:12], x[12:15], x[15:18]
    k3 = (noise.grasp_stiffness_N_per_m,) * 3
    d3 = (noise.grasp_damping_N_s_per_m,) * 3
    kt3 = (noise.grasp_torque_stiffness_N_m_per_rad,) * 3
    dt3 = (noise.grasp_torque_damping_N_m_s_per_rad,) * 3
    f = np.empty(12)
    for i in range(2):
        RA = R_c[i]
        rO = R @ P_OC[i]
        d = p + rO - p_c[i]
        vA, wA = xdot[6 * i:6 * i + 3], xdot[6 * i + 3:6 * i + 6]
        v_rel = v + np.cross(w, rO) - vA - np.cross(wA, d)
        torque, force, code = bushing_force_on_A(
            tuple((RA.T @ R @ R_OC[i]).ravel()), tuple(RA.T @ d), tuple(RA.T @ (w - wA)),
            tuple(RA.T @ v_rel), kt3, dt3, k3, d3)
        assert code == 0
        f[6 * i:6 * i + 3] = -RA @ np.array(force)
        f[6 * i + 3:6 * i + 6] = -RA @ np.array(torque)
    return f


def test_compliant_nees_over_seeded_noisy_runs_lies_within_its_95_percent_bounds():
    """The compliant model's consistency against a simulated bushing truth: the object
    (the RK4 reference, with the model's process noise: F a random walk, white
    accelerations) hangs on two hands through the grasp's spring-dampers (the sensor's
    law, nonlinear, with its damping), the hands deflected by about a millimetre and a
    degree and moving at a constant velocity of their own; the hand wrench acting on the
    truth is the law's over each period (held, as the model holds it), the filter reads it
    with the F/T noise and the hands' velocities with the joint-velocity noise. The
    filter's NEES averaged over the runs, at every tick of the second half, against the
    95% two-sided chi-square interval of the average. The same noisy reading serves the
    update and the next prediction, as in the controller: the model takes the two noises
    as independent (the correlation is of the F/T noise through one period's dynamics,
    h s_f / m, about 2e-4 m/s against a velocity the update knows to about 1e-3 m/s);
    measured: 17.4 of 18 with the same reading, 18.3 with an independent reading in the
    prediction, so the correlation does not show at this size."""
    noise = K_GRASP
    prm = _params(noise)
    runs, ticks = 24, 240
    nees = np.zeros((runs, ticks))
    q_F, s_f = _nees_noise(noise)
    for run in range(runs):
        rng = np.random.default_rng(200 + run)
        J, x_true = _nees_case(rng)
        p_c0, R_c = _deflected_contacts(rng, x_true)
        v_hand = rng.normal(size=3) * 0.05
        qdot_true = np.linalg.lstsq(J, np.tile(np.concatenate([v_hand, np.zeros(3)]), 2),
                                    rcond=None)[0]
        xdot_true = J @ qdot_true  # (the hands' twist as J can give it)
        P = np.diag(OF_INITIAL_STD() ** 2)
        x = np.empty(24)
        OF.boxplus(x_true, rng.multivariate_normal(np.zeros(18), P), x)
        for k in range(ticks):
            p_c = p_c0 + k * H * v_hand
            f_true = _moving_sensor_law(x_true, p_c, R_c, xdot_true, noise)
            f_meas = f_true + np.tile(s_f, 2) * rng.normal(size=12)
            xdot = xdot_true + J @ (noise.joint_velocity_std_rad_per_s * rng.normal(size=14))
            x_post, P_post = np.empty(24), np.empty((18, 18))
            _, _, ok = OF.compliant_update(x, P, p_c, R_c, xdot, J, HAND, P_OC, R_OC,
                                           f_meas, prm.packed, prm.offsets, x_post, P_post,
                                           np.zeros((6, 7)))
            assert ok
            e = np.empty(18)
            OF.boxminus(x_true, x_post, e)
            nees[run, k] = e @ np.linalg.solve(P_post, e)
            x, P, x_true = _tick_on(x_post, P_post, f_meas, p_c, prm, x_true, f_true, p_c,
                                    noise, q_F, rng)
    # measured: time average 17.4 (interval 15.7-20.5), 94% of the ticks inside
    _assert_nees_consistent(nees)


def OF_INITIAL_STD():
    from systems.object_state_filter import INITIAL_STD
    return INITIAL_STD


# --- the zero-noise limit and the LeafSystem ------------------------------------------------
def _kinematics(x, nv=14, J=None, qdot=None):
    """ArmKinematicsData of contacts rigidly on the object state x (J, qdot optional)."""
    R, p = x[0:9].reshape(3, 3), x[9:12]
    p_c = p + (R @ P_OC.T).T
    R_c = np.stack([R @ R_OC[i] for i in range(2)])
    J = np.zeros((12, nv)) if J is None else J
    qdot = np.zeros(nv) if qdot is None else qdot
    return ArmKinematicsData(p_contacts=p_c, R_contacts=R_c, J=J, Jdot_v=np.zeros(12),
                             M=np.eye(nv), c=np.zeros(nv), q=np.zeros(nv), v=qdot)


@pytest.fixture
def filter_system():
    return ObjectStateFilter(P_OC, R_OC, TYPES, _params())


def _step(system, context):
    """One discrete update: the context's state becomes the next tick's prior."""
    state = system.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(state)


def test_at_rest_it_converges_to_the_fit_19_and_the_wrench_18(filter_system):
    sys_ = filter_system
    context = sys_.CreateDefaultContext()
    x_rest = _nominal(_rot([1.2, 0.1, -0.3]), [0.0, 0.5, -0.4], np.zeros(3), np.zeros(3),
                      np.zeros(6))
    kin = _kinematics(x_rest)
    rng = np.random.default_rng(3)
    f = rng.normal(size=12)  # any constant hand wrenches: (18) balances them
    sys_.arm_kinematics_input.FixValue(context, kin)
    sys_.hand_wrench_input.FixValue(context, f)
    for _ in range(4000):  # 2 s
        _step(sys_, context)
    est = sys_.grasp_estimate_output.Eval(context)
    R, p = x_rest[0:9].reshape(3, 3), x_rest[9:12]
    np.testing.assert_allclose(est.R_NO, R, atol=1e-9)
    np.testing.assert_allclose(est.p_NO, p, atol=1e-9)
    np.testing.assert_allclose(sys_.object_velocity_output.Eval(context), 0, atol=1e-9)
    F18 = external_wrench(grasp_matrix(est.r, HAND), f, MASS, R @ P_OG, GRAVITY)
    np.testing.assert_allclose(sys_.external_wrench_output.Eval(context), F18, atol=1e-6)
    pose = sys_.object_pose_output.Eval(context)
    np.testing.assert_allclose(pose[:3], p, atol=1e-9)


def test_with_vanishing_measurement_noise_the_twist_is_the_fit_19():
    """A body moving at constant velocity (the hands carry its weight), measured with
    noise levels going to zero: the filter's twist tends to (19)'s G^+ J qdot."""
    tiny = ObjectFilterNoise(grasp_model="rigid", contact_position_std_m=1e-7, contact_rotation_std_rad=1e-7,
                             joint_velocity_std_rad_per_s=1e-7,
                             contact_velocity_std_m_per_s=1e-7,
                             contact_angular_velocity_std_rad_per_s=1e-7)
    sys_ = ObjectStateFilter(P_OC, R_OC, TYPES, _params(tiny, p_OG=np.zeros(3)))
    context = sys_.CreateDefaultContext()
    v = np.array([0.05, -0.02, 0.01])
    f = np.zeros(12)
    f[2] = f[8] = MASS * 9.81 / 2
    rng = np.random.default_rng(5)
    J = rng.normal(size=(12, 14))
    x = _nominal(_rot([0.3, 0.2, 0.1]), [0.0, 0.5, -0.4], v, np.zeros(3), np.zeros(6))
    qdot = np.linalg.lstsq(J, np.concatenate([v, np.zeros(3), v, np.zeros(3)]),
                           rcond=None)[0]
    sys_.hand_wrench_input.FixValue(context, f)
    for k in range(200):
        x_k = x.copy()
        x_k[9:12] = x[9:12] + v * H * k
        sys_.arm_kinematics_input.FixValue(context, _kinematics(x_k, J=J, qdot=qdot))
        est = sys_.grasp_estimate_output.Eval(context)
        F = sys_.external_wrench_output.Eval(context)
        _step(sys_, context)
    G = grasp_matrix(est.r, HAND)
    fit = np.linalg.lstsq(G, J @ qdot, rcond=None)[0]
    np.testing.assert_allclose(est.ydot, fit, atol=1e-7)
    np.testing.assert_allclose(est.p_NO, x_k[9:12], atol=1e-9)
    # (18): the hands carry the weight, nothing else pushes
    F18 = external_wrench(G, f, MASS, np.zeros(3), GRAVITY)
    np.testing.assert_allclose(F18, 0, atol=1e-12)
    np.testing.assert_allclose(F, F18, atol=1e-6)


def test_a_filter_whose_measurements_leave_its_model_is_a_sensor_fault(filter_system):
    sys_ = filter_system
    context = sys_.CreateDefaultContext()
    x = _nominal(np.eye(3), [0.0, 0.5, -0.4], np.zeros(3), np.zeros(3), np.zeros(6))
    f = np.zeros(12)
    f[2] = f[8] = MASS * 9.81 / 2
    sys_.hand_wrench_input.FixValue(context, f)
    sys_.arm_kinematics_input.FixValue(context, _kinematics(x))
    for _ in range(20):
        _step(sys_, context)
    # the contacts (the whole object, rigidly) jump 2 cm back and forth every tick, which no
    # motion under these wrenches explains: the innovation stays beyond the gate
    gate_ticks = sys_.params.gate_ticks
    with pytest.raises(ObjectFilterDiverged, match="normalised innovation squared"):
        for k in range(gate_ticks + 5):
            x_k = x.copy()
            x_k[9] += 0.02 * (-1) ** k
            sys_.arm_kinematics_input.FixValue(context, _kinematics(x_k))
            _step(sys_, context)
    # and not before gate_ticks ticks: a shorter burst passes
    context = sys_.CreateDefaultContext()
    sys_.hand_wrench_input.FixValue(context, f)
    for k in range(gate_ticks - 1):
        x_k = x.copy()
        x_k[9] += 0.02 * (-1) ** k
        sys_.arm_kinematics_input.FixValue(context, _kinematics(x_k))
        _step(sys_, context)


def test_a_non_finite_covariance_is_a_sensor_fault(filter_system):
    sys_ = filter_system
    context = sys_.CreateDefaultContext()
    x = _nominal(np.eye(3), [0.0, 0.5, -0.4], np.zeros(3), np.zeros(3), np.zeros(6))
    sys_.hand_wrench_input.FixValue(context, np.zeros(12))
    kin = _kinematics(x)
    sys_.arm_kinematics_input.FixValue(context, kin)
    _step(sys_, context)
    kin = _kinematics(x)
    kin.v[0] = np.nan
    kin.J[0, 0] = 1.0
    sys_.arm_kinematics_input.FixValue(context, kin)
    with pytest.raises(ObjectFilterDiverged, match="covariance"):
        sys_.object_pose_output.Eval(context)


@pytest.mark.parametrize("field,value", [
    ("force_std_N", 0.0), ("joint_velocity_std_rad_per_s", -0.01),
    ("contact_position_std_m", float("nan")), ("gate_probability", 1.0)])
def test_bad_noise_parameters_are_refused_with_their_name(field, value):
    noise = ObjectFilterNoise(**{field: value})
    with pytest.raises(ValueError, match=f"object_filter.{field}"):
        _params(noise)


def test_a_non_positive_definite_inertia_or_mass_is_refused():
    with pytest.raises(ValueError, match="positive-definite inertia"):
        _params(inertia=np.diag([0.03, -0.001, 0.03]))
    with pytest.raises(ValueError, match="mass > 0"):
        object_filter_params(TYPES, ObjectFilterNoise(), 0.0, P_OG, I_G, GRAVITY, H)


def test_the_kinematics_layout_is_the_one_the_filter_reads():
    # the filter cuts the arm kinematics buffer by ARM_KINEMATICS' fields, by name
    kin = _kinematics(_nominal(np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(6)))
    assert kin.layout.names == ARM_KINEMATICS.names


@pytest.mark.parametrize("stack", ["modular", "fused"])
def test_a_run_whose_filter_diverges_stops_and_reports_a_sensor_fault(stack):
    """A filter that believes its contacts a hundred thousand times better than they are:
    its innovation leaves the gate within milliseconds; the run ends as a sensor-fault stop
    (summary's sensor_fault_stop names the filter), not with a traceback."""
    from diagrams.apps.run import simulate
    from diagrams.scenario.fields import load_scenario

    sc = load_scenario("paper_position_only_ekf")
    sc.controller_stack = stack
    f = sc.object_filter
    f.grasp_model = "rigid"
    f.contact_position_std_m = f.contact_velocity_std_m_per_s = 1e-7
    f.joint_velocity_std_rad_per_s = 1e-7
    f.gate_time_s = 0.005
    summary = simulate(sc, duration_s=0.3, progress=False).summary
    assert summary["diverged"]
    assert "ObjectFilterDiverged" in summary["diverged_reason"]
    stop = summary["sensor_fault_stop"]
    assert stop["fault"] == "object-state filter diverged" and stop["sensor"] == 0
    assert 0 < stop["time_s"] < 0.3


def test_with_the_compliant_filter_the_initial_reference_is_the_sagged_object():
    """y*(0) with estimator: ekf (compliant) is where the world starts the object, sagged
    under its weight on the bushings (the world's preload_weight, computed from the plant's
    own mass and bushing stiffness), to 1e-9 m where the believed values are the true ones;
    with the fit it is the contacts' pose, the sag (0.98 mm) above it."""
    from diagrams.experiment.build import build_diagram
    from diagrams.scenario.fields import load_scenario

    poses = {}
    for estimator in ("ekf", "fit"):
        sc = load_scenario("paper_position_only_ekf")
        sc.estimator = estimator
        exp = build_diagram(sc)
        context = exp.diagram.CreateDefaultContext()
        exp.initialize(context)
        plant = exp.world.plant
        X = plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(context),
                                      exp.world.object_body)
        poses[estimator] = (np.asarray(exp.object_pose0[:3]), X.translation())
    y0, p_true = poses["ekf"]
    np.testing.assert_allclose(y0, p_true, atol=1e-9)
    y0_fit, p_true_fit = poses["fit"]
    np.testing.assert_allclose(p_true_fit, p_true, atol=1e-12)
    assert 0.9e-3 < y0_fit[2] - p_true[2] < 1.1e-3


# --- the wrench-jump test -------------------------------------------------------------------
def test_the_jump_statistic_is_chi_square_6_on_noise_only_runs():
    """The jump test's statistic T = D^T C^-1 D (math.object_filter.wrench_jump_test) on
    seeded runs where nothing jumps (the compliant consistency case: the truth with the
    model's own process noise, F a random walk), sampled every 4 windows (the discounted
    sums then share e^-4 of their weight: close to independent samples): the count above
    the chi-square(6) 90% quantile inside its binomial 99% interval, and the samples' sum
    inside the chi-square(6 x samples) 99% interval. The test's threshold is this
    distribution's quantile at the stated false-alarm probability per tick."""
    from scipy.stats import binom

    noise = K_GRASP
    prm = _params(noise)
    layout = prm.state_layout
    window = round(noise.wrench_jump_window_s / H)
    runs, spacing, samples_per_run = 16, 4 * window, 8
    ticks = spacing * (samples_per_run + 1)
    q_F, s_f = _nees_noise(noise)
    samples = []
    for run in range(runs):
        rng = np.random.default_rng(300 + run)
        J, x_true = _nees_case(rng)
        p_c, R_c = _deflected_contacts(rng, x_true)
        xdot_true = np.zeros(12)
        P = np.diag(OF_INITIAL_STD() ** 2)
        x = np.empty(24)
        OF.boxplus(x_true, rng.multivariate_normal(np.zeros(18), P), x)
        xs = layout.new()
        views = layout.views(xs)
        D, C = np.zeros(6), np.zeros((6, 6))
        for k in range(ticks):
            f_true = _moving_sensor_law(x_true, p_c, R_c, xdot_true, noise)
            f_meas = f_true + np.tile(s_f, 2) * rng.normal(size=12)
            xdot = xdot_true + J @ (noise.joint_velocity_std_rad_per_s * rng.normal(size=14))
            x_post, P_post, wrench = np.empty(24), np.empty((18, 18)), np.zeros((6, 7))
            _, _, ok = OF.compliant_update(x, P, p_c, R_c, xdot, J, HAND, P_OC, R_OC,
                                           f_meas, prm.packed, prm.offsets, x_post, P_post,
                                           wrench)
            assert ok
            T = OF.wrench_jump_test(xs, layout.offsets, wrench, prm.packed, prm.offsets, D, C)
            views["jump_sum"][:] = D
            views["jump_cov"][:] = C
            if k % spacing == spacing - 1 and k >= spacing:
                samples.append(T)
            x, P, x_true = _tick_on(x_post, P_post, f_meas, p_c, prm, x_true, f_true, p_c,
                                    noise, q_F, rng)
    samples = np.array(samples)
    n = len(samples)
    assert n == runs * samples_per_run and np.all(np.isfinite(samples))
    above = int(np.sum(samples > chi2.isf(0.1, 6)))
    lo, hi = binom.ppf([0.005, 0.995], n, 0.1)
    assert lo <= above <= hi, (above, lo, hi)
    lo, hi = chi2.ppf([0.005, 0.995], 6 * n)
    assert lo < samples.sum() < hi, (samples.sum(), lo, hi, samples.mean())


def _jump_run(noise, step_tick, ticks, step, seed=5):
    """The LeafSystem on a Drake context, the object at rest in the compliant grasp (the
    hands held still, their F/T readings the weight split with the model's noise); at
    step_tick the readings change by `step` (a push the bushings take up: the object
    settles a deflection further, held by an external wrench that (18) gives). Returns
    (the filter's F per tick, (18)'s F after the step, the jump count per tick)."""
    sys_ = ObjectStateFilter(P_OC, R_OC, TYPES, _params(noise))
    layout = sys_.params.state_layout
    context = sys_.CreateDefaultContext()
    x_rest = _nominal(_rot([0.3, 0.1, -0.2]), [0.0, 0.5, -0.4], np.zeros(3), np.zeros(3),
                      np.zeros(6))
    kin = _kinematics(x_rest)
    sys_.arm_kinematics_input.FixValue(context, kin)
    rng = np.random.default_rng(seed)
    f0 = np.zeros(12)
    f0[2] = f0[8] = MASS * 9.81 / 2
    s_f = np.tile([noise.force_std_N] * 3 + [noise.torque_std_N_m] * 3, 2)
    F, jumps = np.empty((ticks, 6)), np.empty(ticks)
    for k in range(ticks):
        f = f0 + (step if k >= step_tick else 0.0) + s_f * rng.normal(size=12)
        sys_.hand_wrench_input.FixValue(context, f)
        F[k] = sys_.external_wrench_output.Eval(context)
        _step(sys_, context)
        jumps[k] = layout.views(context.get_discrete_state_vector().value())["jumps"][0]
    est = sys_.grasp_estimate_output.Eval(context)
    F18 = external_wrench(grasp_matrix(est.r, HAND), f0 + step, MASS,
                          x_rest[0:9].reshape(3, 3) @ P_OG, GRAVITY)
    return F, F18, jumps


def test_a_step_of_the_jump_priors_size_is_detected_within_the_window():
    """A step of the external force of the jump prior's rms size (|dF| = sqrt(100/3) =
    5.8 N, the sweep's pushes') at rest: detected once, within the test's window (10 ms)
    of the step, none before it (1000 noisy ticks); after it the filter's F reaches (18)'s
    within 1 N sooner than with the test off, and both end within 0.3 N of (18)."""
    step = np.zeros(12)
    step[0] = step[6] = -0.5 * np.sqrt(100.0 / 3.0)  # the hands pull 5.8 N less along x
    at, ticks = 1000, 1400
    window = round(K_GRASP.wrench_jump_window_s / H)
    F, F18, jumps = _jump_run(K_GRASP, at, ticks, step)
    assert jumps[at - 1] == 0, jumps[at - 1]
    first = int(np.argmax(jumps > 0))
    assert at <= first < at + window, (first - at, window)
    F_off, F18_off, jumps_off = _jump_run(ObjectFilterNoise(wrench_jump_test="off"), at,
                                          ticks, step)
    assert np.all(jumps_off == 0)
    np.testing.assert_allclose(F18_off, F18)

    def settle(Fk):
        err = np.linalg.norm(Fk[:, :3] - F18[:3], axis=1)
        return at + int(np.argmax((np.arange(ticks) >= at) & (err < 1.0)))
    assert settle(F) < settle(F_off), (settle(F) - at, settle(F_off) - at)
    for Fk in (F, F_off):
        assert np.linalg.norm(Fk[-1, :3] - F18[:3]) < 0.3, (Fk[-1], F18)
