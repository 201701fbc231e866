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

Outputs of the monitor: the checked wrenches, the references and squeeze command the
controller uses, ``sensor_fault_status`` (per sensor: FAULT_* code of this tick) and
``sensor_fault_action`` (ACTION_* of this tick). Both systems update at the sensor period;
their state holds the last sample sent (injector) and the last good sample, the count of
consecutive faulty ticks, the safe-hold latch and the latched values (monitor).
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from systems.closed_chain import CONTACT_SIZE

FAULT_KINDS = ("dropout", "nan", "spike", "bias")
ACTIONS = ("stop", "hold_last", "safe_hold")
FAULT_OK, FAULT_STALE, FAULT_NAN, FAULT_SPIKE = 0, 1, 2, 3
FAULT_NAMES = {FAULT_STALE: "stale (dropout)", FAULT_NAN: "non-finite", FAULT_SPIKE: "spike"}
ACTION_NONE, ACTION_HOLD_LAST, ACTION_SAFE_HOLD = 0, 1, 2


@dataclass
class SensorFault:
    """One fault of contact `sensor`'s F/T sensor (1-based, in the robot's contact order)
    from start_time_s for duration_s (inf: to the end). value: the wrench a spike or bias
    adds, [force N; torque N m] (3 entries for a finger contact)."""

    sensor: int = 1
    kind: str = "dropout"
    start_time_s: float = 1.0
    duration_s: float = 0.02
    value: list[float] = field(default_factory=list)


class SensorFaultStop(RuntimeError):
    """The run stops because of a sensor fault (on_sensor_fault: stop, or hold_last held
    too long)."""

    def __init__(self, sensor: int, fault: int, time: float, why: str):
        self.sensor, self.fault, self.time = int(sensor), int(fault), float(time)
        super().__init__(f"sensor fault: hand {sensor} F/T sensor {FAULT_NAMES[fault]} at "
                         f"t = {time:.4f} s; {why}")


def contact_row_slices(contact_types) -> list[slice]:
    """The rows of each contact's sample in the stacked wrench vector."""
    out, k = [], 0
    for t in contact_types:
        out.append(slice(k, k + CONTACT_SIZE[t]))
        k += CONTACT_SIZE[t]
    return out


def check_faults(faults, contact_types):
    """ValueError naming the field for a fault that cannot be applied."""
    rows = contact_row_slices(contact_types)
    for i, f in enumerate(faults):
        where = f"sensor_faults[{i}]"
        if f.kind not in FAULT_KINDS:
            raise ValueError(f"{where}.kind = {f.kind!r}: expected one of {list(FAULT_KINDS)}")
        if not isinstance(f.sensor, int) or not 1 <= f.sensor <= len(contact_types):
            raise ValueError(f"{where}.sensor = {f.sensor!r}: expected a contact number "
                             f"1..{len(contact_types)}")
        for name in ("start_time_s", "duration_s"):
            v = getattr(f, name)
            if not isinstance(v, (int, float)) or math.isnan(v) or v < 0 or (
                    name == "start_time_s" and math.isinf(v)):
                raise ValueError(f"{where}.{name} = {v!r}: expected a number >= 0")
        n = rows[f.sensor - 1].stop - rows[f.sensor - 1].start
        if f.kind in ("spike", "bias"):
            a = np.asarray(f.value, float) if isinstance(f.value, list) else None
            if a is None or a.shape != (n,) or not np.all(np.isfinite(a)):
                raise ValueError(f"{where}.value = {f.value!r}: expected {n} finite numbers "
                                 f"(the wrench a {f.kind} adds to contact {f.sensor})")
        elif f.value:
            raise ValueError(f"{where}.value = {f.value!r}: expected [] for a {f.kind}")


class SensorFaultInjector(LeafSystem):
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


class SensorFaultMonitor(LeafSystem):
    """The controller's check of every F/T sample and its action on a fault (module
    docstring).

    Inputs: ``hand_wrench_measured``, ``hand_wrench_fresh`` (the driver's), the references
    ``object_pose_desired_in`` and ``joint_position_desired_in``, the squeeze command
    ``relative_acceleration_in`` / ``relative_angular_acceleration_in`` (the PI's), the
    estimated object pose ``object_pose_estimated`` and the measured ``arm_state``.
    Outputs: ``hand_wrench_checked``, ``object_pose_desired``, ``joint_position_desired``,
    ``relative_acceleration``, ``relative_angular_acceleration`` (what the controller
    uses), ``sensor_fault_status``, ``sensor_fault_action``."""

    def __init__(self, contact_types, nq: int, action: str, period_s: float,
                 hold_max_s: float = 0.05, jump_limit_N: float = 200.0):
        super().__init__()
        if action not in ACTIONS:
            raise ValueError(f"on_sensor_fault = {action!r}: expected one of {list(ACTIONS)}")
        if not hold_max_s > 0 or not jump_limit_N > 0:
            raise ValueError(f"sensor_fault_hold_max_s = {hold_max_s!r} and "
                             f"sensor_fault_jump_limit_N = {jump_limit_N!r}: expected > 0")
        self._rows = contact_row_slices(contact_types)
        self._action, self._period = action, period_s
        self._hold_ticks = int(math.floor(hold_max_s / period_s + 1e-9))
        self._jump = jump_limit_N
        n, m, nq = len(self._rows), self._rows[-1].stop, int(nq)
        self._n, self._m, self._nq = n, m, nq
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
        # State: last good sample (m), consecutive faulty ticks per sensor (n), safe hold
        # latched (1), latched y* (7), q* (nq), a_rel, alpha_rel (3n each), has-good (n).
        self._layout = {"good": (0, m), "count": (m, m + n), "hold": (m + n, m + n + 1)}
        k = m + n + 1
        for name, size in (("y", 7), ("q", nq), ("a", 3 * n), ("al", 3 * n), ("seen", n)):
            self._layout[name] = (k, k + size)
            k += size
        self._state = self.DeclareDiscreteState(k)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        # The tick's classification, computed once and read by every output and the update.
        self._check = self.DeclareCacheEntry(
            "the sample and its FAULT_* per sensor",
            ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._classify_now),
            {self.hand_wrench_input.ticket(), self.fresh_input.ticket(), self.xd_ticket()})
        checked = {self._check.ticket(), self.xd_ticket()}
        self.hand_wrench_output = self.DeclareVectorOutputPort(
            "hand_wrench_checked", m, self._calc_wrench, prerequisites_of_calc=checked)
        self.object_pose_desired_output = self._latched_port(
            "object_pose_desired", "y", self.object_pose_desired_input,
            self.object_pose_estimated_input)
        self.joint_position_desired_output = self._latched_port(
            "joint_position_desired", "q", self.joint_position_desired_input,
            self.arm_state_input)
        self.relative_acceleration_output = self._latched_port(
            "relative_acceleration", "a", self.relative_acceleration_input)
        self.relative_angular_acceleration_output = self._latched_port(
            "relative_angular_acceleration", "al", self.relative_angular_acceleration_input)
        self.status_output = self.DeclareVectorOutputPort(
            "sensor_fault_status", n, self._calc_status, prerequisites_of_calc=checked)
        self.action_output = self.DeclareVectorOutputPort(
            "sensor_fault_action", 1, self._calc_action, prerequisites_of_calc=checked)

    def _x(self, context, name):
        a, b = self._layout[name]
        return context.get_discrete_state(self._state).value()[a:b]

    def _latched_port(self, name, key, source, latch_from=None):
        """An output that passes `source` through, or in safe hold the value latched at
        the first faulty tick (from `latch_from`, else from `source`)."""
        size = self._layout[key][1] - self._layout[key][0]
        latch_from = latch_from or source

        def calc(context, output):
            if self._action == "safe_hold" and self._x(context, "hold")[0] > 0.5:
                output.SetFromVector(self._x(context, key))
            elif self._engaged(context):  # the first faulty tick: latched at its update
                output.SetFromVector(self._latch_value(context, key))
            else:
                output.SetFromVector(source.Eval(context))

        return self.DeclareVectorOutputPort(
            name, size, calc, prerequisites_of_calc={
                source.ticket(), latch_from.ticket(), self.xd_ticket(), self._check.ticket()})

    def _latch_value(self, context, key):
        """What safe hold latches: the estimated object pose as y*, the measured joint
        positions as q*, the squeeze command as it stands."""
        if key == "y":
            return self.object_pose_estimated_input.Eval(context)
        if key == "q":
            return self.arm_state_input.Eval(context)[:self._nq]
        if key == "a":
            return self.relative_acceleration_input.Eval(context)
        return self.relative_angular_acceleration_input.Eval(context)

    def classify(self, f, fresh, good, seen) -> np.ndarray:
        """FAULT_* per sensor for the sample f (fresh flags from the driver), against the
        last good samples (`seen`: whether there is one yet)."""
        status = np.zeros(self._n, dtype=int)
        for i, rows in enumerate(self._rows):
            s = f[rows]
            if not np.all(np.isfinite(s)):
                status[i] = FAULT_NAN
            elif fresh[i] < 0.5:
                status[i] = FAULT_STALE
            elif seen[i] > 0.5 and np.max(np.abs(s - good[rows])) > self._jump:
                status[i] = FAULT_SPIKE
        return status

    def _classify_now(self, context, value):
        f = self.hand_wrench_input.Eval(context).copy()
        value.set_value((f, self.classify(f, self.fresh_input.Eval(context),
                                          self._x(context, "good"), self._x(context, "seen"))))

    def _current(self, context):
        """(the sample, FAULT_* per sensor) of this tick (the cache entry)."""
        return self._check.Eval(context)

    def _engaged(self, context) -> bool:
        """Safe hold latched, or starting at this tick."""
        if self._action != "safe_hold":
            return False
        if self._x(context, "hold")[0] > 0.5:
            return True
        return bool(np.any(self._current(context)[1] != FAULT_OK))

    def action_at(self, context) -> int:
        f, status = self._current(context)
        if self._action == "safe_hold" and (self._x(context, "hold")[0] > 0.5
                                             or np.any(status != FAULT_OK)):
            return ACTION_SAFE_HOLD
        if np.any(status != FAULT_OK):
            self._refuse(context, status)
            return ACTION_HOLD_LAST
        return ACTION_NONE

    def _refuse(self, context, status):
        """Raises SensorFaultStop when the action cannot take this fault any longer."""
        counts = self._x(context, "count")
        for i in np.flatnonzero(status != FAULT_OK):
            if self._action == "stop":
                raise SensorFaultStop(i + 1, int(status[i]), context.get_time(),
                                      "on_sensor_fault: stop")
            if self._action == "hold_last" and counts[i] + 1 > self._hold_ticks:
                raise SensorFaultStop(i + 1, int(status[i]), context.get_time(),
                                      f"held the last good sample for "
                                      f"{self._hold_ticks * self._period:g} s "
                                      f"(sensor_fault_hold_max_s): stop")
            if self._action == "hold_last" and self._x(context, "seen")[i] < 0.5:
                raise SensorFaultStop(i + 1, int(status[i]), context.get_time(),
                                      "no good sample to hold yet: stop")

    def _calc_wrench(self, context, output):
        f, status = self._current(context)
        if np.any(status != FAULT_OK):
            self.action_at(context)  # stop raises here, before anyone uses the sample
            f = f.copy()
            good = self._x(context, "good")
            for i in np.flatnonzero(status != FAULT_OK):
                f[self._rows[i]] = good[self._rows[i]]
        output.SetFromVector(f)

    def _calc_status(self, context, output):
        output.SetFromVector(self._current(context)[1].astype(float))

    def _calc_action(self, context, output):
        output.SetFromVector([float(self.action_at(context))])

    def _initialize(self, context, discrete_state):
        x = np.zeros(discrete_state.get_vector(self._state).size())
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)
        self._update(context, discrete_state, initial=True)

    def _update(self, context, discrete_state, initial=False):  # noqa: ARG002
        f, status = self._current(context)
        x = discrete_state.get_mutable_vector(self._state).get_mutable_value()
        L = self._layout
        good, count, seen = (x[L["good"][0]:L["good"][1]], x[L["count"][0]:L["count"][1]],
                             x[L["seen"][0]:L["seen"][1]])
        for i, rows in enumerate(self._rows):
            if status[i] == FAULT_OK:
                good[rows] = f[rows]
                count[i] = 0.0
                seen[i] = 1.0
            else:
                count[i] += 1.0
        if (self._action == "safe_hold" and x[L["hold"][0]] < 0.5
                and np.any(status != FAULT_OK)):
            x[L["hold"][0]] = 1.0
            # The squeeze command as it is at the fault: the PI's output at this tick
            # still comes from the held (last good) wrenches.
            for key in ("y", "q", "a", "al"):
                x[L[key][0]:L[key][1]] = self._latch_value(context, key)
