"""Faults of the hands' force/torque sensors, and what the controller does about them.

Two LeafSystems, one on each side of the sensor cable:

- `SensorFaultInjector` (the world: the F/T driver misbehaving) sits after HandWrenchSensor
  and applies the scenario's faults to one sensor over a time window:
  * ``dropout``: the driver repeats its last sample (its sequence counter stops: the
    ``hand_wrench_fresh`` output is 0 for that sensor, as a real driver's stale counter);
  * ``nan``: NaN samples;
  * ``spike``: `value` added to the sample during the window;
  * ``bias``: `value` added from `start_time_s` for `duration_s` (inf: from then on).
- `SensorFaultMonitor` (the controller: what a robot does about a bad sensor) checks every
  sample before the estimators, the PI and the controller see it: a sensor is faulty at a
  tick when its sample is stale (fresh = 0), non-finite, or jumps by more than
  `jump_limit_N` from its last good sample (a spike: the force a hand can change by in one
  tick, far above any contact transient of these runs). A bias is not detectable from the
  samples alone: it is injected and reported, never acted on. The action, the scenario's
  `on_sensor_fault`:
  * ``stop``: the run ends at the first faulty tick (SensorFaultStop, naming the sensor,
    the fault and the time);
  * ``hold_last``: the last good sample stands in for the faulty one, for at most
    `hold_max_s` of consecutive faulty ticks; then stop;
  * ``safe_hold``: from the first faulty tick on, the object reference is frozen at the
    object's estimated pose, the joint references at the measured joint positions, the
    squeeze command (the PI's relative accelerations) at its last value before the fault,
    and the bad sensor's sample at its last good one; the controller then holds the
    object still while the joint impedance damps the joints (B_j; K_j only towards where
    they are). It stays in safe hold to the end (a robot waits for an operator).
  The exact rules (precedence of the faults, when each stop applies, what is latched when)
  are in systems/math/sensor_monitor.py, whose compiled functions are the one
  implementation: this system calls them, and so does the fused tick (systems/tick.py),
  from the same `MonitorParams`.

Outputs of the monitor: the checked wrenches, the references and squeeze command the
controller uses, ``sensor_fault_status`` (per sensor: FAULT_* code of this tick) and
``sensor_fault_action`` (ACTION_* of this tick). Both systems update at the sensor period;
their state holds the last sample sent (injector) and the last good sample, the count of
consecutive faulty ticks, the safe-hold latch and the latched values (monitor: one
MONITOR_STATE buffer).
"""

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from systems.leaf_system import WitnessFreeLeafSystem
from systems.declared import Choices, Range, ScenarioError, Shape, check_fields, spec
from systems.closed_chain import CONTACT_SIZE
from systems.math.layout import BoundLayout
from systems.math.sensor_monitor import (  # noqa: F401 (FAULT_* and ACTION_* re-exported)
    ACTION_HOLD_LAST, ACTION_NONE, ACTION_SAFE_HOLD, COMMAND_HELD, COMMAND_LATCH, FAULT_NAN,
    FAULT_OK, FAULT_SPIKE, FAULT_STALE, MONITOR_STATE, POLICIES, STOP_HELD_TOO_LONG,
    STOP_NO_GOOD_SAMPLE, STOP_NONE, STOP_POLICY, monitor_action, monitor_checked_wrench,
    monitor_classify, monitor_command_source, monitor_latches, monitor_update,
)

FAULT_KINDS = ("dropout", "nan", "spike", "bias")
ACTIONS = POLICIES  # on_sensor_fault's values; a policy's code is its position
# A diverged object-state filter (estimator: ekf, systems/object_state_filter.py) is
# reported as a sensor fault of its own: sensor 0, this code.
FAULT_FILTER_DIVERGED = 4
FAULT_NAMES = {FAULT_STALE: "stale (dropout)", FAULT_NAN: "non-finite", FAULT_SPIKE: "spike",
               FAULT_FILTER_DIVERGED: "object-state filter diverged"}


@dataclass
class SensorFault:
    """One fault of contact `sensor`'s F/T sensor (1-based, in the robot's contact order)
    from start_time_s for duration_s (inf: to the end). value: the wrench a spike or bias
    adds, [force N; torque N m] (3 entries for a finger contact)."""

    sensor: int = spec(default=1, unit="1", bound=Range(1, integer=True),
                       doc="the contact whose F/T sensor fails (1-based, the robot's contact "
                           "order)")
    kind: str = spec(default="dropout", unit="-", bound=Choices(FAULT_KINDS),
                     doc="'dropout' (the last sample repeats), 'nan', 'spike' or 'bias' "
                         "(value added)")
    start_time_s: float = spec(default=1.0, unit="s", bound=Range(0.0),
                               doc="when the fault starts")
    duration_s: float = spec(default=0.02, unit="s", bound=Range(0.0, finite=False),
                             doc="how long it lasts (.inf: to the end)")
    value: list[float] = spec(
        default_factory=list, unit="N, N m", bound=Shape(),
        doc="the wrench a spike or bias adds, [force; torque] (3 entries for a finger "
            "contact); [] for a dropout or nan")


class SensorFaultStop(RuntimeError):
    """The run stops because of a sensor fault (on_sensor_fault: stop, or hold_last held
    too long)."""

    def __init__(self, sensor: int, fault: int, time: float, why: str):
        self.sensor, self.fault, self.time = int(sensor), int(fault), float(time)
        super().__init__(f"sensor fault: hand {sensor} F/T sensor {FAULT_NAMES[fault]} at "
                         f"t = {time:.4f} s; {why}")


def raise_if_stopped(stop, status, time: float, hold_ticks: int, period_s: float):
    """Raises the SensorFaultStop that math.sensor_monitor.monitor_action's stop code
    ([sensor, STOP_*]) stands for; nothing for STOP_NONE."""
    sensor, reason = int(stop[0]), int(stop[1])
    if reason == STOP_NONE:
        return
    why = {STOP_POLICY: "on_sensor_fault: stop",
           STOP_HELD_TOO_LONG: f"held the last good sample for {hold_ticks * period_s:g} s "
                               f"(sensor_fault_hold_max_s): stop",
           STOP_NO_GOOD_SAMPLE: "no good sample to hold yet: stop"}[reason]
    raise SensorFaultStop(sensor + 1, int(status[sensor]), time, why)


def contact_row_slices(contact_types) -> list[slice]:
    """The rows of each contact's sample in the stacked wrench vector."""
    out, k = [], 0
    for t in contact_types:
        out.append(slice(k, k + CONTACT_SIZE[t]))
        k += CONTACT_SIZE[t]
    return out


def check_faults(faults, contact_types):
    """ScenarioError naming the field (sensor_faults[i].<field>), the value and what is
    allowed for a fault that cannot be applied: a field outside its declared bound, a
    sensor that is not one of the contacts, a value of the wrong length for its kind."""
    rows = contact_row_slices(contact_types)
    for i, f in enumerate(faults):
        where = f"sensor_faults[{i}]"
        # The contact number first: its range 1..n is the robot's (its bound says >= 1).
        if not Range(1, len(contact_types), integer=True).admits(f.sensor):
            raise ScenarioError.of_field(f"{where}.sensor", f.sensor,
                                         f"a contact number 1..{len(contact_types)}")
        # The value by its kind below (its bound, finite numbers, is part of that check).
        check_fields(f, where, skip=("value",))
        n = rows[f.sensor - 1].stop - rows[f.sensor - 1].start
        if f.kind in ("spike", "bias"):
            if Shape(n).check(f.value) is not None:
                raise ScenarioError.of_field(
                    f"{where}.value", f.value,
                    f"{n} finite numbers (the wrench a {f.kind} adds to contact {f.sensor})")
        elif f.value:
            raise ScenarioError.of_field(f"{where}.value", f.value, f"[] for a {f.kind}")


class SensorFaultInjector(WitnessFreeLeafSystem):
    """The F/T driver's faults on the measured hand wrenches (module docstring).

    Ports: input ``hand_wrench_sensed`` (HandWrenchSensor's output); outputs
    ``hand_wrench_measured`` (with the faults) and ``hand_wrench_fresh`` (per sensor, 1 for
    a new sample, 0 for a repeated one)."""

    def __init__(self, contact_types, faults, period_s: float):
        super().__init__()
        check_faults(faults, contact_types)
        self._rows = contact_row_slices(contact_types)
        self._faults = list(faults)
        m = self._rows[-1].stop
        self.hand_wrench_input = self.DeclareVectorInputPort("hand_wrench_sensed", m)
        self._last = self.DeclareDiscreteState(m)  # the last sample the driver sent
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        reads = {self.hand_wrench_input.ticket(), self.time_ticket(), self.xd_ticket()}
        self.hand_wrench_output = self.DeclareVectorOutputPort(
            "hand_wrench_measured", m, self._calc_wrench, prerequisites_of_calc=reads)
        self.fresh_output = self.DeclareVectorOutputPort(
            "hand_wrench_fresh", len(self._rows), self._calc_fresh,
            prerequisites_of_calc={self.time_ticket()})

    def active(self, t: float):
        """The faults active at time t."""
        return [f for f in self._faults
                if f.start_time_s <= t < f.start_time_s + f.duration_s]

    def sample(self, f_in, last, t) -> np.ndarray:
        """The sample the driver sends at t: f_in with the faults active at t."""
        f = np.array(f_in, float)
        for fault in self.active(t):
            rows = self._rows[fault.sensor - 1]
            if fault.kind == "dropout":
                f[rows] = last[rows]
            elif fault.kind == "nan":
                f[rows] = np.nan
            else:
                f[rows] += np.asarray(fault.value, float)
        return f

    def _calc_wrench(self, context, output):
        output.SetFromVector(self.sample(self.hand_wrench_input.Eval(context),
                                         context.get_discrete_state(self._last).value(),
                                         context.get_time()))

    def _calc_fresh(self, context, output):
        fresh = np.ones(len(self._rows))
        for fault in self.active(context.get_time()):
            if fault.kind == "dropout":
                fresh[fault.sensor - 1] = 0.0
        output.SetFromVector(fresh)

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._last).SetFromVector(
            self.hand_wrench_output.Eval(context))


@dataclass(frozen=True)
class MonitorParams:
    """Everything the math.sensor_monitor functions need besides the signals and the state
    (public, so that the fused tick passes the same numbers)."""

    rows: np.ndarray  # (n, 2) int64: [start, stop) of each contact's rows in the sample
    policy: int  # POLICY_* of on_sensor_fault (its position in POLICIES)
    hold_ticks: int  # the most consecutive faulty ticks hold_last holds (hold_max_s)
    jump_limit: float  # N (N m): a larger change from the last good sample is a spike
    period_s: float  # the sensor period: the monitor's update period

    @property
    def n(self) -> int:
        """The number of sensors (contacts)."""
        return self.rows.shape[0]

    @property
    def m(self) -> int:
        """The rows of the stacked sample."""
        return int(self.rows[-1, 1])

    def state_layout(self, nv: int) -> BoundLayout:
        """The monitor's state buffer (MONITOR_STATE) for nv joints."""
        return MONITOR_STATE.bind(m=self.m, n=self.n, nv=int(nv))

    def raise_if_stopped(self, stop, status, time: float):
        """raise_if_stopped with these parameters."""
        raise_if_stopped(stop, status, time, self.hold_ticks, self.period_s)


def monitor_params(contact_types, action: str, period_s: float, hold_max_s: float = 0.05,
                   jump_limit_N: float = 200.0) -> MonitorParams:
    """The checked parameters of the monitor (module docstring)."""
    if action not in ACTIONS:
        raise ValueError(f"on_sensor_fault = {action!r}: expected one of {list(ACTIONS)}")
    if not hold_max_s > 0 or not jump_limit_N > 0:
        raise ValueError(f"sensor_fault_hold_max_s = {hold_max_s!r} and "
                         f"sensor_fault_jump_limit_N = {jump_limit_N!r}: expected > 0")
    rows = np.array([[s.start, s.stop] for s in contact_row_slices(contact_types)],
                    dtype=np.int64).reshape(-1, 2)
    rows.setflags(write=False)
    return MonitorParams(rows=rows, policy=ACTIONS.index(action),
                         hold_ticks=int(math.floor(hold_max_s / period_s + 1e-9)),
                         jump_limit=float(jump_limit_N), period_s=float(period_s))


class MonitorCheck(NamedTuple):
    """One tick's check (the monitor's cache entry): the sample, FAULT_* per sensor, the
    ACTION_*, and monitor_action's stop code."""

    f: np.ndarray
    status: np.ndarray
    action: int
    stop: np.ndarray


class SensorFaultMonitor(WitnessFreeLeafSystem):
    """The controller's check of every F/T sample and its action on a fault (module
    docstring; the rules: systems/math/sensor_monitor.py).

    Inputs: ``hand_wrench_measured``, ``hand_wrench_fresh`` (the driver's), the references
    ``object_pose_desired_in`` and ``joint_position_desired_in``, the squeeze command
    ``relative_acceleration_in`` / ``relative_angular_acceleration_in`` (the PI's), the
    estimated object pose ``object_pose_estimated`` and the measured ``arm_state``.
    Outputs: ``hand_wrench_checked``, ``object_pose_desired``, ``joint_position_desired``,
    ``relative_acceleration``, ``relative_angular_acceleration`` (what the controller
    uses), ``sensor_fault_status``, ``sensor_fault_action``. The outputs that can stop the
    run (``hand_wrench_checked``, ``sensor_fault_action``) raise SensorFaultStop.

    Built from the scenario's options (the constructor) or from MonitorParams
    (`from_params`); `params` and `state_layout` are public for the fused tick."""

    def __init__(self, contact_types, nq: int, action: str, period_s: float,
                 hold_max_s: float = 0.05, jump_limit_N: float = 200.0):
        super().__init__()
        self._declare(int(nq), monitor_params(contact_types, action, period_s, hold_max_s,
                                              jump_limit_N))

    @classmethod
    def from_params(cls, contact_types, nq: int, params: MonitorParams):
        """The monitor of `params` (monitor_params of the same contact_types)."""
        expected = [[s.start, s.stop] for s in contact_row_slices(contact_types)]
        if params.rows.tolist() != expected:
            raise ValueError(f"MonitorParams.rows = {params.rows.tolist()}: expected "
                             f"{expected} for contact types {list(contact_types)}")
        self = cls.__new__(cls)
        LeafSystem.__init__(self)
        self._declare(int(nq), params)
        return self

    def _declare(self, nq: int, params: MonitorParams):
        self.params = p = params
        self.state_layout = p.state_layout(nq)
        n, m = p.n, p.m
        self._nq = nq
        self.hand_wrench_input = self.DeclareVectorInputPort("hand_wrench_measured", m)
        self.fresh_input = self.DeclareVectorInputPort("hand_wrench_fresh", n)
        self.object_pose_desired_input = self.DeclareVectorInputPort("object_pose_desired_in", 7)
        self.joint_position_desired_input = self.DeclareVectorInputPort(
            "joint_position_desired_in", nq)
        self.relative_acceleration_input = self.DeclareVectorInputPort(
            "relative_acceleration_in", 3 * n)
        self.relative_angular_acceleration_input = self.DeclareVectorInputPort(
            "relative_angular_acceleration_in", 3 * n)
        self.object_pose_estimated_input = self.DeclareVectorInputPort(
            "object_pose_estimated", 7)
        self.arm_state_input = self.DeclareVectorInputPort("arm_state_measured", 2 * nq)
        self._state = self.DeclareDiscreteState(self.state_layout.size)
        # The latch values monitor_update reads only at the latching tick: its other ticks
        # get these, and the inputs are evaluated only when they are used (as before).
        spare = self.state_layout.new()
        self._unlatched = tuple(spare[self.state_layout.slice(k)]
                                for k in ("y", "q", "a", "alpha"))
        self.DeclarePeriodicDiscreteUpdateEvent(p.period_s, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        # The tick's check, computed once and read by every output and the update.
        self._check = self.DeclareCacheEntry(
            "the sample, its FAULT_* per sensor and the action",
            ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._check_now),
            {self.hand_wrench_input.ticket(), self.fresh_input.ticket(), self.xd_ticket()})
        checked = {self._check.ticket(), self.xd_ticket()}
        self.hand_wrench_output = self.DeclareVectorOutputPort(
            "hand_wrench_checked", m, self._calc_wrench, prerequisites_of_calc=checked)
        self.object_pose_desired_output = self._command_port(
            "object_pose_desired", "y", self.object_pose_desired_input,
            self.object_pose_estimated_input, self.object_pose_estimated_input.Eval)
        self.joint_position_desired_output = self._command_port(
            "joint_position_desired", "q", self.joint_position_desired_input,
            self.arm_state_input, lambda context: self.arm_state_input.Eval(context)[:nq])
        self.relative_acceleration_output = self._command_port(
            "relative_acceleration", "a", self.relative_acceleration_input)
        self.relative_angular_acceleration_output = self._command_port(
            "relative_angular_acceleration", "alpha", self.relative_angular_acceleration_input)
        self.status_output = self.DeclareVectorOutputPort(
            "sensor_fault_status", n, self._calc_status, prerequisites_of_calc=checked)
        self.action_output = self.DeclareVectorOutputPort(
            "sensor_fault_action", 1, self._calc_action, prerequisites_of_calc=checked)

    def _x(self, context):
        return context.get_discrete_state(self._state).value()

    def _command_port(self, name, key, given, latch_from=None, latch=None):
        """An output that passes `given` through, or in safe hold the command latched in
        the state, or at the latching tick `latch` (the value of `latch_from`, else of
        `given`); math.sensor_monitor.monitor_command_source says which. One command per
        port (not monitor_commands' four) so that each reads only its own inputs."""
        held = self.state_layout.slice(key)
        latch_from = latch_from or given
        latch = latch or given.Eval
        xo = self.state_layout.offsets

        def calc(context, output):
            x = self._x(context)
            source = monitor_command_source(x, xo, self._current(context).action)
            if source == COMMAND_HELD:
                output.SetFromVector(x[held])
            elif source == COMMAND_LATCH:
                output.SetFromVector(latch(context))
            else:
                output.SetFromVector(given.Eval(context))

        return self.DeclareVectorOutputPort(
            name, given.size(), calc, prerequisites_of_calc={
                given.ticket(), latch_from.ticket(), self.xd_ticket(), self._check.ticket()})

    def _latch_values(self, context):
        """What safe hold latches: the estimated object pose as y*, the measured joint
        positions as q*, the squeeze command as it stands."""
        return (self.object_pose_estimated_input.Eval(context),
                self.arm_state_input.Eval(context)[:self._nq],
                self.relative_acceleration_input.Eval(context),
                self.relative_angular_acceleration_input.Eval(context))

    def classify(self, f, fresh, good, seen) -> np.ndarray:
        """FAULT_* per sensor for the sample f (fresh flags from the driver), against the
        last good samples (`seen`: whether there is one yet)."""
        p, layout = self.params, self.state_layout
        x = layout.new()
        layout.view(x, "good")[:] = good
        layout.view(x, "seen")[:] = seen
        status = np.empty(p.n, dtype=np.int64)
        monitor_classify(np.ascontiguousarray(f, float), np.ascontiguousarray(fresh, float),
                         x, layout.offsets, p.rows, p.jump_limit, status)
        return status

    def _check_now(self, context, value):
        p, x, xo = self.params, self._x(context), self.state_layout.offsets
        f = np.array(self.hand_wrench_input.Eval(context), dtype=float)
        status = np.empty(p.n, dtype=np.int64)
        monitor_classify(f, np.ascontiguousarray(self.fresh_input.Eval(context), float), x,
                         xo, p.rows, p.jump_limit, status)
        stop = np.empty(2, dtype=np.int64)
        action = monitor_action(status, x, xo, p.policy, p.hold_ticks, stop)
        value.set_value(MonitorCheck(f, status, int(action), stop))

    def _current(self, context) -> MonitorCheck:
        """This tick's check (the cache entry)."""
        return self._check.Eval(context)

    def action_at(self, context) -> int:
        """The ACTION_* of this tick; raises SensorFaultStop when the policy stops."""
        check = self._current(context)
        self.params.raise_if_stopped(check.stop, check.status, context.get_time())
        return check.action

    def _calc_wrench(self, context, output):
        p, check = self.params, self._current(context)
        # A stop raises here, before anyone uses the sample.
        p.raise_if_stopped(check.stop, check.status, context.get_time())
        out = np.empty(p.m)
        monitor_checked_wrench(check.f, check.status, self._x(context),
                               self.state_layout.offsets, p.rows, out)
        output.SetFromVector(out)

    def _calc_status(self, context, output):
        output.SetFromVector(self._current(context).status.astype(float))

    def _calc_action(self, context, output):
        output.SetFromVector([float(self.action_at(context))])

    def _initialize(self, context, discrete_state):
        # The update from the zero state (no good sample, no hold) whatever the context
        # holds; the check itself is the cache entry's, against the context's state.
        self._update_from(context, self.state_layout.new(), discrete_state)

    def _update(self, context, discrete_state):
        self._update_from(context, self._x(context), discrete_state)

    def _update_from(self, context, x, discrete_state):
        p, xo = self.params, self.state_layout.offsets
        check = self._current(context)
        latch = self._latch_values(context) if monitor_latches(
            check.status, x, xo, p.policy) else self._unlatched
        monitor_update(check.f, check.status, x, xo, p.rows, p.policy, *latch,
                       discrete_state.get_mutable_vector(self._state).get_mutable_value())
