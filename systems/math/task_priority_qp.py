"""The task-priority QP: the paper's two impedance tasks as a strict hierarchy of two QPs over
the joint accelerations, with the torque limits, joint-limit avoidance and (for point
contacts) friction cones as hard constraints. Plain functions; the solver is called through
`solve_qp` (DAQP, chosen by measurement: docs/controllers.md).

The tasks are the paper's, built by the same compiled functions the law (20)-(22) uses
(`task_terms`, i.e. math.impedance.object_task_terms, the law's own first half: eqs.
(18)/(19) estimates in, (22a), (22b), h of (3)-(4) with the squeeze's a_rel of (15), the
closed-chain J~, (E Jdot) qdot and G~ of (10) from math.annihilator.closed_chain_terms):

    primary     J~ qdd = rhs,   rhs = G~ ydd* + h~ - (E Jdot) qdot             (11), (21)
    secondary   qdd = qdd_ns*                                                   (22b)
    dynamics    tau = M qdd + c - tau_f,   tau_f = -J^T f                       (16), (20)

The torque is affine in qdd (the equality (20) with the measured f substituted), so the QPs
are over qdd alone and every torque bound is a row of M qdd: this is the QP over (qdd, tau)
with its equality eliminated, the same problem with half the variables.

    QP1:  min_qdd  1/2 |J~ qdd - rhs|^2 + 1/2 eps qdd^T W qdd
          s.t.     tau_lo - b <= M qdd <= tau_hi - b,   b = c - tau_f           (torque)
                   qdd_lo <= qdd <= qdd_hi                                      (joint limits)
    QP2:  min_qdd  1/2 (qdd - qdd_ns*)^T W (qdd - qdd_ns*)
          s.t.     J~ qdd = J~ qdd_1                                            (keeps QP1's
                   the same torque and joint-limit rows                          optimal task)

QP1's optimal set is {qdd feasible : J~ qdd = J~ qdd_1} (its objective is strictly convex in
J~ qdd), so QP2's equality keeps the primary task's optimal residual exactly: the secondary
task never changes J~ qdd (the strict hierarchy of TSID / mc_rtc's cascade). W = I for the
paper's plain projector, W = M for the inertia-weighted one; eps = max(primary_damping^2,
EPS_MIN). With no constraint active the cascade is eq. (21) exactly: QP1 gives the damped
least-squares J^# rhs ((J^T J + eps W)^-1 J^T rhs = W^-1 J^T (J W^-1 J^T + eps I)^-1 rhs),
QP2 adds the W-orthogonal projection N_j qdd_ns* (tests/test_task_priority_qp.py checks both
against math.impedance.impedance_control).

Joint-limit avoidance (TSID's position bounds as acceleration bounds): over a horizon T the
position q + v T + qdd T^2 / 2 stays within [lower + margin, upper - margin] on the joints
that have limits.

Friction cones (point contacts): the planned contact forces f_c (3 per finger, ON the object)
solve the force-distribution QP

    QPf:  min_fc  1/2 |P f_c - f*|^2 + 1/2 w |f_c - f|^2
          s.t.     G^T f_c = G^T f                    (the measured net wrench on the object)
                   |t_k . f_ci| <= mu / sqrt(2) (n_i . f_ci)   k = 1, 2 (linearised pyramid,
                   n_i . f_ci >= f_n,min                        inscribed in the cone)

with P f_c the pair interaction forces (15) and f* their targets. It is independent of qdd
(the torque (20) uses the measured f), so it is solved before QP1 in the same tick; its
interaction forces P f_c are the squeeze targets the squeeze servo (15) tracks (they rise
above f* where the cones bind). n_i: the inward unit vector from contact i to the contacts'
centroid (the fingertip normal of a sphere grasp); t_1, t_2 complete the frame. QPf is
solved in closed form where that is its optimum (active_set_solution: the KKT system for a
guessed active set, accepted only when the KKT conditions hold), the solver otherwise.

Fallbacks (counted per tick, QP_* codes below): QP1 infeasible with the joint-limit bounds:
solved again without them (QP_RELAXED); QP2 failed: qdd_1 (QP_SECONDARY_FAILED); QP1 failed
even so: the paper's law with its torque priority scaling (QP_FALLBACK, the caller's);
QPf failed: the targets f* unchanged (QP_FRICTION_FAILED).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from systems.math.grasp import contact_rows
from systems.math.impedance import object_task_terms, task_priority_accelerations
from systems.math.layout import EST_G, EST_P, EST_r, KIN_C, KIN_M, KIN_Q, KIN_V, field
from systems.math.small_linalg import chol_solve, chol_solve_rows, cholesky, mm, mtv, mv
from systems.math.squeeze import squeeze_accelerations
from systems.math.status import OK

EPS_MIN = 1e-8  # QP1's smallest regulariser (rad^-2: the damped least squares' lambda^2)
# QPf's smallest normal force f_n,min (N) and its weight w on |f_c - f|^2 (w keeps QPf
# strictly convex where P leaves directions free; small, so the interaction forces rule).
F_N_MIN = 0.1
DISTRIBUTION_WEIGHT = 1e-6
INF = 1e30  # DAQP's "no bound"
# The torque_saturated codes of the QP (beside math.impedance's SAT_* 0-4): a torque bound
# active at the solution, then the fallbacks, the most severe of a tick reported.
QP_TORQUE_BOUND, QP_RELAXED, QP_SECONDARY_FAILED, QP_FALLBACK, QP_FRICTION_FAILED = (
    5, 6, 7, 8, 9)
QP_CODE_NAMES = {QP_TORQUE_BOUND: "torque_bound_active", QP_RELAXED: "joint_limits_relaxed",
                 QP_SECONDARY_FAILED: "secondary_failed", QP_FALLBACK: "fallback_to_paper",
                 QP_FRICTION_FAILED: "friction_qp_failed"}


@numba.njit(cache=True)
def task_terms(kin, kin_offsets, est, est_offsets, hand, nv, F, f, a_rel, alpha_rel,
               pose_des, q_des, M_o_inv, F_star, B_o, K_o, SpS, S_perp, B_j, K_j, M_j_inv,
               has_M_j, mode):
    """The paper's tasks at one sample in the QP's terms: math.impedance.object_task_terms
    (the law's own first half: (22a), (22b), h, J~, rhs of (21)) with M and the torque's
    bias b = c - tau_f of (20). Returns (J~, rhs, qdd_ns*, M, b, L_M, ydd*, dy, status),
    L_M the Cholesky factor of M."""
    Jh, rhs, qdd_ns, L_M, tau_f, ydd, dy, status = object_task_terms(
        kin, kin_offsets, est, est_offsets, hand, nv, F, f, a_rel, alpha_rel, pose_des,
        q_des, M_o_inv, F_star, B_o, K_o, SpS, S_perp, B_j, K_j, M_j_inv, has_M_j, mode)
    M = field(kin, kin_offsets, KIN_M).reshape((nv, nv)).copy()
    b = np.zeros(nv)
    if status == OK:
        b = field(kin, kin_offsets, KIN_C) - tau_f
    return Jh, rhs, qdd_ns, M, b, L_M, ydd, dy, status


@numba.njit(cache=True)
def joint_limit_bounds(q, v, lower, upper, horizon_s, margin):
    """(qdd_lo, qdd_hi): the accelerations that keep q + v T + qdd T^2 / 2 within
    [lower + margin, upper - margin] over the horizon T (-+INF where a joint has no limit;
    lo <= hi always: beyond a limit both push back)."""
    nv = q.shape[0]
    T2 = 0.5 * horizon_s * horizon_s
    lo = np.full(nv, -INF)
    hi = np.full(nv, INF)
    for i in range(nv):
        pred = q[i] + v[i] * horizon_s
        if np.isfinite(lower[i]):
            lo[i] = (lower[i] + margin - pred) / T2
        if np.isfinite(upper[i]):
            hi[i] = (upper[i] - margin - pred) / T2
        if lo[i] > hi[i]:
            lo[i], hi[i] = hi[i], lo[i]
    return lo, hi


@numba.njit(cache=True)
def primary_problem(Jh, rhs, M, b, W, eps, tau_lo, tau_hi, has_limit, qdd_lo, qdd_hi):
    """QP1 in solve_qp's form: (H, g, A, lo, hi) with H = J~^T J~ + eps W, g = -J~^T rhs,
    the simple bounds qdd_lo <= qdd <= qdd_hi first, then (with limits) the torque rows
    tau_lo - b <= M qdd <= tau_hi - b of every joint (+-INF where a joint has none)."""
    nv = M.shape[0]
    H = Jh.T @ Jh + eps * W
    g = -(Jh.T @ rhs)
    rows = nv if has_limit else 0
    A = np.zeros((rows, nv))
    lo = np.empty(nv + rows)
    hi = np.empty(nv + rows)
    lo[:nv] = qdd_lo
    hi[:nv] = qdd_hi
    for i in range(rows):
        A[i] = M[i]
        lo[nv + i] = tau_lo[i] - b[i] if np.isfinite(tau_lo[i]) else -INF
        hi[nv + i] = tau_hi[i] - b[i] if np.isfinite(tau_hi[i]) else INF
    return H, g, A, lo, hi


@numba.njit(cache=True)
def secondary_problem(Jh, qdd1, W, qdd_ns, A, lo, hi):
    """QP2 in solve_qp's form: (H, g, A2, lo2, hi2) with H = W, g = -W qdd_ns*, QP1's
    simple bounds, then the equalities J~ qdd = J~ qdd_1, then QP1's rows."""
    nv = W.shape[0]
    p = Jh.shape[0]
    t1 = Jh @ qdd1
    A2 = np.empty((p + A.shape[0], nv))
    A2[:p] = Jh
    A2[p:] = A
    lo2 = np.empty(lo.shape[0] + p)
    hi2 = np.empty(lo.shape[0] + p)
    lo2[:nv] = lo[:nv]
    hi2[:nv] = hi[:nv]
    lo2[nv:nv + p] = t1
    hi2[nv:nv + p] = t1
    lo2[nv + p:] = lo[nv:]
    hi2[nv + p:] = hi[nv:]
    return W.copy(), -(W @ qdd_ns), A2, lo2, hi2


@numba.njit(cache=True)
def _feasible(qdd, M, b, tau_lo, tau_hi, qdd_lo, qdd_hi):
    tau = mv(M, qdd) + b  # small_linalg's loop: BLAS's call costs more at nv = 14
    for i in range(qdd.shape[0]):
        if qdd[i] < qdd_lo[i] or qdd[i] > qdd_hi[i] or tau[i] < tau_lo[i] or tau[i] > tau_hi[i]:
            return False
    return True


@numba.njit(cache=True)
def unconstrained_cascade(Jh, rhs, qdd_ns, L_M, M, b, weighted, eps, tau_lo, tau_hi, qdd_lo,
                          qdd_hi):
    """(qdd, solved): the cascade in closed form when no constraint binds. QP1's
    unconstrained optimum is the damped least squares J^#_eps rhs and QP2's is
    J^#_eps rhs + N qdd_ns*, eq. (21) (both from one factorisation:
    math.impedance.task_priority_accelerations, W = M for `weighted`, L_M the Cholesky
    factor of M); when both satisfy every bound they are the QPs' optima (the KKT
    conditions hold with zero multipliers), so no solver is called. solved False: a bound
    would bind, solve the QPs."""
    qdd1, qdd = task_priority_accelerations(Jh, L_M, weighted, rhs, qdd_ns, eps)
    if not _feasible(qdd1, M, b, tau_lo, tau_hi, qdd_lo, qdd_hi):
        return qdd1, False
    return qdd, _feasible(qdd, M, b, tau_lo, tau_hi, qdd_lo, qdd_hi)


@numba.njit(cache=True)
def cone_shifted_squeeze(est, est_offsets, hand, a_rel, extra, gain):
    """a_rel (n, 3) of (15) with the friction cones' extra squeeze: each pair's planned
    interaction force above its target (extra, pairs) adds gain * extra along u_ij
    (squeeze_shift); a_rel itself where nothing is extra."""
    for k in range(extra.shape[0]):
        if extra[k] != 0.0:
            return a_rel + squeeze_shift(est, est_offsets, hand, gain * extra)
    return a_rel.copy()


# qp_tick's force-distribution outcome (its 4th result): planned by the closed form
# (planned_interaction), or given by the caller; the caller must solve QPf (neither active
# set guess was its optimum); >= 0: that contact has no inward normal.
PLANNED_OK, PLANNED_NEEDS_SOLVER = -2, -1


@numba.njit(cache=True)
def qp_tick(kin, kin_offsets, est, est_offsets, hand, nv, F, f, a_rel, alpha_rel, pose_des,
            q_des, M_o_inv, F_star, B_o, K_o, SpS, S_perp, B_j, K_j, M_j_inv, has_M_j, mode,
            weighted, eps, tau_lo, tau_hi, joint_lower, joint_upper, horizon_s, margin,
            target, planned_given, cone_k, guess, squeeze_gain, out, active_out):
    """One tick's compiled part in one call (numba's call overhead grows with every
    argument and every returned array, about 1 us each, so the tick makes one call with
    few results):

    1. the squeeze targets after the friction cones: `planned_given` (then out's planned
       slice holds them), else planned_interaction (cone_k = mu / sqrt(2), `guess` the
       last tick's active rows of QPf; active_out gets this tick's);
    2. a_rel (n, 3) of (15) shifted by the cones' extra squeeze (cone_shifted_squeeze);
    3. task_terms, the joint-limit bounds and the closed-form cascade
       (unconstrained_cascade) with its torque (joint_torque_within).

    out = [tau (nv); qdd (nv); the shifted a_rel (3n); the planned f_ij (pairs)]. Returns
    (solved, active, status, planned): solved False when a bound binds (then solve the
    QPs: qp_problem_terms with the shifted a_rel gives their data); planned PLANNED_OK,
    or PLANNED_NEEDS_SOLVER / a contact index (then nothing else was computed: solve QPf,
    write its f_ij into out and call again with planned_given)."""
    npairs = target.shape[0]
    p0 = 2 * nv + a_rel.size
    if not planned_given:
        planned, solved_f, active_f, bad = planned_interaction(
            est, est_offsets, hand, f, target, cone_k, F_N_MIN, DISTRIBUTION_WEIGHT, guess)
        if bad >= 0:
            return False, False, OK, bad
        if not solved_f:
            return False, False, OK, PLANNED_NEEDS_SOLVER
        out[p0:p0 + npairs] = planned
        active_out[:] = active_f
    a_c = cone_shifted_squeeze(est, est_offsets, hand, a_rel,
                               out[p0:p0 + npairs] - target, squeeze_gain)
    out[2 * nv:p0] = a_c.ravel()
    Jh, rhs, qdd_ns, M, b, L_M, _, _, status = task_terms(
        kin, kin_offsets, est, est_offsets, hand, nv, F, f, a_c, alpha_rel, pose_des,
        q_des, M_o_inv, F_star, B_o, K_o, SpS, S_perp, B_j, K_j, M_j_inv, has_M_j, mode)
    if status != OK:
        return False, False, status, PLANNED_OK
    qdd_lo, qdd_hi = joint_limit_bounds(field(kin, kin_offsets, KIN_Q),
                                        field(kin, kin_offsets, KIN_V), joint_lower,
                                        joint_upper, horizon_s, margin)
    qdd, solved = unconstrained_cascade(Jh, rhs, qdd_ns, L_M, M, b, weighted, eps, tau_lo,
                                        tau_hi, qdd_lo, qdd_hi)
    active = False
    if solved:
        tau, active = joint_torque_within(M, qdd, b, tau_lo, tau_hi)
        out[:nv] = tau
        out[nv:2 * nv] = qdd
    return solved, active, OK, PLANNED_OK


@numba.njit(cache=True)
def qp_problem_terms(kin, kin_offsets, est, est_offsets, hand, nv, F, f, a_rel, alpha_rel,
                     pose_des, q_des, M_o_inv, F_star, B_o, K_o, SpS, S_perp, B_j, K_j,
                     M_j_inv, has_M_j, mode, joint_lower, joint_upper, horizon_s, margin):
    """The cascade's data where a bound binds (qp_tick's solved False): (J~, rhs, qdd_ns*,
    M, b, qdd_lo, qdd_hi, status), from task_terms and joint_limit_bounds (a_rel: the
    shifted one qp_tick wrote)."""
    Jh, rhs, qdd_ns, M, b, _, _, _, status = task_terms(
        kin, kin_offsets, est, est_offsets, hand, nv, F, f, a_rel, alpha_rel, pose_des,
        q_des, M_o_inv, F_star, B_o, K_o, SpS, S_perp, B_j, K_j, M_j_inv, has_M_j, mode)
    qdd_lo, qdd_hi = joint_limit_bounds(field(kin, kin_offsets, KIN_Q),
                                        field(kin, kin_offsets, KIN_V), joint_lower,
                                        joint_upper, horizon_s, margin)
    return Jh, rhs, qdd_ns, M, b, qdd_lo, qdd_hi, status


_SENSE_CACHE: dict = {}


def _sense(n_rows, n_bounds, n_eq):
    key = (n_rows, n_bounds, n_eq)
    sense = _SENSE_CACHE.get(key)
    if sense is None:
        sense = np.zeros(n_rows, dtype=np.int32)
        sense[n_bounds:n_bounds + n_eq] = 5
        _SENSE_CACHE[key] = sense
    return sense.copy()  # DAQP writes the active set into it


def solve_qp(H, g, A, lo, hi, n_bounds, n_eq=0, solver="daqp", warm=None):
    """min 1/2 x^T H x + g^T x  s.t. lo[:n_bounds] <= x[:n_bounds] <= hi[:n_bounds] (simple
    bounds on the first variables) and lo[n_bounds:] <= A x <= hi[n_bounds:], the first n_eq
    rows of A equalities (lo = hi); +-INF: no bound. Returns (x, ok, active): active the
    rows (bounds, then A's) with a nonzero multiplier at the solution. `warm`: such a
    boolean array of a previous solve (DAQP's warm start: its active set the initial guess;
    the solution is the same, unique optimum, only found in fewer iterations). `solver`:
    "daqp" (the controller's), "quadprog" (a second, independent solver for the tests and
    the benchmark; no warm start)."""
    if solver == "daqp":
        import daqp

        sense = _sense(lo.shape[0], n_bounds, n_eq)
        if warm is not None and warm.shape[0] == sense.shape[0]:
            sense[warm & (sense == 0)] = 1
        x, _, flag, info = daqp.solve(H, g, A, hi, lo, sense)
        return np.asarray(x), flag == 1, info["lam"] != 0.0
    if solver == "quadprog":
        import quadprog

        # Equalities eliminated first (x = x0 + Z z, Z a basis of their null space, from
        # the SVD): quadprog (Goldfarb-Idnani) needs linearly independent active rows,
        # which equalities beside active bounds at a vertex are not.
        nx = H.shape[0]
        Aall = np.vstack([np.eye(nx)[:n_bounds], A])
        x0, Z = np.zeros(nx), np.eye(nx)
        if n_eq:
            Aeq = Aall[n_bounds:n_bounds + n_eq]
            x0 = np.linalg.lstsq(Aeq, lo[n_bounds:n_bounds + n_eq], rcond=None)[0]
            _, sv, Vt = np.linalg.svd(Aeq)
            rank = int(np.sum(sv > 1e-10 * sv[0]))
            Z = Vt[rank:].T
        ineq = [k for k in range(lo.shape[0]) if not n_bounds <= k < n_bounds + n_eq]
        rows, rhs = [], []
        for k in ineq:
            a, off = Aall[k] @ Z, Aall[k] @ x0
            if hi[k] < INF:
                rows.append(-a)
                rhs.append(off - hi[k])
            if lo[k] > -INF:
                rows.append(a)
                rhs.append(lo[k] - off)
        Hz = Z.T @ H @ Z
        gz = Z.T @ (g + H @ x0)
        C = np.array(rows).reshape(-1, Z.shape[1])
        try:
            z = quadprog.solve_qp(np.ascontiguousarray(Hz), -gz, np.ascontiguousarray(C.T),
                                  np.array(rhs, float), 0)[0]
        except ValueError:  # quadprog: "constraints are inconsistent, no solution"
            return np.zeros(nx), False, np.zeros(lo.shape[0], bool)
        return x0 + Z @ z, True, None
    raise ValueError(f"solve_qp: unknown solver {solver!r}; expected 'daqp' or 'quadprog'")


def cascade(Jh, rhs, qdd_ns, M, b, W, eps, tau_lo, tau_hi, qdd_lo, qdd_hi, solver="daqp",
            warm=None, fast=False, W_is_M=False):
    """The two QPs of the module docstring. Returns (qdd, qdd_1, code, active): code 0
    (solved), or QP_RELAXED, QP_SECONDARY_FAILED, QP_FALLBACK (QP1 failed: qdd None);
    active: both QPs' active sets (solve_qp), which `warm` takes back the next tick.
    tau_lo, tau_hi: +-inf where a joint has no limit. `fast`: first the closed form
    (unconstrained_cascade; W must then be M if W_is_M, else I), the solver only where a
    bound binds (qdd_1 is then not formed: None)."""
    w1, w2 = (None, None) if warm is None else warm
    nv = M.shape[0]
    if fast:
        L_M, ok = cholesky(M)
        qdd, solved = (unconstrained_cascade(Jh, rhs, qdd_ns, L_M, M, b, W_is_M, float(eps),
                                             tau_lo, tau_hi, qdd_lo, qdd_hi)
                       if ok else (None, False))
        if solved:
            return qdd, None, 0, warm
    has_limit = bool(np.any(np.isfinite(tau_lo)) or np.any(np.isfinite(tau_hi)))
    H1, g1, A, lo, hi = primary_problem(Jh, rhs, M, b, W, float(eps), tau_lo, tau_hi,
                                        has_limit, qdd_lo, qdd_hi)
    code = 0
    qdd1, ok, act1 = solve_qp(H1, g1, A, lo, hi, nv, 0, solver, w1)
    if not ok:
        code = QP_RELAXED
        lo[:nv] = -INF
        hi[:nv] = INF
        qdd1, ok, act1 = solve_qp(H1, g1, A, lo, hi, nv, 0, solver)
        if not ok:
            return None, None, QP_FALLBACK, None
    H2, g2, A2, lo2, hi2 = secondary_problem(Jh, qdd1, W, qdd_ns, A, lo, hi)
    qdd2, ok, act2 = solve_qp(H2, g2, A2, lo2, hi2, nv, Jh.shape[0], solver, w2)
    if not ok:
        return qdd1, qdd1, QP_SECONDARY_FAILED, (act1, None)
    return qdd2, qdd1, code, (act1, act2)


@numba.njit(cache=True)
def joint_torque_within(M, qdd, b, tau_lo, tau_hi):
    """tau = M qdd + b (eq. 20), within its bounds (the QP keeps them to its tolerance,
    1e-6 relative; this removes the rounding so the limits hold exactly). Returns (tau, any
    bound active)."""
    tau = mv(M, qdd) + b
    active = False
    for i in range(tau.shape[0]):
        tau[i] = min(max(tau[i], tau_lo[i]), tau_hi[i])
        tol = 1e-6 * max(1.0, abs(tau[i]))
        if tau[i] >= tau_hi[i] - tol or tau[i] <= tau_lo[i] + tol:
            active = True
    return tau, active


# --- friction cones (point contacts) -------------------------------------------------

@numba.njit(cache=True)
def _contact_frames(p, out):
    """Fills out (n, 3, 3) with rows [n; t1; t2]; returns the index of a contact at the
    centroid (no inward normal), or -1."""
    n = p.shape[0]
    c = np.zeros(3)
    for i in range(n):
        c += p[i]
    c /= n
    for i in range(n):
        nrm = c - p[i]
        length = np.sqrt(nrm[0] ** 2 + nrm[1] ** 2 + nrm[2] ** 2)
        if not length > 1e-9:
            return i
        nrm = nrm / length
        a = np.array([1.0, 0.0, 0.0]) if abs(nrm[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        t1 = np.cross(nrm, a)
        t1 /= np.sqrt(t1[0] ** 2 + t1[1] ** 2 + t1[2] ** 2)
        out[i, 0] = nrm
        out[i, 1] = t1
        out[i, 2] = np.cross(nrm, t1)
    return -1


def contact_frames(p):
    """Per contact (n x 3 points p) the inward unit normal n_i (toward the centroid) and two
    tangents t_1, t_2: an (n, 3, 3) array of rows [n; t1; t2]."""
    p = np.ascontiguousarray(p, float)
    out = np.empty((p.shape[0], 3, 3))
    bad = _contact_frames(p, out)
    if bad >= 0:
        raise ValueError(f"contact_frames: contact {bad + 1} at {p[bad].tolist()} is at the "
                         "contacts' centroid; no inward normal")
    return out


@numba.njit(cache=True)
def _pyramid_rows(frames, k, f_n_min):
    n = frames.shape[0]
    A = np.zeros((5 * n, 3 * n))
    lo = np.zeros(5 * n)
    for i in range(n):
        nrm = frames[i, 0]
        for c in range(3):
            A[5 * i, 3 * i + c] = nrm[c]
        lo[5 * i] = f_n_min
        for j in range(4):
            t = frames[i, 1 + j // 2]
            sign = 1.0 if j % 2 == 0 else -1.0
            for c in range(3):
                A[5 * i + 1 + j, 3 * i + c] = k * nrm[c] - sign * t[c]
    return A, lo


def pyramid_rows(frames, mu, f_n_min=0.0):
    """(A, lo) of the linearised friction pyramids A f_c >= lo, 5 rows per contact:
    n.f >= f_n_min and +-t_k.f <= mu/sqrt(2) n.f (the pyramid inscribed in the cone
    |f_t| <= mu n.f, so every force it allows is inside the cone)."""
    if not (np.isfinite(mu) and mu > 0):
        raise ValueError(f"pyramid_rows: friction coefficient mu = {mu!r}; expected a "
                         "finite number > 0")
    return _pyramid_rows(np.ascontiguousarray(frames, float), mu / math.sqrt(2.0),
                         float(f_n_min))


def cone_violation(f_lin, frames, mu):
    """The largest amount by which the forces f_lin (n x 3, ON the object) leave their
    friction cones |f_t| <= mu f_n (N; <= 0 inside), the exact cone, not the pyramid."""
    worst = -np.inf
    for i in range(frames.shape[0]):
        fn = frames[i, 0] @ f_lin[i]
        ft = math.hypot(frames[i, 1] @ f_lin[i], frames[i, 2] @ f_lin[i])
        worst = max(worst, ft - mu * fn)
    return float(worst)


@numba.njit(cache=True)
def pair_matrix(p):
    """P (pairs x 3n): P f = the interaction forces (15) f_ij = (f_i - f_j) . u_ij of the
    contacts' linear forces stacked, u_ij from contact i to j (closed_chain.contact_pairs
    order)."""
    n = p.shape[0]
    P = np.zeros((n * (n - 1) // 2, 3 * n))
    k = 0
    for i in range(n):
        for j in range(i + 1, n):
            u = p[j] - p[i]
            u = u / np.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2)
            P[k, 3 * i:3 * i + 3] = u
            P[k, 3 * j:3 * j + 3] = -u
            k += 1
    return P


@numba.njit(cache=True)
def distribution_problem(G, f, P, targets, A_c, lo_c, weight):
    """QPf in solve_qp's form: (H, g, A, lo, hi), the equalities G^T f_c = G^T f first."""
    nx = f.shape[0]
    # small_linalg's loops, not BLAS: at these sizes (9 forces) a BLAS call's overhead is
    # more than its arithmetic, and this runs every tick
    H = mm(P.T.copy(), P) + weight * np.eye(nx)
    g = -mtv(P, targets) - weight * f
    GT = G.T.copy()
    w = mv(GT, f)
    A = np.empty((GT.shape[0] + A_c.shape[0], nx))
    A[:GT.shape[0]] = GT
    A[GT.shape[0]:] = A_c
    lo = np.empty(A.shape[0])
    hi = np.full(A.shape[0], INF)
    lo[:GT.shape[0]] = w
    hi[:GT.shape[0]] = w
    lo[GT.shape[0]:] = lo_c
    return H, g, A, lo, hi


@numba.njit(cache=True)
def distribution_terms(est, est_offsets, hand, f, targets, k, f_n_min, weight):
    """QPf of one tick from the grasp estimate: (H, g, A, lo, hi, P, bad), A's first 6
    rows the equalities G^T f_c = G^T f, then 5 pyramid rows per contact (>= lo); P the
    pair matrix (pair_matrix) of the estimated contact points; bad >= 0: that contact is at
    the centroid (no inward normal; the other results are then placeholders).
    k = mu / sqrt(2)."""
    n = hand.shape[0]
    _, m = contact_rows(hand)
    p = field(est, est_offsets, EST_r).reshape((n, 3)) + field(est, est_offsets, EST_P)
    G = field(est, est_offsets, EST_G).reshape((m, 6))
    frames = np.empty((n, 3, 3))
    bad = _contact_frames(p, frames)
    nx = f.shape[0]
    if bad >= 0:
        z = np.zeros((0, nx))
        return (np.eye(nx), np.zeros(nx), z, np.zeros(0), np.zeros(0),
                np.zeros((n * (n - 1) // 2, nx)), bad)
    A_c, lo_c = _pyramid_rows(frames, k, f_n_min)
    P = pair_matrix(p)
    H, g, A, lo, hi = distribution_problem(G, f, P, targets, A_c, lo_c, weight)
    return H, g, A, lo, hi, P, -1


@numba.njit(cache=True)
def active_set_solution(H, g, A, lo, n_eq, active):
    """(x, ok): the optimum of min 1/2 x^T H x + g^T x s.t. A[:n_eq] x = lo[:n_eq] and
    A[k] x >= lo[k] (k >= n_eq) if the inequality rows `active` (bool, one per row of A)
    are the ones that bind there: x solves the KKT system with those rows held as
    equalities (H positive definite: x = H^-1 (C^T mu - g), C H^-1 C^T mu = lo_C + C H^-1
    g), and ok says the KKT conditions hold, i.e. every other row is satisfied and the
    active rows' multipliers are >= 0; then x is the QP's unique optimum and no solver is
    needed. ok False (a wrong guess, or dependent active rows): call the solver."""
    nx = H.shape[0]
    L_H, ok = cholesky(H)
    if not ok:
        return np.zeros(nx), False
    rows = np.empty(A.shape[0], np.int64)
    nr = 0
    for i in range(A.shape[0]):
        if i < n_eq or active[i]:
            rows[nr] = i
            nr += 1
    C = np.empty((nr, nx))
    d = np.empty(nr)
    for r in range(nr):
        C[r] = A[rows[r]]
        d[r] = lo[rows[r]]
    Hig = chol_solve(L_H, g)
    HiCt = chol_solve_rows(L_H, C)
    L_S, ok = cholesky(mm(C, HiCt))
    if not ok:
        return np.zeros(nx), False
    mu = chol_solve(L_S, d + mv(C, Hig))
    x = mv(HiCt, mu) - Hig
    for r in range(nr):
        if rows[r] >= n_eq and mu[r] < 0.0:
            return x, False
    c = mv(A, x)
    for i in range(n_eq, A.shape[0]):
        if not active[i] and c[i] < lo[i]:
            return x, False
    return x, True


@numba.njit(cache=True)
def planned_interaction(est, est_offsets, hand, f, targets, k, f_n_min, weight, guess):
    """The squeeze targets after the friction cones, without a solver where possible:
    QPf (distribution_terms) solved by active_set_solution for the active set `guess`
    (bool over QPf's rows: the last tick's, a hint), then for no active row; (planned,
    solved, active, bad) with planned = max(P f_c, f*) per pair (never below the
    targets), active the rows that bound, solved False: neither guess was the optimum
    (call the solver on distribution_terms' QP), bad >= 0: that contact has no normal."""
    H, g, A, lo, hi, P, bad = distribution_terms(est, est_offsets, hand, f, targets, k,
                                                 f_n_min, weight)
    active = np.zeros(A.shape[0], np.bool_)
    if bad >= 0:
        return targets.copy(), False, active, bad
    n_eq = 6
    x, ok = np.zeros(0), False
    if guess.shape[0] == A.shape[0]:
        any_active = False
        for i in range(n_eq, A.shape[0]):
            any_active = any_active or guess[i]
        if any_active:
            x, ok = active_set_solution(H, g, A, lo, n_eq, guess)
            if ok:
                active[:] = guess
                active[:n_eq] = False
    if not ok:
        x, ok = active_set_solution(H, g, A, lo, n_eq, active)
    if not ok:
        return targets.copy(), False, active, -1
    return np.maximum(mv(P, x), targets), True, active, -1


@numba.njit(cache=True)
def squeeze_shift(est, est_offsets, hand, gain):
    """The change of a_rel (n, 3) of (15) for pair gains `gain`: each pair's gain pushes i
    along u_ij and j against it (math.squeeze.squeeze_accelerations), u_ij from the
    estimated contact points."""
    n = hand.shape[0]
    p = field(est, est_offsets, EST_r).reshape((n, 3)) + field(est, est_offsets, EST_P)
    u = np.zeros((n * (n - 1) // 2, 3))
    k = 0
    for i in range(n):
        for j in range(i + 1, n):
            d = p[j] - p[i]
            u[k] = d / np.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
            k += 1
    return squeeze_accelerations(u, gain, n)


def force_distribution(G, f, p, targets, mu, weight=DISTRIBUTION_WEIGHT, f_n_min=F_N_MIN,
                       solver="daqp"):
    """QPf of the module docstring for point contacts: (f_c, ok), the planned forces ON the
    object (3n), within the friction pyramids, with the measured net wrench G^T f and
    their interaction forces as near the targets as the cones allow."""
    p = np.ascontiguousarray(p, float)
    A_c, lo_c = pyramid_rows(contact_frames(p), mu, f_n_min)
    H, g, A, lo, hi = distribution_problem(np.ascontiguousarray(G, float),
                                           np.ascontiguousarray(f, float), pair_matrix(p),
                                           np.ascontiguousarray(targets, float), A_c, lo_c,
                                           weight)
    return solve_qp(H, g, A, lo, hi, 0, G.shape[1], solver)[:2]
