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
  joint errors; docs/reproduction.md "Faithful where it can be").
- ``annihilator='explicit'`` uses Section IV's forms where they exist (else numerical;
  math.annihilator.annihilator_mode decides);
  ``'numerical'`` always uses the SVD annihilator.
- ``primary_damping``: lambda of a damped least-squares J^+ = J^T (J J^T + lambda^2 I)^-1
  for the primary term near singular configurations. N_j stays exact (built from the
  undamped, rank-revealing pseudo-inverse) so the secondary task never disturbs the
  primary one.
- ``torque_limit_N_m``: per-joint saturation of tau (None: no limit);
  ``torque_limit_mode``: "clip" (each joint on its own) or "priority" (the secondary task
  scaled down first, then the primary: math.impedance.prioritized_torque). The output
  ``torque_saturated`` is the SAT_* code of math.impedance (0: the limits did not bind).

M_j = M (the joint-space inertia) by default, as in Table II.

The law is math.impedance.impedance_control (one compiled call a tick); ControlParams
holds its checked parameters, built by control_params; a ControllerConfig carries one
ControlParams that both controller stacks use (`from_params`).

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

import functools
import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from systems.leaf_system import WitnessFreeLeafSystem
from systems.closed_chain import (
    TaskSelection,
    contact_types_of,
    hand_flags,
    num_constraints,
    status_error,
)
from systems.faults import check_finite
from systems.math.annihilator import annihilator_mode
from systems.math.impedance import impedance_control
from systems.math.layout import CONTROL_OUTPUT
from systems.math.status import OK
from systems.signals import ArmKinematicsData, GraspEstimate

PROJECTORS = ("plain", "inertia_weighted")
# "clip": each joint's torque saturated on its own; "priority": the secondary task given up
# before the primary, by scaling (math.impedance.prioritized_torque).
TORQUE_LIMIT_MODES = ("clip", "priority")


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
    """One sample of the control law: tau (N m), qdd* (rad/s^2), ydd* and dy of (22a),
    and whether any joint saturated."""

    tau: np.ndarray
    qdd: np.ndarray
    ydd: np.ndarray
    dy: np.ndarray
    saturated: bool


@dataclass(frozen=True)
class ControlParams:
    """The checked, contiguous parameters of math.impedance.impedance_control."""

    hand: np.ndarray
    nv: int
    M_o_inv: np.ndarray
    F_star: np.ndarray
    B_o: np.ndarray
    K_o: np.ndarray
    SpS: np.ndarray
    S_perp: np.ndarray
    B_j: np.ndarray
    K_j: np.ndarray
    M_j_inv: np.ndarray
    has_M_j: bool
    limit: np.ndarray
    has_limit: bool
    priority_limits: bool  # torque_limit_mode "priority" (math.impedance.prioritized_torque)
    lambda2: float
    mode: int
    weighted: bool

    @functools.cached_property
    def output_layout(self):
        return CONTROL_OUTPUT.bind(nv=self.nv)


def _matrix(value, shape, name):
    A = np.ascontiguousarray(value, dtype=float)
    if A.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{name} must be finite, got {A.tolist()}")
    return A


def control_params(grasp, task: TaskSelection, gains: ImpedanceGains, num_joints: int,
                   annihilator_method="explicit", projector="plain", primary_damping=0.0,
                   torque_limit_N_m=None, torque_limit_mode="clip") -> ControlParams:
    """ControlParams from the controller's options (the checks of its constructor)."""
    types = contact_types_of(grasp)
    if projector not in PROJECTORS:
        raise ValueError(f"unknown projector {projector!r}; expected one of {PROJECTORS}")
    if torque_limit_mode not in TORQUE_LIMIT_MODES:
        raise ValueError(f"unknown torque_limit_mode {torque_limit_mode!r}; expected one of "
                         f"{TORQUE_LIMIT_MODES}")
    mode = annihilator_mode(types, task.name, task.S_perp.shape[1], annihilator_method)
    if not (np.isfinite(primary_damping) and primary_damping >= 0):
        raise ValueError(f"primary_damping must be finite and >= 0, got {primary_damping}")
    nv = int(num_joints)
    six, joints = (6, 6), (nv, nv)
    M_o = _matrix(gains.M_o, six, "M_o")
    M_j = None if gains.M_j is None else _matrix(gains.M_j, joints, "M_j")
    limit = None if torque_limit_N_m is None else np.broadcast_to(
        np.asarray(torque_limit_N_m, float), (nv,)).copy()
    return ControlParams(
        hand=hand_flags(types), nv=nv, M_o_inv=np.linalg.inv(M_o),
        F_star=_matrix(gains.F_star, (6,), "F_star"), B_o=_matrix(gains.B_o, six, "B_o"),
        K_o=_matrix(gains.K_o, six, "K_o"),
        SpS=np.ascontiguousarray(task.S_plus @ task.S, float),
        S_perp=np.ascontiguousarray(task.S_perp, float),
        B_j=_matrix(gains.B_j, joints, "B_j"), K_j=_matrix(gains.K_j, joints, "K_j"),
        M_j_inv=np.zeros(joints) if M_j is None else np.linalg.inv(M_j),
        has_M_j=M_j is not None, limit=np.zeros(nv) if limit is None else limit,
        has_limit=limit is not None, priority_limits=torque_limit_mode == "priority",
        lambda2=float(primary_damping) ** 2, mode=mode,
        weighted=projector == "inertia_weighted")


def control_law(p: ControlParams, kin: ArmKinematicsData, est: GraspEstimate, F, f, a_rel,
                alpha_rel, pose_des, q_des):
    """(status, out): eqs. (20)-(22) for one sample into a CONTROL_OUTPUT buffer. The
    vectors are float64 arrays (port values are; compute() converts other input)."""
    n = p.hand.shape[0]
    out_layout = p.output_layout
    out = np.empty(out_layout.size)
    status = impedance_control(
        kin.buffer, kin.layout.offsets, est.buffer, est.layout.offsets, p.hand, p.nv,
        F, f, a_rel.reshape((n, 3)), alpha_rel.reshape((n, 3)), pose_des, q_des,
        p.M_o_inv, p.F_star, p.B_o, p.K_o, p.SpS, p.S_perp, p.B_j, p.K_j, p.M_j_inv, p.has_M_j,
        p.limit, p.has_limit, p.lambda2, p.mode, p.weighted, out, out_layout.offsets,
        p.priority_limits)
    return status, out


def as_control_output(out, nv) -> ControlOutput:
    """The ControlOutput view of a CONTROL_OUTPUT buffer."""
    v = CONTROL_OUTPUT.bind(nv=nv).views(out)
    return ControlOutput(v["tau"], v["qdd"], v["ydd"], v["dy"], bool(v["saturated"][0]))


class ClosedChainImpedanceController(WitnessFreeLeafSystem):
    """Eqs. (20)-(22), the multi-priority object impedance law (module docstring)."""

    def __init__(self, grasp, task: TaskSelection, gains: ImpedanceGains, num_joints: int,
                 annihilator_method: str = "explicit", projector: str = "plain",
                 primary_damping: float = 0.0, torque_limit_N_m=None,
                 torque_limit_mode: str = "clip", *, params: ControlParams | None = None):
        super().__init__()
        self._types = contact_types_of(grasp)
        self._task = task
        self.params = params if params is not None else control_params(
            grasp, task, gains, num_joints, annihilator_method, projector, primary_damping,
            torque_limit_N_m, torque_limit_mode)
        if self.params.nv != int(num_joints):
            raise ValueError(f"ControlParams for {self.params.nv} joints given to a "
                             f"controller of {num_joints}")
        nq = int(num_joints)
        self._nq = nq
        # In the order of compute()'s arguments after kin and est.
        self._vector_inputs = declare_law_inputs(self, self._types, nq)
        inputs = [self.arm_kinematics_input, self.grasp_estimate_input] + self._vector_inputs
        self._control = self.DeclareCacheEntry(
            "control law (20)-(22)",
            ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._calc_control),
            {p.ticket() for p in inputs})
        self._tau = self.params.output_layout.slice("tau")
        self._declare_outputs(nq)

    @classmethod
    def from_params(cls, grasp, task: TaskSelection,
                    params: ControlParams) -> "ClosedChainImpedanceController":
        """The law of already checked parameters (a ControllerConfig's)."""
        return cls(grasp, task, None, params.nv, params=params)

    def _declare_outputs(self, nq):
        deps = {self._control.ticket()}
        layout = self.params.output_layout

        def port(name, size, field):
            sl = layout.slice(field)
            return self.DeclareVectorOutputPort(
                name, size, lambda c, o: o.SetFromVector(self._control.Eval(c)[sl]),
                prerequisites_of_calc=deps)

        self.joint_torque_output = port("joint_torque_commanded", nq, "tau")
        self.joint_acceleration_output = port("joint_acceleration_commanded", nq, "qdd")
        self.object_acceleration_output = port("object_acceleration_commanded", 6, "ydd")
        self.object_pose_error_output = port("object_pose_error", 6, "dy")
        self.torque_saturated_output = port("torque_saturated", 1, "saturated")

    @property
    def task(self):
        return self._task

    def compute(self, kin: ArmKinematicsData, est: GraspEstimate, F, f, a_rel, pose_des,
                q_des, alpha_rel=None) -> ControlOutput:
        """The control law for one sample (what the LeafSystem computes); tests call it."""
        if alpha_rel is None:
            alpha_rel = np.zeros(3 * len(self._types))
        vectors = [np.ascontiguousarray(v, float) for v in (F, f, a_rel, alpha_rel, pose_des,
                                                             q_des)]
        status, out = control_law(self.params, kin, est, *vectors)
        if status != OK:
            raise status_error(status, est.r, est.p_NO + est.r)
        return as_control_output(out, self._nq)

    def _calc_control(self, context, value):
        vectors = [port.Eval(context) for port in self._vector_inputs]
        est = self.grasp_estimate_input.Eval(context)
        status, out = control_law(self.params, self.arm_kinematics_input.Eval(context), est,
                                  *vectors)
        if status != OK:
            raise status_error(status, est.r, est.p_NO + est.r)
        tau = out[self._tau]
        if not math.isfinite(np.add.reduce(tau)):
            # NaN propagates to tau: name the input that carried it, if any.
            for port, v in zip(self._vector_inputs, vectors):
                check_finite(port.get_name(), context, v)
            check_finite("joint_torque_commanded", context, tau)
        value.set_value(out)


def declare_law_inputs(system: LeafSystem, contact_types, nq: int) -> list:
    """Declares on `system` the input ports of a control law in this controller's place
    (the paper's law, the task-priority QP, the object admittance: the same names, sizes
    and attributes): ``arm_kinematics_input``, ``grasp_estimate_input`` (abstract) and the
    vector inputs it returns in this order, ``external_wrench_input``,
    ``hand_wrench_input``, ``relative_acceleration_input``,
    ``relative_angular_acceleration_input``, ``object_pose_desired_input``,
    ``joint_position_desired_input``."""
    types = tuple(contact_types)
    n, m = len(types), num_constraints(types)
    system.arm_kinematics_input = system.DeclareAbstractInputPort(
        "arm_kinematics", AbstractValue.Make(ArmKinematicsData.empty(types, nq)))
    system.grasp_estimate_input = system.DeclareAbstractInputPort(
        "grasp_estimate", AbstractValue.Make(GraspEstimate.empty(types)))
    system.external_wrench_input = system.DeclareVectorInputPort(
        "object_external_wrench_estimated", 6)
    system.hand_wrench_input = system.DeclareVectorInputPort("hand_wrench_measured", m)
    system.relative_acceleration_input = system.DeclareVectorInputPort(
        "contact_relative_acceleration_commanded", 3 * n)
    system.relative_angular_acceleration_input = system.DeclareVectorInputPort(
        "contact_relative_angular_acceleration_commanded", 3 * n)
    system.object_pose_desired_input = system.DeclareVectorInputPort("object_pose_desired", 7)
    system.joint_position_desired_input = system.DeclareVectorInputPort(
        "joint_position_desired", nq)
    return [system.external_wrench_input, system.hand_wrench_input,
            system.relative_acceleration_input, system.relative_angular_acceleration_input,
            system.object_pose_desired_input, system.joint_position_desired_input]
