"""The whole experiment as Drake systems added to a DiagramBuilder, from a Scenario
(each string option dispatched in one place; the options are listed in diagrams/scenario/options.py).

    world                                               | controller (a robot's ports)
    plant (arms + object + bushings) --state--> F/T sensor [-> F/T driver faults]
          |                              --hand_wrench_measured, _fresh--> +
          +--arm state--> [joint sensor] --arm_state_measured------------> ObjectImpedance-
    references q*, y* --joint_position_desired, object_pose_desired-----> Controller
    plant actuation <-- (zero-order hold at the controller rate) <--joint_torque_commanded

The controller is one system (systems/object_impedance_controller.py) that reads only
what a robot gives it; the object's true state goes to the loggers only. A system of the
caller's own can be spliced between a sensor and the controller (`splices`).

`add_experiment(builder, scenario)` adds all of it to a builder the caller owns and returns
an `Experiment` with every system and every logged signal's output port, so a system of the
caller's own can be connected to any signal (docs/use-from-python.md "Use from Python"). `build_diagram`
builds the experiment alone into its own diagram. Both are sequences of small `_add_...`
steps, one per part of the diagram.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    Multiplexer,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from diagrams.experiment.controller import LOGGED_SIGNALS, add_controller, controller_config, impedance_gains
from diagrams.world.simulated_robot import SimulatedRobot, add_joint_servo, add_simulated_robot
from diagrams.world.plant import (
    WorldHandles,
    joint_positions,
    object_grasp_model,
    set_initial_state,
)
from diagrams.scenario.fields import Scenario
from systems import kernel_cache, kernel_precompile
from systems.controller_config import ControllerConfig
from systems.object_impedance_controller import ObjectImpedanceController, estimated_object_pose

# impedance_gains, object_grasp_model and LOGGED_SIGNALS are re-exported (they lived here).
__all__ = ["Experiment", "add_experiment", "build_diagram", "connect_references",
           "impedance_gains", "object_grasp_model", "LOGGED_SIGNALS", "SlicedLogger",
           "SPLICE_POINTS"]


@dataclass
class Experiment:
    """Handles to one experiment inside a diagram (returned by `add_experiment` and
    `build_diagram`).

    - ``systems``: name -> system. The world's ``plant``-side systems
      ``hand_wrench_sensor`` and, when the scenario has them, ``sensor_fault_injector``,
      ``joint_state_sensor``, ``torque_zero_order_hold``, ``external_wrench``,
      ``contact_monitor``; the controller ``object_impedance_controller`` (one system with
      a robot's ports) and its parts: with ``controller_stack: modular`` the component
      systems ``arm_kinematics``, ``estimator`` (the object state estimator),
      ``wrench_estimator``, ``interaction_force_pi``, ``controller`` (the law) and with
      faults ``sensor_fault_monitor``; with ``fused`` ``fused_controller_tick`` (and
      ``arm_kinematics`` for ``kinematics: drake``). Also the sources
      ``joint_position_desired``, ``object_pose_desired`` and any spliced system.
    - ``controller``: the ObjectImpedanceController; ``controller_config``: its
      ControllerConfig (the scenario's controller parameters); ``robot``: the
      SimulatedRobot, the world side's ports (diagrams/world/simulated_robot.py).
    - ``ports``: every logged signal's OutputPort, keyed exactly like log.npz (docs/getting-started.md "What
      a run produces"; ``t`` and the derived ``internal_wrench_other`` are not ports).
    - ``loggers``: the same keys -> the VectorLogSink (or its slice) that logs the signal;
      `diagrams.apps.run.collect_log(exp, root_context)` reads them all.
    - ``world``: the simulated plant and its handles; ``controller_plant``: the controller's
      own arm-only plant; ``q0``, ``q_target``: the initial and target joint positions
      (rad); ``joint_names``: the robot's joints in that order.
    - ``diagram``: the Diagram `build_diagram` built, or None after `add_experiment`
      (the caller builds its own).
    - ``object_pose0``: y* at the start, the object pose [p; quat wxyz] the controller
      estimates at q0; ``reference_inputs``: the controller's q* and y* InputPorts while
      they are unconnected (`add_experiment(..., reference_sources=False)`), else empty.
    """

    world: WorldHandles
    controller_plant: MultibodyPlant
    controller: ObjectImpedanceController
    controller_config: ControllerConfig
    systems: dict
    ports: dict
    loggers: dict
    scenario: Scenario
    q0: np.ndarray
    q_target: np.ndarray
    joint_names: list
    diagram: Diagram | None = None
    object_pose0: np.ndarray | None = None
    reference_inputs: dict = field(default_factory=dict)
    robot: SimulatedRobot | None = None  # the world side's ports (add_simulated_robot)
    _warmed_up: bool = field(default=False, init=False, repr=False)
    # perf_counter() when add_experiment announced a first compilation (None: cached)
    _compile_started: float | None = field(default=None, init=False, repr=False)

    def initialize(self, root_context):
        """Sets the experiment's initial state in `root_context`, the context of the ROOT
        diagram (whatever diagram the caller built around the experiment): the true object
        mass (`object_mass_kg`) and the initial joint angles and object pose
        (`initial_state`, zero velocities). Call it after creating the context and before
        simulating: the default context has the object at the origin of the world, and the
        run then fails within a few milliseconds with a non-finite signal.

        The first call also evaluates one controller tick on a copy of the context, so that
        the compiled kernels are compiled (the first time on a machine) or loaded from
        numba's on-disk cache now rather than inside the first simulated steps, where they
        would count as simulation wall time. `root_context` itself is left untouched by it.
        """
        plant = self.world.plant
        plant_context = plant.GetMyMutableContextFromRoot(root_context)
        if self.scenario.object_mass_kg is not None:
            self.world.object_body.SetMass(plant_context, float(self.scenario.object_mass_kg))
        set_initial_state(self.world, plant_context, self.scenario.initial_state)
        # The wrench sensing models the bushings as built: a constant changed in this
        # context would not be seen, so it is refused here.
        self.systems["hand_wrench_sensor"].check_plant_parameters(plant_context)
        if not self._warmed_up:
            self._warm_up(root_context)

    def _warm_up(self, root_context):
        """One tick of the torque at the initial state, on a copy of `root_context`; when
        numba has no cache of the kernels yet (the first run on a machine), says so on
        stderr and, at the end, how long the compilation took since it was announced
        (add_experiment announces it: building compiles the kernels of the initial
        object pose estimate)."""
        start = self._compile_started
        if start is None and kernel_cache_is_cold(self.scenario.controller_stack):
            start = announce_compile(self.scenario.controller_stack)
        kernel_precompile.wait_for_first_tick(self.scenario.controller_stack)
        context = root_context.Clone()
        torque = self.ports["joint_torque_commanded"]
        torque.Eval(torque.get_system().GetMyContextFromRoot(context))
        if start is not None:
            print(f"compiled in {time.perf_counter() - start:.0f} s", file=sys.stderr,
                  flush=True)
        self._compile_started = None
        self._warmed_up = True


def announce_compile(controller_stack: str) -> float:
    """Says on stderr that the kernels are being compiled (once a machine), starts the
    second process that compiles the first tick's kernels of `controller_stack` meanwhile
    (systems/kernel_precompile.py); returns the time it started (perf_counter)."""
    kernel_precompile.start(controller_stack)
    print(f"compiling the controller's numba kernels: a one-time step on this machine "
          f"(about {FIRST_COMPILE_S} s here; cached for later runs) ...",
          file=sys.stderr, flush=True)
    return time.perf_counter()


# The first run's compilation of the modular stack's kernels (building and the warm-up
# tick, two processes), measured on the 2-core reference machine, quiet (docs/performance.md
# "First run": 48 and 51 s on 2026-12-23; 75 s in one process).
FIRST_COMPILE_S = 60


# The top-level compiled function of each controller stack: its cache index tells whether
# the stack was compiled on this machine.
_TOP_KERNEL = {"modular": "impedance.impedance_control", "fused": "tick.controller_tick"}


def kernel_cache_is_cold(controller_stack: str = "modular") -> bool:
    """True when numba's on-disk cache (keyed by the kernels' sources:
    systems/kernel_cache.py) holds no compiled top-level kernel of this controller stack
    yet (a fresh clone, or an edited kernel or layout): the next warm-up compiles."""
    return not kernel_cache.kernel_is_cached(_TOP_KERNEL[controller_stack])


class SlicedLogger:
    """Rows a:b of a VectorLogSink, with the FindLog(context).sample_times() / .data() API
    (the experiment logs all its signals through one sink)."""

    def __init__(self, logger, a, b):
        self._logger, self._a, self._b = logger, a, b

    def FindLog(self, context):
        """The slice of the sink's log in `context` (the root diagram's context)."""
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


def _step_source(builder, name, before, after, t_step):
    """A source of `before` until t_step, `after` from then on (constant if t_step <= 0)."""
    if t_step <= 0.0:
        return builder.AddNamedSystem(name, ConstantVectorSource(np.asarray(after, float)))
    traj = PiecewisePolynomial.ZeroOrderHold(
        [0.0, t_step, t_step + 1.0], np.column_stack([before, after, after]))
    return builder.AddNamedSystem(name, TrajectorySource(traj))


def _joint_targets(scenario: Scenario, world: WorldHandles, controller_plant, joint_names):
    """(q0, q*): the initial joint positions and the targets that step in (rad)."""
    q0 = joint_positions(joint_names, world.joints, scenario.initial_state.joint_positions_deg,
                         "initial_state.joint_positions_deg")
    q_target = q0.copy()
    steps = joint_positions(joint_names, world.joints, scenario.joint_targets_deg,
                            "joint_targets_deg")
    for name in scenario.joint_targets_deg:
        i = joint_names.index(name)
        q_target[i] = steps[i]
    return q0, q_target


def _add_joint_reference(builder, scenario: Scenario, q0, q_target, joint_input):
    """q*: q0, stepping to the targets at joint_target_time_s."""
    joint_ref = _step_source(builder, "joint_position_desired", q0, q_target,
                             scenario.joint_target_time_s)
    builder.Connect(joint_ref.get_output_port(), joint_input)
    return joint_ref


def _object_reference_poses(scenario: Scenario, config: ControllerConfig, q0):
    """(y*(0), y* after object_reference_step): the object pose [p; quat wxyz] the
    controller estimates at q0 (its model, not the true object), and that pose stepped by
    the scenario's object_reference_step (the same pose if it has none)."""
    R_NO, p_NO = estimated_object_pose(config, q0)
    pose0 = np.concatenate([p_NO, RotationMatrix(R_NO).ToQuaternion().wxyz()])
    pose1 = pose0.copy()
    step = scenario.object_reference_step
    if step is not None:
        R1 = RotationMatrix(RollPitchYaw(np.deg2rad(step.rotation_offset_deg))).matrix() \
            @ R_NO
        pose1 = np.concatenate([p_NO + np.asarray(step.position_offset_m, float),
                                RotationMatrix(R1).ToQuaternion().wxyz()])
    return pose0, pose1


def pose_ramp(pose0, pose1, t0: float, duration: float, samples_per_s: float = 100.0):
    """y*(t) [p; quat wxyz]: pose0 until t0, then at constant speed to pose1 at t0 +
    duration (position linear, orientation slerped; sampled, first-order hold between),
    then pose1."""
    n = max(2, int(np.ceil(duration * samples_per_s)) + 1)
    s = np.linspace(0.0, 1.0, n)
    q0, q1 = Quaternion(pose0[3:7]), Quaternion(pose1[3:7])
    knots = [np.concatenate([(1 - a) * pose0[:3] + a * pose1[:3], q0.slerp(a, q1).wxyz()])
             for a in s]
    times = [0.0] + list(t0 + duration * s) + [t0 + duration + 1.0]
    knots = [knots[0]] + knots + [knots[-1]]
    if t0 <= 0.0:  # the ramp starts at once: no separate initial knot
        times, knots = times[1:], knots[1:]
    return PiecewisePolynomial.FirstOrderHold(times, np.column_stack(knots))


def _add_object_reference(builder, scenario: Scenario, pose0, pose1, pose_input):
    """y*: pose0, stepping to pose1 at object_reference_step's time if there is one."""
    step = scenario.object_reference_step
    if step is not None and step.ramp_duration_s > 0:
        object_ref = builder.AddNamedSystem("object_pose_desired", TrajectorySource(
            pose_ramp(pose0, pose1, step.time_s, step.ramp_duration_s)))
    else:
        object_ref = _step_source(builder, "object_pose_desired", pose0, pose1,
                                  step.time_s if step is not None else 0.0)
    builder.Connect(object_ref.get_output_port(), pose_input)
    return object_ref


def _logged_ports(world: WorldHandles, joint_ref, object_ref,
                  controller: ObjectImpedanceController, contact_monitor=None,
                  joint_servo=None) -> dict:
    """log.npz key -> the OutputPort whose value is logged under it. With a joint servo
    (`controller: admittance`) also its torque, ``joint_torque_applied``: what drives the
    plant there (the controller's ``joint_torque_commanded`` is only the servo's
    feedforward), which the torque-limit count reads."""
    plant = world.plant
    ports = {"arm_state": world.robot_state_output,
             "joint_position_desired": joint_ref.get_output_port() if joint_ref else None,
             "object_state_true": plant.get_state_output_port(world.object_instance),
             "object_pose_desired": object_ref.get_output_port() if object_ref else None}
    ports = {name: port for name, port in ports.items() if port is not None}
    ports.update({name: controller.GetOutputPort(name) for name in controller.telemetry_slices})
    if joint_servo is not None:
        ports["joint_torque_applied"] = joint_servo.torque_output
    if contact_monitor is not None:
        ports["object_contact_wrench_true"] = contact_monitor.object_wrench_output
        ports["robot_contact_force_true"] = contact_monitor.robot_force_output
    return ports


def _add_loggers(builder, scenario: Scenario, ports: dict,
                 controller: ObjectImpedanceController) -> dict:
    """One VectorLogSink of every logged signal side by side (a Multiplexer of the world's
    ports and the controller's telemetry vector), at the controller rate (or
    output.log_period_s), read back per signal through SlicedLogger: one publish event a
    sample instead of one per signal (the loggers run every tick, so this is most of what
    logging costs)."""
    period = scenario.output.log_period_s or scenario.controller_period_s
    own = [n for n in ports if n not in controller.telemetry_slices]
    sources = [ports[n] for n in own] + [controller.telemetry_output]
    mux = builder.AddNamedSystem("logged_signals", Multiplexer([p.size() for p in sources]))
    for k, port in enumerate(sources):
        builder.Connect(port, mux.get_input_port(k))
    sink = LogVectorOutput(mux.get_output_port(), builder, period)
    sink.set_name("log_signals")
    loggers, a = {}, 0
    for name in own:
        loggers[name] = SlicedLogger(sink, a, a + ports[name].size())
        a += ports[name].size()
    for name, (start, stop) in controller.telemetry_slices.items():
        loggers[name] = SlicedLogger(sink, a + start, a + stop)
    return loggers


def _add_visualizer(builder, world: WorldHandles, meshcat):
    """Meshcat at 60 Hz, if a Meshcat is given."""
    if meshcat is None:
        return
    MeshcatVisualizer.AddToBuilder(builder, world.scene_graph, meshcat,
                                   MeshcatVisualizerParams(publish_period=1 / 60))
    if world.environment_bodies:  # contact forces as arrows (and hydroelastic moments)
        ContactVisualizer.AddToBuilder(builder, world.plant, meshcat,
                                       ContactVisualizerParams(publish_period=1 / 60,
                                                               newtons_per_meter=25.0))


# Where a system of the caller's own can sit between a sensor of the world and the
# controller (`add_experiment(..., splices=...)`): the controller input it feeds.
SPLICE_POINTS = ("arm_state_measured", "hand_wrench_measured")


def _splice(builder, name: str, port: OutputPort, splice, systems: dict) -> OutputPort:
    """`port` through the caller's `splice`: a System with one vector input and one vector
    output of the port's size (added to the builder unless it is already there), or a
    callable (builder, port) -> OutputPort."""
    if splice is None:
        return port
    if callable(splice) and not hasattr(splice, "get_input_port"):
        out = splice(builder, port)
        if not isinstance(out, OutputPort) or out.size() != port.size():
            raise ValueError(f"splices[{name!r}] returned {out!r}; expected an OutputPort "
                             f"of size {port.size()}")
        return out
    if splice.num_input_ports() != 1 or splice.num_output_ports() < 1:
        raise ValueError(f"splices[{name!r}]: the system {splice.get_name()!r} has "
                         f"{splice.num_input_ports()} inputs and {splice.num_output_ports()} "
                         "outputs; expected one input and an output")
    sizes = (splice.get_input_port(0).size(), splice.get_output_port(0).size())
    if sizes != (port.size(), port.size()):
        raise ValueError(f"splices[{name!r}]: the system {splice.get_name()!r} takes "
                         f"{sizes[0]} and gives {sizes[1]} values; {name} has {port.size()}")
    if splice not in builder.GetSystems():
        builder.AddSystem(splice)
    systems[splice.get_name()] = splice
    builder.Connect(port, splice.get_input_port(0))
    return splice.get_output_port(0)


def _add_controller(builder, scenario: Scenario, robot: SimulatedRobot, splices: dict):
    """The controller, wired to the simulated robot's ports (through the caller's
    splices)."""
    unknown = sorted(set(splices) - set(SPLICE_POINTS))
    if unknown:
        raise ValueError(f"splices: unknown splice points {unknown}; expected "
                         f"{list(SPLICE_POINTS)}")
    systems = robot.systems
    # The controller's model of the robot is its own plant, built from the same files.
    config = controller_config(scenario, robot.world, robot.robot_plant, robot.joint_names)
    controller = add_controller(builder, config)
    systems["object_impedance_controller"] = controller
    systems.update(controller.parts)
    arm_state = _splice(builder, "arm_state_measured", robot.arm_state_output,
                        splices.get("arm_state_measured"), systems)
    wrench = _splice(builder, "hand_wrench_measured", robot.hand_wrench_output,
                     splices.get("hand_wrench_measured"), systems)
    builder.Connect(arm_state, controller.arm_state_input)
    builder.Connect(wrench, controller.hand_wrench_input)
    fresh = robot.hand_wrench_fresh_output
    if fresh is not None:
        builder.Connect(fresh, controller.hand_wrench_fresh_input)
    elif config.monitor is not None:  # a driver without faults: every sample new
        ones = builder.AddNamedSystem("hand_wrench_fresh", ConstantVectorSource(
            np.ones(config.num_contacts)))
        builder.Connect(ones.get_output_port(), controller.hand_wrench_fresh_input)
    if config.law == "admittance":  # a position interface: the arm's servo takes it
        q0, _ = _joint_targets(scenario, robot.world, robot.robot_plant, robot.joint_names)
        servo = add_joint_servo(builder, scenario, robot, q0, config.control.limit
                                if config.control.has_limit else None)
        builder.Connect(controller.joint_state_commanded_output,
                        servo.joint_state_commanded_input)
        builder.Connect(controller.joint_torque_output, servo.feedforward_input)
    else:
        builder.Connect(controller.joint_torque_output, robot.torque_input)
    return config, controller


def add_experiment(builder: DiagramBuilder, scenario: Scenario, meshcat=None,
                   reference_sources: bool = True, splices: dict | None = None) -> Experiment:
    """Adds the experiment to `builder`, a DiagramBuilder the caller owns, without building
    it: the plant (arms, object, bushings) and its scene graph, the world's sensors, the
    controller (`controller_stack`: modular or fused, one system either way), the
    references q* and y*, the scenario's push and torque hold, a logger per signal, and
    Meshcat if given.

    Returns the Experiment: connect systems of your own to ``exp.ports[name]`` (the logged
    signals, keyed like log.npz), build, create the root context and call
    ``exp.initialize(root_context)`` before simulating. Every system is named, so two
    experiments cannot share one builder. The scenario should have passed
    `diagrams.world.validation.validate` (`load_runs` does it).

    ``splices``: {splice point: system} puts a system of yours between a sensor and the
    controller: ``"hand_wrench_measured"`` (the F/T readings: a calibration, a filter) or
    ``"arm_state_measured"`` (the joint state). The system has one vector input and one
    vector output of that signal's size (or pass a callable (builder, port) -> the port
    the controller should read). The logged ``hand_wrench_measured`` is what the
    controller received.

    With ``reference_sources=False`` the scenario's sources of q* and y* are not added:
    the controller's two reference inputs are left unconnected, in
    ``exp.reference_inputs`` (``joint_position_desired``, ``object_pose_desired``), for
    references of the caller's own; connect them with `connect_references`, which also
    logs them (diagrams/apps/live.py does this with Meshcat sliders).
    """
    # Building compiles the kernels of the initial object pose estimate: a first run says
    # so before, not after.
    stack = scenario.controller_stack
    compile_started = announce_compile(stack) if kernel_cache_is_cold(stack) else None
    robot = add_simulated_robot(builder, scenario)
    world, controller_plant, joint_names, systems = (robot.world, robot.robot_plant,
                                                     robot.joint_names, robot.systems)
    config, controller = _add_controller(builder, scenario, robot, splices or {})
    q0, q_target = _joint_targets(scenario, world, controller_plant, joint_names)
    pose0, pose1 = _object_reference_poses(scenario, config, q0)
    joint_ref = object_ref = None
    if reference_sources:
        joint_ref = _add_joint_reference(builder, scenario, q0, q_target,
                                         controller.joint_position_desired_input)
        object_ref = _add_object_reference(builder, scenario, pose0, pose1,
                                           controller.object_pose_desired_input)
        systems.update(joint_position_desired=joint_ref, object_pose_desired=object_ref)
    ports = _logged_ports(world, joint_ref, object_ref, controller,
                          systems.get("contact_monitor"), systems.get("joint_servo"))
    loggers = _add_loggers(builder, scenario, ports, controller)
    _add_visualizer(builder, world, meshcat)
    reference_inputs = {} if reference_sources else {
        "joint_position_desired": controller.joint_position_desired_input,
        "object_pose_desired": controller.object_pose_desired_input}
    exp = Experiment(world=world, controller_plant=controller_plant, controller=controller,
                     controller_config=config, systems=systems, ports=ports,
                     loggers=loggers, scenario=scenario, q0=q0, q_target=q_target,
                     joint_names=joint_names, object_pose0=pose0,
                     reference_inputs=reference_inputs, robot=robot)
    exp._compile_started = compile_started
    return exp


def connect_references(builder: DiagramBuilder, exp: Experiment, joint_position_desired,
                       object_pose_desired) -> None:
    """Connects OutputPorts of the caller's own to the reference inputs that
    `add_experiment(..., reference_sources=False)` left open (q*: one angle per joint, rad;
    y*: [p (m); quat wxyz]), and logs them like the scenario's sources (log.npz keys
    ``joint_position_desired``, ``object_pose_desired``; also in ``exp.ports``)."""
    if not exp.reference_inputs:
        raise ValueError("connect_references needs add_experiment(..., "
                         "reference_sources=False): this experiment has its own sources")
    period = exp.scenario.output.log_period_s or exp.scenario.controller_period_s
    sources = {"joint_position_desired": joint_position_desired,
               "object_pose_desired": object_pose_desired}
    for name, port in sources.items():
        builder.Connect(port, exp.reference_inputs[name])
        logger = LogVectorOutput(port, builder, period)
        logger.set_name(f"log_{name}")
        exp.ports[name], exp.loggers[name] = port, logger
        exp.systems[name] = port.get_system()
    exp.reference_inputs = {}


def build_diagram(scenario: Scenario, meshcat=None, warm_up: bool = True) -> Experiment:
    """The experiment alone in a diagram of its own (`add_experiment` into a fresh builder,
    built, named "object_impedance_experiment"), its kernels warmed up. Returns the
    Experiment with ``diagram`` set; simulate it as

        exp = build_diagram(scenario)
        simulator = Simulator(exp.diagram)
        exp.initialize(simulator.get_mutable_context())
        simulator.AdvanceTo(1.0)

    or run it with `diagrams.apps.run.simulate(scenario)`, which also collects the logs and the
    summary."""
    builder = DiagramBuilder()
    exp = add_experiment(builder, scenario, meshcat)
    exp.diagram = builder.Build()
    exp.diagram.set_name("object_impedance_experiment")
    if warm_up:  # the warm-up tick, while building (simulate runs it itself, see there)
        exp.initialize(exp.diagram.CreateDefaultContext())
    return exp
