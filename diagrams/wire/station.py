"""The station: the simulated world of a scenario and a simulated Panda driver per arm, on the
robot's wire (docs/wire.md).

    the loop's LCM handlers --PANDA_COMMAND_<ARM> (decoded, fixed on the input)-->
        SimulatedPandaDriver (+ g(q); safe state) --tau--> world (add_simulated_robot)
    world: measured [q; v], F/T readings (and their injected faults)
        --> StationPublisher --FT_<ARM>, PANDA_STATUS_<ARM>--> the wire, every wire tick

The world is `diagrams.world.simulated_robot.add_simulated_robot` of the scenario with its
sensors at the plant's own rate (controller_rate_hz = 1 / plant.time_step: the driver's
firmware applies the newest command at every plant step, so no zero-order hold is
inserted); the wire's rate is `wire_rate_hz` (1 kHz, the Panda's). As the controller node,
the station has no LCM systems in its diagram: `StationLoop`'s handlers on the DrakeLcm
decode each command with pydrake's type and set it on the driver's command input (the
diagram's ``lcmt_panda_command_<ARM>``) in place, where an LcmSubscriberSystem would latch it
with an event of its own (one more Simulator step a tick, and the LcmInterfaceSystem's
polling at every step). The station logs the
ground truth (the object's true state, the true arm state, the torques applied and the
driver's status) at the wire rate into its own run folder: the controller never sees it
(its summary reads the station's log after the run, diagrams/wire/controller_node.py).
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
import struct
import time
from dataclasses import dataclass, field

import numpy as np
from drake import lcmt_panda_command
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder, TriggerType
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Multiplexer

from diagrams.experiment.build import Experiment, SlicedLogger
from diagrams.files import atomic_folder
from diagrams.scenario.fields import Scenario
from diagrams.world.simulated_robot import SimulatedRobot, add_simulated_robot
from diagrams.wire.channels import REFUSED_UNDECODABLE, WireLayout, frozen, us
from diagrams.wire.panda_driver import (MODE_SAFE, PUBLISH_OFFSET_S, STATUS_FIELDS,
                                        SimulatedPandaDriver, StationPublisher)

WIRE_RATE_HZ = 1000.0  # the Panda's


def world_scenario(scenario: Scenario) -> Scenario:
    """The scenario as the station's world runs it: sensors at the plant's rate."""
    return dataclasses.replace(scenario, controller_rate_hz=1.0 / scenario.plant.time_step)


@dataclass
class Station:
    """Handles to the station in a diagram: the world (``robot``), the ``driver``, the
    ``publisher``, ``command_inputs`` (the name of the diagram's command input per arm),
    ``loggers`` (log key -> its slice of the one VectorLogSink), ``layout``,
    ``wire_period_s``, and ``experiment`` (an Experiment of the world side only, whose
    `initialize` sets the initial state)."""

    scenario: Scenario
    robot: SimulatedRobot
    layout: WireLayout
    driver: SimulatedPandaDriver
    publisher: StationPublisher
    command_inputs: list
    loggers: dict
    wire_period_s: float
    experiment: Experiment = None
    diagram: object = None
    systems: dict = field(default_factory=dict)
    log_sink: object = None  # the VectorLogSink when the loop forces the log (before_step)

    def initialize(self, root_context):
        """The scenario's initial state in `root_context` (the root diagram's)."""
        self.experiment.initialize(root_context)


def add_station(builder: DiagramBuilder, scenario: Scenario, lcm, wire_rate_hz: float = WIRE_RATE_HZ,
                faults=(), missed_limit: int = 5, idle_torque: str = "hold",
                sample: str = "after_step") -> Station:
    """The station in `builder` (module docstring); `lcm` is the DrakeLcm its publisher
    sends on."""
    sc = world_scenario(scenario)
    period = 1.0 / wire_rate_hz
    ratio = period / sc.plant.time_step
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ValueError(f"the wire period {period:g} s is not a whole multiple of the plant's "
                         f"time step {sc.plant.time_step:g} s")
    robot = add_simulated_robot(builder, sc)
    layout = WireLayout.of(robot.joint_names, robot.world.grasp.contact_types)
    driver = builder.AddNamedSystem("panda_driver", SimulatedPandaDriver(
        robot.robot_plant, layout, period, missed_limit=missed_limit, idle_torque=idle_torque,
        load_frames=robot.world.grasp.robot_contact_frames,
        load_kg=robot.world.object_body.default_mass()))
    command_inputs = []
    for port in driver.command_inputs:
        builder.ExportInput(port, port.get_name())
        command_inputs.append(port.get_name())
    builder.Connect(robot.arm_state_output, driver.arm_state_input)
    builder.Connect(driver.torque_output, robot.torque_input)
    publisher = builder.AddNamedSystem("station_publisher", StationPublisher(
        lcm, layout, period, faults, sample))
    builder.Connect(robot.arm_state_output, publisher.arm_state_input)
    builder.Connect(robot.hand_wrench_output, publisher.hand_wrench_input)
    fresh = robot.hand_wrench_fresh_output
    if fresh is None:
        fresh = builder.AddNamedSystem("hand_wrench_fresh", ConstantVectorSource(
            np.ones(layout.num_arms))).get_output_port()
    builder.Connect(fresh, publisher.fresh_input)
    builder.Connect(driver.torque_output, publisher.applied_input)
    builder.Connect(driver.commanded_output, publisher.commanded_input)
    builder.Connect(driver.status_output, publisher.driver_status_input)
    world = robot.world
    ports = {"arm_state": world.robot_state_output,
             "object_state_true": world.plant.get_state_output_port(world.object_instance),
             "joint_torque_applied": driver.torque_output,
             "joint_torque_commanded_wire": driver.commanded_output,
             "driver_status": driver.status_output,
             "hand_wrench_sensed": robot.hand_wrench_output}
    monitor = robot.systems.get("contact_monitor")
    if monitor is not None:
        ports["object_contact_wrench_true"] = monitor.object_wrench_output
        ports["robot_contact_force_true"] = monitor.robot_force_output
    # One logger (as the in-process experiment's): a publish event a tick, not one per
    # signal.
    mux = builder.AddNamedSystem("logged_signals", Multiplexer(
        [port.size() for port in ports.values()]))
    loggers, a = {}, 0
    for k, (name, port) in enumerate(ports.items()):
        builder.Connect(port, mux.get_input_port(k))
        loggers[name] = (a, a + port.size())
        a += port.size()
    # before_step: the loop forces the log at each t_k (StationLoop.log_tick), when the
    # context holds x(t_k) as a periodic publish at t_k would see it, so that the real-time
    # loop can take it after the tick's messages are sent, off the path to them.
    log_forced = sample == "before_step"
    sink = (LogVectorOutput(mux.get_output_port(), builder,
                            publish_triggers={TriggerType.kForced}) if log_forced else
            LogVectorOutput(mux.get_output_port(), builder, period))
    sink.set_name("log")
    loggers = {name: SlicedLogger(sink, a, b) for name, (a, b) in loggers.items()}
    systems = dict(robot.systems, panda_driver=driver, station_publisher=publisher)
    # The world side as an Experiment, for its initial state (Experiment.initialize); its
    # warm-up evaluates the driver's torque.
    exp = Experiment(world=world, controller_plant=robot.robot_plant, controller=None,
                     controller_config=None, systems=systems,
                     ports={"joint_torque_commanded": driver.torque_output}, loggers={},
                     scenario=sc, q0=None, q_target=None, joint_names=robot.joint_names,
                     robot=robot)
    return Station(scenario=sc, robot=robot, layout=layout, driver=driver,
                   publisher=publisher, command_inputs=command_inputs, loggers=loggers,
                   wire_period_s=period, experiment=exp, systems=systems,
                   log_sink=sink if log_forced else None)


def build_station(scenario: Scenario, lcm, **kwargs) -> Station:
    builder = DiagramBuilder()
    station = add_station(builder, scenario, lcm, **kwargs)
    station.diagram = builder.Build()
    station.diagram.set_name("station")
    return station


class StationLoop:
    """Advances a built station tick by tick: `advance(k)` takes the commands that have
    arrived (the controller's answer to the messages of t_{k-1}) and runs to t_k +
    PUBLISH_OFFSET_S: the plant's steps to t_k (with that command, under `sample:
    after_step`), then the messages of t_k (StationPublisher's `sample`), sent at once or,
    with the publisher's `defer`, when the real-time loop calls `send` at the tick's wall
    time.

    Commands: the loop's handlers on `lcm` decode each command (pydrake's
    lcmt_panda_command; bytes that are not one are refused, counted in `refused`, never
    applied) and set the newest on the driver's input in place, as an
    LcmSubscriberSystem would latch it; the driver checks it (torque mode, 7 finite
    torques). `command_utime` holds per arm the utime of the newest command that has
    arrived, `command_arrival` when (CLOCK_MONOTONIC, s); `arrivals` every command's
    arrival by its utime (late ones too)."""

    def __init__(self, station: Station, lcm):
        from pydrake.systems.analysis import Simulator

        self.station, self.lcm = station, lcm
        self.simulator = Simulator(station.diagram)
        self.context = self.simulator.get_mutable_context()
        # Before any command: the subscriber's empty default (the driver idles).
        self._fixed = [port.FixValue(self.context, AbstractValue.Make(
            frozen(lcmt_panda_command)())) for port in (
                station.diagram.GetInputPort(name) for name in station.command_inputs)]
        station.initialize(self.context)
        self.period = station.wire_period_s
        self.plant_step = station.scenario.plant.time_step
        self.substeps = int(round(self.period / self.plant_step))  # plant steps a tick
        self._log_context = (station.log_sink.GetMyContextFromRoot(self.context)
                             if station.log_sink is not None else None)
        self.k = -1
        L = station.layout
        self.command_utime = [-1] * L.num_arms
        self.command_arrival = [math.nan] * L.num_arms
        self.refused = {}  # channel -> {reason: count}
        self.arrivals = {}  # utime -> per arm when its command first arrived (s), late too
        for a in range(L.num_arms):
            lcm.Subscribe(L.command_channel(a), lambda data, a=a: self._on_command(a, data))

    def _on_command(self, a, data):
        try:
            msg = frozen(lcmt_panda_command).decode(data)
        except (ValueError, IndexError, struct.error):  # not an lcmt_panda_command
            channel = self.station.layout.command_channel(a)
            self.refused.setdefault(channel, {}).setdefault(REFUSED_UNDECODABLE, 0)
            self.refused[channel][REFUSED_UNDECODABLE] += 1
            return
        now = time.clock_gettime(time.CLOCK_MONOTONIC)
        arrived = self.arrivals.setdefault(msg.utime, [math.nan] * len(self.command_utime))
        if math.isnan(arrived[a]):
            arrived[a] = now
        if msg.utime > self.command_utime[a]:  # the newest (an older one that comes late
            self._fixed[a].GetMutableData().set_value(msg)  # after it is not applied)
            self.command_utime[a] = msg.utime
            self.command_arrival[a] = now

    def answered(self, k: int) -> bool:
        """Has every arm's command answering the messages of tick k arrived?"""
        u = us(k * self.period)
        return all(c >= u for c in self.command_utime)

    def advance(self, k: int):
        """Lockstep: the commands that have arrived, then to t_k + PUBLISH_OFFSET_S (under
        before_step, the log of t_k is forced on the way, at t_k)."""
        self.lcm.HandleSubscriptions(0)
        if k == 0:
            self.simulator.Initialize()
        if self._log_context is not None:
            if k > 0:  # (at t_0 AdvanceTo would take the steps at t_0 first)
                self.simulator.AdvanceTo(k * self.period)
            self.log_tick()
        self.simulator.AdvanceTo(k * self.period + PUBLISH_OFFSET_S)
        self.k = k

    def advance_to(self, t: float):
        """To simulated time t, with the commands set on the driver's input as they are (the
        real-time loop takes the arrived ones before)."""
        self.simulator.AdvanceTo(t)

    def log_tick(self):
        """The station's log of now (before_step: the loop calls it at each t_k, when the
        context holds x(t_k))."""
        self.station.log_sink.ForcedPublish(self._log_context)

    def log(self) -> dict:
        return station_log(self.station, self.context)


def station_log(station: Station, context) -> dict:
    """The station's logs (key -> (samples, size)) and "t"."""
    out, t = {}, None
    for name, logger in station.loggers.items():
        log = logger.FindLog(context)
        if t is None:
            t = log.sample_times().copy()
        n = min(len(t), log.data().shape[1])
        out[name] = log.data().T[:n].copy()
        t = t[:n]
    for name in out:
        out[name] = out[name][:len(t)]
    out["t"] = t
    return out


def station_summary(station: Station, log: dict, wall_s: float, extra: dict) -> dict:
    """summary.json of the station: the wire's counts, the driver's modes and when the
    safe state began, the object's height over the run and after the safe state."""
    t = log["t"]
    L = station.layout
    status = log["driver_status"].reshape(len(t), L.num_arms, len(STATUS_FIELDS))
    z = log["object_state_true"][:, 6]
    out = {"role": "station", "scenario": "", "arms": list(L.arms),
           "channels": [list(c) for c in L.channels()],
           "wire_rate_hz": 1.0 / station.wire_period_s,
           "plant_time_step_s": station.scenario.plant.time_step,
           "sim_time_s": float(t[-1]) if len(t) else 0.0, "wall_time_s": wall_s,
           "realtime_factor": float(t[-1]) / wall_s if len(t) and wall_s > 0 else None,
           "messages": dict(station.publisher.counts),
           "driver_refused_commands": {arm: int(status[-1, a, 2]) if len(t) else 0
                                       for a, arm in enumerate(L.arms)},
           "object_height_initial_m": float(z[0]) if len(t) else None,
           "object_height_final_m": float(z[-1]) if len(t) else None}
    safe = {}
    for a, arm in enumerate(L.arms):
        idx = np.nonzero(status[:, a, 0] == MODE_SAFE)[0]
        if len(idx):
            k = int(idx[0])
            t_safe = float(t[k])
            after = (t >= t_safe) & (t <= t_safe + 2.0)
            safe[arm] = {"safe_state_from_s": t_safe,
                         "object_height_change_2s_after_m": float(
                             np.max(np.abs(z[after] - z[k]))),
                         "object_height_window_s": float(t[after][-1] - t_safe)}
    out["driver_safe_state"] = safe
    out.update(extra)
    return json.loads(json.dumps(out, default=float).replace("NaN", "null"))


def write_station_folder(out_dir, station: Station, log: dict, summary: dict):
    """log.npz, summary.json, diagram.dot into out_dir (atomically, as diagrams.apps.run)."""
    out_dir = pathlib.Path(out_dir)
    with atomic_folder(out_dir) as tmp:
        np.savez_compressed(tmp / "log.npz", **log)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2))
        if station.diagram is not None:
            (tmp / "diagram.dot").write_text(station.diagram.GetGraphvizString(max_depth=1))
    return out_dir
