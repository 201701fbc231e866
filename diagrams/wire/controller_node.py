"""The controller on the robot's wire: ObjectImpedanceController driven by the Panda's status
messages, its torques published (docs/wire.md).

    DrakeLcm --PANDA_STATUS_<ARM>, FT_<ARM>, OBJECT_IMPEDANCE_REFERENCE--> ControllerLoop's
        handlers (decoded with pydrake's message types, checked, refused or held)
    --> the node's diagram, its input ports fixed every tick:
        arm_state_measured, hand_wrench_measured, hand_wrench_fresh --> ObjectImpedance-
        joint_position_desired, object_pose_desired --------------->  Controller (fault
            monitor always on) --tau--> + --joint_torque_without_gravity--> the handler
        arm_state_measured --> InverseDynamics (gravity compensation, C++) --(-1)--^
    --> lcmt_panda_command per arm, published on the DrakeLcm

**Driven by the status, as Drake's LcmDrivenLoop** (but without a Simulator: the node's
diagram has no continuous state and one periodic discrete update, so a tick is its
output evaluated at fixed inputs, then that update, and nothing else would run between
them). `ControllerLoop` waits for the status of every arm with a new utime, sets the
context's time to that tick (the station's simulated time: the controller ticks exactly
when the robot's state was sampled), fixes the inputs, evaluates the command and
publishes it at once, the command carrying the status' utime. Only then, off the latency
path, it logs the tick (one VectorLogSink, forced publish) and applies the discrete update
(`EvalUniquePeriodicDiscreteUpdate`), in the Simulator's order: the output at t_k from
(x_k, u_k), then x_{k+1} from (x_k, u_k). The first tick runs the initialization events
first, as Simulator.Initialize does. The controller's period is the wire's (1 kHz); a
tick the loop skipped (it ran late and went on at the newest status) is not run: the
controller's state advances one period per tick it runs.

**Gravity.** The controller's joint_torque_commanded contains gravity compensation (c of
eq. 16 holds -tau_g of the controller's own plant). The Panda's firmware adds its own, so
the command is ``tau - g_ctrl(q)``, ``g_ctrl(q) = -tau_g(q)`` (Drake's InverseDynamics in
gravity-compensation mode on the controller plant at the measured q, negated and added:
`add_gravity_split`), and the station's driver adds g(q) of its model: the sum is tau.

**Staleness and refusals** (ControllerLoop; counted in summary.json). Each message is
decoded and checked in its handler, when it arrives: a malformed one (a status without 7
joints or with a non-finite q, v or tau, an F/T message with a non-finite value, bytes
that do not decode as the channel's type) is refused: counted per channel and reason,
never used (the last good values stand in). At a tick at time t a channel is *fresh* when
its newest message is good and its utime (F/T: timestamp) is t or later (within half a
period), *refused* when its newest message was refused, else *stale*. What the controller
does about it is the scenario's `on_sensor_fault` (the fault monitor is always on here,
built with the scenario's on_sensor_fault, sensor_fault_hold_max_s,
sensor_fault_jump_limit_N): an F/T channel stale or refused makes that hand's
``hand_wrench_fresh`` 0; **a stale or refused status of any arm makes every hand's
hand_wrench_fresh 0** (the held joint state makes every contact's kinematics stale): stop
ends the run, hold_last holds for at most sensor_fault_hold_max_s, safe_hold freezes the
references. A status tick that has not arrived one tick after it was due (two wire periods
after the previous one) is run without it (a stale tick at the next period); no status at
all for `lost_after_s` ends the run: the controller stops publishing and exits 1 with one
line naming what it lost and when. A refused reference message is counted and ignored (the
last good reference, or the scenario's, stands).
"""

from __future__ import annotations

import dataclasses
import math
import struct
import time
from dataclasses import dataclass

import numpy as np
from drake import lcmt_force_torque, lcmt_panda_status, lcmt_scope
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import DiagramBuilder, TriggerType
from pydrake.systems.primitives import Adder, Gain, LogVectorOutput, Multiplexer

from diagrams.experiment.build import Experiment, SlicedLogger, add_experiment
from diagrams.experiment.controller import add_controller
from diagrams.scenario.fields import Scenario
from diagrams.wire.channels import (
    ARM_JOINTS,
    REFERENCE_CHANNEL,
    REFUSED_UNDECODABLE,
    WireLayout,
    check_ft,
    check_reference,
    check_status,
    command_message,
    ft_values,
    percentile_us,
    us,
)
from systems.sensor_faults import monitor_params

WIRE_FRESH, WIRE_STALE, WIRE_REFUSED = 0, 1, 2

# The node diagram's input ports (fixed by ControllerLoop every tick), and its logged
# signals in the order of its one logger's Multiplexer (then the controller's telemetry).
ROBOT_INPUTS = ("arm_state_measured", "hand_wrench_measured", "hand_wrench_fresh")
REFERENCE_INPUTS = ("joint_position_desired", "object_pose_desired")
LOGGED_INPUTS = (("arm_state", "arm_state_measured"),
                 ("joint_position_desired", "joint_position_desired"),
                 ("object_pose_desired", "object_pose_desired"),
                 ("wire_status", "wire_status"))
COMMAND_OUTPUT = "joint_torque_without_gravity"


@dataclass
class ControllerNode:
    """Handles to the controller node's diagram (module docstring): ``inputs`` (name ->
    the root diagram's InputPort), ``command_output`` (the torque without gravity),
    ``logger`` (the one VectorLogSink) and ``loggers`` (log key -> its slice),
    ``reference_table`` (q*, y* of the scenario at every wire tick)."""

    scenario: Scenario
    layout: WireLayout
    controller: object
    config: object
    diagram: object
    inputs: dict
    command_output: object
    logger: object
    loggers: dict
    reference_table: np.ndarray
    experiment: Experiment  # for summarize / write_results (world: the model files only)
    period_s: float
    scratch: tuple = ()  # keeps the scratch builder alive


def node_scenario(scenario: Scenario, wire_rate_hz: float, stack: str) -> Scenario:
    return dataclasses.replace(scenario, controller_rate_hz=float(wire_rate_hz),
                               controller_stack=stack)


def _reference_table(exp: Experiment, period: float, duration: float) -> np.ndarray:
    """The scenario's q* and y* at every wire tick to `duration` (its own sources)."""
    rows = []
    j_src, o_src = exp.systems["joint_position_desired"], exp.systems["object_pose_desired"]
    jc, oc = j_src.CreateDefaultContext(), o_src.CreateDefaultContext()
    for k in range(int(round(duration / period)) + 2):
        jc.SetTime(k * period)
        oc.SetTime(k * period)
        rows.append(np.concatenate([j_src.get_output_port().Eval(jc),
                                    o_src.get_output_port().Eval(oc)]))
    return np.array(rows)


def add_gravity_split(builder: DiagramBuilder, plant):
    """tau - g(q), g = -tau_g(q) of `plant` (Drake's InverseDynamics in gravity-compensation
    mode, in C++): returns (adder, gravity); connect tau to adder input 0 and [q; v] to
    gravity.get_input_port_estimated_state(); adder's output is the torque without
    gravity. `plant` holds the robot only (its state is [q; v] of the driven joints)."""
    nv = plant.num_velocities()
    gravity = builder.AddNamedSystem("gravity_compensation", InverseDynamics(
        plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
    negate = builder.AddNamedSystem("minus_gravity_compensation", Gain(-1.0, nv))
    adder = builder.AddNamedSystem("torque_without_gravity", Adder(2, nv))
    builder.Connect(gravity.get_output_port_generalized_force(), negate.get_input_port())
    builder.Connect(negate.get_output_port(), adder.get_input_port(1))
    return adder, gravity


def build_controller_node(scenario: Scenario, wire_rate_hz: float = 1000.0,
                          stack: str = "fused", duration_s: float | None = None
                          ) -> ControllerNode:
    """The controller node's diagram (module docstring), warmed up."""
    sc = node_scenario(scenario, wire_rate_hz, stack)
    period = sc.controller_period_s
    duration = sc.duration_s if duration_s is None else float(duration_s)
    # The controller's configuration from the scenario and the model files, by the one
    # translation (controller_config inside add_experiment), in a scratch builder that is
    # never built nor simulated: its world is the model files' description only.
    scratch_builder = DiagramBuilder()
    scratch = add_experiment(scratch_builder, sc)
    config = scratch.controller_config
    if config.monitor is None:
        config = dataclasses.replace(config, monitor=monitor_params(
            config.contact_types, sc.on_sensor_fault, period, sc.sensor_fault_hold_max_s,
            sc.sensor_fault_jump_limit_N))
    layout = WireLayout.of(scratch.joint_names, config.contact_types)
    builder = DiagramBuilder()
    controller = add_controller(builder, config)
    adder, gravity = add_gravity_split(builder, config.controller_plant)
    builder.Connect(controller.joint_torque_output, adder.get_input_port(0))
    nv, n = layout.num_joints, layout.num_arms
    sinks = {"arm_state_measured": [controller.arm_state_input,
                                    gravity.get_input_port_estimated_state()],
             "hand_wrench_measured": [controller.hand_wrench_input],
             "hand_wrench_fresh": [controller.hand_wrench_fresh_input],
             "joint_position_desired": [controller.joint_position_desired_input],
             "object_pose_desired": [controller.object_pose_desired_input]}
    sizes = {"arm_state_measured": 2 * nv, "joint_position_desired": nv,
             "object_pose_desired": 7, "wire_status": 2 * n}
    # One logger (as the in-process experiment's): the logged inputs and the telemetry
    # side by side, published when the loop forces it (after each tick's command).
    mux = builder.AddNamedSystem("logged_signals", Multiplexer(
        [sizes[port] for _, port in LOGGED_INPUTS] + [controller.telemetry_output.size()]))
    for k, (_, port) in enumerate(LOGGED_INPUTS):
        sinks.setdefault(port, []).append(mux.get_input_port(k))
    builder.Connect(controller.telemetry_output, mux.get_input_port(len(LOGGED_INPUTS)))
    logger = LogVectorOutput(mux.get_output_port(), builder,
                             publish_triggers={TriggerType.kForced})
    logger.set_name("log")
    for name, ports in sinks.items():
        builder.ExportInput(ports[0], name)
        for port in ports[1:]:
            builder.ConnectInput(name, port)
    builder.ExportOutput(adder.get_output_port(), COMMAND_OUTPUT)
    diagram = builder.Build()
    diagram.set_name("controller_node")
    loggers, a = {}, 0
    for key, port in LOGGED_INPUTS:
        loggers[key] = SlicedLogger(logger, a, a + sizes[port])
        a += sizes[port]
    for name, (start, stop) in controller.telemetry_slices.items():
        loggers[name] = SlicedLogger(logger, a + start, a + stop)
    systems = {"object_impedance_controller": controller, "gravity_compensation": gravity,
               "torque_without_gravity": adder}
    exp = Experiment(world=scratch.world, controller_plant=config.controller_plant,
                     controller=controller, controller_config=config, systems=systems,
                     ports={"telemetry": controller.telemetry_output}, loggers=loggers,
                     scenario=sc, q0=scratch.q0, q_target=scratch.q_target,
                     joint_names=scratch.joint_names, object_pose0=scratch.object_pose0)
    exp.diagram = diagram
    node = ControllerNode(
        scenario=sc, layout=layout, controller=controller, config=config, diagram=diagram,
        inputs={name: diagram.GetInputPort(name) for name in sinks},
        command_output=diagram.GetOutputPort(COMMAND_OUTPUT), logger=logger,
        loggers=loggers, reference_table=_reference_table(scratch, period, duration),
        experiment=exp, period_s=period, scratch=(scratch_builder, scratch))
    warm_up(node)
    return node


def warm_up(node: ControllerNode):
    """One controller tick at the initial posture on a context of the controller alone, so
    that the compiled kernels are compiled or loaded now, not in the first tick."""
    c = node.controller
    ctx = c.CreateDefaultContext()
    exp = node.experiment
    c.arm_state_input.FixValue(ctx, np.concatenate([exp.q0, np.zeros(len(exp.q0))]))
    c.hand_wrench_input.FixValue(ctx, np.zeros(node.config.wrench_size))
    c.hand_wrench_fresh_input.FixValue(ctx, np.ones(node.config.num_contacts))
    c.joint_position_desired_input.FixValue(ctx, exp.q0)
    c.object_pose_desired_input.FixValue(ctx, exp.object_pose0)
    c.ExecuteInitializationEvents(ctx)
    c.joint_torque_output.Eval(ctx)
    c.EvalUniquePeriodicDiscreteUpdate(ctx)  # the update's kernels too


def node_log(node: ControllerNode, context) -> dict:
    """The node's log as log.npz holds an in-process run's (the controller's telemetry
    sliced by name), plus its wire signals; "t"."""
    log = node.logger.FindLog(context)
    out = {name: lg.FindLog(context).data().T.copy() for name, lg in node.loggers.items()}
    out["t"] = log.sample_times().copy()
    return out


class WireLost(RuntimeError):
    """No status message for lost_after_s: the station is gone."""


@dataclass
class TickRecord:
    t: float
    arrivals: list  # CLOCK_MONOTONIC (s) of each arm's status arrival (nan: stale)
    sends: list  # the station's send time of each (robot_utime, s)
    publish: float  # CLOCK_MONOTONIC (s) after the commands were published
    stale: bool


def _now() -> float:
    return time.clock_gettime(time.CLOCK_MONOTONIC)


# What pydrake's (lcm-gen) decode raises on bytes that are not the type: a wrong
# fingerprint (ValueError), a truncated body (struct.error).
_UNDECODABLE = (ValueError, IndexError, struct.error)


class _Channel:
    """The newest message of one channel as the handler left it: ``stamp`` (its utime or
    timestamp, us; None before any), ``refused`` (the newest was refused), ``values``
    (the last good one's numbers; for a status True once one was good: its q and v go
    straight into the loop's held arm state)."""

    __slots__ = ("stamp", "refused", "values")

    def __init__(self, values):
        self.stamp, self.refused, self.values = None, False, values


class ControllerLoop:
    """Runs a ControllerNode from the status messages on `lcm` (module docstring). Use
    `step()` (lockstep) or `run_realtime()`; `records` and `refused` hold the wire's
    numbers (`wire_summary`)."""

    def __init__(self, node: ControllerNode, lcm, lost_after_s: float = 5e-3,
                 warmup_ticks: int = 0):
        self.node, self.lcm = node, lcm
        # The first ticks of a new context allocate its caches: in real time the loop runs
        # `warmup_ticks` ticks without publishing (the driver holds the arms meanwhile),
        # and their numbers are not counted.
        self.warmup_ticks = int(warmup_ticks)
        self._ticks = 0
        self.context = node.diagram.CreateDefaultContext()
        self.lost_after_s = float(lost_after_s)
        L = self.layout = node.layout
        self._period_us = us(node.period_s)
        self._half = 0.5 * node.period_s
        self._pending = {}  # utime -> {arm: (arrival, send)}
        self.refused = {}  # channel -> {reason: count}
        self.records: list[TickRecord] = []
        self.t_last_us = None
        self.last_arrival = None
        self.started = False
        self.stop_wall = None
        self._tick_end = -math.inf
        self.join_retries = 0
        n, nv = L.num_arms, L.num_joints
        self._status = [_Channel(None) for _ in range(n)]
        self._ft = [_Channel(np.zeros(6)) for _ in range(n)]
        self._ft_stamp = [-1] * n  # the newest F/T message's timestamp, good or not
        self._state = np.zeros(2 * nv)  # [q; v] held from the last good statuses
        self._reference = None  # the newest good reference message's [q*; y*]
        self._channels = ([L.status_channel(a) for a in range(n)]
                          + [L.ft_channel(a) for a in range(n)])
        self._commands = [L.command_channel(a) for a in range(n)]
        self._command_msgs = [command_message(0, np.zeros(ARM_JOINTS)) for _ in range(n)]
        self._joints = [L.joints(a) for a in range(n)]
        self._velocities = [slice(nv + j.start, nv + j.stop) for j in self._joints]
        for a in range(n):
            lcm.Subscribe(L.status_channel(a), lambda data, a=a: self._on_status(a, data))
            lcm.Subscribe(L.ft_channel(a), lambda data, a=a: self._on_ft(a, data))
        lcm.Subscribe(REFERENCE_CHANNEL, self._on_reference)
        self._logger_context = node.logger.GetMyContextFromRoot(self.context)
        self._fixed = {}  # input name -> its FixedInputPortValue in self.context

    def _refuse(self, channel, why):
        self.refused.setdefault(channel, {}).setdefault(why, 0)
        self.refused[channel][why] += 1

    def _on_status(self, a, data):
        arrival = _now()
        self.last_arrival = arrival
        try:
            msg = lcmt_panda_status.decode(data)
        except _UNDECODABLE:  # not an lcmt_panda_status
            # Its bytes name no tick one could trust (a garbage utime would become the
            # newest tick): the arm's status is missing from its tick, which then runs
            # with this channel refused.
            self._refuse(self._channels[a], REFUSED_UNDECODABLE)
            self._status[a].refused = True
            return
        ch = self._status[a]
        ch.stamp = msg.utime
        why = check_status(msg)
        ch.refused = bool(why)
        if why:
            self._refuse(self._channels[a], why)
        else:
            j, jv = self._joints[a], self._velocities[a]
            self._state[j] = msg.joint_position
            self._state[jv] = msg.joint_velocity
            ch.values = True
        self._pending.setdefault(msg.utime, {})[a] = (arrival, msg.robot_utime * 1e-6)

    def _on_ft(self, a, data):
        ch = self._ft[a]
        try:
            msg = lcmt_force_torque.decode(data)
        except _UNDECODABLE:
            self._refuse(self._channels[len(self._ft) + a], REFUSED_UNDECODABLE)
            ch.refused = True
            return
        self._ft_stamp[a] = ch.stamp = msg.timestamp
        why = check_ft(msg)
        ch.refused = bool(why)
        if why:
            self._refuse(self._channels[len(self._ft) + a], why)
        else:
            ch.values = np.array(ft_values(msg), float)

    def _on_reference(self, data):
        try:
            msg = lcmt_scope.decode(data)
        except _UNDECODABLE:
            self._refuse(REFERENCE_CHANNEL, REFUSED_UNDECODABLE)
            return
        why = check_reference(msg, self.layout.num_joints)
        if why:
            self._refuse(REFERENCE_CHANNEL, why)
        else:
            self._reference = np.asarray(msg.value, float)

    def poll(self, timeout_ms: int = 0) -> int:
        """Handles every message that has arrived (waiting up to timeout_ms for the first):
        one HandleSubscriptions call may handle only some of what is queued, and a loop
        that took one tick's messages at a time would never catch up after a slow tick
        (`ready` then skips to the newest tick)."""
        n = self.lcm.HandleSubscriptions(int(timeout_ms))
        total = n
        while n > 0:
            n = self.lcm.HandleSubscriptions(0)
            total += n
        return total

    def ready(self):
        """(utime, complete) of the newest status tick newer than the last handled one, or
        None."""
        newer = [u for u in self._pending if self.t_last_us is None or u > self.t_last_us]
        if not newer:
            return None
        u = max(newer)
        return u, (len(self._pending[u]) == self.layout.num_arms
                   and min(self._ft_stamp) >= u)

    def _tick_time(self, utime: int) -> float:
        k = int(round(utime / self._period_us))
        return k * self.node.period_s

    def _wire_status(self, t: float) -> list:
        """Per status channel, then per F/T channel: fresh, stale or refused at t."""
        oldest = (t - self._half) * 1e6
        return [WIRE_REFUSED if ch.refused else
                WIRE_FRESH if ch.stamp is not None and ch.stamp > oldest else
                WIRE_STALE for ch in self._status + self._ft]

    def _references(self, t: float) -> np.ndarray:
        if self._reference is not None:
            return self._reference
        table = self.node.reference_table
        return table[max(min(int(round(t / self.node.period_s)), len(table) - 1), 0)]

    def _fix(self, name: str, value):
        """The node's input `name` fixed to `value`: FixValue the first time, then the
        fixed value's data set in place (GetMutableData notifies what depends on it; a
        third of FixValue's 15 us, which allocates a new value every time)."""
        fixed = self._fixed.get(name)
        if fixed is None:
            self._fixed[name] = self.node.inputs[name].FixValue(self.context, value)
        else:
            fixed.GetMutableData().get_mutable_value().SetFromVector(value)

    def tick(self, utime: int, stale: bool = False):
        """One controller tick at the status time utime: inputs, command, publish, then
        log and update (module docstring); records it."""
        t = self._tick_time(utime)
        info = self._pending.pop(utime, {})
        for u in [u for u in self._pending if u <= utime]:
            del self._pending[u]
        if not self.started and any(ch.values is None for ch in self._status):
            # Joining mid-burst (an arm never heard yet): the next tick starts the clock.
            self.join_retries += 1
            self.t_last_us = utime
            self._tick_end = _now()
            return
        ctx, L = self.context, self.layout
        n, nv = L.num_arms, L.num_joints
        wire = self._wire_status(t)
        # (Python floats, not numpy's: a handful of numbers, on the latency path)
        status_fresh = all(w == WIRE_FRESH for w in wire[:n])
        fresh = np.array([1.0 if status_fresh and w == WIRE_FRESH else 0.0
                          for w in wire[n:]])
        wire = np.array(wire, float)
        ref = self._references(t)
        ctx.SetTime(t)
        self._fix("arm_state_measured", self._state)
        self._fix("hand_wrench_measured", np.concatenate([ch.values for ch in self._ft]))
        self._fix("hand_wrench_fresh", fresh)
        self._fix("joint_position_desired", ref[:nv])
        self._fix("object_pose_desired", ref[nv:])
        self._fix("wire_status", wire)
        diagram = self.node.diagram
        if not self.started:
            diagram.ExecuteInitializationEvents(ctx)  # as Simulator.Initialize
            self.started = True
        tau = self.node.command_output.Eval(ctx)  # raises on a sensor fault stop
        self._ticks += 1
        publishing = self._ticks > self.warmup_ticks
        if publishing:
            t_us = us(t)
            for a in range(n):
                msg = self._command_msgs[a]  # (encoded at once: one message an arm, refilled)
                msg.utime = t_us
                msg.joint_torque = tau[self._joints[a]].tolist()
                self.lcm.Publish(self._commands[a], msg.encode())
            published = _now()
        # Off the latency path: the log of this tick, then the update to the next.
        self.node.logger.ForcedPublish(self._logger_context)
        ctx.SetDiscreteState(diagram.EvalUniquePeriodicDiscreteUpdate(ctx))
        self.t_last_us = utime
        if not publishing:
            self._tick_end = _now()
            return
        self.records.append(TickRecord(
            t, [info[a][0] if a in info else math.nan for a in range(n)],
            [info[a][1] if a in info else math.nan for a in range(n)], published,
            stale or len(info) < n))
        if info:  # a tick run without any status is not the loop being busy
            self._tick_end = _now()

    def step(self) -> bool:
        """Lockstep: handles what has arrived, ticks if a status tick is there."""
        self.poll(0)
        r = self.ready()
        if r is None:
            return False
        self.tick(r[0], stale=not r[1])
        return True

    def run_realtime(self, duration_s: float, first_timeout_s: float = 60.0,
                     realtime_rate: float = 1.0):
        """Until the status of `duration_s` has been handled. Raises WireLost when no
        status arrives for lost_after_s (first_timeout_s before the first one)."""
        end_us = us(duration_s)
        period = self.node.period_s / realtime_rate  # a wire period of wall time
        while self.t_last_us is None or self.t_last_us < end_us:
            last_tick_wall = self.records[-1].publish if self.records else None
            # Before the first status: first_timeout_s; while joining (warm-up and as many
            # ticks again) the first ticks of both programs allocate: 100 ms; then
            # lost_after_s.
            limit = (first_timeout_s if self.last_arrival is None else
                     max(self.lost_after_s, 0.1) if self._ticks <= 2 * self.warmup_ticks
                     else self.lost_after_s)
            while True:
                r = self.ready()
                now = _now()
                if r is not None and r[1]:
                    self.tick(r[0])
                    break
                if r is not None:  # part of a tick: the rest is in the same burst
                    first = min(v[0] for v in self._pending[r[0]].values())
                    if now - first > 0.5 * period:
                        self.tick(r[0], stale=True)
                        break
                # Silence since the last status, or since the loop was last busy (a slow
                # first tick is not the station's silence).
                ref = self.last_arrival
                if ref is None:
                    ref = self._wait_start = getattr(self, "_wait_start", now)
                else:
                    ref = max(ref, self._tick_end)
                if now - ref > limit:
                    self.stop_wall = now
                    raise WireLost(self._lost_text(now - ref))
                if (self.started and r is None and last_tick_wall is not None
                        and self._ticks > self.warmup_ticks
                        and now - last_tick_wall > 2 * period):
                    # due one tick ago: run the tick without it (stale)
                    try:
                        self.tick(self.t_last_us + self._period_us, stale=True)
                    except RuntimeError as e:  # the policy stops on the missing status
                        self.stop_wall = _now()
                        raise WireLost(f"{self._lost_text(self.stop_wall - ref)}: {e}") \
                            from e
                    break
                self.poll(1)

    def _lost_text(self, silent_s: float) -> str:
        L = self.node.layout
        lost = ", ".join(L.status_channel(a) for a in range(L.num_arms))
        t = self._tick_time(self.t_last_us) if self.t_last_us is not None else 0.0
        return (f"lost {lost}: no status for {silent_s * 1e3:.1f} ms after t = {t:.4f} s "
                f"(simulated; wall CLOCK_MONOTONIC {_now():.6f} s); stopped publishing")

    def wire_summary(self) -> dict:
        """The wire's numbers for summary.json."""
        lat, lat_send, missed, stale = [], [], 0, 0
        recs = self.records
        for i, r in enumerate(recs):
            if r.stale:
                stale += 1
            for arr, snd in zip(r.arrivals, r.sends):
                if not math.isnan(arr):
                    lat.append(r.publish - arr)
                    lat_send.append(r.publish - snd)
            if i + 1 < len(recs):
                nxt = [s for s in recs[i + 1].sends if not math.isnan(s)]
                if nxt and r.publish >= min(nxt):
                    missed += 1
        return {
            "wire_ticks": len(recs),
            "wire_latency_p50_us": percentile_us(lat, 50),
            "wire_latency_p99_us": percentile_us(lat, 99),
            "wire_latency_max_us": percentile_us(lat, 100),
            "wire_missed_deadlines": int(missed),
            "wire_on_time_fraction": (1.0 - missed / max(len(recs) - 1, 1)) if recs else None,
            "wire_latency_from_send_p50_us": percentile_us(lat_send, 50),
            "wire_latency_from_send_p99_us": percentile_us(lat_send, 99),
            "wire_stale_ticks": int(stale),
            "wire_refused": self.refused,
            "wire_rate_hz": 1.0 / self.node.period_s,
            "wire_warmup_ticks": self.warmup_ticks,
            "wire_join_retries": self.join_retries,
            # CLOCK_MONOTONIC (s): the last status heard, the last command sent, and when
            # the loop gave the station up (WireLost), if it did
            "wire_last_status_arrival_s": self.last_arrival,
            "wire_last_publish_s": recs[-1].publish if recs else None,
            "wire_lost_at_s": self.stop_wall,
        }
