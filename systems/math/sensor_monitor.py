"""The controller's check of the hands' F/T samples and its action on a bad one: the one
implementation that SensorFaultMonitor (systems/sensor_faults.py, the modular diagram) and
the fused tick (systems/tick.py) both run.

The rules, per sensor i (contact i's rows of the stacked sample f) at every tick:

- classification, first match wins:
  * FAULT_NAN: some entry of f_i is not finite (NaN, +-inf);
  * FAULT_STALE: the driver's fresh flag is 0 (its sequence counter stopped);
  * FAULT_SPIKE: a last good sample g_i exists and max |f_i - g_i| > jump_limit (N or N m):
    no contact transient of these runs changes a wrench that fast in one tick;
  * FAULT_OK otherwise. A bias is not detectable from the samples alone.
- the action of the tick, by the policy (the scenario's on_sensor_fault):
  * safe_hold: ACTION_SAFE_HOLD once the hold is latched or at any faulty sensor;
  * otherwise ACTION_HOLD_LAST at any faulty sensor, ACTION_NONE without one. The first
    faulty sensor (in contact order) that the policy cannot take stops the run: any, under
    stop (STOP_POLICY); under hold_last, one faulty for more than hold_ticks consecutive
    ticks counting this one (STOP_HELD_TOO_LONG), or one with no good sample yet
    (STOP_NO_GOOD_SAMPLE), in that order. Compiled code cannot raise: the reason comes
    back as codes and the Python caller raises (sensor_faults.raise_if_stopped).
- the checked sample: f with every faulty sensor's rows replaced by its last good sample.
- the commands the controller uses (object pose y*, joint positions q*, relative linear
  and angular accelerations a_rel, alpha_rel): once safe hold is latched, the latched
  values; at the tick that latches it (the first faulty one), the values it latches:
  the estimated object pose, the measured joint positions, a_rel and alpha_rel as they
  stand (the PI's output of this tick still comes from the held, last good, samples);
  otherwise the given ones.
- the state update: a good sample becomes g_i, sets "seen" and zeroes the count of
  consecutive faulty ticks; a faulty one adds one to the count. Under safe_hold the first
  faulty tick latches the hold and the four commands above; it stays latched to the end.

The state is one MONITOR_STATE buffer (the monitor's discrete state); codes are int64,
flags in the state are 0.0 / 1.0 (compared with 0.5).
"""

import numba
import numpy as np

from systems.math.layout import Layout, field

FAULT_OK, FAULT_STALE, FAULT_NAN, FAULT_SPIKE = 0, 1, 2, 3
ACTION_NONE, ACTION_HOLD_LAST, ACTION_SAFE_HOLD = 0, 1, 2

# on_sensor_fault: the code of a policy is its position in POLICIES (derived by name, so
# that reordering POLICIES cannot leave a code wrong).
POLICIES = ("stop", "hold_last", "safe_hold")
POLICY_STOP, POLICY_HOLD_LAST, POLICY_SAFE_HOLD = (
    POLICIES.index(p) for p in ("stop", "hold_last", "safe_hold"))

# Why the run stops (monitor_action's stop[1]).
STOP_NONE, STOP_POLICY, STOP_HELD_TOO_LONG, STOP_NO_GOOD_SAMPLE = 0, 1, 2, 3

# Where a command comes from at this tick (monitor_command_source).
COMMAND_GIVEN, COMMAND_LATCH, COMMAND_HELD = 0, 1, 2

# good: the last good sample; count: consecutive faulty ticks; hold: safe hold latched;
# y, q, a, alpha: the latched commands; seen: whether sensor i has had a good sample.
MONITOR_STATE = Layout("sensor fault monitor state", [
    ("good", ("m",)), ("count", ("n",)), ("hold", (1,)), ("y", (7,)), ("q", ("nv",)),
    ("a", ("n", 3)), ("alpha", ("n", 3)), ("seen", ("n",))])
MON_GOOD, MON_COUNT, MON_HOLD, MON_Y, MON_Q, MON_A, MON_ALPHA, MON_SEEN = \
    MONITOR_STATE.indices("good", "count", "hold", "y", "q", "a", "alpha", "seen")


@numba.njit(cache=True)
def _any_fault(status):
    for s in status:
        if s != FAULT_OK:
            return True
    return False


@numba.njit(cache=True)
def monitor_classify(f, fresh, x, xo, rows, jump_limit, status):
    """FAULT_* per sensor into status (n,) for the sample f (m,), with the driver's fresh
    flags (n,), against the last good samples of state x (offsets xo); rows (n, 2) the
    [start, stop) rows of each contact in f."""
    good = field(x, xo, MON_GOOD)
    seen = field(x, xo, MON_SEEN)
    for i in range(rows.shape[0]):
        a, b = rows[i, 0], rows[i, 1]
        finite = True
        for r in range(a, b):
            if not np.isfinite(f[r]):
                finite = False
        if not finite:
            status[i] = FAULT_NAN
        elif fresh[i] < 0.5:
            status[i] = FAULT_STALE
        elif seen[i] > 0.5:
            jump = 0.0
            for r in range(a, b):
                jump = max(jump, abs(f[r] - good[r]))
            status[i] = FAULT_SPIKE if jump > jump_limit else FAULT_OK
        else:
            status[i] = FAULT_OK


@numba.njit(cache=True)
def monitor_action(status, x, xo, policy, hold_ticks, stop):
    """The ACTION_* of this tick; stop (2,) = [the sensor (0-based) the policy cannot take,
    its STOP_* reason], or [-1, STOP_NONE]."""
    stop[0], stop[1] = -1, STOP_NONE
    faulty = _any_fault(status)
    if policy == POLICY_SAFE_HOLD and (field(x, xo, MON_HOLD)[0] > 0.5 or faulty):
        return ACTION_SAFE_HOLD
    if not faulty:
        return ACTION_NONE
    count = field(x, xo, MON_COUNT)
    seen = field(x, xo, MON_SEEN)
    for i in range(status.shape[0]):
        if status[i] == FAULT_OK:
            continue
        reason = STOP_NONE
        if policy == POLICY_STOP:
            reason = STOP_POLICY
        elif policy == POLICY_HOLD_LAST and count[i] + 1.0 > hold_ticks:
            reason = STOP_HELD_TOO_LONG
        elif policy == POLICY_HOLD_LAST and seen[i] < 0.5:
            reason = STOP_NO_GOOD_SAMPLE
        if reason != STOP_NONE:
            stop[0], stop[1] = i, reason
            break
    return ACTION_HOLD_LAST


@numba.njit(cache=True)
def monitor_checked_wrench(f, status, x, xo, rows, out):
    """The sample the controller uses into out (m,): f, each faulty sensor's rows replaced
    by its last good sample."""
    good = field(x, xo, MON_GOOD)
    out[:] = f
    for i in range(rows.shape[0]):
        if status[i] != FAULT_OK:
            out[rows[i, 0]:rows[i, 1]] = good[rows[i, 0]:rows[i, 1]]


@numba.njit(cache=True)
def monitor_command_source(x, xo, action):
    """Where the controller's commands come from at this tick: COMMAND_HELD (latched in
    x), COMMAND_LATCH (the values this tick latches) or COMMAND_GIVEN."""
    if action != ACTION_SAFE_HOLD:
        return COMMAND_GIVEN
    if field(x, xo, MON_HOLD)[0] > 0.5:
        return COMMAND_HELD
    return COMMAND_LATCH


@numba.njit(cache=True)
def _command(x, xo, k, source, given, latch, out):
    if source == COMMAND_HELD:
        out[:] = field(x, xo, k)
    elif source == COMMAND_LATCH:
        out[:] = latch
    else:
        out[:] = given


@numba.njit(cache=True)
def monitor_commands(x, xo, action, y_in, q_in, a_in, alpha_in, y_latch, q_latch,
                     y_out, q_out, a_out, alpha_out):
    """The commands the controller uses (y* (7), q* (nv), a_rel and alpha_rel (3n) each
    flat) into the *_out arrays: the given *_in, or in safe hold the latched values, or at
    the latching tick y_latch (the estimated object pose), q_latch (the measured joint
    positions) and a_in, alpha_in."""
    source = monitor_command_source(x, xo, action)
    _command(x, xo, MON_Y, source, y_in, y_latch, y_out)
    _command(x, xo, MON_Q, source, q_in, q_latch, q_out)
    _command(x, xo, MON_A, source, a_in, a_in, a_out)
    _command(x, xo, MON_ALPHA, source, alpha_in, alpha_in, alpha_out)


@numba.njit(cache=True)
def monitor_latches(status, x, xo, policy):
    """Whether this tick's update latches safe hold (safe_hold, not latched yet, a faulty
    sensor): the only tick whose update reads the latch values."""
    return (policy == POLICY_SAFE_HOLD and field(x, xo, MON_HOLD)[0] < 0.5
            and _any_fault(status))


@numba.njit(cache=True)
def monitor_update(f, status, x, xo, rows, policy, y_latch, q_latch, a_latch, alpha_latch,
                   x_next):
    """The state after this tick into x_next (all of it; it must not alias x): good, count,
    seen per sensor, and at the latching tick the hold and the latched commands (the
    latch values are read only then)."""
    x_next[:] = x
    good = field(x_next, xo, MON_GOOD)
    count = field(x_next, xo, MON_COUNT)
    seen = field(x_next, xo, MON_SEEN)
    for i in range(rows.shape[0]):
        if status[i] == FAULT_OK:
            good[rows[i, 0]:rows[i, 1]] = f[rows[i, 0]:rows[i, 1]]
            count[i] = 0.0
            seen[i] = 1.0
        else:
            count[i] += 1.0
    if monitor_latches(status, x, xo, policy):
        field(x_next, xo, MON_HOLD)[0] = 1.0
        field(x_next, xo, MON_Y)[:] = y_latch
        field(x_next, xo, MON_Q)[:] = q_latch
        field(x_next, xo, MON_A)[:] = a_latch
        field(x_next, xo, MON_ALPHA)[:] = alpha_latch
