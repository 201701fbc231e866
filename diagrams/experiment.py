"""The whole experiment as one Drake diagram, built from a Scenario (STYLE pattern 8).

    plant (arms + object + bushings) --state--> hand_wrench_sensor --f--+
          |                                                              |
          +--arm state--> arm_kinematics --> object_state_estimator --+  |
                                 |                |                   |  |
                                 |                +--> wrench_estimator <-+
                                 |                +--> interaction_force_pi <-+
                                 +---------------------> controller <---------+
    controller --tau--> (zero-order hold at the controller rate) --> plant actuation

The controller side reads only the arm state and the hand wrenches; the object's true state
goes to the loggers only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    TrajectorySource,
    ZeroOrderHold,
)
from pydrake.trajectories import PiecewisePolynomial

from diagrams.plant import (
    GRAVITY,
    add_plant,
    grasp_model,
    joint_position_vector,
    make_controller_plant,
    set_initial_state,
)
from diagrams.scenario import Scenario, as_matrix
from systems.arm_kinematics import ArmKinematics
from systems.closed_chain import task_selection
from systems.closed_chain_impedance_controller import (
    ClosedChainImpedanceController,
    ImpedanceGains,
)
from systems.external_wrench_source import ExternalWrenchSource
from systems.hand_wrench_sensor import HandWrenchSensor
from systems.interaction_force_pi import InteractionForcePI
from systems.object_state_estimator import ObjectStateEstimator


@dataclass
class Experiment:
    diagram: object
    world: object
    controller_plant: MultibodyPlant
    loggers: dict
    systems: dict
    scenario: Scenario
    q0: np.ndarray
    q_target: np.ndarray
    joint_names: list

    def initialize(self, context):
        """Sets the true object mass and the initial state in a diagram context."""
        plant = self.world.plant
        pc = plant.GetMyMutableContextFromRoot(context)
        if self.scenario.object_mass_kg is not None:
            self.world.object_body.SetMass(pc, float(self.scenario.object_mass_kg))
        set_initial_state(self.world, pc, self.scenario.initial_state)


def object_grasp_model(plant: MultibodyPlant, grasp, context=None):
    """(p_OC, R_OC): the object's contact frames in its body frame, from the object model.
    This is the controller's model of where it holds the object."""
    context = context or plant.CreateDefaultContext()
    body = plant.GetBodyByName(grasp.object_body)
    p, R = [], []
    for name in grasp.object_contact_frames:
        X_BC = plant.GetFrameByName(name).CalcPose(context, body.body_frame())
        p.append(X_BC.translation())
        R.append(X_BC.rotation().matrix())
    return np.array(p), np.array(R)


def impedance_gains(scenario: Scenario, joint_names) -> ImpedanceGains:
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


def _step_source(builder, name, before, after, t_step):
    if t_step <= 0.0:
        return builder.AddNamedSystem(name, ConstantVectorSource(np.asarray(after, float)))
    traj = PiecewisePolynomial.ZeroOrderHold(
        [0.0, t_step, t_step + 1.0], np.column_stack([before, after, after]))
    return builder.AddNamedSystem(name, TrajectorySource(traj))


# The controller-side signals the experiment logs (port names of the systems that make
# them, and of ControlStack).
LOGGED_SIGNALS = ("object_pose_estimated", "object_velocity_estimated", "hand_wrench_measured",
                  "interaction_force_measured", "object_external_wrench_estimated",
                  "joint_torque_commanded", "torque_saturated", "contact_positions")


class SlicedLogger:
    """Rows a:b of a VectorLogSink, with the FindLog(context).sample_times() / .data() API
    (the fused stack logs all its signals through one sink)."""

    def __init__(self, logger, a, b):
        self._logger, self._a, self._b = logger, a, b

    def FindLog(self, context):
        return _SlicedLog(self._logger.FindLog(context), self._a, self._b)


class _SlicedLog:
    def __init__(self, log, a, b):
        self._log, self._a, self._b = log, a, b

    def sample_times(self):
        return self._log.sample_times()

    def data(self):
        return self._log.data()[self._a:self._b]

    def num_samples(self):
        return self._log.num_samples()


def _named(name, system):
    system.set_name(name)
    return system


def build_diagram(scenario: Scenario, meshcat=None) -> Experiment:
    grasp = grasp_model(scenario.grasp)
    builder = DiagramBuilder()
    world = add_plant(builder, grasp, scenario.bushing, scenario.plant)
    plant = world.plant
    plant.set_name("plant")
    controller_plant = make_controller_plant(grasp)
    from diagrams.plant import robot_joint_names

    joint_names = robot_joint_names(controller_plant, controller_plant.GetModelInstanceByName(
        plant.GetModelInstanceName(world.robot)))
    nq = len(joint_names)
    period = scenario.controller_period_s
    types = grasp.contact_types

    kin = _named("arm_kinematics", ArmKinematics(
        controller_plant, grasp.robot_contact_frames, types))
    sensor = _named("hand_wrench_sensor", HandWrenchSensor(
        plant, world.bushings, types, scenario.sensor_noise, period, controller_plant))
    p_OC, R_OC = object_grasp_model(plant, grasp)
    estimator = _named("object_state_estimator",
                                       ObjectStateEstimator(p_OC, R_OC, types))
    true_mass = (scenario.object_mass_kg if scenario.object_mass_kg is not None
                 else world.object_body.default_mass())
    believed_mass = (scenario.controller_object_mass_kg
                     if scenario.controller_object_mass_kg is not None else true_mass)
    from systems.wrench_estimator import WrenchEstimator

    wrench_est = _named("wrench_estimator", WrenchEstimator(
        sensor.hand_wrench_output.size(), believed_mass,
        world.object_body.default_com(), GRAVITY))
    g = scenario.gains
    pi = _named("interaction_force_pi", InteractionForcePI(
        types, scenario.interaction_force_target_N, g.k_P, g.k_I, g.integral_limit_N_s,
        period, scenario.internal_wrench))
    task = task_selection(scenario.task, scenario.selection_matrix or None)
    controller = _named("controller", ClosedChainImpedanceController(
        scenario.grasp, task, impedance_gains(scenario, joint_names), nq,
        scenario.annihilator, scenario.projector, scenario.primary_damping,
        scenario.torque_limit_N_m))

    robot_state = plant.get_state_output_port(world.robot)
    measured_state = robot_state
    if scenario.sensor_noise.joint_velocity_std_rad_per_s > 0:
        from systems.joint_state_sensor import JointStateSensor

        joint_sensor = builder.AddNamedSystem("joint_state_sensor", JointStateSensor(
            nq, scenario.sensor_noise.joint_velocity_std_rad_per_s,
            scenario.sensor_noise.seed, period))
        builder.Connect(robot_state, joint_sensor.arm_state_input)
        measured_state = joint_sensor.arm_state_output
    systems = dict(arm_kinematics=kin, hand_wrench_sensor=sensor, estimator=estimator,
                   wrench_estimator=wrench_est, interaction_force_pi=pi, controller=controller)
    if scenario.controller_stack == "fused":
        from systems.control_stack import ControlStack

        stack = builder.AddNamedSystem("control_stack", ControlStack(
            plant, controller_plant, sensor, kin, estimator, wrench_est, pi, controller,
            period))
        systems["control_stack"] = stack
        builder.Connect(plant.get_state_output_port(), stack.plant_state_input)
        builder.Connect(measured_state, stack.arm_state_input)
        signals = {name: stack.GetOutputPort(name) for name in LOGGED_SIGNALS}
        joint_desired_input = stack.joint_position_desired_input
        object_desired_input = stack.object_pose_desired_input
    else:
        for system in systems.values():
            builder.AddSystem(system)
        builder.Connect(measured_state, kin.arm_state_input)
        builder.Connect(plant.get_state_output_port(), sensor.plant_state_input)
        builder.Connect(kin.arm_kinematics_output, estimator.arm_kinematics_input)
        builder.Connect(sensor.hand_wrench_output, wrench_est.hand_wrench_input)
        builder.Connect(estimator.grasp_estimate_output, wrench_est.grasp_estimate_input)
        builder.Connect(sensor.hand_wrench_output, pi.hand_wrench_input)
        builder.Connect(estimator.grasp_estimate_output, pi.grasp_estimate_input)
        builder.Connect(kin.arm_kinematics_output, controller.arm_kinematics_input)
        builder.Connect(estimator.grasp_estimate_output, controller.grasp_estimate_input)
        builder.Connect(wrench_est.external_wrench_output, controller.external_wrench_input)
        builder.Connect(sensor.hand_wrench_output, controller.hand_wrench_input)
        builder.Connect(pi.relative_acceleration_output,
                        controller.relative_acceleration_input)
        builder.Connect(pi.relative_angular_acceleration_output,
                        controller.relative_angular_acceleration_input)
        owner = dict(object_pose_estimated=estimator, object_velocity_estimated=estimator,
                     hand_wrench_measured=sensor, interaction_force_measured=pi,
                     object_external_wrench_estimated=wrench_est,
                     joint_torque_commanded=controller, torque_saturated=controller,
                     contact_positions=kin)
        signals = {name: owner[name].GetOutputPort(name) for name in LOGGED_SIGNALS}
        joint_desired_input = controller.joint_position_desired_input
        object_desired_input = controller.object_pose_desired_input

    # Targets. q* and y* start at the initial configuration and its estimated object pose
    # (from the controller's model, not the true object) and step as the scenario says.
    q0 = joint_position_vector(controller_plant, controller_plant.GetModelInstanceByName(
        plant.GetModelInstanceName(world.robot)), scenario.initial_state.joint_positions_deg)
    q_target = q0.copy()
    for name, deg in scenario.joint_targets_deg.items():
        if name not in joint_names:
            raise ValueError(f"unknown joint {name!r} in joint_targets_deg; "
                             f"the robot has joints {joint_names}")
        q_target[joint_names.index(name)] = np.deg2rad(deg)
    joint_ref = _step_source(builder, "joint_position_desired", q0, q_target,
                             scenario.joint_target_time_s)
    builder.Connect(joint_ref.get_output_port(), joint_desired_input)

    kin_context = kin.CreateDefaultContext()
    kin.arm_state_input.FixValue(kin_context, np.concatenate([q0, np.zeros(nq)]))
    est0 = estimator.compute(kin.arm_kinematics_output.Eval(kin_context))
    pose0 = np.concatenate([est0.p_NO, RotationMatrix(est0.R_NO).ToQuaternion().wxyz()])
    pose1 = pose0.copy()
    step = scenario.object_reference_step
    if step is not None:
        R1 = RotationMatrix(RollPitchYaw(np.deg2rad(step.rotation_offset_deg))).matrix() \
            @ est0.R_NO
        pose1 = np.concatenate([est0.p_NO + np.asarray(step.position_offset_m, float),
                                RotationMatrix(R1).ToQuaternion().wxyz()])
    object_ref = _step_source(builder, "object_pose_desired", pose0, pose1,
                              step.time_s if step is not None else 0.0)
    builder.Connect(object_ref.get_output_port(), object_desired_input)

    # The controller samples at its own rate; a discrete plant whose step equals the
    # controller period samples it exactly once per step, so no hold is needed then.
    torque = signals["joint_torque_commanded"]
    plant_step = scenario.plant.time_step
    if not np.isclose(plant_step, period, rtol=1e-9, atol=0.0):
        zoh = builder.AddNamedSystem("torque_zero_order_hold", ZeroOrderHold(period, nq))
        builder.Connect(torque, zoh.get_input_port())
        torque = zoh.get_output_port()
    builder.Connect(torque, plant.get_actuation_input_port(world.robot))

    if scenario.external_wrench is not None:
        w = scenario.external_wrench
        push = builder.AddNamedSystem("external_wrench", ExternalWrenchSource(
            plant, world.object_body, w.wrench, w.start_time_s, w.duration_s, w.frame))
        builder.Connect(plant.get_state_output_port(), push.plant_state_input)
        builder.Connect(push.wrench_output, plant.get_applied_spatial_force_input_port())

    log_period = scenario.output.log_period_s or period
    loggers = {}

    def log(name, port):
        logger = LogVectorOutput(port, builder, log_period)
        logger.set_name(f"log_{name}")
        loggers[name] = logger

    log("arm_state", robot_state)
    log("joint_position_desired", joint_ref.get_output_port())
    log("object_state_true", plant.get_state_output_port(world.object_instance))
    log("object_pose_desired", object_ref.get_output_port())
    if scenario.controller_stack == "fused":
        log("telemetry", stack.telemetry_output)
        telemetry = loggers.pop("telemetry")
        for name, (a, b) in stack.telemetry_slices.items():
            loggers[name] = SlicedLogger(telemetry, a, b)
    else:
        for name in LOGGED_SIGNALS:
            log(name, signals[name])

    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        MeshcatVisualizer.AddToBuilder(builder, world.scene_graph, meshcat,
                                       MeshcatVisualizerParams(publish_period=1 / 60))

    diagram = builder.Build()
    diagram.set_name("object_impedance_experiment")
    exp = Experiment(
        diagram=diagram, world=world, controller_plant=controller_plant, loggers=loggers,
        systems=systems,
        scenario=scenario, q0=q0, q_target=q_target, joint_names=joint_names)
    _warm_up(exp, signals["joint_torque_commanded"])
    return exp


def _warm_up(exp: Experiment, torque_port):
    """Evaluates one tick at the initial state, so that the compiled kernels it calls are
    compiled (the first time on a machine, about 30 s; loaded from numba's on-disk cache
    afterwards) while the diagram is built, not inside the first simulated steps where
    they would count as simulation wall time."""
    context = exp.diagram.CreateDefaultContext()
    exp.initialize(context)
    torque_port.Eval(torque_port.get_system().GetMyContextFromRoot(context))
