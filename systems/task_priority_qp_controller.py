"""TaskPriorityQPController: the paper's two impedance tasks on the closed-chain J~ as a
strict hierarchy of QPs, in place of the closed-form law (20)-(22) (`controller: qp`).

Per tick (math.task_priority_qp, whose docstring states every equation):

    primary     J~ qdd = G~ ydd* + h~ - (E Jdot) qdot     ydd* of (22a), h with a_rel (15)
    secondary   qdd = qdd_ns*                             (22b)
    QP1: min |J~ qdd - rhs|^2 + eps qdd^T W qdd   s.t. torque limits, joint-limit bounds
    QP2: min (qdd - qdd_ns*)^T W (qdd - qdd_ns*)  s.t. J~ qdd = J~ qdd_1, the same bounds
    tau = M qdd + c - tau_f,   tau_f = -J^T f                                      (20)

W = I (projector 'plain') or M ('inertia_weighted'); eps = max(primary_damping^2, 1e-8).
With no constraint active the output equals the law (20)-(22) (tests). Hard torque limits:
ControlParams' limits (`torque_limit_N_m` / `torque_limits_N_m`), never exceeded (the QP's
rounding is clipped away). Joint limits: the controller plant's position limits, over a
horizon `horizon_s` with a `margin_rad`.

Point contacts with a friction coefficient mu: the force-distribution QP plans contact
forces inside the linearised friction pyramids with the measured net wrench; where the cones
need more squeeze than the targets f_ij*, the squeeze command a_rel of (15) is shifted by
k_P (f_ij,cone - f_ij*) along u_ij (math.squeeze.squeeze_accelerations), i.e. the servo (15)
tracks the cone-feasible squeeze (its P part: with k_I > 0 the integral still integrates
toward f_ij*).

Fallbacks: the QP_* codes of math.task_priority_qp on ``torque_saturated`` (5: a torque
bound active; 6: joint-limit bounds dropped; 7: QP2 failed, qdd_1 used; 8: QP1 failed, the
paper's law with torque_limit_mode 'priority' used; 9: the force distribution failed, f*
kept); the summary counts them (``qp_ticks``).

Ports: the law's (ClosedChainImpedanceController), the same names, frames and units:
inputs ``arm_kinematics``, ``grasp_estimate``, ``object_external_wrench_estimated`` (6),
``hand_wrench_measured`` (m), ``contact_relative_acceleration_commanded`` (3n),
``contact_relative_angular_acceleration_commanded`` (3n), ``object_pose_desired`` (7),
``joint_position_desired`` (nq); outputs ``joint_torque_commanded`` (nq, N m),
``joint_acceleration_commanded`` (qdd, rad/s^2), ``torque_saturated`` (1, the code above),
``interaction_force_planned`` (pairs, N: the squeeze targets after the friction cones; f*
without them).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import ValueProducer

from systems.leaf_system import WitnessFreeLeafSystem
from systems.closed_chain import contact_types_of, status_error
from systems.closed_chain_impedance_controller import (
    ControlParams,
    control_law,
    declare_law_inputs,
)
from systems.faults import check_finite
from systems.math.status import OK
from systems.math.task_priority_qp import (
    DISTRIBUTION_WEIGHT,
    EPS_MIN,
    F_N_MIN,
    PLANNED_OK,
    QP_FALLBACK,
    QP_FRICTION_FAILED,
    QP_TORQUE_BOUND,
    cascade,
    contact_frames,
    distribution_terms,
    joint_torque_within,
    planned_interaction,
    qp_problem_terms,
    qp_tick,
    solve_qp,
)
from systems.signals import ArmKinematicsData, GraspEstimate


@dataclass(frozen=True)
class QPParams:
    """The QP's own parameters beside the law's ControlParams.

    - ``joint_lower``, ``joint_upper`` (nv, rad): position limits (+-inf: none);
    - ``horizon_s``, ``margin_rad``: joint-limit avoidance's horizon and margin;
    - ``friction_coefficient``: mu of the point contacts (None: no cones; required with
      fingers);
    - ``squeeze_gain``: k_P of (15), for the cone correction of a_rel;
    - ``squeeze_target`` (pairs, N): f_ij*;
    - ``solver``: "daqp" (or "quadprog", for comparison); ``warm_start``: DAQP starts from
      the last tick's active sets.
    """

    joint_lower: np.ndarray
    joint_upper: np.ndarray
    horizon_s: float = 0.1
    margin_rad: float = math.radians(2.0)
    friction_coefficient: float | None = None
    squeeze_gain: float = 0.0
    squeeze_target: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    solver: str = "daqp"
    warm_start: bool = True


def qp_params(contact_types, num_joints, joint_lower, joint_upper, squeeze_gain,
              squeeze_target, friction_coefficient=None, horizon_s=0.1,
              margin_rad=math.radians(2.0), solver="daqp") -> QPParams:
    """Checked QPParams (errors name the bad value)."""
    nv = int(num_joints)
    lower = np.asarray(joint_lower, float).reshape(-1)
    upper = np.asarray(joint_upper, float).reshape(-1)
    if lower.shape != (nv,) or upper.shape != (nv,):
        raise ValueError(f"qp_params: joint limits of shapes {lower.shape}, {upper.shape}; "
                         f"expected ({nv},)")
    if np.any(lower > upper):
        raise ValueError(f"qp_params: a lower joint limit above its upper one: {lower} > "
                         f"{upper}")
    if not (horizon_s > 0 and math.isfinite(horizon_s)):
        raise ValueError(f"qp_params: horizon_s = {horizon_s!r}; expected a finite number > 0")
    if not (margin_rad >= 0 and math.isfinite(margin_rad)):
        raise ValueError(f"qp_params: margin_rad = {margin_rad!r}; expected >= 0")
    fingers = "finger" in tuple(contact_types)
    if friction_coefficient is not None and not (
            math.isfinite(friction_coefficient) and friction_coefficient > 0):
        raise ValueError(f"qp_params: friction_coefficient = {friction_coefficient!r}; "
                         "expected a finite number > 0")
    if fingers and friction_coefficient is None:
        raise ValueError("qp_params: the grasp has point contacts: a friction_coefficient "
                         "is required for their friction cones")
    if solver not in ("daqp", "quadprog"):
        raise ValueError(f"qp_params: solver = {solver!r}; expected 'daqp' or 'quadprog'")
    return QPParams(lower, upper, float(horizon_s), float(margin_rad),
                    None if not fingers else float(friction_coefficient),
                    float(squeeze_gain), np.asarray(squeeze_target, float).copy(), solver)


class TaskPriorityQPController(WitnessFreeLeafSystem):
    """The task-priority QP in place of the law (20)-(22) (module docstring)."""

    def __init__(self, grasp, control: ControlParams, qp: QPParams):
        super().__init__()
        self._types = contact_types_of(grasp)
        self.params = control
        self.qp = qp
        nq, n = control.nv, len(self._types)
        self._nq, self._n = nq, n
        self._hand = control.hand
        self._W_is_M = bool(control.weighted)
        # the primary's regularisation weight eps (module docstring)
        self.eps = max(control.lambda2, EPS_MIN)
        lim = control.limit if control.has_limit else np.full(nq, np.inf)
        self._tau_lo, self._tau_hi = -lim, lim.copy()
        self._fallback = dataclasses.replace(control, priority_limits=True)
        self._cone_k = (0.0 if qp.friction_coefficient is None
                        else qp.friction_coefficient / math.sqrt(2.0))
        self.solve_times_s: list[float] = []  # an instrument: each tick's wall time
        # DAQP's warm start: the last tick's active sets (a solver hint, not state: the QPs
        # are strictly convex, their optimum the same from any start, to the tolerance).
        self._warm = None
        # the force distribution's active pyramid rows at the last tick (the same kind of
        # hint: planned_interaction tries it first)
        self._friction_active = np.zeros(0, bool)
        self._no_rows = np.zeros(0, bool)
        # qp_tick's arguments that do not change between ticks, in its order (built once:
        # the tick's Python overhead is part of its time)
        p, qp_ = control, qp
        self._tick_params = (p.M_o_inv, p.F_star, p.B_o, p.K_o, p.SpS, p.S_perp, p.B_j, p.K_j,
                             p.M_j_inv, p.has_M_j, p.mode, self._W_is_M, self.eps,
                             self._tau_lo, self._tau_hi, qp_.joint_lower, qp_.joint_upper,
                             qp_.horizon_s, qp_.margin_rad, qp_.squeeze_target)
        self._vector_inputs = declare_law_inputs(self, self._types, nq)
        inputs = [self.arm_kinematics_input, self.grasp_estimate_input] + self._vector_inputs
        npairs = n * (n - 1) // 2
        self._planned = self.DeclareCacheEntry(
            "force distribution in the friction cones",
            ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._calc_planned),
            {self.hand_wrench_input.ticket(), self.grasp_estimate_input.ticket()})
        self._solution = self.DeclareCacheEntry(
            "task-priority QP", ValueProducer(allocate=lambda: AbstractValue.Make(None),
                                              calc=self._calc_solution),
            {p.ticket() for p in inputs})
        deps = {self._solution.ticket()}
        self.joint_torque_output = self.DeclareVectorOutputPort(
            "joint_torque_commanded", nq,
            lambda c, o: o.SetFromVector(self._solution.Eval(c)[0]), prerequisites_of_calc=deps)
        self.joint_acceleration_output = self.DeclareVectorOutputPort(
            "joint_acceleration_commanded", nq,
            lambda c, o: o.SetFromVector(self._solution.Eval(c)[1]), prerequisites_of_calc=deps)
        self.torque_saturated_output = self.DeclareVectorOutputPort(
            "torque_saturated", 1,
            lambda c, o: o.SetFromVector([float(self._solution.Eval(c)[2])]),
            prerequisites_of_calc=deps)
        self.interaction_force_planned_output = self.DeclareVectorOutputPort(
            "interaction_force_planned", npairs,
            lambda c, o: o.SetFromVector(self._planned.Eval(c)[0]),
            prerequisites_of_calc={self._planned.ticket()})

    @classmethod
    def from_params(cls, grasp, control: ControlParams, qp: QPParams):
        return cls(grasp, control, qp)

    # --- the computation ------------------------------------------------------------
    def planned_squeeze(self, f, est: GraspEstimate):
        """(f_ij planned (pairs), ok): the force distribution's interaction forces (never
        below the targets), or the targets f_ij* (no cones, or the QP failed: ok False).
        The closed form for the last tick's active set first (planned_interaction), DAQP
        only where the active set changed."""
        target = self.qp.squeeze_target
        if self.qp.friction_coefficient is None or target.shape[0] == 0:
            return target, True
        f = np.ascontiguousarray(f, float)
        planned, solved, active, bad = planned_interaction(
            est.buffer, est.layout.offsets, self._hand, f, target, self._cone_k, F_N_MIN,
            DISTRIBUTION_WEIGHT, self._friction_active)
        if bad >= 0:
            contact_frames(np.asarray(est.p_NO) + np.asarray(est.r))  # raises, naming it
        if not solved:
            H, g, A, lo, hi, P, _ = distribution_terms(
                est.buffer, est.layout.offsets, self._hand, f, target, self._cone_k,
                F_N_MIN, DISTRIBUTION_WEIGHT)
            f_c, ok, active = solve_qp(H, g, A, lo, hi, 0, 6, self.qp.solver)
            if not ok:
                return target, False
            planned = np.maximum(P @ f_c, target)
        if active is not None:  # (quadprog reports no active set)
            # a solver hint, not state (QPf is strictly convex: its optimum is the same
            # whichever active set is tried first, to rounding)
            self._friction_active = active
        return planned, True

    def compute(self, kin: ArmKinematicsData, est: GraspEstimate, F, f, a_rel, pose_des,
                q_des, alpha_rel=None):
        """(tau, qdd, code) for one sample (what the LeafSystem computes); tests call it."""
        if alpha_rel is None:
            alpha_rel = np.zeros(3 * self._n)
        vectors = [np.ascontiguousarray(v, float) for v in (F, f, a_rel, alpha_rel,
                                                            pose_des, q_des)]
        return self._solve(kin, est, *vectors)

    def _solve(self, kin, est, F, f, a_rel, alpha_rel, pose_des, q_des):
        """(tau, qdd, code) of one tick: qp_tick (the force distribution's closed form
        inside), then DAQP where a closed form does not serve (planned_squeeze, cascade)."""
        p, n, nv, qp = self.params, self._n, self._nq, self.qp
        target = qp.squeeze_target
        cones = qp.friction_coefficient is not None and target.shape[0] > 0
        alpha_rel = alpha_rel.reshape((n, 3))
        a_rel = a_rel.reshape((n, 3))
        out = np.empty(2 * nv + 3 * n + target.shape[0])
        p0 = 2 * nv + 3 * n
        planned_ok = True
        given = not cones  # without cones the targets are the plan
        if given:
            out[p0:] = target
        # QPf's active rows, which qp_tick writes when it plans (never without cones)
        active_f = np.zeros(6 + 5 * n, bool) if cones else self._no_rows
        args = (kin.buffer, kin.layout.offsets, est.buffer, est.layout.offsets, p.hand, nv,
                F, f, a_rel, alpha_rel, pose_des, q_des, *self._tick_params)
        tail = (self._cone_k, self._friction_active, qp.squeeze_gain, out, active_f)
        solved, active, status, planned_code = qp_tick(*args, given, *tail)
        if planned_code != PLANNED_OK:  # the closed form did not serve QPf: the solver
            planned, planned_ok = self.planned_squeeze(f, est)
            out[p0:] = planned
            solved, active, status, _ = qp_tick(*args, True, *tail)
        elif not given:
            self._friction_active = active_f  # the hint (planned_squeeze)
        if status != OK:
            raise status_error(status, est.r, est.p_NO + est.r)
        code = 0
        tau, qdd = out[:nv], out[nv:2 * nv]
        if not solved:  # a bound binds: the two QPs
            a_c = out[2 * nv:p0].reshape((n, 3))
            Jh, rhs, qdd_ns, M, b, lo, hi, status = qp_problem_terms(
                kin.buffer, kin.layout.offsets, est.buffer, est.layout.offsets, p.hand, nv,
                F, f, a_c, alpha_rel, pose_des, q_des, p.M_o_inv, p.F_star, p.B_o, p.K_o,
                p.SpS, p.S_perp, p.B_j, p.K_j, p.M_j_inv, p.has_M_j, p.mode, qp.joint_lower,
                qp.joint_upper, qp.horizon_s, qp.margin_rad)
            W = M if self._W_is_M else np.eye(nv)
            qdd, _, code, active_sets = cascade(Jh, rhs, qdd_ns, M, b, W, self.eps,
                                                self._tau_lo, self._tau_hi, lo, hi, qp.solver,
                                                self._warm if qp.warm_start else None)
            if qp.warm_start and qp.solver == "daqp":
                self._warm = active_sets
            if qdd is None:  # QP1 failed: the paper's law with priority torque limits
                status, law_out = control_law(self._fallback, kin, est, F, f, a_c.ravel(),
                                              alpha_rel.ravel(), pose_des, q_des)
                if status != OK:
                    raise status_error(status, est.r, est.p_NO + est.r)
                view = p.output_layout.views(law_out)
                return view["tau"].copy(), view["qdd"].copy(), QP_FALLBACK
            tau, active = joint_torque_within(M, qdd, b, self._tau_lo, self._tau_hi)
        if code == 0 and not planned_ok:
            code = QP_FRICTION_FAILED
        elif code == 0 and active and p.has_limit:
            code = QP_TORQUE_BOUND
        return tau, qdd, code

    def _calc_planned(self, context, value):
        value.set_value(self.planned_squeeze(self.hand_wrench_input.Eval(context),
                                             self.grasp_estimate_input.Eval(context)))

    def _calc_solution(self, context, value):
        start = time.perf_counter()
        vectors = [port.Eval(context) for port in self._vector_inputs]
        # the force distribution inside the tick's one compiled call (the same function as
        # the interaction_force_planned port's, which this does not evaluate)
        tau, qdd, code = self._solve(self.arm_kinematics_input.Eval(context),
                                     self.grasp_estimate_input.Eval(context), *vectors)
        if not math.isfinite(np.add.reduce(tau)):  # NaN propagates to tau
            for port, v in zip(self._vector_inputs, vectors):
                check_finite(port.get_name(), context, v)
            check_finite("joint_torque_commanded", context, tau)
        self.solve_times_s.append(time.perf_counter() - start)
        value.set_value((tau, qdd, code))
