"""The simulated Panda driver: what the robot's firmware does with the wire's commands, per
arm, and the station's publisher of the robot's messages.

`SimulatedPandaDriver` (one diagram for all arms of the robot, a command input per arm:
`PandaFirmware`, the logic below in Python, and the gravity compensation g(q) in C++,
Drake's InverseDynamics added by an Adder):

- **Torque mode, gravity added by the driver.** A command (lcmt_panda_command,
  control_mode_expected = CONTROL_MODE_TORQUE, 7 torques) is the torque *without* gravity,
  as for the real Panda, whose firmware adds its own gravity compensation (libfranka:
  "gravity ... is compensated by the robot"). The driver applies
  ``tau_applied = tau_command + g(q)``, ``g(q) = -tau_g(q)`` with tau_g
  `MultibodyPlant.CalcGravityGeneralizedForces` of the driver's own model of the robot (the
  robot-only plant, no object, no load), at the measured q of every plant step (the
  firmware's loop runs at least as fast as the wire). So a controller sends its torque
  minus its own model's -tau_g (diagrams/wire/controller_node.py), and the sum is the
  controller's torque when both models are the same robot.
- **Missing commands.** Every wire tick the driver checks that a new command (a larger
  utime) arrived since the previous tick; a command that is refused (not torque mode, not 7
  joints, non-finite) counts as missing and is never applied (the last good one stands in).
  After `missed_limit` (5) consecutive wire ticks without a new good command (5 ms at 1
  kHz) it latches its **safe state** for the rest of the run, as the real Panda stops with
  a communication_constraints_violation reflex after a few lost packets: gravity
  compensation and joint damping, ``tau = g(q) + J^T w_load - M(q) v / T_d``: the arm's
  gravity, the configured load's (the grasped object's model mass shared by the hands'
  contact frames, as Franka's firmware compensates the load given to setLoad; in torque
  mode the load is left to the controller, which models the object, eq. 18) and a
  damping of time constant T_d = `damping_time_s` (1 ms: M-weighted so that the light
  wrist and the heavy shoulder are damped alike; h / T_d < 2 keeps the sampled damping
  stable). Before the first command the arms are held in the same way (the robot idles);
  robot_mode reports kIdle, kMove (commands applied) or kReflex (safe state).

Ports: inputs ``lcmt_panda_command_<ARM>`` (abstract: the newest command message, set by
the station's loop; `channels.frozen` lcmt_panda_command) per arm,
``arm_state_measured`` [q; v] (2 nv); outputs ``joint_torque_applied`` (nv, to the world),
``joint_torque_commanded`` (nv: the commands' torques in effect, without gravity),
``driver_status`` (per arm: mode 0 idle / 1 torque / 2 safe, consecutive missed ticks,
refused commands, control_command_success_rate).
"""

from __future__ import annotations

import time

import numpy as np
from drake import lcmt_panda_command, lcmt_panda_status
from pydrake.common.value import AbstractValue
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Diagram, DiagramBuilder, ValueProducer
from pydrake.systems.primitives import Adder

from systems.leaf_system import WitnessFreeLeafSystem
from diagrams.wire.channels import (ARM_JOINTS, WireLayout, check_command, frozen, ft_message, us)
from systems.multibody.plant_scratch import declare_plant_scratch

MODE_IDLE, MODE_TORQUE, MODE_SAFE = 0, 1, 2
ROBOT_MODE = {MODE_IDLE: lcmt_panda_status.kIdle, MODE_TORQUE: lcmt_panda_status.kMove,
              MODE_SAFE: lcmt_panda_status.kReflex}
# driver_status per arm: [mode, missed (consecutive ticks), refused (total), success rate]
STATUS_FIELDS = ("mode", "missed_ticks", "refused_commands", "command_success_rate")
_STATUS_ROWS = [0, 2, 3, 4]  # the driver's state rows of STATUS_FIELDS


class PandaFirmware(WitnessFreeLeafSystem):
    """The Panda's firmware for every arm of `layout` but its gravity compensation
    (SimulatedPandaDriver adds g(q) in C++): outputs ``joint_torque_besides_gravity``
    (torque mode: the command; the safe state: J^T w_load - M(q) v / T_d; idle with
    idle_torque "zero": -g(q)), ``joint_torque_commanded`` and ``driver_status``.
    `plant`: the driver's model of the robot (robot only, finalized, nv = the layout's
    joints)."""

    def __init__(self, plant, layout: WireLayout, wire_period_s: float, missed_limit: int = 5,
                 damping_time_s: float = 1e-3, idle_torque: str = "hold",
                 load_frames=(), load_kg: float = 0.0):
        super().__init__()
        # The load the safe state's gravity compensation holds (Franka's setLoad): load_kg
        # shared equally by the frames `load_frames` of `plant` (the hands' contact frames).
        self._load_frames = [plant.GetFrameByName(f) for f in load_frames]
        self._load_kg = float(load_kg)
        if idle_torque not in ("hold", "zero"):
            raise ValueError(f"idle_torque = {idle_torque!r}: expected 'hold' or 'zero'")
        # Before the first command: "hold" (gravity compensation and damping, as the robot
        # idles) or "zero" (no torque: what the in-process run's zero-order hold applies
        # before its first sample, for the lockstep comparison).
        self._idle_zero = idle_torque == "zero"
        nv = layout.num_joints
        if plant.num_velocities() != nv:
            raise ValueError(f"the driver's plant has {plant.num_velocities()} velocities; "
                             f"the wire {nv} joints")
        self._plant, self._layout = plant, layout
        self._joints = [layout.joints(a) for a in range(layout.num_arms)]
        self._checked = [(None, "")] * layout.num_arms  # (message, check_command of it)
        self._missed_limit, self._damping_time = int(missed_limit), float(damping_time_s)
        self.wire_period_s = float(wire_period_s)
        self.command_inputs = [
            self.DeclareAbstractInputPort(f"lcmt_panda_command_{arm}",
                                          AbstractValue.Make(frozen(lcmt_panda_command)()))
            for arm in layout.arms]
        self.arm_state_input = self.DeclareVectorInputPort("arm_state_measured", 2 * nv)
        self._scratch = declare_plant_scratch(self, plant, self.arm_state_input,
                                              "arm_state_measured")
        n = layout.num_arms
        # State per arm: mode, last good utime, consecutive missed ticks, refused count,
        # success rate, last good torque (7).
        self._n = n
        # driver_status: per arm its rows _STATUS_ROWS of the state's first 5 n.
        self._status_index = np.array([r * n + a for a in range(n) for r in _STATUS_ROWS])
        self._x = self.DeclareDiscreteState(np.concatenate([
            np.zeros(n), np.full(n, -1.0), np.zeros(n), np.zeros(n), np.zeros(n),
            np.full(n, -1.0), np.zeros(nv)]))
        self.DeclarePeriodicDiscreteUpdateEvent(self.wire_period_s, 0.0, self._update)
        # The commands in effect (torque per joint, mode per arm): a function of the
        # command messages and the driver's state only, not of the arm's state, so that it
        # is recomputed when a command arrives or the wire tick's update runs, not at
        # every plant step.
        self._in_effect = self.DeclareCacheEntry("commands in effect", ValueProducer(
            allocate=lambda: AbstractValue.Make(None),
            calc=lambda c, v: v.set_value(self._commanded(c))),
            {self.xd_ticket()} | {p.ticket() for p in self.command_inputs})
        self.besides_gravity_output = self.DeclareVectorOutputPort(
            "joint_torque_besides_gravity", nv, self._calc_besides_gravity,
            prerequisites_of_calc={self._in_effect.ticket(), self._scratch.ticket(),
                                   self.arm_state_input.ticket()})
        self.commanded_output = self.DeclareVectorOutputPort(
            "joint_torque_commanded", nv, self._calc_commanded,
            prerequisites_of_calc={self._in_effect.ticket()})
        self.status_output = self.DeclareVectorOutputPort(
            "driver_status", len(STATUS_FIELDS) * n, self._calc_status,
            prerequisites_of_calc={self.xd_ticket()})

    # -- state views
    def _views(self, x):
        n = self._n
        return dict(mode=x[0:n], utime=x[n:2 * n], missed=x[2 * n:3 * n],
                    refused=x[3 * n:4 * n], rate=x[4 * n:5 * n], taken=x[5 * n:6 * n],
                    tau=x[6 * n:])

    def modes(self, context) -> np.ndarray:
        return self._views(context.get_discrete_state(self._x).value())["mode"].copy()

    def last_command_utime(self, context) -> np.ndarray:
        """Per arm the utime of the newest good command taken (-1: none)."""
        return self._views(context.get_discrete_state(self._x).value())["utime"].copy()

    def last_command_taken_s(self, context) -> np.ndarray:
        """Per arm the wire tick (simulated s) at which the newest good command was taken
        (-1: none): the missed ticks count from there."""
        return self._views(context.get_discrete_state(self._x).value())["taken"].copy()

    def gravity_compensation(self, context) -> np.ndarray:
        """g(q) = -tau_g(q) (N m) at the measured q: what the firmware adds."""
        return -self._plant.CalcGravityGeneralizedForces(self._scratch.Eval(context))

    def load_compensation(self, pc) -> np.ndarray:
        """J^T of the load's weight: the torque that holds load_kg shared by the hands."""
        tau = np.zeros(self._plant.num_velocities())
        if not self._load_frames:
            return tau
        plant = self._plant
        world = plant.world_frame()
        up = np.array([0.0, 0.0, -plant.gravity_field().gravity_vector()[2]])
        share = self._load_kg / len(self._load_frames)
        for frame in self._load_frames:
            J = plant.CalcJacobianTranslationalVelocity(
                pc, JacobianWrtVariable.kV, frame, np.zeros(3), world, world)
            tau += J.T @ (share * up)
        return tau

    def safe_torque_besides_gravity(self, pc) -> np.ndarray:
        """The safe state's torque but its g(q) (added in C++ by SimulatedPandaDriver): the
        load's J^T w_load - M(q) v / T_d, at the plant context pc."""
        v = self._plant.GetVelocities(pc)
        return (self.load_compensation(pc)
                - self._plant.CalcMassMatrix(pc) @ v / self._damping_time)

    def _new_command(self, a, context, last_utime):
        """(torque or None, refused?) of arm a's current message: a torque when it is a
        good command newer than last_utime."""
        msg = self.command_inputs[a].Eval(context)
        if msg.utime <= last_utime or (msg.utime == 0 and msg.num_joint_torque == 0
                                        and msg.control_mode_expected == 0):
            return None, False  # nothing new (or the subscriber's empty default)
        # The subscriber hands out the same (frozen, never changed) message object until
        # the next one arrives: its check is kept with it rather than redone at every
        # plant step (a cache of a pure function of the message, not state).
        checked = self._checked[a]
        if checked[0] is not msg:
            checked = self._checked[a] = (msg, check_command(msg))
        if checked[1]:
            return None, True
        return msg.joint_torque, False

    def _commanded(self, context) -> tuple[np.ndarray, np.ndarray]:
        """(torque without gravity per joint, effective mode per arm) now: the newest good
        command (the subscriber's, if good, else the last good one)."""
        # Runs when a command arrives and at the wire tick's update: the state read once.
        x = context.get_discrete_state(self._x).value()
        n = self._n
        tau = x[6 * n:].copy()
        modes = x[:n].copy()
        for a in range(n):
            if modes[a] == MODE_SAFE:
                continue
            cmd, _ = self._new_command(a, context, x[n + a])
            if cmd is not None:
                tau[self._joints[a]] = cmd
                modes[a] = MODE_TORQUE
        return tau, modes

    def _calc_besides_gravity(self, context, output):
        # Runs every plant step. In torque mode (the common case) the torque is the
        # commands' in effect, cached apart from the arm's state (it changes once a wire
        # tick at most): no plant math here, g(q) is added in C++ (SimulatedPandaDriver's
        # InverseDynamics).
        tau, modes = self._in_effect.Eval(context)
        if all(m == MODE_TORQUE for m in modes):
            output.SetFromVector(tau)
            return
        # An arm idle or in the safe state: its torque depends on the arm's state.
        besides = tau.copy()
        safe = self.safe_torque_besides_gravity(self._scratch.Eval(context))
        g = None
        for a in range(self._n):
            if modes[a] != MODE_TORQUE:
                j = self._joints[a]
                if self._idle_zero and modes[a] == MODE_IDLE:
                    if g is None:
                        g = self.gravity_compensation(context)
                    besides[j] = -g[j]  # the driver's + g(q) cancelled: no torque
                else:
                    besides[j] = safe[j]
        output.SetFromVector(besides)

    def _calc_commanded(self, context, output):
        tau, modes = self._in_effect.Eval(context)
        if any(m != MODE_TORQUE for m in modes):
            tau = tau.copy()
            for a in range(self._n):
                if modes[a] != MODE_TORQUE:
                    tau[self._joints[a]] = 0.0
        output.SetFromVector(tau)

    def _calc_status(self, context, output):
        # [mode, missed, refused, rate] per arm: rows 0, 2, 3, 4 of the state's first 5 n.
        output.SetFromVector(context.get_discrete_state(self._x).value()[self._status_index])

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._x).value().copy()
        n = self._n
        # x: mode, utime, missed, refused, rate, taken (n each), then tau (plain indexing:
        # this runs every wire tick).
        for a in range(n):
            cmd, refused = self._new_command(a, context, x[n + a])
            new = cmd is not None
            if refused:
                x[3 * n + a] += 1
                x[n + a] = self.command_inputs[a].Eval(context).utime  # counted once
            x[4 * n + a] += ((1.0 if new else 0.0) - x[4 * n + a]) / 100.0
            if x[a] == MODE_SAFE:
                continue
            if new:
                x[n + a] = self.command_inputs[a].Eval(context).utime
                x[5 * n + a] = context.get_time()
                j = self._joints[a]
                x[6 * n + j.start: 6 * n + j.stop] = cmd
                x[2 * n + a] = 0
                x[a] = MODE_TORQUE
            elif x[a] == MODE_TORQUE:
                x[2 * n + a] += 1
                if x[2 * n + a] >= self._missed_limit:
                    x[a] = MODE_SAFE
        discrete_state.get_mutable_vector(self._x).SetFromVector(x)


class SimulatedPandaDriver(Diagram):
    """The simulated Panda driver (module docstring): PandaFirmware (the commands, the
    missed ticks, the safe state; Python) and the firmware's gravity compensation g(q) =
    -tau_g(q) of `plant` at the measured q (Drake's InverseDynamics in
    gravity-compensation mode, C++), added by an Adder: ``joint_torque_applied`` =
    joint_torque_besides_gravity + g(q). The same ports as one system: inputs
    ``lcmt_panda_command_<ARM>`` (``command_inputs``), ``arm_state_measured``; outputs
    ``joint_torque_applied`` (``torque_output``), ``joint_torque_commanded``,
    ``driver_status``."""

    def __init__(self, plant, layout: WireLayout, wire_period_s: float, **kwargs):
        super().__init__()
        builder = DiagramBuilder()
        fw = self.firmware = builder.AddNamedSystem("panda_firmware", PandaFirmware(
            plant, layout, wire_period_s, **kwargs))
        nv = layout.num_joints
        gravity = builder.AddNamedSystem("gravity_compensation", InverseDynamics(
            plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
        adder = builder.AddNamedSystem("joint_torque_applied", Adder(2, nv))
        builder.Connect(fw.besides_gravity_output, adder.get_input_port(0))
        builder.Connect(gravity.get_output_port_generalized_force(), adder.get_input_port(1))
        for port in fw.command_inputs:
            builder.ExportInput(port, port.get_name())
        builder.ExportInput(fw.arm_state_input, "arm_state_measured")
        builder.ConnectInput("arm_state_measured", gravity.get_input_port_estimated_state())
        builder.ExportOutput(adder.get_output_port(), "joint_torque_applied")
        builder.ExportOutput(fw.commanded_output, "joint_torque_commanded")
        builder.ExportOutput(fw.status_output, "driver_status")
        builder.BuildInto(self)
        self.wire_period_s = fw.wire_period_s
        self.command_inputs = [self.GetInputPort(p.get_name()) for p in fw.command_inputs]
        self.arm_state_input = self.GetInputPort("arm_state_measured")
        self.torque_output = self.GetOutputPort("joint_torque_applied")
        self.commanded_output = self.GetOutputPort("joint_torque_commanded")
        self.status_output = self.GetOutputPort("driver_status")

    def _fw(self, context):
        return self.GetSubsystemContext(self.firmware, context)

    def modes(self, context) -> np.ndarray:
        """Per arm the mode (MODE_IDLE, MODE_TORQUE, MODE_SAFE) in the driver's state."""
        return self.firmware.modes(self._fw(context))

    def last_command_utime(self, context) -> np.ndarray:
        """Per arm the utime of the newest good command taken (-1: none)."""
        return self.firmware.last_command_utime(self._fw(context))

    def last_command_taken_s(self, context) -> np.ndarray:
        """Per arm the wire tick (simulated s) at which the newest good command was taken
        (-1: none)."""
        return self.firmware.last_command_taken_s(self._fw(context))


class WireFault:
    """A fault of the wire itself, applied by the station's publisher to one channel from
    start_time_s for duration_s (simulated time): ``drop`` (the message is not sent),
    ``delay`` (sent delay_s later), ``wrong_size`` (a status with 6 joints), ``nan`` (NaN in
    q of a status, in the force of an F/T message)."""

    KINDS = ("drop", "delay", "wrong_size", "nan")

    def __init__(self, kind: str, channel: str, start_time_s: float, duration_s: float,
                 delay_s: float = 0.0):
        if kind not in self.KINDS:
            raise ValueError(f"wire fault kind {kind!r}: expected one of {list(self.KINDS)}")
        self.kind, self.channel = kind, channel
        self.start_time_s, self.duration_s = float(start_time_s), float(duration_s)
        self.delay_s = float(delay_s)

    @classmethod
    def parse(cls, text: str) -> "WireFault":
        """KIND:CHANNEL:START_S:DURATION_S[:DELAY_S]."""
        parts = text.split(":")
        if len(parts) not in (4, 5):
            raise ValueError(f"--wire-fault {text!r}: expected KIND:CHANNEL:START_S:DURATION_S"
                             "[:DELAY_S]")
        return cls(parts[0], parts[1], *(float(p) for p in parts[2:]))

    def active(self, channel: str, t: float) -> bool:
        return (channel == self.channel
                and self.start_time_s <= t + 1e-9 < self.start_time_s + self.duration_s)


# When the station samples the messages of tick t_k (utime t_k), `sample`:
# - "before_step" (the default; the robot's): at t_k, the state x(t_k), before the plant's
#   step from t_k, which is then computed while the controller computes: the command
#   answering x(t_k) acts from the next plant step, t_k + h (h the plant's time step);
# - "after_step": at t_k + PUBLISH_OFFSET_S, right after the plant's step from t_k (Drake's
#   discrete MultibodyPlant takes its step as an unrestricted update at t_k, before any
#   discrete update at t_k): the state the in-process controller's zero-order hold samples
#   at t_k, so the closed loop is the in-process run's, but the station's step and the
#   controller then run one after the other.
PUBLISH_OFFSET_S = 1e-6
SAMPLES = {"before_step": 0.0, "after_step": PUBLISH_OFFSET_S}


class StationPublisher(WitnessFreeLeafSystem):
    """Publishes the robot's messages every wire tick, in a fixed order (per arm the F/T
    message, then per arm the status), at t_k + PUBLISH_OFFSET_S with utime t_k, applying
    the wire faults (WireFault).

    Inputs: ``arm_state_measured`` (2 nv), ``hand_wrench_measured`` (6 per hand),
    ``hand_wrench_fresh`` (per hand), ``joint_torque_applied``, ``joint_torque_commanded``
    (nv), ``driver_status``. The F/T timestamp is the time of the newest fresh sample (a
    repeated sample keeps its old timestamp). Counts what it sent, dropped and delayed
    (``counts``)."""

    def __init__(self, lcm, layout: WireLayout, wire_period_s: float, faults=(),
                 sample: str = "after_step"):
        super().__init__()
        if sample not in SAMPLES:
            raise ValueError(f"sample = {sample!r}: expected one of {list(SAMPLES)}")
        self._offset = SAMPLES[sample]
        self.sample = sample
        nv, n = layout.num_joints, layout.num_arms
        self._lcm, self._layout, self._faults = lcm, layout, list(faults)
        self.arm_state_input = self.DeclareVectorInputPort("arm_state_measured", 2 * nv)
        self.hand_wrench_input = self.DeclareVectorInputPort("hand_wrench_measured", 6 * n)
        self.fresh_input = self.DeclareVectorInputPort("hand_wrench_fresh", n)
        self.applied_input = self.DeclareVectorInputPort("joint_torque_applied", nv)
        self.commanded_input = self.DeclareVectorInputPort("joint_torque_commanded", nv)
        self.driver_status_input = self.DeclareVectorInputPort(
            "driver_status", len(STATUS_FIELDS) * n)
        self._ts = self.DeclareDiscreteState(np.zeros(n))  # newest fresh F/T sample (s)
        self.DeclarePeriodicDiscreteUpdateEvent(wire_period_s, 0.0, self._update)
        self.DeclarePeriodicPublishEvent(wire_period_s, self._offset, self._publish)
        self._period = float(wire_period_s)
        self._queue = []  # (due time, channel, bytes) of delayed messages
        self.counts = {"sent": 0, "dropped": 0, "delayed": 0, "corrupted": 0}
        self.send_wall_s = []  # CLOCK_MONOTONIC of each tick's sending
        self._joints = [layout.joints(a) for a in range(n)]
        self._status_msgs = [self._status_message(a) for a in range(n)]
        self._ft_msgs = [ft_message(0, np.zeros(6)) for _ in range(n)]
        self._outbox = []  # (channel, message or bytes) of the tick, until `send`
        self._stamp = None  # the robot_utime (s) the outbox was encoded with, if it was
        # False: send at the publish event (lockstep); True: the loop calls `send` when
        # the tick is due (real time).
        self.defer = False

    def tick_time(self, context) -> float:
        """t_k: the wire tick at or just before the context's time."""
        return round((context.get_time() - self._offset) / self._period) * self._period

    def _timestamps(self, context) -> list:
        """The newest fresh F/T sample time per hand (the state holds the one before this
        tick). Python floats: it runs twice a wire tick, and numpy's scalars cost more than
        these few numbers."""
        t = self.tick_time(context)
        return [t if f > 0.5 else s for f, s in zip(
            self.fresh_input.Eval(context).tolist(),
            context.get_discrete_state(self._ts).value().tolist())]

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._ts).SetFromVector(self._timestamps(context))

    def _status_message(self, a) -> lcmt_panda_status:
        """Arm a's status message, made once: the fields that never change are set here,
        the tick's in `_fill_status` (pre-allocated: a message is built once, not every
        tick)."""
        msg = lcmt_panda_status()
        msg.num_joints = ARM_JOINTS
        msg.joint_acceleration_desired = [0.0] * ARM_JOINTS
        msg.joint_torque_external = [0.0] * ARM_JOINTS  # not estimated by the simulation
        msg.control_mode = lcmt_panda_status.CONTROL_MODE_TORQUE
        return msg

    def _fill_status(self, msg, a, t_us, q, v, applied, commanded, st):
        """Arm a's status from this tick's signals (lists: q, v, applied, commanded of the
        whole robot; st: the driver's status row of the arm). robot_utime is set when it
        is sent (`send`)."""
        j = self._joints[a]
        msg.utime = t_us
        msg.joint_position = msg.joint_position_desired = q[j]  # torque mode: no q command
        msg.joint_velocity = msg.joint_velocity_desired = v[j]
        msg.joint_torque = applied[j]  # link side, gravity included
        msg.joint_torque_desired = commanded[j]  # the command: without gravity
        msg.control_command_success_rate = st[3]
        msg.robot_mode = ROBOT_MODE[int(round(st[0]))]
        return msg

    def _corrupt(self, channel, msg, t):
        """The faults active on `channel` at t applied to a copy of msg (wrong_size, nan);
        returns (msg, the active faults)."""
        kinds = [f for f in self._faults if f.active(channel, t)]
        if not kinds:
            return msg, kinds
        msg = type(msg).decode(msg.encode())  # a private copy (the original is reused)
        for f in kinds:
            if f.kind == "wrong_size" and hasattr(msg, "num_joints"):
                msg.num_joints = ARM_JOINTS - 1
                msg.joint_position = msg.joint_position[:-1]
                msg.joint_velocity = msg.joint_velocity[:-1]
                msg.joint_torque = msg.joint_torque[:-1]
                self.counts["corrupted"] += 1
            elif f.kind == "nan":
                if hasattr(msg, "joint_position"):
                    msg.joint_position = [float("nan")] + list(msg.joint_position[1:])
                else:
                    msg.fx = float("nan")
                self.counts["corrupted"] += 1
        return msg, kinds

    def _queue_message(self, channel, msg, t):
        """This tick's message on `channel`, with the wire's faults: dropped, delayed
        (queued for its due tick, encoded now) or put in the tick's outbox."""
        if not self._faults:
            self._outbox.append((channel, msg))
            return
        msg, kinds = self._corrupt(channel, msg, t)
        if any(f.kind == "drop" for f in kinds):
            self.counts["dropped"] += 1
            return
        delay = max([f.delay_s for f in kinds if f.kind == "delay"], default=0.0)
        if delay > 0:
            if hasattr(msg, "robot_utime"):
                msg.robot_utime = int(time.clock_gettime(time.CLOCK_MONOTONIC) * 1e6)
            self._queue.append((t + delay, channel, msg.encode()))
            self.counts["delayed"] += 1
            return
        self._outbox.append((channel, msg))

    def _publish(self, context):
        t = self.tick_time(context)
        L = self._layout
        if self._queue:
            due = [m for m in self._queue if m[0] <= t + 1e-9]
            self._queue = [m for m in self._queue if m[0] > t + 1e-9]
            self._outbox.extend((channel, data) for _, channel, data in due)
        ts = self._timestamps(context)
        f = self.hand_wrench_input.Eval(context).tolist()
        nv = L.num_joints
        x = self.arm_state_input.Eval(context).tolist()
        q, v = x[:nv], x[nv:]
        applied = self.applied_input.Eval(context).tolist()
        commanded = self.commanded_input.Eval(context).tolist()
        st = self.driver_status_input.Eval(context).tolist()
        w = len(STATUS_FIELDS)
        t_us = us(t)
        for a in range(L.num_arms):
            m = self._ft_msgs[a]
            m.timestamp = us(ts[a])
            m.fx, m.fy, m.fz, m.tx, m.ty, m.tz = f[6 * a:6 * a + 6]
            self._queue_message(L.ft_channel(a), m, t)
        for a in range(L.num_arms):
            self._queue_message(L.status_channel(a), self._fill_status(
                self._status_msgs[a], a, t_us, q, v, applied, commanded,
                st[w * a:w * a + w]), t)
        if not self.defer:
            self.send()

    def encode(self, send_wall_s: float | None = None):
        """Encodes this tick's messages (the F/T messages, then the statuses), each status
        stamped with robot_utime = `send_wall_s` (CLOCK_MONOTONIC, s; None: now), when it
        will be sent: the real-time loop encodes a tick's messages before it is due and
        sends the bytes at once when it is (`send`)."""
        wall = time.clock_gettime(time.CLOCK_MONOTONIC) if send_wall_s is None \
            else max(send_wall_s, time.clock_gettime(time.CLOCK_MONOTONIC))
        wall_us = int(wall * 1e6)
        out = []
        for channel, msg in self._outbox:
            if not isinstance(msg, bytes):  # (a delayed message: encoded when it was made)
                if hasattr(msg, "robot_utime"):
                    msg.robot_utime = wall_us
                msg = msg.encode()
            out.append((channel, msg))
        self._outbox = out
        self._stamp = wall

    def send(self):
        """Sends this tick's messages (encoded now unless `encode` was called; with
        `defer` the station's loop calls it when the tick is due: the messages are made
        right after the plant's step, sent at the tick's wall time)."""
        if self._stamp is None:
            self.encode()
        self.send_wall_s.append(time.clock_gettime(time.CLOCK_MONOTONIC))
        for channel, data in self._outbox:
            self._lcm.Publish(channel, data)
            self.counts["sent"] += 1
        self._outbox.clear()
        self._stamp = None
