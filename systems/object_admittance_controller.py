"""ObjectAdmittanceController: the motion-based form of the paper's object impedance
(`controller: admittance`), for arms that take joint position and velocity commands.

The object admittance M_o, B_o, K_o (Table II's gains) acts on the estimated external
wrench F of (18) and is integrated to a desired object motion y_d; the closed-chain
J~ qdot = G~ ydot (Section III C, first order) resolves it to joint velocities, with the
joint impedance in its null space and the squeeze (15) through relative velocities of the
contacts (math.admittance, whose docstring states every equation):

    M_o ydd_d + B_o ydot_d + K_o (y_d - y*) = F - F*                        (1) on S
    qdot_c = J~^# (G~ (ydot_d - k_t (y - y_d)) + E x_rel) + N qdot_ns
    qdot_ns: the joint impedance (2) with M_j, B_j, K_j integrated from the last qdot_c
    q_c = integral of qdot_c

The robot follows [q_c; qdot_c] with its own joint servo (systems/joint_servo.py, the world
side), so the same simulated plant serves.

Ports (SI units; spatial vectors [linear; angular]): the inputs of the law
ClosedChainImpedanceController (the same names; ``contact_relative_acceleration_commanded``
and ``contact_relative_angular_acceleration_commanded`` are read by nothing: the squeeze
is commanded at velocity level here); outputs ``joint_state_commanded`` ([q_c (rad);
qdot_c (rad/s)], 2 nq), ``joint_torque_commanded`` (nq, N m: zero, the feedforward torque
a position interface may take: the admittance commands none), ``torque_saturated`` (1:
zero). Discrete state: math.admittance's (p_d, R_d, ydot_d, q_c, qdot_c and a started
flag), updated every period h; until the first update the command is the measured q at
rest.
"""


import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.systems.framework import BasicVector

from systems.leaf_system import WitnessFreeLeafSystem
from systems.closed_chain import contact_types_of, status_error
from systems.closed_chain_impedance_controller import ControlParams, declare_law_inputs
from systems.declared import Choices, OrNull, Range, spec
from systems.joint_servo import SERVO_INERTIA
from systems.math.admittance import ADM_INIT, ADM_Q, admittance_step, state_size
from systems.math.status import OK
from systems.signals import ArmKinematicsData, GraspEstimate


@dataclass
class AdmittanceGains:
    """The admittance's own gains (Scenario field ``admittance``); the object admittance
    itself is Table II's M_o, B_o, K_o, the joint impedance B_j, K_j."""

    tracking_gain_per_s: float = spec(
        default=20.0, unit="1/s", bound=Range(0.0, 1e4),
        doc="k_t: the reference twist's correction by the pose error y - y_d (19)")
    squeeze_gain_m_per_s_per_N: float = spec(
        default=2e-3, unit="(m/s)/N", bound=Range(0.0, 1.0),
        doc="k_v: relative contact velocity per newton of squeeze error (15)")
    squeeze_time_constant_s: Optional[float] = spec(
        default=None, unit="s", bound=OrNull(Range(0.0, 1e3, lo_open=True)),
        doc="null: the squeeze's gain is squeeze_gain_m_per_s_per_N; else the squeeze "
            "loop's time constant, from which k_v follows with the grasp's stiffness (the "
            "servo's at each contact at the start in series with the bushing's: "
            "math.admittance.squeeze_gain_for_time_constant), so the squeeze rises as "
            "1 - exp(-t / tau) whatever the arm")
    servo_frequency_hz: float = spec(
        default=15.0, unit="Hz", bound=Range(0.1, 200.0, lo_open=False),
        doc="the joint servo's natural frequency f (the world side's firmware): "
            "K_p = (2 pi f)^2 M, K_d = 2 zeta (2 pi f) M with M the joint-space inertia at "
            "the start (servo_inertia: the matrix, or its diagonal)")
    servo_damping_ratio: float = spec(
        default=1.0, unit="1", bound=Range(0.0, 10.0, lo_open=True),
        doc="the joint servo's damping ratio zeta")
    servo_inertia: str = spec(
        default="matrix", unit="-", bound=Choices(SERVO_INERTIA),
        doc="the servo's gains from M(q0): 'matrix' (K_p = w^2 M, K_d = 2 zeta w M: every "
            "mode of the free arm at w) or 'diagonal' (per joint from M_ii, the servo "
            "before this field: on coupled joints its modes are far faster than w; the "
            "Panda chatters with it, and validation refuses it there); "
            "systems/joint_servo.py")


@dataclass(frozen=True)
class AdmittanceParams:
    """The checked parameters of math.admittance.admittance_step beside ControlParams."""

    k_track: float
    k_squeeze: float
    squeeze_target: np.ndarray
    period_s: float
    gains: AdmittanceGains


def admittance_params(control: ControlParams, gains: AdmittanceGains, squeeze_target,
                      period_s, squeeze_gain=None) -> AdmittanceParams:
    """Checked AdmittanceParams: B_j must be invertible (the null-space task's rate
    B_j^-1 K_j). `squeeze_gain`: k_v when it is derived (gains.squeeze_time_constant_s
    set: diagrams/experiment/controller.py), else gains.squeeze_gain_m_per_s_per_N."""
    B_j = np.asarray(control.B_j, float)
    sign, logdet = np.linalg.slogdet(B_j)
    if not (sign > 0 and np.isfinite(logdet)) or np.linalg.cond(B_j) > 1e12:
        raise ValueError(f"admittance: B_j must be invertible (the null-space rate "
                         f"B_j^-1 K_j); its diagonal is {np.diag(B_j).tolist()}")
    for name in ("tracking_gain_per_s", "squeeze_gain_m_per_s_per_N"):
        v = getattr(gains, name)
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"admittance.{name} = {v!r}: expected a finite number >= 0")
    if not period_s > 0:
        raise ValueError(f"admittance: period_s = {period_s!r}; expected > 0")
    if gains.squeeze_time_constant_s is not None and squeeze_gain is None:
        raise ValueError("admittance: squeeze_time_constant_s is set but no squeeze gain "
                         "was derived from it")
    k_v = gains.squeeze_gain_m_per_s_per_N if squeeze_gain is None else squeeze_gain
    if not (math.isfinite(k_v) and k_v >= 0):
        raise ValueError(f"admittance: the squeeze gain k_v = {k_v!r}; expected >= 0")
    return AdmittanceParams(float(gains.tracking_gain_per_s), float(k_v),
                            np.asarray(squeeze_target, float).copy(), float(period_s), gains)


class ObjectAdmittanceController(WitnessFreeLeafSystem):
    """The object admittance (module docstring)."""

    def __init__(self, grasp, control: ControlParams, params: AdmittanceParams):
        super().__init__()
        self._types = contact_types_of(grasp)
        self.params = control
        self.admittance = params
        nq = control.nv
        self._nq = nq
        declare_law_inputs(self, self._types, nq)  # the law's ports, the same names
        self._state = self.DeclareDiscreteState(state_size(nq))
        self.DeclarePeriodicDiscreteUpdateEvent(params.period_s, 0.0, self._update)
        self.joint_state_commanded_output = self.DeclareVectorOutputPort(
            "joint_state_commanded", 2 * nq, self._calc_command,
            prerequisites_of_calc={self.xd_ticket(), self.arm_kinematics_input.ticket()})
        self.joint_torque_output = self.DeclareVectorOutputPort(
            "joint_torque_commanded", BasicVector(np.zeros(nq)),
            lambda c, o: o.SetFromVector(np.zeros(nq)), prerequisites_of_calc={
                self.nothing_ticket()})
        self.torque_saturated_output = self.DeclareVectorOutputPort(
            "torque_saturated", BasicVector(np.zeros(1)),
            lambda c, o: o.SetFromVector(np.zeros(1)),
            prerequisites_of_calc={self.nothing_ticket()})

    @classmethod
    def from_params(cls, grasp, control: ControlParams, params: AdmittanceParams):
        return cls(grasp, control, params)

    def step(self, state, kin: ArmKinematicsData, est: GraspEstimate, F, f, pose_des, q_des):
        """(next state, qdot_c) of one period (what the update computes); tests call it."""
        p, a = self.params, self.admittance
        out = np.empty(state_size(self._nq))
        qdot, status = admittance_step(
            kin.buffer, kin.layout.offsets, est.buffer, est.layout.offsets, p.hand, p.nv,
            np.ascontiguousarray(state, float), np.ascontiguousarray(F, float),
            np.ascontiguousarray(f, float), np.ascontiguousarray(pose_des, float),
            np.ascontiguousarray(q_des, float), p.M_o_inv, p.F_star, p.B_o, p.K_o, p.SpS,
            p.S_perp, p.B_j, p.K_j, p.M_j_inv, p.has_M_j, p.mode, p.weighted, a.k_track,
            a.k_squeeze,
            a.squeeze_target, a.period_s, out)
        if status != OK:
            raise status_error(status, est.r, est.p_NO + est.r)
        if not np.all(np.isfinite(out)):
            raise ValueError(f"ObjectAdmittanceController: a non-finite command at the "
                             f"inputs F = {np.asarray(F).tolist()}, q* = "
                             f"{np.asarray(q_des).tolist()}")
        return out, qdot

    def _update(self, context, discrete_state):
        state = context.get_discrete_state(self._state).value()
        out, _ = self.step(state, self.arm_kinematics_input.Eval(context),
                           self.grasp_estimate_input.Eval(context),
                           self.external_wrench_input.Eval(context),
                           self.hand_wrench_input.Eval(context),
                           self.object_pose_desired_input.Eval(context),
                           self.joint_position_desired_input.Eval(context))
        discrete_state.get_mutable_vector(self._state).SetFromVector(out)

    def _calc_command(self, context, output):
        state = context.get_discrete_state(self._state).value()
        nq = self._nq
        if state[ADM_INIT] == 0.0:  # not started: hold the measured q, at rest
            output.SetFromVector(np.concatenate([self.arm_kinematics_input.Eval(context).q,
                                                 np.zeros(nq)]))
            return
        output.SetFromVector(state[ADM_Q:ADM_Q + 2 * nq])
