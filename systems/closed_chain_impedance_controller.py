"""ClosedChainImpedanceController: the multi-priority object impedance law, eqs. (20)-(22).

Primary task, object impedance (1) on the DOFs selected by S (Section III C):

    ydd* = M_o^-1 (F - F* - B_o ydot - K_o dy)                              (22a)

dy = [p_O - p_O*; angle-axis of R_NO R_NO*^T] (rotation from desired to actual, frame N),
ydot = [v; w] the velocity estimate (19), F the external wrench estimate (18).

Closed-chain transformation (10)-(11), E the annihilator of G S_perp (eq. 8):

    qdd* = J^+ (G^ ydd* + h^ - (E Jdot) qdot) + N_j qdd_ns*                 (21)
    qdd_ns* = M_j^-1 (tau_f - B_j qdot - K_j (q - q*))                      (22b)

with J^ = E J, G^ = E G S^+ S, h^ = E h, and h of (3)-(4) built from the estimated w, r_i,
the rigid-fit residual v_rel_i and the commanded relative accelerations a_rel_i of (15).

Inverse dynamics (20), (17):

    tau = M qdd* + c - tau_f,   tau_f = -J^T f                              (20)

f are the measured contact wrenches ON the object, so -f acts on the hands.

Options:
- ``projector='plain'`` (the paper's): J^+ = J^T (J J^T)^-1, N_j = I - J^+ J.
  ``projector='inertia_weighted'``: J^# = M^-1 J^T (J M^-1 J^T)^-1 for both the primary
  term and N_j = I - J^# J (dynamically consistent: with the plain projector the contact
  term tau_f of the secondary task leaks through M^-1 into the null-space motion and leaves
  joint errors; see READING-NOTES).
- ``annihilator='explicit'`` uses Section IV's forms where they exist (else numerical);
  ``'numerical'`` always uses the SVD annihilator.
- ``primary_damping``: lambda of a damped least-squares J^+ = J^T (J J^T + lambda^2 I)^-1
  for the primary term near singular configurations. N_j stays exact (built from the
  undamped, rank-revealing pseudo-inverse) so the secondary task never disturbs the
  primary one.
- ``torque_limit_N_m``: per-joint saturation of tau (None: no limit).

M_j = M (the joint-space inertia) by default, as in Table II.

Ports (all in N, SI units; spatial vectors [linear; angular]):
- input ``arm_kinematics`` (abstract ArmKinematicsData), ``grasp_estimate`` (abstract),
  ``object_external_wrench_estimated`` (6), ``hand_wrench_measured`` (m),
  ``contact_relative_acceleration_commanded`` (3n, a_rel_i),
  ``contact_relative_angular_acceleration_commanded`` (3n, alpha_rel_i), ``object_pose_desired``
  ([p (m); quaternion wxyz], 7), ``joint_position_desired`` (nq, rad).
- output ``joint_torque_commanded`` (nq, N m), ``joint_acceleration_commanded``
  (qdd*, rad/s^2), ``object_acceleration_commanded`` (ydd*, 6),
  ``object_pose_error`` (dy, 6), ``torque_saturated`` (1: 1.0 when any joint saturated).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from systems.arm_kinematics import ArmKinematicsData
from systems import control_kernels as ck
from systems.closed_chain import (
    GRASP_TYPES,
    HAND,
    TaskSelection,
    annihilator,
    contact_types_of,
    num_constraints,
    velocity_product,
)
from systems.faults import check_finite
from systems.object_state_estimator import GraspEstimate
from systems.rotations import quaternion_to_matrix, rotation_vector

PROJECTORS = ("plain", "inertia_weighted")


@dataclass
class ImpedanceGains:
    """Table II. M_j None means M_j = M, the joint-space inertia matrix."""

    M_o: np.ndarray
    B_o: np.ndarray
    K_o: np.ndarray
    B_j: np.ndarray
    K_j: np.ndarray
    F_star: np.ndarray
    M_j: np.ndarray | None = None


@dataclass
class ControlOutput:
    tau: np.ndarray
    qdd: np.ndarray
    ydd: np.ndarray
    dy: np.ndarray
    saturated: bool


def orientation_error(R, R_des) -> np.ndarray:
    """Angle-axis vector (angle * unit axis, frame N) of the rotation R R_des^T that takes
    the desired orientation to the actual one."""
    return rotation_vector(R @ R_des.T)


def pose_error(p, R, pose_des) -> np.ndarray:
    """dy of eq. (1): [p - p*; angle-axis(R R*^T)]; pose_des = [p*; quaternion wxyz]."""
    R_des = quaternion_to_matrix(pose_des[3:])
    return np.concatenate([p - pose_des[:3], orientation_error(R, R_des)])


class ClosedChainImpedanceController(LeafSystem):
    def __init__(self, grasp, task: TaskSelection, gains: ImpedanceGains, num_joints: int,
                 annihilator_method: str = "explicit", projector: str = "plain",
                 primary_damping: float = 0.0, torque_limit_N_m=None):
        super().__init__()
        self._types = contact_types_of(grasp)
        self._grasp = grasp
        self._task = task
        if projector not in PROJECTORS:
            raise ValueError(f"unknown projector {projector!r}; expected one of {PROJECTORS}")
        if annihilator_method not in ("explicit", "numerical"):
            raise ValueError(f"unknown annihilator {annihilator_method!r}; "
                             "expected 'explicit' or 'numerical'")
        if not (np.isfinite(primary_damping) and primary_damping >= 0):
            raise ValueError(f"primary_damping must be finite and >= 0, got {primary_damping}")
        self._projector = projector
        self._method = annihilator_method
        self._lambda2 = float(primary_damping) ** 2
        nq = num_joints
        self._nq = nq
        self._gains = gains
        self._M_o_inv = np.linalg.inv(gains.M_o)
        self._M_j_inv = None if gains.M_j is None else np.linalg.inv(gains.M_j)
        self._SpS = task.S_plus @ task.S
        self._full_pose = task.name == "full_pose" or task.S_perp.shape[1] == 0
        self._limit = None if torque_limit_N_m is None else np.broadcast_to(
            np.asarray(torque_limit_N_m, float), (nq,)).copy()
        m = num_constraints(self._types)
        n = len(self._types)
        self._n, self._m = n, m
        self._kin_size = ck.kin_size(n, m, nq)
        self._kernel_dims, self._kernel_params = self._kernel_setup()
        self.arm_kinematics_input = self.DeclareAbstractInputPort(
            "arm_kinematics", AbstractValue.Make(ArmKinematicsData(*([None] * 8))))
        self.grasp_estimate_input = self.DeclareAbstractInputPort(
            "grasp_estimate", AbstractValue.Make(GraspEstimate(*([None] * 7))))
        self.external_wrench_input = self.DeclareVectorInputPort(
            "object_external_wrench_estimated", 6)
        self.hand_wrench_input = self.DeclareVectorInputPort("hand_wrench_measured", m)
        self.relative_acceleration_input = self.DeclareVectorInputPort(
            "contact_relative_acceleration_commanded", 3 * n)
        self.relative_angular_acceleration_input = self.DeclareVectorInputPort(
            "contact_relative_angular_acceleration_commanded", 3 * n)
        self.object_pose_desired_input = self.DeclareVectorInputPort("object_pose_desired", 7)
        self.joint_position_desired_input = self.DeclareVectorInputPort(
            "joint_position_desired", nq)
        inputs = [self.arm_kinematics_input, self.grasp_estimate_input,
                  self.external_wrench_input, self.hand_wrench_input,
                  self.relative_acceleration_input, self.object_pose_desired_input,
                  self.joint_position_desired_input, self.relative_angular_acceleration_input]
        self._checked_inputs = [(p.get_name(), p) for p in inputs[2:]]
        self._control = self.DeclareCacheEntry(
            "control law (20)-(22)",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(ControlOutput(
                    np.zeros(nq), np.zeros(nq), np.zeros(6), np.zeros(6), False)),
                calc=self._calc_control),
            {p.ticket() for p in inputs},
        )
        deps = {self._control.ticket()}
        self.joint_torque_output = self.DeclareVectorOutputPort(
            "joint_torque_commanded", nq,
            lambda c, o: o.SetFromVector(self._control.Eval(c).tau), prerequisites_of_calc=deps)
        self.joint_acceleration_output = self.DeclareVectorOutputPort(
            "joint_acceleration_commanded", nq,
            lambda c, o: o.SetFromVector(self._control.Eval(c).qdd), prerequisites_of_calc=deps)
        self.object_acceleration_output = self.DeclareVectorOutputPort(
            "object_acceleration_commanded", 6,
            lambda c, o: o.SetFromVector(self._control.Eval(c).ydd), prerequisites_of_calc=deps)
        self.object_pose_error_output = self.DeclareVectorOutputPort(
            "object_pose_error", 6,
            lambda c, o: o.SetFromVector(self._control.Eval(c).dy), prerequisites_of_calc=deps)
        self.torque_saturated_output = self.DeclareVectorOutputPort(
            "torque_saturated", 1,
            lambda c, o: o.SetFromVector([float(self._control.Eval(c).saturated)]),
            prerequisites_of_calc=deps)

    @property
    def task(self):
        return self._task

    def _kernel_setup(self):
        """control_kernel's dims and params (its docstring has the layout)."""
        g, nq, task = self._gains, self._nq, self._task
        if self._full_pose:
            mode = ck.E_IDENTITY
        elif self._method == "explicit" and task.name in ("position_only", "orientation_only") \
                and self._types in GRASP_TYPES.values():
            two_hands = self._types == GRASP_TYPES["two_hands"]
            mode = {("position_only", True): ck.E_TWO_HANDS_POSITION,
                    ("orientation_only", True): ck.E_TWO_HANDS_ORIENTATION,
                    ("position_only", False): ck.E_FINGERS_POSITION,
                    ("orientation_only", False): ck.E_FINGERS_ORIENTATION}[(task.name,
                                                                            two_hands)]
        else:
            mode = ck.E_NUMERICAL
        S_perp = np.asarray(task.S_perp, float)
        dims = np.array([len(self._types), num_constraints(self._types), nq]
                        + [t == HAND for t in self._types]
                        + [mode, self._projector == "inertia_weighted",
                           self._M_j_inv is not None, self._limit is not None,
                           S_perp.shape[1]], dtype=np.int64)
        zeros = np.zeros((nq, nq))
        params = np.concatenate([
            self._M_o_inv.ravel(), np.asarray(g.F_star, float), np.asarray(g.B_o).ravel(),
            np.asarray(g.K_o).ravel(), self._SpS.ravel(), np.asarray(g.B_j).ravel(),
            np.asarray(g.K_j).ravel(),
            (zeros if self._M_j_inv is None else self._M_j_inv).ravel(),
            np.zeros(nq) if self._limit is None else self._limit, [self._lambda2],
            S_perp.ravel()]).astype(float)
        return dims, params

    def compute(self, kin: ArmKinematicsData, est: GraspEstimate, F, f, a_rel, pose_des,
                q_des, alpha_rel=None) -> ControlOutput:
        """The control law for one sample; the LeafSystem calls this, tests may too.
        The compiled kernel runs on buffer-backed inputs; otherwise, or when the kernel
        declines the sample (near-singular J^, a rotation error near pi, a degenerate grasp),
        compute_reference does."""
        out = self._compute_compiled(kin, est, F, f, a_rel, pose_des, q_des, alpha_rel)
        if out is None:
            out = self.compute_reference(kin, est, F, f, a_rel, pose_des, q_des, alpha_rel)
        return out

    def _compute_compiled(self, kin, est, F, f, a_rel, pose_des, q_des, alpha_rel=None):
        """control_kernel's result, or None where it declines (or cannot take) the sample;
        a finite torque from it means every input was finite (NaN propagates to tau)."""
        nq = self._nq
        if kin.buffer is None or est.buffer is None or kin.buffer.shape[0] != self._kin_size:
            return None
        if alpha_rel is None:
            alpha_rel = np.zeros(3 * self._n)
        inputs = np.concatenate([F, f, a_rel, alpha_rel, pose_des, q_des])
        out = np.empty(2 * nq + 13)
        if not ck.run(ck.control_kernel, kin.buffer, est.buffer, inputs,
                      self._kernel_params, self._kernel_dims, out):
            return None
        return ControlOutput(out[:nq], out[nq:2 * nq], out[2 * nq:2 * nq + 6],
                             out[2 * nq + 6:2 * nq + 12], bool(out[-1]))

    def compute_reference(self, kin: ArmKinematicsData, est: GraspEstimate, F, f, a_rel,
                          pose_des, q_des, alpha_rel=None) -> ControlOutput:
        """The control law in plain numpy: the readable reference of control_kernel."""
        g = self._gains
        dy = pose_error(est.p_NO, est.R_NO, pose_des)
        ydd = self._M_o_inv @ (F - g.F_star - g.B_o @ est.ydot - g.K_o @ dy)
        n = len(self._types)
        h = velocity_product(est.ydot[3:], est.r, self._types, est.v_rel,
                             np.reshape(a_rel, (n, 3)),
                             None if alpha_rel is None else np.reshape(alpha_rel, (n, 3)))
        # G^ ydd + h^ - (E Jdot) qdot; full pose has E = I.
        rhs = est.G @ (self._SpS @ ydd) + h - kin.Jdot_v
        if self._full_pose:
            Jh = kin.J
        else:
            E = annihilator(self._grasp, self._task, est.G, est.r, self._method)
            Jh = E @ kin.J
            rhs = E @ rhs
        tau_f = -kin.J.T @ f
        M = kin.M
        M_inv = np.linalg.inv(M)
        x = tau_f - g.B_j @ kin.v - g.K_j @ (kin.q - q_des)
        qdd_ns = M_inv @ x if self._M_j_inv is None else self._M_j_inv @ x
        qdd = self._accelerations(Jh, M, M_inv, rhs, qdd_ns)
        tau = M @ qdd + kin.c - tau_f
        saturated = False
        if self._limit is not None:
            clipped = np.clip(tau, -self._limit, self._limit)
            saturated = bool(np.any(clipped != tau))
            tau = clipped
        return ControlOutput(tau, qdd, ydd, dy, saturated)

    def _accelerations(self, Jh, M, M_inv, rhs, qdd_ns):
        """qdd* = J^# rhs + N qdd_ns (21), J^# = W J^T (J W J^T)^-1, N = I - J^# J, with
        W = I (plain, the paper's) or W = M^-1 (inertia-weighted).

        Well-conditioned J^ (1-norm condition of J W J^T below 1e6): explicit inverse.
        Otherwise an SVD of J^ (weighted: of J^ L^-T, M = L L^T): the primary term uses the
        damped pseudo-inverse s / (s^2 + lambda^2), and N projects with the orthonormal
        right singular vectors, so J^ N = 0 to rounding however ill-conditioned J^ is.
        """
        W_JT = Jh.T if self._projector == "plain" else M_inv @ Jh.T
        A = Jh @ W_JT
        try:
            A_inv = np.linalg.inv(A)
            cond = np.abs(A).sum(axis=0).max() * np.abs(A_inv).sum(axis=0).max()
        except np.linalg.LinAlgError:
            cond = np.inf
        if cond < 1e6:
            A_primary = A_inv if self._lambda2 == 0.0 else np.linalg.inv(
                A + self._lambda2 * np.eye(A.shape[0]))
            # N qdd_ns = qdd_ns - J^# (J^ qdd_ns), with the undamped J^#.
            return W_JT @ (A_primary @ rhs) + qdd_ns - W_JT @ (A_inv @ (Jh @ qdd_ns))
        if self._projector == "plain":
            Jt, to_q, from_q = Jh, None, None
        else:
            L = np.linalg.cholesky(M)
            Jt = np.linalg.solve(L, Jh.T).T  # J^ L^-T
            to_q = lambda y: np.linalg.solve(L.T, y)  # noqa: E731  L^-T y
            from_q = lambda x: L.T @ x  # noqa: E731
        U, sv, Vt = np.linalg.svd(Jt, full_matrices=False)
        keep = sv > 1e-10 * sv[0]
        gain = np.divide(sv, sv ** 2 + self._lambda2, out=np.zeros_like(sv), where=keep)
        primary = Vt.T @ (gain * (U.T @ rhs))
        Vr = Vt[keep]
        y = qdd_ns if from_q is None else from_q(qdd_ns)
        null = y - Vr.T @ (Vr @ y)
        if to_q is None:
            return primary + null
        return to_q(primary + null)

    def _calc_control(self, context, value):
        vectors = [port.Eval(context) for _, port in self._checked_inputs]
        kin = self.arm_kinematics_input.Eval(context)
        est = self.grasp_estimate_input.Eval(context)
        out = self._compute_compiled(kin, est, *vectors)
        if out is None:
            # The slow path names a non-finite input before any math sees it.
            for (name, _), v in zip(self._checked_inputs, vectors):
                check_finite(name, context, v)
            out = self.compute_reference(kin, est, *vectors)
        check_finite("joint_torque_commanded", context, out.tau)
        value.set_value(out)
