"""An error-state Kalman filter of the object: its pose, twist and the external wrench on
it, from the hands' kinematics and F/T readings (`estimator: ekf`; the paper's estimates,
(19) and (18), are `estimator: fit`, math/estimation.py). No access to the true object.

State. The nominal state is the object pose on SO(3) x R^3 (R_NO and the position p of the
reference point O, frame N; a pose of SE(3) written as its rotation and translation, the
error of the translation not coupled to the rotation), its twist [v; w] (v the velocity of
O, w the angular velocity, both in N: the ydot of eq. 19) and the external wrench
F = [force; moment about O] on it (frame N, the F of eq. 18), a random walk. Nothing else
is estimated: an F/T bias is not separable from F by these measurements (both enter the
object's equation of motion the same way) and stays in F, as in (18).
The error state (18) is

    dx = [dp; dth; dv; dw; dF],   R = exp(dth^) R_hat (a perturbation in N),

with boxplus x [+] dx and boxminus xa [-] xb (= the dx with xb [+] dx = xa) below.

Process model: the rigid-body (Newton-Euler) equations of eq. (14) about O, with the
believed mass m, centre of mass c = R p_OG and inertia I = R I_G R^T (about the centre of
mass), under the measured hand wrenches f (G^T f about the estimated O, r_i = p_i - p from
the measured contact points), gravity and F:

    [m I3,  -m c^x          ] [a_O  ]   [f_hands + F_f + m g                    ]
    [m c^x,  I - m c^x c^x  ] [alpha] = [t_hands + F_t + c x m g - w x I w
                                        - m c x (w x (w x c))] - [m w x (w x c); 0]

integrated over the controller period h with the accelerations held over it
(p+ = p + h v + h^2/2 a_O, R+ = exp(h w + h^2/2 alpha) R, v+ = v + h a_O,
w+ = w + h alpha, F+ = F). The covariance follows the
linearised error dynamics: the Jacobians of [a_O; alpha] by dp, dth, dw and dF by forward
differences of the same function (the one implementation of the dynamics), and the process
noise Q = h^2 M^-1 G^T S_f G M^-T (the F/T noise S_f through the dynamics) + h diag(q_a^2,
q_alpha^2) on [dv; dw] (unmodelled accelerations) + h diag(q_F^2) on dF (the random walk).

Measurements, per contact i through the grasp model (p_OCi, R_OCi: the contact frame's pose
in O): its position p_i = p + R p_OCi (noise s_p per axis), for a hand its orientation
R_i = R R_OCi (s_R; residual log(R_i R_OCi^T R^T), its Jacobian the inverse right
Jacobian of SO(3)), and its velocity from the arm kinematics xdot_i = J_i qdot =
G_i [v; w] with r_i = p_i - p (linear rows v + w x r_i, a hand's angular rows w), of
covariance s_qd^2 J_i J_i^T (the joint-velocity noise) + diag(s_vc^2, s_wc^2) (the
contacts' own motion in their compliant grasp). The update is the stacked Kalman update
computed in information form: Lam = H^T R^-1 H and b = H^T R^-1 nu over the 12 pose and
twist states (contact by contact, each block whitened by its Cholesky factor), then the
equivalent measurement z = Lam^-1 b of covariance Lam^-1, H = [I12 0]: the same posterior
as the stacked update, at a fraction of its cost. The stacked normalised innovation
squared, NIS = nu^T (H P H^T + R)^-1 nu (2m degrees of freedom), is

    NIS = nu^T R^-1 nu - b^T Lam^-1 b + z^T (P_aa + Lam^-1)^-1 z:

the least-squares residual of the contacts among themselves (2m - 12 degrees of freedom:
how far the grasp is from rigid, its bushings deforming under the internal wrenches, not an
error of the filter) plus the innovation's NIS z^T S^-1 z (12 degrees of freedom: the
prediction against what the contacts say together), which the gate tests.

That is the rigid grasp model (object_filter.grasp_model: rigid). The compliant one (the
default, `compliant_update`) measures the object through the grasp's spring-dampers
instead: each contact's wrench f_i is the bushing law between the hand's measured frame and
the object's contact frame of the state (p_i, R_i, J_i qdot from the arm kinematics; the
law's constants those the controller believes), noise the F/T noise and the hand
velocity's through the damping. The rigid model takes the contact frames on their nominal
places within s_p (1 mm) and their velocities within s_vc (5 mm/s); the compliant one
reads where the object is behind the deflected contacts from the forces (0.5 N / 1e4 N/m:
0.05 mm), and where a hand moves on while the object stops (pressed on a table), it sees
the object stop, which the rigid one attributes to F.

Wrench jumps (wrench_jump_test, object_filter.wrench_jump_test: chi_square): besides its
random walk, F may jump at an unknown time (a push on or off, a contact made). Each tick's
correction of F, dF = K_F nu, and its covariance K_F S K_F^T (white innovations: the ticks'
corrections independent) join discounted sums D, C (time constant wrench_jump_window_s);
T = D^T C^-1 D is chi-square with 6 degrees of freedom where nothing jumps, and a jump makes
the corrections point one way. T above its quantile at the stated false-alarm probability
per tick (wrench_jump_false_alarm_rate_per_s times h) is a detected jump: the prior gets the
jump's covariance (the stated push prior, wrench_jump_*_std) as a jump n ticks ago carried
through the dynamics (wrench_jump_inflate; n the ticks since T was last at or below its
mean, 6, as CUSUM dates a change from its statistic's last zero), the tick is updated again
and the sums restart. The state counts the jumps detected. The divergence gate tests the
tick's first update (the prior as predicted), and jumps detected faster than the stated
rates allow (their count discounted over the gate's time above the Poisson quantile of
the stated jump and false-alarm rates at the gate's probability: jump_limit) are a
divergence too (DIVERGED_JUMPS): measurements that leave the model, which the test would
otherwise take for jump after jump.

Divergence: a state or covariance (or Lam, or S) that is not finite or not positive
definite, or an innovation NIS (below) above `gate` for `gate_ticks` consecutive ticks,
returns FILTER_DIVERGED with the reason in the state (DIVERGED_*); the Python caller
reports it as a sensor fault (systems/object_state_filter.py). The compliant model's gated
NIS allows for the stated uncertainty of the grasp's stiffness (one factor 1 + e on every
bushing's springs, rms grasp_stiffness_relative_std): the springs' share of the predicted
reading times that std is a bias direction b of the innovation, and the gate tests
nu^T (S + b b^T)^-1 nu (the Kalman update itself keeps S).

Timing: the state holds the prior of this tick; `object_filter_step` updates it with this
tick's measurements (the posterior is what the controller uses this tick) and predicts the
prior of the next tick with this tick's hand wrenches. The first tick's prior is the fit
(19) and (18) with the initial covariance, updated with that tick's measurements like any
other.
"""

import numba
import numpy as np

from systems.math.estimation import external_wrench
from systems.math.grasp import contact_rows, grasp_matrix_into
from systems.math.layout import (
    EST_G, EST_P, EST_QUAT, EST_R, EST_YDOT, KIN_J, KIN_P, KIN_R, KIN_V, Layout, field,
)
from systems.math.small_linalg import (
    chol_inverse, chol_solve, cholesky, cross3, dot3, mtv3, mv, mv3,
)
from systems.math.so3 import exp3, log3, rotation_to_quaternion_into
from systems.math.status import FILTER_DIVERGED, OK
# The grasp's spring-damper law (Drake's LinearBushingRollPitchYaw, compiled): the compliant
# model's measurement function, with the constants the controller believes. Pure math (no
# Drake types); it lives beside the compiled HandWrenchSensor that uses it too.
from systems.multibody.bushing_law import bushing_force_on_A

ERROR_SIZE = 18  # [dp; dth; dv; dw; dF]
NOMINAL_SIZE = 24  # R (9), p, v, w, F (6)
ACTIVE = 12  # the measured states: pose and twist

# Why a filter diverged (the state's "reason").
DIVERGED_NONE, DIVERGED_COVARIANCE, DIVERGED_GATE, DIVERGED_JUMPS = 0, 1, 2, 3

# The filter's state: the nominal x (R, p, v, w, F side by side: `nominal`), the covariance
# P of the error state, whether it has started, the count of consecutive ticks over the
# gate, the last NIS and the reason of a divergence.
FILTER_STATE = Layout("object filter state", [
    ("R", (3, 3)), ("p", (3,)), ("v", (3,)), ("w", (3,)), ("F", (6,)),
    ("P", (ERROR_SIZE, ERROR_SIZE)), ("started", (1,)), ("over_gate", (1,)), ("nis", (1,)),
    ("reason", (1,)), ("jump_sum", (6,)), ("jump_cov", (6, 6)), ("jump_statistic", (1,)),
    ("jump_onset", (1,)), ("jumps", (1,)), ("jumps_recent", (1,))])
(FS_R, FS_P, FS_V, FS_W, FS_F, FS_COV, FS_STARTED, FS_OVER, FS_NIS, FS_REASON, FS_JUMP_D,
 FS_JUMP_C, FS_JUMP_T, FS_JUMP_N, FS_JUMPS, FS_JUMPS_RECENT) = FILTER_STATE.indices(
    "R", "p", "v", "w", "F", "P", "started", "over_gate", "nis", "reason", "jump_sum",
    "jump_cov", "jump_statistic", "jump_onset", "jumps", "jumps_recent")
# The wrench-jump test's (wrench_jump_test): the discounted sum D of the wrench's
# corrections and its covariance C, the statistic D^T C^-1 D, the ticks since it was last
# at or below its mean (the onset's estimate), the count of jumps detected and their
# count discounted over the gate's time (the divergence test on their rate).

# Its parameters (one float array; systems/object_state_filter.py fills it by name):
# the believed object, the period h, the noise model, the initial standard deviations and
# the gate. wrench_std: per row of f (N, N m); accel_density: q_a (m/s^2/sqrt(Hz)),
# q_alpha (rad/s^2/sqrt(Hz)); wrench_rate: q_F per axis of F (N/sqrt(s), N m/sqrt(s));
# pose_std: s_p (m), s_R (rad); contact_velocity_std: s_vc (m/s), s_wc (rad/s).
FILTER_PARAMS = Layout("object filter parameters", [
    ("mass", (1,)), ("p_OG", (3,)), ("I_G", (3, 3)), ("gravity", (3,)), ("h", (1,)),
    ("wrench_std", ("m",)), ("accel_density", (2,)), ("wrench_rate", (6,)),
    ("pose_std", (2,)), ("joint_velocity_std", (1,)), ("contact_velocity_std", (2,)),
    ("initial_std", (ERROR_SIZE,)), ("gate", (1,)), ("gate_ticks", (1,)),
    ("compliance", (5,)), ("jump_threshold", (1,)), ("jump_var", (6,)), ("jump_decay", (1,)),
    ("stiffness_std", (1,)), ("jump_limit", (1,))])
(FP_MASS, FP_P_OG, FP_I_G, FP_GRAVITY, FP_H, FP_WSTD, FP_ACC, FP_WRATE, FP_POSE,
 FP_QD, FP_VC, FP_INIT, FP_GATE, FP_GATE_TICKS, FP_COMPLIANCE, FP_JUMP_T,
 FP_JUMP_VAR, FP_JUMP_DECAY, FP_STIFF_STD, FP_JUMP_LIMIT) = FILTER_PARAMS.indices(
    "mass", "p_OG", "I_G", "gravity", "h", "wrench_std", "accel_density", "wrench_rate",
    "pose_std", "joint_velocity_std", "contact_velocity_std", "initial_std", "gate",
    "gate_ticks", "compliance", "jump_threshold", "jump_var", "jump_decay",
    "stiffness_std", "jump_limit")
# jump_threshold: the wrench-jump test's chi-square threshold (6 degrees of freedom; 0: no
# test), jump_var: the jump's prior variance per axis of F, jump_decay: the discount per
# tick of its sum, exp(-h / window) (wrench_jump_test below); stiffness_std: the relative
# uncertainty of the grasp's stiffness, one factor for every bushing (the compliant
# model's gate, compliant_update); jump_limit: the most jumps the stated rates allow within
# the gate's time at the gate's probability (more: diverged).
# compliance: [grasp model (0 rigid, 1 compliant), k (N/m), d (N s/m), k_t (N m/rad),
# d_t (N m s/rad)]: the grasp's spring-damper per contact (the compliant measurement below).
GRASP_RIGID, GRASP_COMPLIANT = 0, 1


# --- the error-state algebra ----------------------------------------------------------------
@numba.njit(cache=True)
def boxplus(x, dx, out):
    """out = x [+] dx for nominal states (NOMINAL_SIZE: R row-major, p, v, w, F) and an
    error dx (ERROR_SIZE: dp, dth, dv, dw, dF): R_out = exp(dth^) R, the rest added."""
    E = exp3((dx[3], dx[4], dx[5]))
    for i in range(3):
        for j in range(3):
            out[3 * i + j] = E[3 * i] * x[j] + E[3 * i + 1] * x[3 + j] + E[3 * i + 2] * x[6 + j]
    for k in range(3):
        out[9 + k] = x[9 + k] + dx[k]
    for k in range(12):
        out[12 + k] = x[12 + k] + dx[6 + k]


@numba.njit(cache=True)
def boxminus(xa, xb, dx):
    """dx = xa [-] xb: dth = log(R_a R_b^T), the rest subtracted (xb [+] dx = xa)."""
    Ra = (xa[0], xa[1], xa[2], xa[3], xa[4], xa[5], xa[6], xa[7], xa[8])
    D = np.empty(9)
    for i in range(3):
        for j in range(3):
            D[3 * i + j] = Ra[3 * i] * xb[3 * j] + Ra[3 * i + 1] * xb[3 * j + 1] \
                + Ra[3 * i + 2] * xb[3 * j + 2]
    t = log3((D[0], D[1], D[2], D[3], D[4], D[5], D[6], D[7], D[8]))
    for k in range(3):
        dx[k] = xa[9 + k] - xb[9 + k]
        dx[3 + k] = t[k]
    for k in range(12):
        dx[6 + k] = xa[12 + k] - xb[12 + k]


# --- the process model ----------------------------------------------------------------------
@numba.njit(cache=True)
def hand_wrench_about(f, p_contacts, p, hand):
    """G^T f about the point p: the total wrench [force; moment about p] the hands apply,
    r_i = p_i - p (frame N)."""
    W = np.zeros(6)
    row = 0
    for i in range(hand.shape[0]):
        fi = (f[row], f[row + 1], f[row + 2])
        r = (p_contacts[i, 0] - p[0], p_contacts[i, 1] - p[1], p_contacts[i, 2] - p[2])
        m = cross3(r, fi)
        for k in range(3):
            W[k] += fi[k]
            W[3 + k] += m[k]
        if hand[i]:
            for k in range(3):
                W[3 + k] += f[row + 3 + k]
            row += 6
        else:
            row += 3
    return W


@numba.njit(cache=True, inline="always")
def _rotated_inertia(R, I_G):
    """R I_G R^T, the inertia about G in N's axes, as a row-major 9-tuple (R one too)."""
    RI = (R[0] * I_G[0, 0] + R[1] * I_G[1, 0] + R[2] * I_G[2, 0],  # R I_G
          R[0] * I_G[0, 1] + R[1] * I_G[1, 1] + R[2] * I_G[2, 1],
          R[0] * I_G[0, 2] + R[1] * I_G[1, 2] + R[2] * I_G[2, 2],
          R[3] * I_G[0, 0] + R[4] * I_G[1, 0] + R[5] * I_G[2, 0],
          R[3] * I_G[0, 1] + R[4] * I_G[1, 1] + R[5] * I_G[2, 1],
          R[3] * I_G[0, 2] + R[4] * I_G[1, 2] + R[5] * I_G[2, 2],
          R[6] * I_G[0, 0] + R[7] * I_G[1, 0] + R[8] * I_G[2, 0],
          R[6] * I_G[0, 1] + R[7] * I_G[1, 1] + R[8] * I_G[2, 1],
          R[6] * I_G[0, 2] + R[7] * I_G[1, 2] + R[8] * I_G[2, 2])
    return (RI[0] * R[0] + RI[1] * R[1] + RI[2] * R[2],  # (R I_G) R^T
            RI[0] * R[3] + RI[1] * R[4] + RI[2] * R[5],
            RI[0] * R[6] + RI[1] * R[7] + RI[2] * R[8],
            RI[3] * R[0] + RI[4] * R[1] + RI[5] * R[2],
            RI[3] * R[3] + RI[4] * R[4] + RI[5] * R[5],
            RI[3] * R[6] + RI[4] * R[7] + RI[5] * R[8],
            RI[6] * R[0] + RI[7] * R[1] + RI[8] * R[2],
            RI[6] * R[3] + RI[7] * R[4] + RI[8] * R[5],
            RI[6] * R[6] + RI[7] * R[7] + RI[8] * R[8])


@numba.njit(cache=True)
def spatial_inertia_and_bias(R, w, mass, p_OG, I_G, gravity):
    """(M, k) of the Newton-Euler equations about O (module docstring), M [a_O; alpha] =
    W + k for the applied wrench W = hands + external [force; moment about O]: M the
    spatial inertia about O in N, k gravity and the velocity terms; R the rotation
    (row-major 9-tuple), w the angular velocity (3-tuple)."""
    c = mv3(R, (p_OG[0], p_OG[1], p_OG[2]))
    IR = _rotated_inertia(R, I_G)
    M = np.zeros((6, 6))
    for i in range(3):  # I = R I_G R^T into M's lower right block
        for j in range(3):
            M[3 + i, 3 + j] = IR[3 * i + j]
    Iw = (M[3, 3] * w[0] + M[3, 4] * w[1] + M[3, 5] * w[2],
          M[4, 3] * w[0] + M[4, 4] * w[1] + M[4, 5] * w[2],
          M[5, 3] * w[0] + M[5, 4] * w[1] + M[5, 5] * w[2])
    wwc = cross3(w, cross3(w, c))
    gyro = cross3(w, Iw)
    cwwc = cross3(c, wwc)
    mg = (mass * gravity[0], mass * gravity[1], mass * gravity[2])
    cmg = cross3(c, mg)
    k = np.empty(6)
    for q in range(3):
        M[q, q] = mass
        k[q] = mg[q] - mass * wwc[q]
        k[3 + q] = cmg[q] - gyro[q] - mass * cwwc[q]
    # m c^x above right, its transpose below left; I - m c^x c^x = I + m (|c|^2 I - c c^T)
    cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
    cx = (0.0, -c[2], c[1], c[2], 0.0, -c[0], -c[1], c[0], 0.0)
    for i in range(3):
        for j in range(3):
            M[i, 3 + j] = -mass * cx[3 * i + j]
            M[3 + i, j] = mass * cx[3 * i + j]
            M[3 + i, 3 + j] += mass * ((cc if i == j else 0.0) - c[i] * c[j])
    return M, k


@numba.njit(cache=True)
def object_accelerations(R, w, W, mass, p_OG, I_G, gravity):
    """[a_O; alpha] = M^-1 (W + k) (spatial_inertia_and_bias); NaNs when M is not
    positive definite."""
    M, k = spatial_inertia_and_bias(R, w, mass, p_OG, I_G, gravity)
    L, ok = cholesky(M)
    if not ok:
        return np.full(6, np.nan)
    for q in range(6):
        k[q] += W[q]
    return chol_solve(L, k)


@numba.njit(cache=True)
def predict_nominal(x, f, p_contacts, hand, mass, p_OG, I_G, gravity, h, out):
    """The nominal state one period h on (the Newton-Euler equations' accelerations held
    over the period: p+ = p + h v + h^2/2 a_O, R+ = exp(h w + h^2/2 alpha) R, v+ = v + h a_O,
    w+ = w + h alpha); returns [a_O; alpha] at x."""
    W = hand_wrench_about(f, p_contacts, x[9:12], hand)
    for k in range(6):
        W[k] += x[18 + k]
    acc = object_accelerations((x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8]),
                               (x[15], x[16], x[17]), W, mass, p_OG, I_G, gravity)
    _advance_nominal(x, acc, h, out)
    return acc


@numba.njit(cache=True)
def _advance_nominal(x, acc, h, out):
    """predict_nominal's step with the accelerations [a_O; alpha] at x given."""
    hh = 0.5 * h * h
    E = exp3((h * x[15] + hh * acc[3], h * x[16] + hh * acc[4], h * x[17] + hh * acc[5]))
    for i in range(3):
        for j in range(3):
            out[3 * i + j] = E[3 * i] * x[j] + E[3 * i + 1] * x[3 + j] + E[3 * i + 2] * x[6 + j]
    for k in range(3):
        out[9 + k] = x[9 + k] + h * x[12 + k] + hh * acc[k]
        out[12 + k] = x[12 + k] + h * acc[k]
        out[15 + k] = x[15 + k] + h * acc[3 + k]
    for k in range(6):
        out[18 + k] = x[18 + k]


@numba.njit(cache=True)
def _row_nonzeros(A):
    """(idx, count): the columns of each row of A that are not zero, in order (the
    transition matrix is mostly zero; one pass serves both of A P A^T's products)."""
    n, k = A.shape[0], A.shape[1]
    idx = np.empty((n, k), np.int64)
    count = np.zeros(n, np.int64)
    for i in range(n):
        c = 0
        for q in range(k):
            idx[i, c] = q
            c += A[i, q] != 0.0  # branch-free: the pattern is irregular
        count[i] = c
    return idx, count


@numba.njit(cache=True)
def _sparse_mm(A, idx, count, B, out):
    """out = A B over A's nonzeros (_row_nonzeros), each entry's sum in column order."""
    c = B.shape[1]
    for i in range(A.shape[0]):
        for j in range(c):
            out[i, j] = 0.0
        for t in range(count[i]):
            q = idx[i, t]
            a = A[i, q]
            for j in range(c):
                out[i, j] += a * B[q, j]


@numba.njit(cache=True, inline="always")
def _mv_into_column(A, x, out, col):
    """out[:, col] = A x (mv's sums, without its allocation)."""
    for r in range(A.shape[0]):
        t = 0.0
        for q in range(A.shape[1]):
            t += A[r, q] * x[q]
        out[r, col] = t


@numba.njit(cache=True)
def transition_and_noise(x, f, p_contacts, hand, prm, po):
    """(A, Q): the error-state transition over one period and the process noise at the
    nominal state x (_transition)."""
    A, Q, _ = _transition(x, f, p_contacts, hand, prm, po)
    return A, Q


@numba.njit(cache=True)
def _transition(x, f, p_contacts, hand, prm, po):
    """(A, Q, [a_O; alpha]): the error-state transition over one period and the process noise
    (module docstring), at the nominal state x. The Jacobian of [a_O; alpha]: by dF
    M^-1; by dp M^-1 [0; f_hands^x] (the hands' moment about O moves with O); by dw
    M^-1 dk/dw and by dth M^-1 (dk - dM [a_O; alpha]), where M and k both turn with R:
    the derivatives of spatial_inertia_and_bias's M and k in closed form (checked against
    finite differences of the prediction,
    tests/test_object_filter.py::test_transition_matrix_matches_finite_differences_of_the_prediction)."""
    mass = field(prm, po, FP_MASS)[0]
    p_OG = field(prm, po, FP_P_OG)
    I_G = field(prm, po, FP_I_G).reshape((3, 3))
    gravity = field(prm, po, FP_GRAVITY)
    h = field(prm, po, FP_H)[0]
    R = (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8])
    w = (x[15], x[16], x[17])
    M0, k0 = spatial_inertia_and_bias(R, w, mass, p_OG, I_G, gravity)
    L0, ok = cholesky(M0)
    if not ok:  # a non-finite state: a non-finite transition (the caller's check)
        return (np.full((ERROR_SIZE, ERROR_SIZE), np.nan),
                np.full((ERROR_SIZE, ERROR_SIZE), np.nan), np.full(6, np.nan))
    Jac = np.zeros((6, ERROR_SIZE))
    Minv = chol_inverse(L0)
    W = hand_wrench_about(f, p_contacts, x[9:12], hand)
    fh = (W[0], W[1], W[2])
    for q in range(6):
        W[q] += x[18 + q]
    # (as object_accelerations computes them: predict_nominal's, bit for bit)
    kW = np.empty(6)
    for q in range(6):
        kW[q] = k0[q] + W[q]
    acc0 = chol_solve(L0, kW)
    fx = (0.0, -fh[2], fh[1], fh[2], 0.0, -fh[0], -fh[1], fh[0], 0.0)
    # the derivatives of M and k (spatial_inertia_and_bias) in closed form: a turn dth e_j
    # (R -> exp(dth e_j^) R) moves c = R p_OG by e_j x c and I_R = R I_G R^T by
    # e_j^ I_R + (e_j^ I_R)^T (c . dc = 0); d[a; alpha] = M^-1 (dk - dM [a; alpha]), W fixed
    c = mv3(R, (p_OG[0], p_OG[1], p_OG[2]))
    IR = _rotated_inertia(R, I_G)
    a_O = (acc0[0], acc0[1], acc0[2])
    alpha = (acc0[3], acc0[4], acc0[5])
    mg = (mass * gravity[0], mass * gravity[1], mass * gravity[2])
    wc = cross3(w, c)
    wwc = cross3(w, wc)
    IRw = mv3(IR, w)
    dr = np.empty(6)
    for j in range(3):
        e = (1.0 if j == 0 else 0.0, 1.0 if j == 1 else 0.0, 1.0 if j == 2 else 0.0)
        # dth_j
        dc = cross3(e, c)
        # dI = X + X^T, X = e^ I_R: X's columns are e x I_R's (x0, x1, x2)
        x0 = cross3(e, (IR[0], IR[3], IR[6]))
        x1 = cross3(e, (IR[1], IR[4], IR[7]))
        x2 = cross3(e, (IR[2], IR[5], IR[8]))
        dI = (x0[0] + x0[0], x1[0] + x0[1], x2[0] + x0[2],
              x0[1] + x1[0], x1[1] + x1[1], x2[1] + x1[2],
              x0[2] + x2[0], x1[2] + x2[1], x2[2] + x2[2])
        dIw = mv3(dI, w)
        dIa = mv3(dI, alpha)
        wwdc = cross3(w, cross3(w, dc))
        top_k = (-mass * wwdc[0], -mass * wwdc[1], -mass * wwdc[2])
        b1 = cross3(dc, mg)
        b2 = cross3(w, dIw)
        b3 = cross3(dc, wwc)
        b4 = cross3(c, wwdc)
        dca = cross3(dc, alpha)  # dM's upper row on [a; alpha]: -m dc x alpha
        dcO = cross3(dc, a_O)
        c_al, dc_al = dot3(c, alpha), dot3(dc, alpha)
        for q in range(3):
            dr[q] = top_k[q] + mass * dca[q]
            dr[3 + q] = (b1[q] - b2[q] - mass * b3[q] - mass * b4[q]
                         - (mass * dcO[q] + dIa[q] - mass * (dc[q] * c_al + c[q] * dc_al)))
        _mv_into_column(Minv, dr, Jac, 3 + j)
        # dw_j: only k moves
        ewc = cross3(e, wc)
        wec = cross3(w, cross3(e, c))
        g1 = cross3(e, IRw)
        g2 = cross3(w, (IR[j], IR[3 + j], IR[6 + j]))
        s3 = (ewc[0] + wec[0], ewc[1] + wec[1], ewc[2] + wec[2])
        cs3 = cross3(c, s3)
        for q in range(3):
            dr[q] = -mass * s3[q]
            dr[3 + q] = -(g1[q] + g2[q]) - mass * cs3[q]
        _mv_into_column(Minv, dr, Jac, 9 + j)
        # dp: M^-1 [0; f_hands^x]
        for r in range(6):
            t = 0.0
            for q in range(3):
                t += Minv[r, 3 + q] * fx[3 * q + j]
            Jac[r, j] = t
    for r in range(6):
        for q in range(6):
            Jac[r, 12 + q] = Minv[r, q]
    A = np.zeros((ERROR_SIZE, ERROR_SIZE))
    for k in range(ERROR_SIZE):
        A[k, k] = 1.0
    hh = 0.5 * h * h
    E = exp3((h * w[0] + hh * acc0[3], h * w[1] + hh * acc0[4], h * w[2] + hh * acc0[5]))
    for i in range(3):
        A[i, 6 + i] = h  # dp+ = dp + h dv + h^2/2 da
        A[3 + i, 9 + i] = h  # dth+ = exp((h w + h^2/2 alpha)^) dth + h dw + h^2/2 dalpha
        for j in range(3):
            A[3 + i, 3 + j] = E[3 * i + j]
    for r in range(6):
        for col in range(ERROR_SIZE):
            A[r, col] += hh * Jac[r, col]
            A[6 + r, col] += h * Jac[r, col]
    # process noise
    Q = np.zeros((ERROR_SIZE, ERROR_SIZE))
    n = hand.shape[0]
    r_c = np.empty((n, 3))
    for i in range(n):
        for k in range(3):
            r_c[i, k] = p_contacts[i, k] - x[9 + k]
    _, m = contact_rows(hand)
    G = np.empty((m, 6))
    grasp_matrix_into(r_c, hand, G)
    s = field(prm, po, FP_WSTD)
    CW = np.zeros((6, 6))  # G^T S_f G
    for i in range(6):
        for j in range(6):
            t = 0.0
            for k in range(m):
                t += G[k, i] * s[k] * s[k] * G[k, j]
            CW[i, j] = t
    T = np.zeros((6, 6))
    for i in range(6):
        for j in range(6):
            t = 0.0
            for k in range(6):
                t += Minv[i, k] * CW[k, j]
            T[i, j] = t
    for i in range(6):
        for j in range(6):
            t = 0.0
            for k in range(6):
                t += T[i, k] * Minv[j, k]
            Q[6 + i, 6 + j] = h * h * t
    qa = field(prm, po, FP_ACC)
    qF = field(prm, po, FP_WRATE)
    for k in range(3):
        Q[6 + k, 6 + k] += h * qa[0] * qa[0]
        Q[9 + k, 9 + k] += h * qa[1] * qa[1]
    for k in range(6):
        Q[12 + k, 12 + k] += h * qF[k] * qF[k]
    return A, Q, acc0


@numba.njit(cache=True)
def predict(x, P, f, p_contacts, hand, prm, po, x_out, P_out):
    """The prior of the next tick: x_out = the nominal one period on, P_out = A P A^T + Q."""
    A, Q, acc = _transition(x, f, p_contacts, hand, prm, po)
    _advance_nominal(x, acc, field(prm, po, FP_H)[0], x_out)  # predict_nominal's step
    AP = np.empty((ERROR_SIZE, ERROR_SIZE))
    idx, count = _row_nonzeros(A)
    _sparse_mm(A, idx, count, P, AP)
    APT = np.ascontiguousarray(AP.T)  # P A^T (P symmetric)
    _sparse_mm(A, idx, count, APT, P_out)
    for i in range(ERROR_SIZE):
        for j in range(i, ERROR_SIZE):
            s = 0.5 * (P_out[i, j] + P_out[j, i]) + Q[i, j]
            P_out[i, j] = s
            P_out[j, i] = s


# --- the measurement update -----------------------------------------------------------------
@numba.njit(cache=True)
def _lower_solve_inplace(L, B):
    """B <- L^-1 B (L lower triangular d x d, B d x k)."""
    # row by row, axpy over B's contiguous columns (vectorised; each entry's sum in the
    # same order as the dot-product form)
    d, k = B.shape[0], B.shape[1]
    for i in range(d):
        inv = 1.0 / L[i, i]
        for q in range(i):
            a = L[i, q]
            for c in range(k):
                B[i, c] -= a * B[q, c]
        for c in range(k):
            B[i, c] *= inv


@numba.njit(cache=True)
def _upper_solve_inplace(L, B):
    """B <- L^-T B."""
    d, k = B.shape[0], B.shape[1]
    for i in range(d - 1, -1, -1):
        inv = 1.0 / L[i, i]
        for q in range(i + 1, d):
            a = L[q, i]
            for c in range(k):
                B[i, c] -= a * B[q, c]
        for c in range(k):
            B[i, c] *= inv


@numba.njit(cache=True)
def _accumulate(Hb, nu, Rb, Lam, b):
    """Adds one block's H^T R^-1 H and H^T R^-1 nu (Hb: d x ACTIVE, nu: d x 1, Rb: d x d)
    to Lam and b, whitening Hb and nu in place; returns (nu^T R^-1 nu, ok)."""
    d = nu.shape[0]
    L, ok = cholesky(Rb)
    if not ok:
        return 0.0, False
    _lower_solve_inplace(L, Hb)
    _lower_solve_inplace(L, nu)
    for i in range(ACTIVE):
        t = 0.0
        for r in range(d):
            t += Hb[r, i] * nu[r, 0]
        b[i] += t
        for j in range(i, ACTIVE):
            s = 0.0
            for r in range(d):
                s += Hb[r, i] * Hb[r, j]
            Lam[i, j] += s
            if j != i:
                Lam[j, i] += s
    c0 = 0.0
    for r in range(d):
        c0 += nu[r, 0] * nu[r, 0]
    return c0, True


@numba.njit(cache=True)
def measurement_information(x, p_contacts, R_contacts, xdot, J, hand, p_OC, R_OC, prm, po):
    """(Lam, b, nu^T R^-1 nu, degrees of freedom, ok) of the contacts' poses and velocities
    at the prior x (module docstring), over the error states [dp; dth; dv; dw]."""
    n = hand.shape[0]
    s_p, s_R = field(prm, po, FP_POSE)[0], field(prm, po, FP_POSE)[1]
    s_qd = field(prm, po, FP_QD)[0]
    s_vc, s_wc = field(prm, po, FP_VC)[0], field(prm, po, FP_VC)[1]
    Rh = (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8])
    p = (x[9], x[10], x[11])
    v = (x[12], x[13], x[14])
    w = (x[15], x[16], x[17])
    Lam = np.zeros((ACTIVE, ACTIVE))
    b = np.zeros(ACTIVE)
    c0 = 0.0
    dof = 0
    start, _ = contact_rows(hand)
    nv = J.shape[1]
    for i in range(n):
        d = 6 if hand[i] else 3
        # pose: p_i = p + R p_OC, R_i = R R_OC
        rO = mv3(Rh, (p_OC[i, 0], p_OC[i, 1], p_OC[i, 2]))
        Hb = np.zeros((d, ACTIVE))
        nu = np.empty((d, 1))
        Rb = np.zeros((d, d))
        for k in range(3):
            nu[k, 0] = p_contacts[i, k] - p[k] - rO[k]
            Hb[k, k] = 1.0
            Rb[k, k] = s_p * s_p
        # dp_i = dp + dth x rO = dp - rO^x dth
        Hb[0, 4], Hb[0, 5] = rO[2], -rO[1]
        Hb[1, 3], Hb[1, 5] = -rO[2], rO[0]
        Hb[2, 3], Hb[2, 4] = rO[1], -rO[0]
        if hand[i]:
            # log(R_i R_OC^T R^T)
            D = np.empty(9)
            for a in range(3):
                for c in range(3):
                    # (R_i R_OC^T)[a, c]
                    D[3 * a + c] = R_contacts[i, a, 0] * R_OC[i, c, 0] \
                        + R_contacts[i, a, 1] * R_OC[i, c, 1] + R_contacts[i, a, 2] * R_OC[i, c, 2]
            E = np.empty(9)
            for a in range(3):
                for c in range(3):
                    E[3 * a + c] = D[3 * a] * Rh[3 * c] + D[3 * a + 1] * Rh[3 * c + 1] \
                        + D[3 * a + 2] * Rh[3 * c + 2]
            t = log3((E[0], E[1], E[2], E[3], E[4], E[5], E[6], E[7], E[8]))
            # log(exp(t^) exp(-dth^)) = t - Jr^-1(t) dth: H = Jr^-1(t), the inverse right
            # Jacobian of SO(3), I + t^/2 + c t^ t^
            th2 = t[0] * t[0] + t[1] * t[1] + t[2] * t[2]
            if th2 < 1e-8:
                cj = 1.0 / 12.0
            else:
                th = np.sqrt(th2)
                cj = 1.0 / th2 - (1.0 + np.cos(th)) / (2.0 * th * np.sin(th))
            tx = (0.0, -t[2], t[1], t[2], 0.0, -t[0], -t[1], t[0], 0.0)
            for k in range(3):
                nu[3 + k, 0] = t[k]
                Rb[3 + k, 3 + k] = s_R * s_R
                for j in range(3):
                    txx = tx[3 * k] * tx[j] + tx[3 * k + 1] * tx[3 + j] + tx[3 * k + 2] * tx[6 + j]
                    Hb[3 + k, 3 + j] = (1.0 if k == j else 0.0) + 0.5 * tx[3 * k + j] + cj * txx
        cp, ok = _accumulate(Hb, nu, Rb, Lam, b)
        if not ok:
            return Lam, b, c0, dof, False
        c0 += cp
        # velocity: xdot_i = [v + w x r_i; w], r_i = p_i - p
        r = (p_contacts[i, 0] - p[0], p_contacts[i, 1] - p[1], p_contacts[i, 2] - p[2])
        wr = cross3(w, r)
        Hv = np.zeros((d, ACTIVE))
        nv_ = np.empty((d, 1))
        Rv = np.zeros((d, d))
        row = start[i]
        for k in range(3):
            nv_[k, 0] = xdot[row + k] - v[k] - wr[k]
            Hv[k, 6 + k] = 1.0
        # d(w x r) = -r^x dw + w^x dp (r_i = p_i - p moves with O): H = [-w^x, 0, I, -r^x]
        Hv[0, 10], Hv[0, 11] = r[2], -r[1]
        Hv[1, 9], Hv[1, 11] = -r[2], r[0]
        Hv[2, 9], Hv[2, 10] = r[1], -r[0]
        Hv[0, 1], Hv[0, 2] = w[2], -w[1]
        Hv[1, 0], Hv[1, 2] = -w[2], w[0]
        Hv[2, 0], Hv[2, 1] = w[1], -w[0]
        if hand[i]:
            for k in range(3):
                nv_[3 + k, 0] = xdot[row + 3 + k] - w[k]
                Hv[3 + k, 9 + k] = 1.0
        for a in range(d):
            for c in range(a, d):
                s = 0.0
                for q in range(nv):
                    s += J[row + a, q] * J[row + c, q]
                s *= s_qd * s_qd
                Rv[a, c] = s
                Rv[c, a] = s
            Rv[a, a] += s_vc * s_vc if a < 3 else s_wc * s_wc
        cv, ok = _accumulate(Hv, nv_, Rv, Lam, b)
        if not ok:
            return Lam, b, c0, dof, False
        c0 += cv
        dof += 2 * d
    return Lam, b, c0, dof, True


@numba.njit(cache=True)
def kalman_correct(x, P, PHt, S, nu, x_out, P_out, wrench, gate_b):
    """The Kalman correction both grasp models end in: from the prior (x, P), P H^T (PHt,
    ERROR_SIZE x d), the innovation's covariance S = H P H^T + R (d x d) and the innovation
    nu (d): K = PHt S^-1 (S's Cholesky factor, S^-1 [PHt^T, nu] by two triangular solves),
    x_out = x [+] K nu, P_out = P - K PHt^T (symmetric, its upper triangle computed);
    wrench[:, 0] = the wrench's correction dF = K_F nu and wrench[:, 1:7] its covariance
    K_F S K_F^T where the model holds (the jump test's, wrench_jump_test). gate_b: a
    direction b (d) of an unknown bias of the innovation, of variance 1 (the compliant
    model's uncertain stiffness); the gate's NIS is nu^T (S + b b^T)^-1 nu = nu^T S^-1 nu
    - (b^T S^-1 nu)^2 / (1 + b^T S^-1 b) (Sherman-Morrison, with S's Cholesky factor;
    nu^T S^-1 nu itself where b = 0). Returns (nu^T S^-1 nu, the gate's NIS, ok): not ok
    where S is not positive definite."""
    d = nu.shape[0]
    LS, ok = cholesky(S)
    if not ok:
        return np.nan, np.nan, False
    B = np.empty((d, ERROR_SIZE + 2))
    bb = 0.0
    for a in range(d):
        for r in range(ERROR_SIZE):
            B[a, r] = PHt[r, a]
        B[a, ERROR_SIZE] = nu[a]
        B[a, ERROR_SIZE + 1] = gate_b[a]
        bb += gate_b[a] * gate_b[a]
    _lower_solve_inplace(LS, B)
    # the gate's rank-one term from the whitened y = L_S^-1 nu and z = L_S^-1 b
    yy, zy, zz = 0.0, 0.0, 0.0
    if bb > 0.0:
        for a in range(d):
            yy += B[a, ERROR_SIZE] * B[a, ERROR_SIZE]
            zy += B[a, ERROR_SIZE + 1] * B[a, ERROR_SIZE]
            zz += B[a, ERROR_SIZE + 1] * B[a, ERROR_SIZE + 1]
    # K_F S K_F^T = A A^T, A^T = L_S^-1 (P H^T)[dF rows]^T (B's dF columns)
    for i in range(6):
        for j in range(i, 6):
            t2 = 0.0
            for a in range(d):
                t2 += B[a, 12 + i] * B[a, 12 + j]
            wrench[i, 1 + j] = t2
            wrench[j, 1 + i] = t2
    _upper_solve_inplace(LS, B)
    dx = np.zeros(ERROR_SIZE)
    nis = 0.0
    for a in range(d):
        nis += nu[a] * B[a, ERROR_SIZE]
    for r in range(ERROR_SIZE):
        t2 = 0.0
        for a in range(d):
            t2 += PHt[r, a] * B[a, ERROR_SIZE]
        dx[r] = t2
    for i in range(6):
        wrench[i, 0] = dx[12 + i]
    gate_nis = nis if bb == 0.0 else yy - zy * zy / (1.0 + zz)
    boxplus(x, dx, x_out)
    row = np.empty(ERROR_SIZE)
    for i in range(ERROR_SIZE):
        for j in range(i, ERROR_SIZE):
            row[j] = 0.0
        for a in range(d):
            c = PHt[i, a]
            for j in range(i, ERROR_SIZE):
                row[j] += c * B[a, j]
        for j in range(i, ERROR_SIZE):
            v2 = P[i, j] - row[j]
            P_out[i, j] = v2
            P_out[j, i] = v2
    return nis, gate_nis, True


@numba.njit(cache=True)
def update(x, P, p_contacts, R_contacts, xdot, J, hand, p_OC, R_OC, prm, po, x_out, P_out,
           wrench):
    """The posterior of this tick (x_out, P_out) from the prior (x, P) and the contacts'
    measured poses and velocities; returns (the stacked NIS, the innovation's NIS z^T S^-1 z
    (ACTIVE degrees of freedom: the gate's), ok)."""
    Lam, b, c0, dof, ok = measurement_information(x, p_contacts, R_contacts, xdot, J, hand,
                                                  p_OC, R_OC, prm, po)
    if not ok:
        return np.nan, np.nan, False
    LL, ok = cholesky(Lam)
    if not ok:
        return np.nan, np.nan, False
    # Lam^-1 (the equivalent measurement's covariance) and z = Lam^-1 b together
    Linv = np.zeros((ACTIVE, ACTIVE + 1))
    for i in range(ACTIVE):
        Linv[i, i] = 1.0
        Linv[i, ACTIVE] = b[i]
    _lower_solve_inplace(LL, Linv)
    _upper_solve_inplace(LL, Linv)
    z = np.empty(ACTIVE)
    S = np.empty((ACTIVE, ACTIVE))
    for i in range(ACTIVE):
        z[i] = Linv[i, ACTIVE]
        for j in range(ACTIVE):
            S[i, j] = P[i, j] + Linv[i, j]
    # the equivalent measurement z = [I12 0] dx + noise (Lam^-1): P H^T = P[:, a]
    PHt = np.ascontiguousarray(P[:, 0:ACTIVE])
    zz, _, ok = kalman_correct(x, P, PHt, S, z, x_out, P_out, wrench, np.zeros(ACTIVE))
    if not ok:
        return np.nan, np.nan, False
    bz = 0.0
    for k in range(ACTIVE):
        bz += b[k] * z[k]
    return c0 - bz + zz, zz, True


@numba.njit(cache=True)
def compliant_update(x, P, p_contacts, R_contacts, xdot, J, hand, p_OC, R_OC, f, prm, po,
                     x_out, P_out, wrench):
    """The posterior (x_out, P_out) with the compliant grasp model: each contact joins the
    object through a spring-damper (the grasp's, believed constants k, d per axis; a
    hand's k_t, d_t too), so its measured wrench f_i is a measurement of the object's state
    given the hand's measured pose and velocity: f_i = h_i(x) + noise, h_i the law of
    Drake's LinearBushingRollPitchYaw (multibody.bushing_law.bushing_force_on_A, the one
    the simulated sensor uses) between the hand's frame A (p_i, R_i, pdot_i = J_i qdot,
    w_i) and the object's contact frame C (p + R p_OCi, R R_OCi, its velocity from v, w);
    in the small-deflection limit

        f_i = k (p_i - p - R p_OCi) + d (pdot_i - v - w x R p_OCi)
        t_i = k_t log(R_i R_OCi^T R^T) + d_t (w_i - w)                  (a hand's moment)

    which gives H. The contact frames are no longer assumed on their nominal places (the
    rigid model's s_p, s_R, s_vc, s_wc): where the hand presses the object against the
    environment, the hand moves on while the object stops, and the bushing's force, not
    the hand's motion, says so. Noise: the F/T noise s_f and the hand velocity's,
    d^2 s_qd^2 J_i J_i^T (d_t on a hand's angular rows). The m rows together do not
    determine the 12 pose and twist states at one tick (k dp and d dv enter as one sum),
    the dynamics separate them over ticks: so the stacked Kalman update, not the
    information form. Returns (NIS, NIS, ok): the stacked NIS, m degrees of freedom; not
    ok where S is not positive definite or the law is out of its range (a relative
    rotation near pi or pitch near 90 deg)."""
    n = hand.shape[0]
    start, m = contact_rows(hand)
    cp = field(prm, po, FP_COMPLIANCE)
    k, d, kt, dt = cp[1], cp[2], cp[3], cp[4]
    s = field(prm, po, FP_WSTD)
    s_qd = field(prm, po, FP_QD)[0]
    Rh = (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8])
    p = (x[9], x[10], x[11])
    v = (x[12], x[13], x[14])
    w = (x[15], x[16], x[17])
    H = np.zeros((m, ACTIVE))
    nu = np.empty(m)
    Rm = np.zeros((m, m))
    gate_b = np.zeros(m)
    s_k = field(prm, po, FP_STIFF_STD)[0]
    nv = J.shape[1]
    k3, d3 = (k, k, k), (d, d, d)
    for i in range(n):
        row = start[i]
        dd = 6 if hand[i] else 3
        rO = mv3(Rh, (p_OC[i, 0], p_OC[i, 1], p_OC[i, 2]))
        wr = cross3(w, rO)
        # the predicted reading: the bushing law between the hand's measured frame A and
        # the object's contact frame C of the state (its twist from v, w); a finger's
        # angular velocity is not measured (3 rows): taken as the object's, and its
        # rotational terms are zero
        RA = (R_contacts[i, 0, 0], R_contacts[i, 0, 1], R_contacts[i, 0, 2],
              R_contacts[i, 1, 0], R_contacts[i, 1, 1], R_contacts[i, 1, 2],
              R_contacts[i, 2, 0], R_contacts[i, 2, 1], R_contacts[i, 2, 2])
        RC = np.empty(9)  # R R_OC
        for a in range(3):
            for c in range(3):
                RC[3 * a + c] = Rh[3 * a] * R_OC[i, 0, c] + Rh[3 * a + 1] * R_OC[i, 1, c] \
                    + Rh[3 * a + 2] * R_OC[i, 2, c]
        R_AC = np.empty(9)  # RA^T RC
        for a in range(3):
            for c in range(3):
                R_AC[3 * a + c] = RA[a] * RC[c] + RA[3 + a] * RC[3 + c] + RA[6 + a] * RC[6 + c]
        dW = (p[0] + rO[0] - p_contacts[i, 0], p[1] + rO[1] - p_contacts[i, 1],
              p[2] + rO[2] - p_contacts[i, 2])
        vA = (xdot[row], xdot[row + 1], xdot[row + 2])
        wA = (xdot[row + 3], xdot[row + 4], xdot[row + 5]) if hand[i] else w
        wAd = cross3(wA, dW)
        vrel = (v[0] + wr[0] - vA[0] - wAd[0], v[1] + wr[1] - vA[1] - wAd[1],
                v[2] + wr[2] - vA[2] - wAd[2])
        wrel = (w[0] - wA[0], w[1] - wA[1], w[2] - wA[2])
        kt3, dt3 = (kt, kt, kt) if hand[i] else (0.0, 0.0, 0.0), \
            (dt, dt, dt) if hand[i] else (0.0, 0.0, 0.0)
        torque, force, code = bushing_force_on_A(
            (R_AC[0], R_AC[1], R_AC[2], R_AC[3], R_AC[4], R_AC[5], R_AC[6], R_AC[7], R_AC[8]),
            mtv3(RA, dW), mtv3(RA, wrel), mtv3(RA, vrel), kt3, dt3, k3, d3)
        if code != OK:
            return np.nan, np.nan, False
        fW = mv3(RA, force)
        tW = mv3(RA, torque)
        # the gate's bias direction: the springs' share of the predicted reading times the
        # stiffness's relative uncertainty (one factor for every bushing: one direction)
        for q in range(3):
            gate_b[row + q] = -s_k * k * dW[q]
        if hand[i]:
            rv = mv3(RA, log3((R_AC[0], R_AC[1], R_AC[2], R_AC[3], R_AC[4], R_AC[5],
                               R_AC[6], R_AC[7], R_AC[8])))
            for q in range(3):
                gate_b[row + 3 + q] = -s_k * kt * rv[q]
        for q in range(3):
            nu[row + q] = f[row + q] + fW[q]  # the object feels minus the force on A
        if hand[i]:
            for q in range(3):
                nu[row + 3 + q] = f[row + 3 + q] + tW[q]
        # H: the law's small-deflection limit (isotropic constants), f_i = k (p_i - p -
        # R p_OCi) + d (pdot_i - v - w x R p_OCi), t_i = k_t log(R_i R_OCi^T R^T) +
        # d_t (w_i - w): dh/d[dp; dth; dv; dw] = [-k I, k rO^x + d w^x rO^x, -d I, d rO^x]
        # and [0, -k_t I, 0, -d_t I] (its error: second order in the deflection)
        rx = (0.0, -rO[2], rO[1], rO[2], 0.0, -rO[0], -rO[1], rO[0], 0.0)
        wx = (0.0, -w[2], w[1], w[2], 0.0, -w[0], -w[1], w[0], 0.0)
        for a in range(3):
            H[row + a, a] = -k
            H[row + a, 6 + a] = -d
            for c in range(3):
                wxrx = wx[3 * a] * rx[c] + wx[3 * a + 1] * rx[3 + c] + wx[3 * a + 2] * rx[6 + c]
                H[row + a, 3 + c] = k * rx[3 * a + c] + d * wxrx
                H[row + a, 9 + c] = d * rx[3 * a + c]
        if hand[i]:
            for a in range(3):
                H[row + 3 + a, 3 + a] = -kt
                H[row + 3 + a, 9 + a] = -dt
        # the noise: F/T, and the hand velocity's through the damping
        for a in range(dd):
            ga = d if a < 3 else dt
            for c in range(a, dd):
                gc = d if c < 3 else dt
                t2 = 0.0
                for q in range(nv):
                    t2 += J[row + a, q] * J[row + c, q]
                t2 *= ga * gc * s_qd * s_qd
                Rm[row + a, row + c] = t2
                Rm[row + c, row + a] = t2
            Rm[row + a, row + a] += s[row + a] * s[row + a]
    # PHt = P[:, a] H^T (ERROR_SIZE x m), S = H P_aa H^T + R
    # (axpy over contiguous rows, vectorised; each entry's sum in the dot product's order)
    HT = np.ascontiguousarray(H.T)
    PHt = np.zeros((ERROR_SIZE, m))
    for r in range(ERROR_SIZE):
        for q in range(ACTIVE):
            a = P[r, q]
            for c in range(m):
                PHt[r, c] += a * HT[q, c]
    S = np.empty((m, m))
    for a in range(m):
        for c in range(a, m):
            S[a, c] = Rm[a, c]
        for q in range(ACTIVE):
            e = H[a, q]
            for c in range(a, m):
                S[a, c] += e * PHt[q, c]
        for c in range(a + 1, m):
            S[c, a] = S[a, c]
    nis, gate_nis, ok = kalman_correct(x, P, PHt, S, nu, x_out, P_out, wrench, gate_b)
    if not ok:
        return np.nan, np.nan, False
    return nis, gate_nis, True


@numba.njit(cache=True)
def wrench_jump_inflate(x, P, n, prm, po):
    """P += Gam Sig Gam^T in place: a jump of the external wrench n periods ago (F constant
    since), of prior covariance Sig = diag(jump_var) (mean zero), through the dynamics
    linearised over those periods (Gam = the dF columns: (n h)^2/2 M^-1 on [dp; dth],
    n h M^-1 on [dv; dw], I on dF; M the spatial inertia at x). Returns False where M is
    not positive definite."""
    mass = field(prm, po, FP_MASS)[0]
    h = n * field(prm, po, FP_H)[0]
    var = field(prm, po, FP_JUMP_VAR)
    M, _ = spatial_inertia_and_bias((x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8]),
                                    (x[15], x[16], x[17]), mass, field(prm, po, FP_P_OG),
                                    field(prm, po, FP_I_G).reshape((3, 3)),
                                    field(prm, po, FP_GRAVITY))
    L, ok = cholesky(M)
    if not ok:
        return False
    Minv = chol_inverse(L)
    Gam = np.zeros((ERROR_SIZE, 6))
    hh = 0.5 * h * h
    for r in range(6):
        for q in range(6):
            Gam[r, q] = hh * Minv[r, q]
            Gam[6 + r, q] = h * Minv[r, q]
        Gam[12 + r, r] = 1.0
    for i in range(ERROR_SIZE):
        for j in range(i, ERROR_SIZE):
            t = 0.0
            for q in range(6):
                t += Gam[i, q] * var[q] * Gam[j, q]
            P[i, j] += t
            if j != i:
                P[j, i] += t
    return True


@numba.njit(cache=True)
def wrench_jump_test(xf, xo, wrench, prm, po, D, C):
    """The wrench-jump test of one tick (object_filter.wrench_jump_test): the tick's
    correction of the wrench dF = K_F nu and its covariance K_F S K_F^T (wrench, from
    kalman_correct) join the discounted sums of the earlier ticks',

        D = lam D + dF,   C = lam^2 C + K_F S K_F^T,   lam = exp(-h / window),

    (into D, C). Where the filter's model holds the innovations are white, the ticks'
    corrections independent, and C is D's covariance: T = D^T C^-1 D is chi-square with
    6 degrees of freedom at every tick; a jump of F makes the corrections point one way
    and T grow. Returns T (NaN where C is not positive definite: no test)."""
    lam = field(prm, po, FP_JUMP_DECAY)[0]
    D0 = field(xf, xo, FS_JUMP_D)
    C0 = field(xf, xo, FS_JUMP_C).reshape((6, 6))
    for i in range(6):
        D[i] = lam * D0[i] + wrench[i, 0]
        for j in range(6):
            C[i, j] = lam * lam * C0[i, j] + wrench[i, 1 + j]
    L, ok = cholesky(C)
    if not ok:
        return np.nan
    y = chol_solve(L, D)
    t = 0.0
    for i in range(6):
        t += D[i] * y[i]
    return t


@numba.njit(cache=True)
def _finite_spd_diagonal(P, x):
    """P finite with a positive diagonal, and the state x finite."""
    for v in x:
        if not np.isfinite(v):
            return False
    for i in range(P.shape[0]):
        if not P[i, i] > 0.0 or not np.isfinite(P[i, i]):
            return False
        for j in range(P.shape[1]):
            if not np.isfinite(P[i, j]):
                return False
    return True


@numba.njit(cache=True, inline="always")  # as a call (16 arrays passed) 0.6 us a tick here
def _measurement_update(compliant, x, P, p_c, R_c, xdot, J, hand, p_OC, R_OC, f, prm, po,
                        x_post, P_post, wrench):
    """The tick's update with the grasp model of the parameters (compliant_update or the
    rigid update): (the gated NIS, ok)."""
    if compliant:
        _, nis, ok = compliant_update(x, P, p_c, R_c, xdot, J, hand, p_OC, R_OC, f, prm, po,
                                      x_post, P_post, wrench)
    else:
        _, nis, ok = update(x, P, p_c, R_c, xdot, J, hand, p_OC, R_OC, prm, po, x_post,
                            P_post, wrench)
    return nis, ok


@numba.njit(cache=True)
def object_filter_step(xf, xo, kin, ko, est, eo, f, hand, nv, p_OC, R_OC, prm, po,
                       xf_next, F_out):
    """One tick of the filter (module docstring): from its state xf (FILTER_STATE, offsets
    xo; the prior of this tick), the arm kinematics buffer and the hand wrenches f, with the
    grasp estimate est already holding the fit (19) (estimate_grasp): writes the posterior
    pose, quaternion and twist into est (its r, G, v_rel and w_rel stay the fit's: the
    geometry and relative motion of the measured contacts), the posterior external wrench
    into F_out, and the prior of the next tick into xf_next. Returns OK or FILTER_DIVERGED
    (xf_next's reason says why)."""
    n = hand.shape[0]
    _, m = contact_rows(hand)
    p_c = field(kin, ko, KIN_P).reshape((n, 3))
    R_c = field(kin, ko, KIN_R).reshape((n, 3, 3))
    J = field(kin, ko, KIN_J).reshape((m, nv))
    xdot = mv(J, field(kin, ko, KIN_V))
    P = field(xf, xo, FS_COV).reshape((ERROR_SIZE, ERROR_SIZE))
    x = np.empty(NOMINAL_SIZE)
    x_post = np.empty(NOMINAL_SIZE)
    P_post = np.empty((ERROR_SIZE, ERROR_SIZE))
    P_prior = np.empty((ERROR_SIZE, ERROR_SIZE))
    over = field(xf, xo, FS_OVER)[0]
    nis = 0.0
    ok = True
    if field(xf, xo, FS_STARTED)[0] < 0.5:
        # the first tick: the prior is the fit (19), (18) with the initial covariance, and
        # this tick's update follows (with the compliant model it moves the pose behind
        # the contacts the bushings hold deflected: the fit alone sits a sag off the
        # object)
        x[0:9] = field(est, eo, EST_R)
        x[9:12] = field(est, eo, EST_P)
        x[12:18] = field(est, eo, EST_YDOT)
        R_NO = field(est, eo, EST_R).reshape((3, 3))
        G = field(est, eo, EST_G).reshape((m, 6))
        x[18:24] = external_wrench(G, f, field(prm, po, FP_MASS)[0],
                                   mv(R_NO, field(prm, po, FP_P_OG)),
                                   field(prm, po, FP_GRAVITY))
        s0 = field(prm, po, FP_INIT)
        P_prior[:, :] = 0.0
        for k in range(ERROR_SIZE):
            P_prior[k, k] = s0[k] * s0[k]
    else:
        x[:] = xf[xo[2 * FS_R]:xo[2 * FS_F + 1]]
        P_prior[:, :] = P
    compliant = field(prm, po, FP_COMPLIANCE)[0] == GRASP_COMPLIANT
    wrench = np.zeros((6, 7))
    nis, ok = _measurement_update(compliant, x, P_prior, p_c, R_c, xdot, J, hand, p_OC, R_OC,
                                  f, prm, po, x_post, P_post, wrench)
    jumps = field(xf, xo, FS_JUMPS)[0]
    # the detections' count discounted over the gate's time (exp(-1 / gate_ticks) a tick)
    recent = field(xf, xo, FS_JUMPS_RECENT)[0] * np.exp(-1.0 / field(prm, po, FP_GATE_TICKS)[0])
    onset = field(xf, xo, FS_JUMP_N)[0] + 1.0
    threshold = field(prm, po, FP_JUMP_T)[0]
    D = np.zeros(6)
    C = np.zeros((6, 6))
    statistic = np.nan
    gate_nis = nis  # the gate tests the prior as predicted, before a jump's inflation
    if ok and threshold > 0.0:
        statistic = wrench_jump_test(xf, xo, wrench, prm, po, D, C)
        if not statistic > 6.0:  # at or below its mean: no jump under way
            onset = 0.0
        if statistic > threshold and wrench_jump_inflate(x, P_prior, max(onset, 1.0), prm, po):
            # a jump of the external wrench detected: the prior with the jump's covariance
            # (onset ticks ago), this tick's update again, the test's sums restarted
            jumps += 1.0
            recent += 1.0
            onset = 0.0
            D[:] = 0.0
            C[:, :] = 0.0
            nis, ok = _measurement_update(compliant, x, P_prior, p_c, R_c, xdot, J, hand,
                                          p_OC, R_OC, f, prm, po, x_post, P_post, wrench)
    if not ok:
        x_post[:] = x
        P_post[:, :] = P_prior
    else:
        over = over + 1.0 if gate_nis > field(prm, po, FP_GATE)[0] else 0.0
        nis = gate_nis
    field(est, eo, EST_R)[:] = x_post[0:9]
    field(est, eo, EST_P)[:] = x_post[9:12]
    rotation_to_quaternion_into(x_post[0:9].reshape((3, 3)), field(est, eo, EST_QUAT))
    field(est, eo, EST_YDOT)[:] = x_post[12:18]
    F_out[:] = x_post[18:24]
    x_next = xf_next[xo[2 * FS_R]:xo[2 * FS_F + 1]]
    P_next = field(xf_next, xo, FS_COV).reshape((ERROR_SIZE, ERROR_SIZE))
    reason = DIVERGED_NONE
    if ok and _finite_spd_diagonal(P_post, x_post):
        predict(x_post, P_post, f, p_c, hand, prm, po, x_next, P_next)
        if not _finite_spd_diagonal(P_next, x_next):
            reason = DIVERGED_COVARIANCE
    else:
        reason = DIVERGED_COVARIANCE
        x_next[:] = x_post
        P_next[:, :] = P_post
    if reason == DIVERGED_NONE and over >= field(prm, po, FP_GATE_TICKS)[0]:
        reason = DIVERGED_GATE
    if reason == DIVERGED_NONE and threshold > 0.0 and recent > field(prm, po, FP_JUMP_LIMIT)[0]:
        reason = DIVERGED_JUMPS  # jump after jump: measurements the model does not hold
    field(xf_next, xo, FS_STARTED)[0] = 1.0
    field(xf_next, xo, FS_OVER)[0] = over
    field(xf_next, xo, FS_NIS)[0] = nis
    field(xf_next, xo, FS_REASON)[0] = reason
    field(xf_next, xo, FS_JUMP_D)[:] = D
    field(xf_next, xo, FS_JUMP_C)[:] = C.ravel()
    field(xf_next, xo, FS_JUMP_T)[0] = statistic
    field(xf_next, xo, FS_JUMP_N)[0] = onset
    field(xf_next, xo, FS_JUMPS)[0] = jumps
    field(xf_next, xo, FS_JUMPS_RECENT)[0] = recent
    return OK if reason == DIVERGED_NONE else FILTER_DIVERGED
