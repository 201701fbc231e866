"""The two sides of the experiment's boundary, from a Scenario.

(The world's sensors, what a robot offers its controller, are in
diagrams/world/simulated_robot.py.)

- The controller: `controller_config`, the one translation of the scenario's fields into a
  `systems.controller_config.ControllerConfig`, from which `add_controller` builds the
  `systems.object_impedance_controller.ObjectImpedanceController` of either stack.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from diagrams.world.plant import GRAVITY, WorldHandles, object_grasp_model
from diagrams.scenario.fields import Scenario, as_matrix
from systems.closed_chain import task_selection
from systems.closed_chain_impedance_controller import ImpedanceGains, control_params
from systems.controller_config import ControllerConfig
from systems.interaction_force_pi import squeeze_params
from systems.math.layout import TELEMETRY
from systems.object_impedance_controller import ObjectImpedanceController
from systems.object_state_filter import object_filter_params
from systems.sensor_faults import monitor_params

# The controller's telemetry signals the experiment logs (its output ports; with a fault
# monitor also sensor_fault_status and sensor_fault_action).
LOGGED_SIGNALS = tuple(TELEMETRY.names)


def impedance_gains(scenario: Scenario, joint_names) -> ImpedanceGains:
    """Table II's gains of the scenario as the controller's ImpedanceGains (joint gains as
    diagonal matrices in the order of `joint_names`)."""
    g = scenario.gains
    n = len(joint_names)

    def joint_diag(values: dict, default=0.0):
        d = np.full(n, float(default))
        for name, v in values.items():
            if name not in joint_names:
                raise ValueError(f"unknown joint {name!r}; the robot has joints {joint_names}")
            d[joint_names.index(name)] = float(v)
        return np.diag(d)

    M_j = None if g.M_j == "M" else joint_diag(g.M_j_diagonal)
    return ImpedanceGains(
        M_o=as_matrix(g.M_o, "gains.M_o"), B_o=as_matrix(g.B_o, "gains.B_o"),
        K_o=as_matrix(g.K_o, "gains.K_o"), F_star=np.asarray(g.F_star, float),
        B_j=joint_diag(g.B_j, g.B_j_all), K_j=joint_diag(g.K_j), M_j=M_j)


def torque_limits(scenario: Scenario, joint_names):
    """The per-joint torque limit vector (N m) of `torque_limit_N_m` (all joints) and
    `torque_limits_N_m` (per joint; the smaller applies), or None when neither is set."""
    if scenario.torque_limit_N_m is None and not scenario.torque_limits_N_m:
        return None
    limit = np.full(len(joint_names), np.inf if scenario.torque_limit_N_m is None
                    else float(scenario.torque_limit_N_m))
    for name, value in scenario.torque_limits_N_m.items():
        if name not in joint_names:
            raise ValueError(f"unknown joint {name!r} in torque_limits_N_m; the robot has "
                             f"joints {joint_names}")
        i = joint_names.index(name)
        limit[i] = min(limit[i], float(value))
    return limit


def _believed_mass(scenario: Scenario, world: WorldHandles) -> float:
    """The object mass the controller believes (eq. 18): the scenario's, else the true."""
    true_mass = (scenario.object_mass_kg if scenario.object_mass_kg is not None
                 else world.object_body.default_mass())
    return float(scenario.controller_object_mass_kg
                 if scenario.controller_object_mass_kg is not None else true_mass)


def _believed_inertia(scenario: Scenario, world: WorldHandles, mass: float) -> np.ndarray:
    """The object's rotational inertia about its centre of mass, in its own axes (kg m^2),
    that the object-state filter believes: the model file's, scaled to the believed mass."""
    body = world.object_body
    M = body.default_spatial_inertia()
    I_cm = M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
    return np.ascontiguousarray(I_cm * (mass / body.default_mass()), float)


def object_filter(scenario: Scenario, world: WorldHandles, types, period: float):
    """The object-state filter's parameters of `estimator: ekf` (None for 'fit')."""
    if scenario.estimator != "ekf":
        return None
    mass = _believed_mass(scenario, world)
    return object_filter_params(types, scenario.object_filter, mass,
                                world.object_body.default_com(),
                                _believed_inertia(scenario, world, mass), GRAVITY, period)
def qp_config(scenario: Scenario, controller_plant: MultibodyPlant, joint_names, types):
    """The task-priority QP's parameters of `controller: qp` (None otherwise): the
    controller plant's joint limits, the squeeze gain and targets, the friction
    coefficient."""
    if scenario.controller != "qp":
        return None
    from systems.closed_chain import contact_pairs
    from systems.task_priority_qp_controller import qp_params

    pairs = len(contact_pairs(len(types)))
    return qp_params(types, len(joint_names), controller_plant.GetPositionLowerLimits(),
                     controller_plant.GetPositionUpperLimits(), scenario.gains.k_P,
                     np.broadcast_to(np.asarray(scenario.interaction_force_target_N, float),
                                     (pairs,)), scenario.friction_coefficient)


def admittance_config(scenario: Scenario, control, types, world=None,
                      controller_plant=None, joint_names=None):
    """The admittance's parameters of `controller: admittance` (None otherwise)."""
    if scenario.controller != "admittance":
        return None
    from systems.closed_chain import contact_pairs
    from systems.object_admittance_controller import admittance_params

    pairs = len(contact_pairs(len(types)))
    k_v = None
    if scenario.admittance.squeeze_time_constant_s is not None:
        k_v = squeeze_gain_from_time_constant(scenario, world, controller_plant, joint_names)
    return admittance_params(control, scenario.admittance, np.broadcast_to(
        np.asarray(scenario.interaction_force_target_N, float), (pairs,)),
        scenario.controller_period_s, k_v)


def squeeze_gain_from_time_constant(scenario: Scenario, world: WorldHandles,
                                    controller_plant: MultibodyPlant, joint_names) -> float:
    """k_v of `admittance.squeeze_time_constant_s` (math.admittance.
    squeeze_gain_for_time_constant) at the initial joint angles, from what the controller
    is told about the arm and the grasp: its own plant's contact Jacobians, the servo's
    joint stiffness K_p (systems/joint_servo.servo_gains, the same gains the world's servo
    has: its firmware's published model) and the grasp bushings' stiffness (the scenario's
    `bushing`, per axis of the robot's contact frame)."""
    from pydrake.multibody.tree import JacobianWrtVariable

    from diagrams.world.plant import joint_positions
    from systems.joint_servo import servo_gains
    from systems.math.admittance import squeeze_gain_for_time_constant
    from systems.math.squeeze import squeeze_matrix

    a = scenario.admittance
    q0 = joint_positions(joint_names, world.joints, scenario.initial_state.joint_positions_deg,
                         "initial_state.joint_positions_deg")
    K_p, _ = servo_gains(controller_plant, q0, a.servo_frequency_hz, a.servo_damping_ratio,
                         a.servo_inertia)
    K_p = np.diag(K_p) if K_p.ndim == 1 else K_p
    ctx = controller_plant.CreateDefaultContext()
    controller_plant.SetPositions(ctx, q0)
    W = controller_plant.world_frame()
    k_b = np.asarray(scenario.bushing.force_stiffness_N_per_m, float)
    p, C_servo, C_contact = [], [], []
    for name in world.grasp.robot_contact_frames:
        frame = controller_plant.GetFrameByName(name)
        X = frame.CalcPoseInWorld(ctx)
        J = controller_plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, frame, np.zeros(3), W, W)
        R = X.rotation().matrix()
        p.append(X.translation())
        C_servo.append(J @ np.linalg.solve(K_p, J.T))
        C_contact.append(R @ np.diag(1.0 / k_b) @ R.T)
    k_v, _ = squeeze_gain_for_time_constant(a.squeeze_time_constant_s, squeeze_matrix(p),
                                            C_servo, C_contact)
    return k_v


def controller_config(scenario: Scenario, world: WorldHandles,
                      controller_plant: MultibodyPlant, joint_names) -> ControllerConfig:
    """The controller's parameters from the scenario: the one place where scenario fields
    become controller parameters (both stacks take theirs from the result). The grasp
    model (p_OC, R_OC) and the default object mass come from the object's model file, as
    a robot's configuration would: the controller never sees the simulated world."""
    grasp = world.grasp
    types = tuple(grasp.contact_types)
    period = scenario.controller_period_s
    p_OC, R_OC = object_grasp_model(world.plant, grasp)
    g = scenario.gains
    task = task_selection(scenario.task, scenario.selection_matrix or None)
    monitor = None
    if scenario.sensor_faults:
        monitor = monitor_params(types, scenario.on_sensor_fault, period,
                                 scenario.sensor_fault_hold_max_s,
                                 scenario.sensor_fault_jump_limit_N)
    control = control_params(types, task, impedance_gains(scenario, joint_names),
                             len(joint_names), scenario.annihilator, scenario.projector,
                             scenario.primary_damping, torque_limits(scenario, joint_names),
                             scenario.torque_limit_mode)
    return ControllerConfig(
        controller_plant=controller_plant,
        contact_frame_names=tuple(grasp.robot_contact_frames), contact_types=types,
        p_OC=np.ascontiguousarray(p_OC, float), R_OC=np.ascontiguousarray(R_OC, float),
        object_mass_kg=_believed_mass(scenario, world),
        com_in_object_m=np.ascontiguousarray(world.object_body.default_com(), float),
        gravity=np.ascontiguousarray(GRAVITY, float), task=task,
        squeeze=squeeze_params(types, scenario.interaction_force_target_N, g.k_P, g.k_I,
                               g.integral_limit_N_s, period, scenario.internal_wrench),
        control=control,
        period_s=period, kinematics=scenario.kinematics, monitor=monitor,
        stack=scenario.controller_stack,
        object_filter=object_filter(scenario, world, types, period), law=scenario.controller,
        qp=qp_config(scenario, controller_plant, joint_names, types),
        admittance=admittance_config(scenario, control, types, world, controller_plant,
                                     joint_names))


def add_controller(builder, config: ControllerConfig,
                   name: str = "object_impedance_controller") -> ObjectImpedanceController:
    """The controller of `config` in `builder`, named (its ports: the ObjectImpedance-
    Controller docstring)."""
    return builder.AddNamedSystem(name, ObjectImpedanceController(config))
