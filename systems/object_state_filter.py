"""ObjectStateFilter: the object's pose, twist and external wrench from an error-state
Kalman filter (`estimator: ekf`), in place of ObjectStateEstimator (19) and
WrenchEstimator (18) (`estimator: fit`, the paper's). No access to the true object.

The filter (systems/math/object_filter.py, the one implementation, which the fused tick
calls too): nominal state the object pose on SO(3) x R^3, its twist ydot = [v; w] (of O,
frame N) and the external wrench F = [force; moment about O] (frame N) as a random walk;
process model the Newton-Euler equations of (14) under the measured hand wrenches f,
gravity and F with the believed mass, centre of mass and inertia; measurements each
contact frame's pose and velocity from the arm kinematics through the grasp model
(p_OC, R_OC). Each tick: the fit of (19) (math.estimation.estimate_grasp) gives the
geometry (r_i, G) and the first tick's state; math.object_filter.object_filter_step then
updates the filter with this tick's contact poses and velocities, writes the posterior
pose and twist into the grasp estimate and F into the wrench output, and predicts the next
tick's prior with this tick's f. Discrete state: the filter's FILTER_STATE (nominal state,
covariance 18 x 18, gate counter), updated at the controller period.

External wrench jumps: a chi-square test on the innovation's part that moves F
(`wrench_jump_*` fields; math.object_filter's module docstring).

A filter that diverges (covariance not finite or not positive definite, or the NIS above
the chi-square gate for `gate_time_s`; the compliant model's NIS allowing for the stated
stiffness uncertainty) raises ObjectFilterDiverged, a SensorFaultStop: the
run stops and reports it as a sensor fault, under every on_sensor_fault policy (a diverged
filter has no last good estimate to hold: its own state is what failed).

Noise model (`ObjectFilterNoise`, the scenario's `object_filter` fields; defaults derived
from the sensor noise model of the sweep, docs/estimators.md):
F/T noise s_f (per axis) enters the dynamics; joint-velocity noise s_qd gives each contact
velocity the covariance s_qd^2 J_i J_i^T; the compliant grasp lets each contact frame sit
s_p, s_R off its nominal place and move at s_vc, s_wc; unmodelled accelerations q_a,
q_alpha; the random walk q_F of F (steps of the sweep's pushes, docs/estimators.md).

Ports:
- input  ``arm_kinematics``: ArmKinematicsData (abstract).
- input  ``hand_wrench_measured``: f (N, N m), paper ordering, frame N (the checked ones
  with a fault monitor).
- output ``grasp_estimate``: GraspEstimate (abstract): the filter's R_NO, p_NO, quaternion
  and ydot; r_i, G, v_rel, w_rel of the fit (19).
- output ``object_pose_estimated``: [p_NO (m); quaternion wxyz], 7.
- output ``object_velocity_estimated``: ydot = [v (m/s); w (rad/s)] in N, 6.
- output ``object_external_wrench_estimated``: F = [force (N); moment about O (N m)], 6.
"""


import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import ValueProducer

from systems.leaf_system import WitnessFreeLeafSystem
from systems.closed_chain import hand_flags, num_constraints
from systems.declared import Choices, Range, check_fields, spec
from systems.math.estimation import estimate_grasp
from systems.math.layout import GRASP_ESTIMATE, BoundLayout
from systems.math.object_filter import (
    DIVERGED_COVARIANCE, DIVERGED_JUMPS, FILTER_PARAMS, FILTER_STATE, FP_COMPLIANCE, FP_GRAVITY, FP_MASS,
    GRASP_COMPLIANT, object_filter_step,
)
from systems.math.status import FILTER_DIVERGED, OK
from systems.object_state_estimator import checked_grasp_model
from systems.sensor_faults import FAULT_FILTER_DIVERGED, SensorFaultStop
from systems.signals import ArmKinematicsData, GraspEstimate

ESTIMATORS = ("fit", "ekf")
# How the filter sees the object through the contacts (object_filter.grasp_model):
# 'rigid', each contact frame on its nominal place on the object (the pose and velocity
# measurements, within s_p, s_R, s_vc, s_wc); 'compliant', each contact a spring-damper
# (the grasp_* stiffness and damping) whose measured wrench is the measurement.
GRASP_MODELS = ("rigid", "compliant")
# The wrench-jump test (object_filter.wrench_jump_test; math.object_filter's
# wrench_jump_statistic): 'chi_square' or 'off'.
WRENCH_JUMP_TESTS = ("chi_square", "off")

# The initial standard deviations of the error state [dp; dth; dv; dw; dF] (the first
# tick starts from the fit, which is this good at rest): a few mm and degrees, a few cm/s,
# and the size of the object's weight for the wrench.
INITIAL_STD = np.array([5e-3] * 3 + [0.05] * 3 + [0.05] * 3 + [0.2] * 3 + [5.0] * 3
                       + [1.0] * 3)


@dataclass
class ObjectFilterNoise:
    """The noise model of the object-state filter (estimator: ekf): what the controller
    believes of its sensors and of the grasp. Defaults: the sweep's sensor noise model and
    the shipped grasp's compliance (the derivation: docs/estimators.md)."""

    force_std_N: float = spec(
        default=0.5, unit="N", bound=Range(0.0, lo_open=True),
        doc="F/T force noise per axis the filter assumes (the sweep's F/T noise)")
    torque_std_N_m: float = spec(
        default=0.05, unit="N m", bound=Range(0.0, lo_open=True),
        doc="F/T torque noise per axis the filter assumes (the sweep's)")
    joint_velocity_std_rad_per_s: float = spec(
        default=0.01, unit="rad/s", bound=Range(0.0, lo_open=True),
        doc="joint-velocity noise the filter assumes (the sweep's); each contact's "
            "velocity gets the covariance s^2 J_i J_i^T")
    contact_position_std_m: float = spec(
        default=1e-3, unit="m", bound=Range(0.0, lo_open=True),
        doc="how far a contact frame sits from its nominal place on the object (the "
            "bushing's deflection under the 10 N squeeze per hand: 10 N / 1e4 N/m)")
    contact_rotation_std_rad: float = spec(
        default=0.05, unit="rad", bound=Range(0.0, lo_open=True),
        doc="the same for a hand's orientation: its rotation in the bushing under the "
            "internal moments that build up where nothing regulates them (up to 5 N m / "
            "100 N m/rad)")
    contact_velocity_std_m_per_s: float = spec(
        default=5e-3, unit="m/s", bound=Range(0.0, lo_open=True),
        doc="a contact's own velocity in the compliant grasp (measured in the paper's "
            "experiment under the sweep's noise: 3-4 mm/s per axis)")
    contact_angular_velocity_std_rad_per_s: float = spec(
        default=0.05, unit="rad/s", bound=Range(0.0, lo_open=True),
        doc="the same for a hand's angular velocity (the translational one over the "
            "0.1 m of a hand)")
    acceleration_density: float = spec(
        default=0.01, unit="m/s^2/sqrt(Hz)", bound=Range(0.0, lo_open=True),
        doc="unmodelled linear acceleration of O (white, spectral density q_a)")
    angular_acceleration_density: float = spec(
        default=0.1, unit="rad/s^2/sqrt(Hz)", bound=Range(0.0, lo_open=True),
        doc="unmodelled angular acceleration (q_alpha)")
    external_force_rate_N_per_sqrt_s: float = spec(
        default=2.7, unit="N/sqrt(s)", bound=Range(0.0, lo_open=True),
        doc="the random walk of the external force, per axis, q_F: the intensity of "
            "steps of mean square size E|dF|^2 at a rate lam, q_F^2 = lam E|dF|^2 / 3 "
            "(a compound Poisson process's covariance is a Wiener process's of that "
            "intensity, for which the filter is the best linear estimator), with the "
            "randomized sweep's pushes: 0-10 N uniform in a uniform direction (E|dF|^2 = "
            "100/3 N^2), on and off in its 3 s run (lam = 2/3 per s): 2.7 N/sqrt(s)")
    external_torque_rate_N_m_per_sqrt_s: float = spec(
        default=0.54, unit="N m/sqrt(s)", bound=Range(0.0, lo_open=True),
        doc="the same for the external moment: those pushes applied at the contacts' "
            "0.2 m from O (0.2 m q_F)")
    grasp_model: str = spec(
        default="compliant", unit="-", bound=Choices(GRASP_MODELS),
        doc="'compliant': each contact joins the object through a spring-damper (the "
            "grasp_* fields) and its measured wrench, with the hand's measured pose and "
            "velocity, is the measurement; 'rigid': the contact frames' poses and "
            "velocities as measurements of the object's, within contact_*_std")
    grasp_stiffness_N_per_m: float = spec(
        default=1.0e4, unit="N/m", bound=Range(0.0, lo_open=True),
        doc="the grasp's translational stiffness per axis the compliant model believes "
            "(the shipped bushing's)")
    grasp_damping_N_s_per_m: float = spec(
        default=150.0, unit="N s/m", bound=Range(0.0, lo_open=True),
        doc="its translational damping per axis (the shipped bushing's)")
    grasp_torque_stiffness_N_m_per_rad: float = spec(
        default=100.0, unit="N m/rad", bound=Range(0.0, lo_open=True),
        doc="a hand's rotational stiffness per axis (the shipped bushing's)")
    grasp_torque_damping_N_m_s_per_rad: float = spec(
        default=1.0, unit="N m s/rad", bound=Range(0.0, lo_open=True),
        doc="a hand's rotational damping per axis (the shipped bushing's)")
    wrench_jump_test: str = spec(
        default="chi_square", unit="-", bound=Choices(WRENCH_JUMP_TESTS),
        doc="a jump of the external wrench at an unknown time (a push on or off), on top of "
            "its random walk: 'chi_square', each tick's innovation part that moves F "
            "(T = dF^T C^-1 dF, C = K_F S K_F^T its covariance: chi-square with 6 degrees "
            "of freedom where the model holds) tested at wrench_jump_false_alarm_rate_per_s;"
            " on detection the prior gets the jump's covariance (wrench_jump_*_std, in the "
            "last period, through the dynamics) and the tick is updated again; 'off': the "
            "random walk alone")
    wrench_jump_rate_per_s: float = spec(
        default=2.0 / 3.0, unit="1/s", bound=Range(0.0, lo_open=True),
        doc="the rate of the jumps the test is for: the randomized sweep's pushes, on and "
            "off in its 3 s run (2/3 per s); with the false alarms' rate it bounds how many "
            "detections the gate's time may hold (a Poisson quantile at gate_probability): "
            "more are a divergence, a sensor fault")
    wrench_jump_false_alarm_rate_per_s: float = spec(
        default=1.0 / 15.0, unit="1/s", bound=Range(0.0, lo_open=True),
        doc="the jump test's false alarms per second where nothing jumps (per tick: this "
            "times the period, the chi-square test's probability): a tenth of the rate of "
            "the randomized sweep's pushes' steps (on and off in its 3 s run: 2/3 per s), "
            "so one alarm in ten is false")
    wrench_jump_window_s: float = spec(
        default=0.01, unit="s", bound=Range(0.0, lo_open=True),
        doc="the time constant of the discounted sum over which the jump test collects "
            "the wrench's corrections (longer: smaller jumps found, later): 10 ms, the time "
            "in which the random walk alone takes up a third of a step (the push, "
            "docs/estimators.md)")
    wrench_jump_force_std_N: float = spec(
        default=math.sqrt(100.0 / 9.0), unit="N", bound=Range(0.0, lo_open=True),
        doc="the prior size of a jump of the external force, per axis: the randomized "
            "sweep's pushes, 0-10 N uniform in a uniform direction, E|dF|^2 = 100/3 N^2, "
            "100/9 N^2 per axis (3.33 N)")
    wrench_jump_torque_std_N_m: float = spec(
        default=0.2 * math.sqrt(100.0 / 9.0), unit="N m", bound=Range(0.0, lo_open=True),
        doc="the same for the external moment: those pushes at the contacts' 0.2 m from O "
            "(as external_torque_rate: 0.2 m x 3.33 N = 0.67 N m)")
    grasp_stiffness_relative_std: float = spec(
        default=0.5, unit="1", bound=Range(0.0),
        doc="the compliant model's gate only: how uncertain the grasp's stiffness is, as "
            "one factor (1 + e) on every bushing's springs, rms of e: the gate's NIS takes "
            "the springs' share of the predicted reading times e as an unknown bias of the "
            "innovation (rank one: nu^T (S + b b^T)^-1 nu). 0.5: the randomized sweep's "
            "stiffness factor, uniform on [0.5, 2] about the believed, E[(c - 1)^2] = 0.25")
    gate_probability: float = spec(
        default=0.999999, unit="1", bound=Range(0.5, 1.0, hi_open=True),
        doc="the chi-square gate on the normalised innovation squared (NIS; rigid model: "
            "the innovation's, 12 degrees of freedom, the pose and twist; compliant: the "
            "stacked one, a degree of freedom per row of the hand wrenches): its quantile")
    gate_time_s: float = spec(
        default=0.1, unit="s", bound=Range(0.0, lo_open=True),
        doc="how long the NIS may stay above the gate before the filter counts as "
            "diverged (a sensor fault)")


class ObjectFilterDiverged(SensorFaultStop):
    """The object-state filter diverged: the run stops, reported as a sensor fault."""

    def __init__(self, reason: int, time: float, nis: float, gate: float, gate_s: float,
                 jump_limit: float = math.nan):
        RuntimeError.__init__(self, (
            f"sensor fault: the object-state filter diverged at t = {time:.4f} s: "
            + ("its state or covariance is not finite or not positive definite"
               if reason == DIVERGED_COVARIANCE else
               f"it detected jumps of the external wrench faster than its stated rates "
               f"allow (more than {jump_limit:g} within {gate_s:g} s: "
               f"object_filter.wrench_jump_rate_per_s)"
               if reason == DIVERGED_JUMPS else
               f"its normalised innovation squared {nis:.4g} stayed above the gate "
               f"{gate:.4g} for {gate_s:g} s (object_filter.gate_time_s)")
            + "; stop"))
        self.sensor, self.time, self.reason = 0, float(time), int(reason)
        self.fault = FAULT_FILTER_DIVERGED


@dataclass(frozen=True)
class ObjectFilterParams:
    """The filter's packed parameters (FILTER_PARAMS) and its state layout: what
    math.object_filter.object_filter_step needs besides the signals (public, so that the
    fused tick passes the same numbers)."""

    packed: np.ndarray
    offsets: np.ndarray
    state_layout: BoundLayout
    gate: float
    gate_ticks: int
    period_s: float
    jump_limit: float = math.nan

    def rest_sag(self, contacts: int) -> np.ndarray:
        """The translation (m, frame N) by which the compliant model believes the object
        hangs at rest below the pose the contacts' rigid fit gives: its believed weight
        m g on the `contacts` spring-dampers of believed stiffness k, m g / (contacts k)
        (the simulated world's preload_weight, there with the true values; the moment of
        an off-centre weight is left out, as there). Zero for the rigid model, which
        believes the contacts on the object."""
        a = self.offsets[2 * FP_COMPLIANCE]  # [model, k, d, k_t, d_t]
        model, k = self.packed[a], self.packed[a + 1]
        if model != GRASP_COMPLIANT:
            return np.zeros(3)
        mass = self.packed[self.offsets[2 * FP_MASS]]
        gravity = self.packed[self.offsets[2 * FP_GRAVITY]:self.offsets[2 * FP_GRAVITY + 1]]
        return mass * gravity / (contacts * k)

    def initial_state(self) -> np.ndarray:
        """The state before the first tick (not started: it starts from the fit)."""
        return self.state_layout.new()

    def raise_if_diverged(self, status: int, state_next, time: float):
        """ObjectFilterDiverged for a FILTER_DIVERGED status."""
        if status == FILTER_DIVERGED:
            s = self.state_layout.views(state_next)
            raise ObjectFilterDiverged(int(s["reason"][0]), time, float(s["nis"][0]),
                                       self.gate, self.gate_ticks * self.period_s,
                                       self.jump_limit)


def _positive_definite(name: str, A) -> np.ndarray:
    A = np.asarray(A, float)
    if A.shape != (3, 3) or not np.all(np.isfinite(A)) or not np.allclose(A, A.T, atol=1e-12):
        raise ValueError(f"{name} = {A.tolist()}: expected a finite symmetric 3 x 3 matrix")
    eig = np.linalg.eigvalsh(A)
    if not eig.min() > 0:
        raise ValueError(f"{name} = {A.tolist()} has eigenvalues {eig.tolist()}: expected "
                         f"a positive-definite inertia (all > 0)")
    return A


def object_filter_params(contact_types, noise: ObjectFilterNoise, mass_kg: float,
                         com_in_object_m, inertia_about_com_kg_m2, gravity,
                         period_s: float) -> ObjectFilterParams:
    """The checked parameters of the filter: the believed object (mass > 0, centre of mass
    in O, inertia about the centre of mass in O's axes, positive definite), gravity, the
    controller period and the noise model. A bad value raises a ValueError naming it."""
    from scipy.stats import chi2, poisson

    types = tuple(contact_types)
    m = num_constraints(types)
    if not (math.isfinite(mass_kg) and mass_kg > 0):
        raise ValueError(f"the object-state filter needs the object mass > 0 (its dynamics "
                         f"divide by it), got {mass_kg!r}")
    if not (math.isfinite(period_s) and period_s > 0):
        raise ValueError(f"period_s = {period_s!r}: expected > 0")
    # every field against its declared bound (the scenario loader's check, for a caller
    # that builds the noise model itself): the noise levels > 0 (0 makes the covariance
    # singular), the stiffness's relative std >= 0, the gate's probability in [0.5, 1)
    check_fields(noise, "object_filter")
    p_OG = np.asarray(com_in_object_m, float)
    g = np.asarray(gravity, float)
    if p_OG.shape != (3,) or g.shape != (3,):
        raise ValueError(f"com_in_object_m and gravity must be 3-vectors, got "
                         f"{p_OG.shape} and {g.shape}")
    I_G = _positive_definite("the object's inertia about its centre of mass",
                             inertia_about_com_kg_m2)
    hand = hand_flags(types)
    std = []
    for is_hand in hand:
        std += [noise.force_std_N] * 3 + ([noise.torque_std_N_m] * 3 if is_hand else [])
    # the gated NIS: the rigid model's innovation, 12 degrees of freedom (the pose and
    # twist); the compliant model's stacked one, m (math.object_filter's docstrings)
    compliant = noise.grasp_model == "compliant"
    gate = float(chi2.ppf(noise.gate_probability, m if compliant else 12))
    gate_ticks = max(1, int(math.ceil(noise.gate_time_s / period_s - 1e-9)))
    # the jump test: chi-square, 6 degrees of freedom, at the false-alarm probability per
    # tick (the rate times the period); 0: no test
    alarm = noise.wrench_jump_false_alarm_rate_per_s * period_s
    if noise.wrench_jump_test == "chi_square" and not alarm < 0.5:
        raise ValueError(f"object_filter.wrench_jump_false_alarm_rate_per_s = "
                         f"{noise.wrench_jump_false_alarm_rate_per_s!r}: expected below "
                         f"0.5 per period ({0.5 / period_s:g} per s)")
    jump_threshold = float(chi2.isf(alarm, 6)) if noise.wrench_jump_test == "chi_square" \
        else 0.0
    # the most detections within the gate's time the stated rates allow at the gate's
    # probability (Poisson; more are a divergence)
    jump_limit = float(poisson.ppf(noise.gate_probability, (
        noise.wrench_jump_rate_per_s + noise.wrench_jump_false_alarm_rate_per_s)
        * gate_ticks * period_s))
    values = dict(
        mass=mass_kg, p_OG=p_OG, I_G=I_G, gravity=g, h=period_s,
        wrench_std=np.array(std, float),
        accel_density=[noise.acceleration_density, noise.angular_acceleration_density],
        wrench_rate=[noise.external_force_rate_N_per_sqrt_s] * 3
        + [noise.external_torque_rate_N_m_per_sqrt_s] * 3,
        pose_std=[noise.contact_position_std_m, noise.contact_rotation_std_rad],
        joint_velocity_std=noise.joint_velocity_std_rad_per_s,
        contact_velocity_std=[noise.contact_velocity_std_m_per_s,
                              noise.contact_angular_velocity_std_rad_per_s],
        initial_std=INITIAL_STD, gate=gate, gate_ticks=gate_ticks,
        compliance=[1.0 if compliant else 0.0, noise.grasp_stiffness_N_per_m,
                    noise.grasp_damping_N_s_per_m, noise.grasp_torque_stiffness_N_m_per_rad,
                    noise.grasp_torque_damping_N_m_s_per_rad],
        jump_threshold=jump_threshold,
        jump_decay=math.exp(-period_s / noise.wrench_jump_window_s),
        stiffness_std=noise.grasp_stiffness_relative_std,
        jump_limit=jump_limit,
        jump_var=[noise.wrench_jump_force_std_N ** 2] * 3
        + [noise.wrench_jump_torque_std_N_m ** 2] * 3)
    bound = FILTER_PARAMS.bind(m=m)
    packed = bound.new()
    for name in FILTER_PARAMS.names:
        bound.view(packed, name)[...] = values[name]
    packed.setflags(write=False)
    return ObjectFilterParams(packed=packed, offsets=bound.offsets,
                              state_layout=FILTER_STATE.bind(), gate=gate,
                              gate_ticks=gate_ticks, period_s=float(period_s),
                              jump_limit=jump_limit)


class ObjectStateFilter(WitnessFreeLeafSystem):
    """The object-state filter (module docstring) with ObjectStateEstimator's and
    WrenchEstimator's output ports."""

    def __init__(self, p_OC, R_OC, contact_types, params: ObjectFilterParams):
        super().__init__()
        self._p_OC, self._R_OC = checked_grasp_model(p_OC, R_OC, contact_types)
        self._types = tuple(contact_types)
        n = len(self._types)
        m = num_constraints(self._types)
        if params.packed.size != FILTER_PARAMS.bind(m=m).size:
            raise ValueError(f"ObjectFilterParams for {params.packed.size} parameters; "
                             f"expected those of contact types {list(self._types)}")
        self.params = params
        self._hand = hand_flags(self._types)
        self._m = m
        self._layout = GRASP_ESTIMATE.bind(n=n, m=m)
        self._pose = slice(self._layout.slice("p_NO").start,
                           self._layout.slice("quaternion").stop)
        self._ydot = self._layout.slice("ydot")
        self.arm_kinematics_input = self.DeclareAbstractInputPort(
            "arm_kinematics", AbstractValue.Make(ArmKinematicsData.empty(self._types, 1)))
        self.hand_wrench_input = self.DeclareVectorInputPort("hand_wrench_measured", m)
        self._state = self.DeclareDiscreteState(params.initial_state())
        self.DeclarePeriodicDiscreteUpdateEvent(params.period_s, 0.0, self._update)
        self._tick = self.DeclareCacheEntry(
            "one filter tick: (grasp estimate, F, next state)", ValueProducer(
                allocate=lambda: AbstractValue.Make(None), calc=self._calc_tick),
            {self.arm_kinematics_input.ticket(), self.hand_wrench_input.ticket(),
             self.xd_ticket()})
        deps = {self._tick.ticket()}
        self.grasp_estimate_output = self.DeclareAbstractOutputPort(
            "grasp_estimate", lambda: AbstractValue.Make(GraspEstimate.empty(self._types)),
            lambda c, v: v.set_value(self._tick.Eval(c)[0]), prerequisites_of_calc=deps)
        self.object_pose_output = self.DeclareVectorOutputPort(
            "object_pose_estimated", 7,
            lambda c, o: o.SetFromVector(self._tick.Eval(c)[0].buffer[self._pose]),
            prerequisites_of_calc=deps)
        self.object_velocity_output = self.DeclareVectorOutputPort(
            "object_velocity_estimated", 6,
            lambda c, o: o.SetFromVector(self._tick.Eval(c)[0].buffer[self._ydot]),
            prerequisites_of_calc=deps)
        self.external_wrench_output = self.DeclareVectorOutputPort(
            "object_external_wrench_estimated", 6,
            lambda c, o: o.SetFromVector(self._tick.Eval(c)[1]), prerequisites_of_calc=deps)

    def compute(self, kin: ArmKinematicsData, f, state):
        """(grasp estimate, F, the next state) for one tick from the filter's state;
        raises ObjectFilterDiverged when it diverges (time unknown here: nan)."""
        est, F, nxt, status = self._step(kin, f, state)
        if status != OK:
            self.params.raise_if_diverged(status, nxt, math.nan)
        return est, F, nxt

    def _step(self, kin, f, state):
        p = self.params
        est = GraspEstimate.wrap(self._layout.new(), self._layout)
        estimate_grasp(kin.buffer, kin.layout.offsets, est.buffer, self._layout.offsets,
                       self._hand, kin.num_joints, self._p_OC, self._R_OC)
        F = np.empty(6)
        nxt = np.empty(p.state_layout.size)
        status = object_filter_step(
            np.ascontiguousarray(state, float), p.state_layout.offsets, kin.buffer,
            kin.layout.offsets, est.buffer, self._layout.offsets,
            np.ascontiguousarray(f, float), self._hand, kin.num_joints, self._p_OC,
            self._R_OC, p.packed, p.offsets, nxt, F)
        return est, F, nxt, status

    def _calc_tick(self, context, value):
        est, F, nxt, status = self._step(self.arm_kinematics_input.Eval(context),
                                         self.hand_wrench_input.Eval(context),
                                         context.get_discrete_state(self._state).value())
        if status != OK:
            self.params.raise_if_diverged(status, nxt, context.get_time())
        value.set_value((est, F, nxt))

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            self._tick.Eval(context)[2])
