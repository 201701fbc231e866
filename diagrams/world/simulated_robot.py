"""The world side of the experiment's boundary: the simulated robot, as a controller sees
a real one.

`add_simulated_robot(builder, scenario)` adds the plant (arms, object, bushings,
environment), the scenario's push on the object, the ground-truth contact monitor, and the
robot's sensors: the measured arm state (a JointStateSensor with velocity noise when asked),
the F/T sensors (HandWrenchSensor: noise, bias, filter) and the F/T driver's injected faults
(SensorFaultInjector). It returns a `SimulatedRobot`: the ports a robot offers its
controller (arm state, hand wrenches, their freshness) and the one it takes (joint
torques). The in-process experiment (diagrams/experiment/build.py) connects the controller to
them; a station process on the robot's wire can serve the same ports over messages.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import InputPort, OutputPort
from pydrake.systems.primitives import ZeroOrderHold

from diagrams.world.plant import WorldHandles, add_plant, controller_joint_names, make_controller_plant
from diagrams.scenario.fields import Scenario, robot_of
from systems.external_wrench_source import ExternalWrenchSource
from systems.hand_wrench_sensor import HandWrenchSensor
from systems.joint_state_sensor import JointStateSensor
from systems.sensor_faults import SensorFaultInjector
from systems.object_contact_wrench import ObjectContactWrench


@dataclass
class SimulatedRobot:
    """The world's handles (module docstring).

    - ``world``: the plant and its handles; ``robot_plant``: a robot-only model from the same
      files (the compiled bushing law's; the controller's own model is built the same way);
      ``joint_names``: the driven joints, in the order of every joint vector;
    - ``arm_state_output``: [q (rad); v (rad/s)] measured; ``hand_wrench_output``: the F/T
      readings (per contact, the wrench on the object: N, and N m about the contact point,
      frame N); ``hand_wrench_fresh_output``: per contact 1 for a new sample, or None when
      the driver injects no faults (every sample new);
    - ``torque_input``: the joint torques (N m) the robot applies, held at the controller
      rate;
    - ``systems``: name -> every system added.
    """

    world: WorldHandles
    robot_plant: MultibodyPlant
    joint_names: list
    arm_state_output: OutputPort
    hand_wrench_output: OutputPort
    hand_wrench_fresh_output: OutputPort | None
    torque_input: InputPort
    systems: dict = field(default_factory=dict)


def add_arm_state_sensor(builder, scenario: Scenario, world: WorldHandles, nq: int,
                         systems: dict) -> OutputPort:
    """The measured arm state [q; v]: the plant's, or through a JointStateSensor that adds
    velocity noise when the scenario asks for it."""
    robot_state = world.robot_state_output
    noise = scenario.sensor_noise
    if noise.joint_velocity_std_rad_per_s <= 0:
        return robot_state
    joint_sensor = builder.AddNamedSystem("joint_state_sensor", JointStateSensor(
        nq, noise.joint_velocity_std_rad_per_s, noise.seed, scenario.controller_period_s))
    builder.Connect(robot_state, joint_sensor.arm_state_input)
    systems["joint_state_sensor"] = joint_sensor
    return joint_sensor.arm_state_output


def add_hand_wrench_sensing(builder, scenario: Scenario, world: WorldHandles, robot_plant,
                            systems: dict) -> tuple[OutputPort, OutputPort | None]:
    """The F/T sensors of the world: (the measured hand wrenches, the driver's per-sensor
    freshness or None when the driver has no faults: every sample is then new). The
    sensor reads the simulated plant's state; robot_plant is a robot-only model from the
    same files, which the compiled bushing law needs."""
    types = world.grasp.contact_types
    period = scenario.controller_period_s
    sensor = builder.AddNamedSystem("hand_wrench_sensor", HandWrenchSensor(
        world.plant, world.bushings, types, scenario.sensor_noise, period, robot_plant,
        backend=scenario.bushing_model))
    builder.Connect(world.plant.get_state_output_port(), sensor.plant_state_input)
    systems["hand_wrench_sensor"] = sensor
    if not scenario.sensor_faults:
        return sensor.hand_wrench_output, None
    injector = builder.AddNamedSystem("sensor_fault_injector", SensorFaultInjector(
        types, scenario.sensor_faults, period))
    builder.Connect(sensor.hand_wrench_output, injector.hand_wrench_input)
    systems["sensor_fault_injector"] = injector
    return injector.hand_wrench_output, injector.fresh_output


def _add_world(builder, scenario: Scenario):
    """The simulated plant (named "plant"), the controller's arm-only plant and the robot's
    joint names."""
    description = robot_of(scenario)
    world = add_plant(builder, description, scenario.bushing, scenario.plant,
                      scenario.environment)
    world.plant.set_name("plant")
    controller_plant = make_controller_plant(description)
    names = controller_joint_names(controller_plant, description)
    if names != world.joint_names:  # the same files and code build both
        raise RuntimeError(f"controller plant joints {names} != the world's "
                           f"{world.joint_names}")
    return world, controller_plant, names


def _torque_input(builder, scenario: Scenario, world: WorldHandles, nq: int,
                  systems: dict) -> InputPort:
    """Where tau goes in. The controller samples at its own rate; a discrete plant whose
    step equals the controller period samples it exactly once per step, so a zero-order
    hold is inserted only when the two differ."""
    period = scenario.controller_period_s
    if np.isclose(scenario.plant.time_step, period, rtol=1e-9, atol=0.0):
        return world.robot_actuation_input
    zoh = builder.AddNamedSystem("torque_zero_order_hold", ZeroOrderHold(period, nq))
    builder.Connect(zoh.get_output_port(), world.robot_actuation_input)
    systems["torque_zero_order_hold"] = zoh
    return zoh.get_input_port()


def _add_external_wrench(builder, scenario: Scenario, world: WorldHandles, systems: dict):
    """The scenario's push on the object (`external_wrench`), if any."""
    w = scenario.external_wrench
    if w is None:
        return
    plant = world.plant
    push = builder.AddNamedSystem("external_wrench", ExternalWrenchSource(
        plant, world.object_body, w.wrench, w.start_time_s, w.duration_s, w.frame))
    builder.Connect(plant.get_state_output_port(), push.plant_state_input)
    builder.Connect(push.wrench_output, plant.get_applied_spatial_force_input_port())
    systems["external_wrench"] = push


def _add_contact_monitor(builder, scenario: Scenario, world: WorldHandles, systems: dict):
    """With environment bodies: the true contact wrench on the object and the contact force
    on the robot, from Drake's ContactResults (ground truth, logged for checking only)."""
    if not scenario.environment.bodies:
        return
    plant = world.plant
    robot_bodies = [int(i) for inst in world.robot_instances for i in plant.GetBodyIndices(inst)]
    monitor = builder.AddNamedSystem("contact_monitor", ObjectContactWrench(
        plant, world.object_body, plant.GetCollisionGeometriesForBody(world.object_body),
        robot_bodies))
    builder.Connect(plant.get_contact_results_output_port(), monitor.contact_results_input)
    builder.Connect(plant.get_state_output_port(), monitor.plant_state_input)
    systems["contact_monitor"] = monitor


def add_joint_servo(builder, scenario: Scenario, robot: "SimulatedRobot", q0,
                    torque_limit=None):
    """The arm's own joint servo (systems/joint_servo.py) for a controller that commands
    joint positions and velocities (`controller: admittance`): it reads the encoders (the
    plant's robot state) and drives `robot.torque_input`. Returns it (named
    "joint_servo"); connect the command to its ``joint_state_commanded_input`` and a
    feedforward torque to its ``feedforward_input``."""
    from systems.joint_servo import JointServo, servo_gains

    a = scenario.admittance
    K_p, K_d = servo_gains(robot.robot_plant, q0, a.servo_frequency_hz, a.servo_damping_ratio,
                           a.servo_inertia)
    servo = builder.AddNamedSystem("joint_servo", JointServo(robot.robot_plant, K_p, K_d,
                                                             torque_limit))
    builder.Connect(robot.world.robot_state_output, servo.arm_state_input)
    builder.Connect(servo.torque_output, robot.torque_input)
    robot.systems["joint_servo"] = servo
    return servo


def add_simulated_robot(builder, scenario: Scenario, systems: dict | None = None
                        ) -> SimulatedRobot:
    """The world side of the experiment in `builder` (module docstring); its systems are
    also put into `systems` if given."""
    systems = {} if systems is None else systems
    world, robot_plant, names = _add_world(builder, scenario)
    arm_state = add_arm_state_sensor(builder, scenario, world, len(names), systems)
    wrench, fresh = add_hand_wrench_sensing(builder, scenario, world, robot_plant, systems)
    torque = _torque_input(builder, scenario, world, len(names), systems)
    _add_external_wrench(builder, scenario, world, systems)
    _add_contact_monitor(builder, scenario, world, systems)
    return SimulatedRobot(world, robot_plant, names, arm_state, wrench, fresh, torque,
                          systems)
