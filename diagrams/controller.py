"""The controller side of the experiment: its six systems, one per equation, and the two
ways of putting them into a diagram (the option `controller_stack`, dispatched in one
place, `ADD_STACK`, like every string option of diagrams/options.py).

- `make_controller_systems`: the six LeafSystems (not yet in a builder);
- `add_measured_arm_state`: the arm state they read (with joint-velocity noise if asked);
- `add_modular_stack`: the six in the diagram, wired port to port (the default, the paper's
  structure, what diagram.svg shows);
- `add_fused_stack`: the same computations in one `systems.control_stack.ControlStack`.

Both return a `Stack`: the logged signals' output ports and the two reference inputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import OutputPort

from diagrams.options import FUSED, MODULAR
from diagrams.plant import GRAVITY, WorldHandles, object_grasp_model
from diagrams.scenario import Scenario, as_matrix
from systems.arm_kinematics import ArmKinematics
from systems.closed_chain import task_selection
from systems.closed_chain_impedance_controller import (
    ClosedChainImpedanceController,
    ImpedanceGains,
    control_params,
)
from systems.control_stack import ControlStack, ControlStackConfig
from systems.hand_wrench_sensor import HandWrenchSensor
from systems.interaction_force_pi import InteractionForcePI, squeeze_params
from systems.joint_state_sensor import JointStateSensor
from systems.object_state_estimator import ObjectStateEstimator
from systems.sensor_faults import SensorFaultInjector, SensorFaultMonitor
from systems.wrench_estimator import WrenchEstimator

# The controller-side signals the experiment logs (port names of the systems that make
# them, and of ControlStack).
LOGGED_SIGNALS = ("object_pose_estimated", "object_velocity_estimated", "hand_wrench_measured",
                  "interaction_force_measured", "object_external_wrench_estimated",
                  "joint_torque_commanded", "torque_saturated", "contact_positions")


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


def _named(name, system):
    system.set_name(name)
    return system


@dataclass
class Stack:
    """What the rest of the diagram needs of the controller stack, modular or fused."""

    signals: dict  # LOGGED_SIGNALS name -> OutputPort
    joint_position_desired: object  # InputPort
    object_pose_desired: object  # InputPort
    telemetry: ControlStack | None = None  # the fused stack, which logs one vector


def _believed_mass(scenario: Scenario, world: WorldHandles) -> float:
    """The object mass the controller believes (eq. 18): the scenario's, else the true."""
    true_mass = (scenario.object_mass_kg if scenario.object_mass_kg is not None
                 else world.object_body.default_mass())
    return float(scenario.controller_object_mass_kg
                 if scenario.controller_object_mass_kg is not None else true_mass)


def make_controller_systems(scenario: Scenario, world: WorldHandles,
                            controller_plant: MultibodyPlant, joint_names) -> dict:
    """The six systems of the controller, one per equation, not yet in a builder:
    sensing, kinematics (5), (16), the estimate (19), (18), the PI (15), (20)-(22)."""
    plant, grasp = world.plant, world.grasp
    types = grasp.contact_types
    period = scenario.controller_period_s
    kin = _named("arm_kinematics", ArmKinematics(
        controller_plant, grasp.robot_contact_frames, types, backend=scenario.kinematics))
    sensor = _named("hand_wrench_sensor", HandWrenchSensor(
        plant, world.bushings, types, scenario.sensor_noise, period, controller_plant,
        backend=scenario.bushing_model))
    p_OC, R_OC = object_grasp_model(plant, grasp)
    estimator = _named("object_state_estimator", ObjectStateEstimator(p_OC, R_OC, types))
    wrench_est = _named("wrench_estimator", WrenchEstimator(
        sensor.hand_wrench_output.size(), _believed_mass(scenario, world),
        world.object_body.default_com(), GRAVITY))
    g = scenario.gains
    pi = _named("interaction_force_pi", InteractionForcePI(
        types, scenario.interaction_force_target_N, g.k_P, g.k_I, g.integral_limit_N_s,
        period, scenario.internal_wrench))
    task = task_selection(scenario.task, scenario.selection_matrix or None)
    controller = _named("controller", ClosedChainImpedanceController(
        types, task, impedance_gains(scenario, joint_names), len(joint_names),
        scenario.annihilator, scenario.projector, scenario.primary_damping,
        torque_limits(scenario, joint_names), scenario.torque_limit_mode))
    systems = dict(arm_kinematics=kin, hand_wrench_sensor=sensor, estimator=estimator,
                   wrench_estimator=wrench_est, interaction_force_pi=pi, controller=controller)
    if scenario.sensor_faults:
        systems["sensor_fault_injector"] = _named("sensor_fault_injector", SensorFaultInjector(
            types, scenario.sensor_faults, period))
        systems["sensor_fault_monitor"] = _named("sensor_fault_monitor", SensorFaultMonitor(
            types, len(joint_names), scenario.on_sensor_fault, period,
            scenario.sensor_fault_hold_max_s, scenario.sensor_fault_jump_limit_N))
    return systems


def add_measured_arm_state(builder, scenario: Scenario, world: WorldHandles, nq: int,
                           systems: dict) -> OutputPort:
    """The arm state the controller reads: the plant's, or through a JointStateSensor that
    adds velocity noise when the scenario asks for it."""
    robot_state = world.robot_state_output
    noise = scenario.sensor_noise
    if noise.joint_velocity_std_rad_per_s <= 0:
        return robot_state
    joint_sensor = builder.AddNamedSystem("joint_state_sensor", JointStateSensor(
        nq, noise.joint_velocity_std_rad_per_s, noise.seed, scenario.controller_period_s))
    builder.Connect(robot_state, joint_sensor.arm_state_input)
    systems["joint_state_sensor"] = joint_sensor
    return joint_sensor.arm_state_output


def add_modular_stack(builder, scenario: Scenario, world: WorldHandles,
                      controller_plant: MultibodyPlant, joint_names, systems: dict,
                      measured_state: OutputPort) -> Stack:
    """The six controller systems in the diagram, wired as diagrams/experiment.py draws."""
    kin, sensor, estimator = (systems["arm_kinematics"], systems["hand_wrench_sensor"],
                              systems["estimator"])
    wrench_est, pi, controller = (systems["wrench_estimator"],
                                  systems["interaction_force_pi"], systems["controller"])
    for system in (kin, sensor, estimator, wrench_est, pi, controller):
        builder.AddSystem(system)
    connect = builder.Connect
    connect(measured_state, kin.arm_state_input)
    connect(world.plant.get_state_output_port(), sensor.plant_state_input)
    connect(kin.arm_kinematics_output, estimator.arm_kinematics_input)
    wrench, measured = sensor.hand_wrench_output, sensor
    squeeze = (pi.relative_acceleration_output, pi.relative_angular_acceleration_output)
    references = (controller.joint_position_desired_input,
                  controller.object_pose_desired_input)
    monitor = systems.get("sensor_fault_monitor")
    if monitor is not None:
        # The F/T driver's faults, then the controller's check of every sample: the
        # estimators, the PI and the controller see the checked wrenches, the controller
        # the references and squeeze command the monitor passes (or holds).
        injector = systems["sensor_fault_injector"]
        builder.AddSystem(injector)
        builder.AddSystem(monitor)
        connect(sensor.hand_wrench_output, injector.hand_wrench_input)
        connect(injector.hand_wrench_output, monitor.hand_wrench_input)
        connect(injector.fresh_output, monitor.fresh_input)
        connect(measured_state, monitor.arm_state_input)
        connect(estimator.object_pose_output, monitor.object_pose_estimated_input)
        connect(squeeze[0], monitor.relative_acceleration_input)
        connect(squeeze[1], monitor.relative_angular_acceleration_input)
        connect(monitor.joint_position_desired_output, references[0])
        connect(monitor.object_pose_desired_output, references[1])
        wrench, measured = monitor.hand_wrench_output, injector
        squeeze = (monitor.relative_acceleration_output,
                   monitor.relative_angular_acceleration_output)
        references = (monitor.joint_position_desired_input, monitor.object_pose_desired_input)
    connect(wrench, wrench_est.hand_wrench_input)
    connect(estimator.grasp_estimate_output, wrench_est.grasp_estimate_input)
    connect(wrench, pi.hand_wrench_input)
    connect(estimator.grasp_estimate_output, pi.grasp_estimate_input)
    connect(kin.arm_kinematics_output, controller.arm_kinematics_input)
    connect(estimator.grasp_estimate_output, controller.grasp_estimate_input)
    connect(wrench_est.external_wrench_output, controller.external_wrench_input)
    connect(wrench, controller.hand_wrench_input)
    connect(squeeze[0], controller.relative_acceleration_input)
    connect(squeeze[1], controller.relative_angular_acceleration_input)
    owner = dict(object_pose_estimated=estimator, object_velocity_estimated=estimator,
                 hand_wrench_measured=measured, interaction_force_measured=pi,
                 object_external_wrench_estimated=wrench_est,
                 joint_torque_commanded=controller, torque_saturated=controller,
                 contact_positions=kin)
    signals = {name: owner[name].GetOutputPort(name) for name in LOGGED_SIGNALS}
    if monitor is not None:
        signals["sensor_fault_status"] = monitor.status_output
        signals["sensor_fault_action"] = monitor.action_output
    return Stack(signals, references[0], references[1])


def control_stack_config(scenario: Scenario, world: WorldHandles,
                         controller_plant: MultibodyPlant, joint_names) -> ControlStackConfig:
    """The fused stack's configuration from the scenario: the same values, through the same
    factories (squeeze_params, control_params), as make_controller_systems passes to the
    six systems."""
    plant, grasp = world.plant, world.grasp
    types = grasp.contact_types
    period = scenario.controller_period_s
    p_OC, R_OC = object_grasp_model(plant, grasp)
    g = scenario.gains
    task = task_selection(scenario.task, scenario.selection_matrix or None)
    return ControlStackConfig(
        plant=plant, bushings=list(world.bushings), controller_plant=controller_plant,
        contact_frame_names=list(grasp.robot_contact_frames), contact_types=tuple(types),
        p_OC=np.ascontiguousarray(p_OC, float), R_OC=np.ascontiguousarray(R_OC, float),
        object_mass_kg=_believed_mass(scenario, world),
        com_in_object_m=np.ascontiguousarray(world.object_body.default_com(), float),
        gravity=np.ascontiguousarray(GRAVITY, float),
        squeeze=squeeze_params(types, scenario.interaction_force_target_N, g.k_P, g.k_I,
                               g.integral_limit_N_s, period, scenario.internal_wrench),
        control=control_params(types, task, impedance_gains(scenario, joint_names),
                               len(joint_names), scenario.annihilator, scenario.projector,
                               scenario.primary_damping, torque_limits(scenario, joint_names),
                               scenario.torque_limit_mode),
        period_s=period, noise=scenario.sensor_noise, bushing_backend=scenario.bushing_model,
        kinematics_backend=scenario.kinematics)


def add_fused_stack(builder, scenario: Scenario, world: WorldHandles,
                    controller_plant: MultibodyPlant, joint_names, systems: dict,
                    measured_state: OutputPort) -> Stack:
    """The same computations in one ControlStack (`controller_stack: fused`); the six
    component systems stay out of the diagram."""
    if scenario.sensor_faults:
        raise ValueError("sensor_faults need controller_stack: modular (the fused tick "
                         "measures and uses the wrenches inside one compiled call, with no "
                         "place for the fault monitor)")
    plant = world.plant
    stack = builder.AddNamedSystem("control_stack", ControlStack(control_stack_config(
        scenario, world, controller_plant, joint_names)))
    systems["control_stack"] = stack
    builder.Connect(plant.get_state_output_port(), stack.plant_state_input)
    builder.Connect(measured_state, stack.arm_state_input)
    return Stack({name: stack.GetOutputPort(name) for name in LOGGED_SIGNALS},
                 stack.joint_position_desired_input, stack.object_pose_desired_input,
                 telemetry=stack)


# The one dispatch on `controller_stack` (its values: diagrams/options.py).
ADD_STACK = {MODULAR: add_modular_stack, FUSED: add_fused_stack}
