"""The controller on the robot's wire: ObjectImpedanceController fed by LCM subscribers, its
torques published, driven by the status messages (docs/wire.md).

    LcmInterfaceSystem --PANDA_STATUS_<ARM>, FT_<ARM>--> LcmSubscriberSystem per channel
        --> WireDecoder --arm_state_measured, hand_wrench_measured, hand_wrench_fresh-->
    WireReferences (the scenario's q*, y*; OBJECT_IMPEDANCE_REFERENCE overrides) -->
        ObjectImpedanceController (fault monitor always on) --tau-->
    CommandEncoder (tau minus the controller model's gravity compensation)
        --> LcmPublisherSystem per arm (forced: one command per status tick)

**Driven by the status, as Drake's LcmDrivenLoop**: `ControllerLoop` waits for the status
of every arm with a new utime, advances the controller's Simulator to that time (the
station's simulated time: the controller ticks exactly when the robot's state was
sampled) and publishes the commands at once (ForcedPublish of the command publishers), the
command carrying the status' utime. The controller's period is the wire's (1 kHz).

**Gravity.** The controller's joint_torque_commanded contains gravity compensation (c of
eq. 16 holds -tau_g of the controller's own plant). The Panda's firmware adds its own, so
the command is ``tau - g_ctrl(q)``, ``g_ctrl(q) = -tau_g(q)``
(`CalcGravityGeneralizedForces` of the controller plant at the measured q), and the
station's driver adds g(q) of its model: the sum is tau.

**Staleness and refusals** (WireDecoder; counted in summary.json). At a tick at time t a
channel's message is *fresh* when it is good and its utime (F/T: timestamp) is t or later. A
message is *refused* (never used) when it is malformed: a status without 7 joints or with
a non-finite q, v or tau, an F/T message with a non-finite value. A stale or refused
channel's last good values stand in. What the controller does about it is the scenario's
`on_sensor_fault` (the fault monitor is always on here, built with the scenario's
on_sensor_fault, sensor_fault_hold_max_s, sensor_fault_jump_limit_N): an F/T channel stale
or refused makes that hand's ``hand_wrench_fresh`` 0; **a stale or refused status of any
arm makes every hand's hand_wrench_fresh 0** (the held joint state makes every contact's
kinematics stale): stop ends the run, hold_last holds for at most
sensor_fault_hold_max_s, safe_hold freezes the references. A status tick that has not
arrived one tick after it was due (two wire periods after the previous one) is run
without it (a stale tick at the next period); no status at all for `lost_after_s` (5 ms)
ends the run: the controller stops publishing and exits 1 with one line naming what it
lost and when.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np
from drake import lcmt_force_torque, lcmt_panda_command, lcmt_panda_status, lcmt_scope
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, TriggerType
from pydrake.systems.lcm import LcmInterfaceSystem, LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import LogVectorOutput

from diagrams.experiment.controller import add_controller
from diagrams.experiment.build import Experiment, add_experiment
from diagrams.scenario.fields import Scenario
from diagrams.wire.channels import (
    REFERENCE_CHANNEL,
    WireLayout,
    check_ft,
    check_status,
    frozen,
    status_times,
    percentile_us,
    us,
)
from diagrams.wire.node_systems import (  # noqa: F401 (re-exported)
    WIRE_FRESH,
    WIRE_REFUSED,
    WIRE_STALE,
    WireDecoder,
    WireReferences,
    CommandEncoder,
)
from systems.sensor_faults import monitor_params


@dataclass
class ControllerNode:
    """Handles to the controller node in a diagram (module docstring)."""

    scenario: Scenario
    layout: WireLayout
    controller: object
    config: object
    decoder: WireDecoder
    references: WireReferences
    encoder: CommandEncoder
    publishers: list
    loggers: dict
    experiment: Experiment  # for summarize / write_results (world: the model files only)
    period_s: float
    diagram: object = None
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


def add_controller_node(builder: DiagramBuilder, scenario: Scenario, lcm,
                        wire_rate_hz: float = 1000.0, stack: str = "fused",
                        duration_s: float | None = None) -> ControllerNode:
    """The controller node in `builder`, with its own LcmInterfaceSystem on `lcm`."""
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
    iface = builder.AddNamedSystem("lcm_interface", LcmInterfaceSystem(lcm))
    decoder = builder.AddNamedSystem("wire_decoder", WireDecoder(layout, period))
    for a in range(layout.num_arms):
        for channel, mtype, port in ((layout.status_channel(a), lcmt_panda_status,
                                      decoder.status_inputs[a]),
                                     (layout.ft_channel(a), lcmt_force_torque,
                                      decoder.ft_inputs[a])):
            sub = builder.AddNamedSystem(f"subscribe_{channel}", LcmSubscriberSystem.Make(
                channel, frozen(mtype), iface))
            builder.Connect(sub.get_output_port(), port)
    nv = layout.num_joints
    refs = builder.AddNamedSystem("wire_references", WireReferences(
        nv, _reference_table(scratch, period, duration), period))
    ref_sub = builder.AddNamedSystem(f"subscribe_{REFERENCE_CHANNEL}",
                                     LcmSubscriberSystem.Make(REFERENCE_CHANNEL, frozen(lcmt_scope),
                                                              iface))
    builder.Connect(ref_sub.get_output_port(), refs.reference_input)
    controller = add_controller(builder, config)
    builder.Connect(decoder.arm_state_output, controller.arm_state_input)
    builder.Connect(decoder.hand_wrench_output, controller.hand_wrench_input)
    builder.Connect(decoder.fresh_output, controller.hand_wrench_fresh_input)
    builder.Connect(refs.joint_position_desired_output, controller.joint_position_desired_input)
    builder.Connect(refs.object_pose_desired_output, controller.object_pose_desired_input)
    encoder = builder.AddNamedSystem("command_encoder", CommandEncoder(
        layout, config.controller_plant))
    builder.Connect(controller.joint_torque_output, encoder.torque_input)
    builder.Connect(decoder.arm_state_output, encoder.arm_state_input)
    publishers = []
    for a in range(layout.num_arms):
        pub = builder.AddNamedSystem(f"publish_{layout.command_channel(a)}",
                                     LcmPublisherSystem.Make(
                                         layout.command_channel(a), frozen(lcmt_panda_command), iface,
                                         publish_triggers={TriggerType.kForced}))
        builder.Connect(encoder.command_outputs[a], pub.get_input_port())
        publishers.append(pub)
    ports = {"arm_state": decoder.arm_state_output,
             "joint_position_desired": refs.joint_position_desired_output,
             "object_pose_desired": refs.object_pose_desired_output,
             "telemetry": controller.telemetry_output,
             "wire_status": decoder.wire_status_output}
    loggers = {}
    for name, port in ports.items():
        loggers[name] = LogVectorOutput(port, builder, period)
        loggers[name].set_name(f"log_{name}")
    systems = {"object_impedance_controller": controller, "wire_decoder": decoder,
               "wire_references": refs, "command_encoder": encoder}
    exp = Experiment(world=scratch.world, controller_plant=config.controller_plant,
                     controller=controller, controller_config=config, systems=systems,
                     ports=ports, loggers=loggers, scenario=sc, q0=scratch.q0,
                     q_target=scratch.q_target, joint_names=scratch.joint_names,
                     object_pose0=scratch.object_pose0)
    return ControllerNode(scenario=sc, layout=layout, controller=controller, config=config,
                          decoder=decoder, references=refs, encoder=encoder,
                          publishers=publishers, loggers=loggers, experiment=exp,
                          period_s=period, scratch=(scratch_builder, scratch))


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
    c.joint_torque_output.Eval(ctx)


def build_controller_node(scenario: Scenario, lcm, **kwargs) -> ControllerNode:
    builder = DiagramBuilder()
    node = add_controller_node(builder, scenario, lcm, **kwargs)
    node.diagram = builder.Build()
    node.diagram.set_name("controller_node")
    node.experiment.diagram = node.diagram
    warm_up(node)
    return node


def node_log(node: ControllerNode, context) -> dict:
    """The node's logs as log.npz holds an in-process run's (the controller's telemetry
    sliced by name), plus its wire signals; "t"."""
    raw, t = {}, None
    for name, logger in node.loggers.items():
        log = logger.FindLog(context)
        ts = log.sample_times().copy()
        t = ts if t is None or len(ts) < len(t) else t
        raw[name] = log.data().T.copy()
    n = len(t)
    out = {name: v[:n] for name, v in raw.items() if name != "telemetry"}
    for name, (a, b) in node.controller.telemetry_slices.items():
        out[name] = raw["telemetry"][:n, a:b]
    out["t"] = t[:n]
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


class ControllerLoop:
    """Runs a ControllerNode from the status messages (module docstring). Use
    `start()` then `step()` / `run_realtime()`; `records` and `refused` hold the wire's
    numbers (`wire_summary`)."""

    def __init__(self, node: ControllerNode, lcm, lost_after_s: float = 5e-3,
                 warmup_ticks: int = 0):
        self.node, self.lcm = node, lcm
        # The first ticks of a new context allocate its caches (13 and 9 ms here): in real
        # time the loop runs `warmup_ticks` ticks without publishing (the driver holds the
        # arms meanwhile), and their numbers are not counted.
        self.warmup_ticks = int(warmup_ticks)
        self._ticks = 0
        self.simulator = Simulator(node.diagram)
        self.context = self.simulator.get_mutable_context()
        self.lost_after_s = float(lost_after_s)
        L = node.layout
        self._period_us = us(node.period_s)
        self._latest = {}  # arm -> (utime, arrival, robot_utime)
        self._pending = {}  # utime -> {arm: (arrival, send)}
        self.refused = {}  # channel -> {reason: count}
        self.records: list[TickRecord] = []
        self.t_last_us = None
        self.last_arrival = None
        self.started = False
        self.stop_wall = None
        self._tick_end = -math.inf
        self.join_retries = 0
        for a in range(L.num_arms):
            lcm.Subscribe(L.status_channel(a), lambda data, a=a: self._on_status(a, data))
            lcm.Subscribe(L.ft_channel(a), lambda data, a=a: self._on_ft(a, data))
        self._ft_stamp = [-1] * L.num_arms
        self._pub_contexts = [p.GetMyContextFromRoot(self.context) for p in node.publishers]
        self._decoder_context = node.decoder.GetMyContextFromRoot(self.context)
        self._channels = ([L.status_channel(a) for a in range(L.num_arms)]
                          + [L.ft_channel(a) for a in range(L.num_arms)])
        self._refused_seen = {}

    def _refuse(self, channel, why):
        self.refused.setdefault(channel, {}).setdefault(why, 0)
        self.refused[channel][why] += 1

    def _on_status(self, a, data):
        arrival = _now()
        utime, robot_utime = status_times(data)  # no decoding on the latency path
        self.last_arrival = arrival
        self._pending.setdefault(utime, {})[a] = (arrival, robot_utime * 1e-6)

    def _on_ft(self, a, data):
        # lcmt_force_torque: the int64 timestamp after the 8-byte fingerprint.
        self._ft_stamp[a] = int.from_bytes(data[8:16], "big", signed=True)

    def _count_refused(self):
        """Counts each refused message once (the decoder's wire_status of this tick and
        the message's own check for the reason)."""
        dec, c = self.node.decoder, self._decoder_context
        wire = dec.wire_status_output.Eval(c)
        L = self.node.layout
        for k in np.nonzero(wire == WIRE_REFUSED)[0]:
            a = int(k) % L.num_arms
            port = (dec.status_inputs if k < L.num_arms else dec.ft_inputs)[a]
            msg = port.Eval(c)
            stamp = msg.utime if k < L.num_arms else msg.timestamp
            if self._refused_seen.get(k) == stamp:
                continue
            self._refused_seen[k] = stamp
            why = check_status(msg) if k < L.num_arms else check_ft(msg)
            self._refuse(self._channels[k], why)

    def poll(self, timeout_ms: int = 0) -> int:
        return self.lcm.HandleSubscriptions(int(timeout_ms))

    def ready(self):
        """(utime, complete) of the newest status tick newer than the last handled one, or
        None."""
        newer = [u for u in self._pending if self.t_last_us is None or u > self.t_last_us]
        if not newer:
            return None
        u = max(newer)
        return u, (len(self._pending[u]) == self.node.layout.num_arms
                   and min(self._ft_stamp) >= u)

    def _tick_time(self, utime: int) -> float:
        k = int(round(utime / self._period_us))
        return k * self.node.period_s

    def tick(self, utime: int, stale: bool = False):
        """One controller tick at the status time utime: advance, publish, record."""
        t = self._tick_time(utime)
        info = self._pending.pop(utime, {})
        for u in [u for u in self._pending if u <= utime]:
            del self._pending[u]
        if not self.started:
            self.context.SetTime(t)  # the first status heard: the clock starts there
            try:
                self.simulator.Initialize()  # latches the first messages
            except RuntimeError:
                # Joining mid-burst (a sample of this tick not latched yet): while warming
                # up, the next tick starts the clock instead.
                if self.warmup_ticks == 0:
                    raise
                self.join_retries += 1
                self.t_last_us = utime
                self._tick_end = _now()
                return
            self.started = True
        else:
            self.simulator.AdvanceTo(t)
        self._ticks += 1
        if self._ticks <= self.warmup_ticks:
            self.t_last_us = utime
            self._tick_end = _now()
            return
        for pub, pc in zip(self.node.publishers, self._pub_contexts):
            pub.ForcedPublish(pc)
        published = _now()
        self._count_refused()
        n = self.node.layout.num_arms
        self.records.append(TickRecord(
            t, [info[a][0] if a in info else math.nan for a in range(n)],
            [info[a][1] if a in info else math.nan for a in range(n)], published,
            stale or len(info) < n))
        self.t_last_us = utime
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
