"""The compiled sensor-fault monitor (systems/math/sensor_monitor.py) against a plain-Python
oracle written from its docstring's rules, on random cases and on edge cases, and
SensorFaultMonitor (systems/sensor_faults.py) stepped with fixed inputs against the same
oracle. Every comparison is exact: the monitor only compares and copies."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from systems.math.sensor_monitor import (
    ACTION_HOLD_LAST, ACTION_NONE, ACTION_SAFE_HOLD, FAULT_NAN, FAULT_OK, FAULT_SPIKE,
    FAULT_STALE, MONITOR_STATE, POLICIES, POLICY_HOLD_LAST, POLICY_SAFE_HOLD, POLICY_STOP,
    STOP_HELD_TOO_LONG, STOP_NO_GOOD_SAMPLE, STOP_NONE, STOP_POLICY, monitor_action,
    monitor_checked_wrench, monitor_classify, monitor_commands, monitor_latches,
    monitor_update,
)
from systems.sensor_faults import (
    SensorFaultMonitor, SensorFaultStop, monitor_params, raise_if_stopped,
)

SIZE = {"hand": 6, "finger": 3}
NV = 4
H = 5e-4


# ---------------------------------------------------------------- the oracle
def oracle_classify(f, fresh, good, seen, rows, jump):
    status = []
    for i, (a, b) in enumerate(rows):
        s = f[a:b]
        if not all(math.isfinite(v) for v in s):
            status.append(FAULT_NAN)
        elif not fresh[i]:
            status.append(FAULT_STALE)
        elif seen[i] and max(abs(v - g) for v, g in zip(s, good[a:b])) > jump:
            status.append(FAULT_SPIKE)
        else:
            status.append(FAULT_OK)
    return status


def oracle_action(status, st_, policy, hold_ticks):
    """(action, (sensor or -1, STOP_*))."""
    faulty = [i for i, s in enumerate(status) if s != FAULT_OK]
    if policy == "safe_hold" and (st_["hold"] or faulty):
        return ACTION_SAFE_HOLD, (-1, STOP_NONE)
    if not faulty:
        return ACTION_NONE, (-1, STOP_NONE)
    for i in faulty:
        if policy == "stop":
            return ACTION_HOLD_LAST, (i, STOP_POLICY)
        if policy == "hold_last" and st_["count"][i] + 1 > hold_ticks:
            return ACTION_HOLD_LAST, (i, STOP_HELD_TOO_LONG)
        if policy == "hold_last" and not st_["seen"][i]:
            return ACTION_HOLD_LAST, (i, STOP_NO_GOOD_SAMPLE)
    return ACTION_HOLD_LAST, (-1, STOP_NONE)


def oracle_checked(f, status, good, rows):
    out = list(f)
    for (a, b), s in zip(rows, status):
        if s != FAULT_OK:
            out[a:b] = good[a:b]
    return out


def oracle_commands(st_, action, given, latch):
    """given, latch: dicts y, q, a, alpha."""
    if action == ACTION_SAFE_HOLD:
        return {k: st_[k] for k in given} if st_["hold"] else dict(latch)
    return dict(given)


def oracle_update(f, status, st_, rows, policy, latch):
    nxt = {k: list(v) if isinstance(v, list) else v for k, v in st_.items()}
    for i, ((a, b), s) in enumerate(zip(rows, status)):
        if s == FAULT_OK:
            nxt["good"][a:b] = f[a:b]
            nxt["count"][i] = 0.0
            nxt["seen"][i] = 1.0
        else:
            nxt["count"][i] += 1.0
    if policy == "safe_hold" and not st_["hold"] and any(s != FAULT_OK for s in status):
        nxt["hold"] = 1.0
        nxt.update({k: list(v) for k, v in latch.items()})
    return nxt


# ---------------------------------------------------------------- helpers
def rows_of(types):
    out, k = [], 0
    for t in types:
        out.append((k, k + SIZE[t]))
        k += SIZE[t]
    return out


def layout_of(types):
    return MONITOR_STATE.bind(m=rows_of(types)[-1][1], n=len(types), nv=NV)


def pack(types, st_):
    L = layout_of(types)
    x = L.new()
    for k, v in st_.items():
        L.view(x, k).ravel()[:] = v
    return x, L


def unpack(L, x):
    st_ = {k: L.view(x, k).ravel().tolist() for k in L.names}
    st_["hold"] = st_["hold"][0]
    return st_


def run_compiled(types, f, fresh, st_, policy, hold_ticks, jump, given, latch):
    """Every compiled function on one tick: status, action, stop, checked, commands, next
    state."""
    x, L = pack(types, st_)
    xo = L.offsets
    rows = np.array(rows_of(types), dtype=np.int64)
    n, m = len(types), rows[-1, 1]
    f = np.array(f, float)
    code = POLICIES.index(policy)
    status = np.empty(n, np.int64)
    monitor_classify(f, np.array(fresh, float), x, xo, rows, jump, status)
    stop = np.empty(2, np.int64)
    action = monitor_action(status, x, xo, code, hold_ticks, stop)
    checked = np.empty(m)
    monitor_checked_wrench(f, status, x, xo, rows, checked)
    g = {k: np.array(v, float) for k, v in given.items()}
    c = {k: np.array(v, float) for k, v in latch.items()}
    outs = {k: np.empty_like(v) for k, v in g.items()}
    monitor_commands(x, xo, action, g["y"], g["q"], g["a"], g["alpha"], c["y"], c["q"],
                     outs["y"], outs["q"], outs["a"], outs["alpha"])
    x_next = np.full(L.size, np.nan)  # all of it must be written
    monitor_update(f, status, x, xo, rows, code, c["y"], c["q"], c["a"], c["alpha"],
                   x_next)
    return (status.tolist(), int(action), tuple(stop.tolist()), checked, outs,
            unpack(L, x_next), bool(monitor_latches(status, x, xo, code)))


def check_against_oracle(types, f, fresh, st_, policy, hold_ticks, jump, given, latch_yq):
    rows = rows_of(types)
    latch = dict(latch_yq, a=given["a"], alpha=given["alpha"])
    status, action, stop, checked, outs, nxt, latches = run_compiled(
        types, f, fresh, st_, policy, hold_ticks, jump, given, latch)
    want_status = oracle_classify(f, fresh, st_["good"], st_["seen"], rows, jump)
    assert status == want_status
    want_action, want_stop = oracle_action(want_status, st_, policy, hold_ticks)
    assert (action, stop) == (want_action, want_stop)
    np.testing.assert_array_equal(checked, oracle_checked(f, want_status, st_["good"], rows))
    for k, v in oracle_commands(st_, want_action, given, latch).items():
        np.testing.assert_array_equal(outs[k], v, err_msg=k)
    want_next = oracle_update(f, want_status, st_, rows, policy, latch)
    for k in want_next:
        np.testing.assert_array_equal(nxt[k], want_next[k], err_msg=k)
    assert latches == (policy == "safe_hold" and not st_["hold"]
                       and any(s != FAULT_OK for s in want_status))
    return want_status, want_action, want_stop


def commands(n, offset=0.0):
    return {"y": list(np.arange(7.0) + offset), "q": list(np.arange(NV) - 10.0 + offset),
            "a": list(np.arange(3.0 * n) + 20.0 + offset),
            "alpha": list(np.arange(3.0 * n) + 40.0 + offset)}


def state(types, good=None, count=None, hold=0.0, seen=None, latched=0.5):
    n, m = len(types), rows_of(types)[-1][1]
    st_ = {"good": list(good if good is not None else np.linspace(-50.0, 50.0, m)),
           "count": list(count if count is not None else [0.0] * n), "hold": hold,
           "seen": list(seen if seen is not None else [1.0] * n)}
    st_.update({k: [latched + j for j in range(len(v))]
                for k, v in commands(n).items()})
    return st_


def test_the_layout_is_the_hand_written_one_it_replaces():
    # The old monitor's state: good (m), count (n), hold (1), y (7), q (nq), a, al (3n
    # each), seen (n), in that order.
    L = layout_of(("hand", "finger", "finger"))
    m, n = 12, 3
    sizes = [m, n, 1, 7, NV, 3 * n, 3 * n, n]
    starts = np.cumsum([0] + sizes[:-1])
    assert L.slices == tuple((int(a), int(a + s)) for a, s in zip(starts, sizes))
    assert L.size == sum(sizes)


def test_policy_codes_are_positions_and_the_monitor_takes_the_names():
    assert (POLICY_STOP, POLICY_HOLD_LAST, POLICY_SAFE_HOLD) == tuple(
        POLICIES.index(p) for p in ("stop", "hold_last", "safe_hold"))
    for name in POLICIES:
        assert monitor_params(("hand", "hand"), name, H).policy == POLICIES.index(name)


# ---------------------------------------------------------------- random cases
TYPES = st.lists(st.sampled_from(["hand", "finger"]), min_size=1, max_size=4).map(tuple)
POLICY = st.sampled_from(POLICIES)


@st.composite
def ticks(draw):
    types = draw(TYPES)
    rows = rows_of(types)
    n, m = len(types), rows[-1][1]
    jump = draw(st.sampled_from([1.0, 200.0, 0.5]))
    hold_ticks = draw(st.integers(0, 6))
    good = draw(st.lists(st.floats(-1e3, 1e3), min_size=m, max_size=m))
    f = []
    for g in good:
        kind = draw(st.sampled_from(["near", "edge", "far", "nan", "inf", "-inf", "any"]))
        if kind == "near":
            f.append(g + draw(st.floats(-jump, jump)))
        elif kind == "edge":  # just at, above and below the limit, either direction
            f.append(g + draw(st.sampled_from([-1, 1])) * jump * draw(
                st.sampled_from([1.0, 1.0 + 1e-12, 1.0 - 1e-12])))
        elif kind == "far":
            f.append(g + draw(st.sampled_from([-1, 1])) * jump * draw(st.floats(1.5, 1e6)))
        elif kind == "any":
            f.append(draw(st.floats(-1e4, 1e4)))
        else:
            f.append(float(kind))
    fresh = draw(st.lists(st.booleans(), min_size=n, max_size=n))
    seen = [float(s) for s in draw(st.lists(st.booleans(), min_size=n, max_size=n))]
    count = [float(c) for c in draw(st.lists(
        st.integers(0, hold_ticks + 2), min_size=n, max_size=n))]
    policy = draw(POLICY)
    hold = float(draw(st.booleans())) if policy == "safe_hold" else 0.0
    return types, f, fresh, state(types, good, count, hold, seen), policy, hold_ticks, jump


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ticks())
def test_the_compiled_monitor_follows_the_rules_on_random_ticks(case):
    types, f, fresh, st_, policy, hold_ticks, jump = case
    n = len(types)
    check_against_oracle(types, f, fresh, st_, policy, hold_ticks, jump, commands(n, 100.0),
                         {"y": list(np.arange(7.0) + 200.0),
                          "q": list(np.arange(NV) + 300.0)})


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_a_sequence_of_ticks_follows_the_rules(data):
    """Several ticks, each from the state the last one left (the counts and latches are
    reached, not drawn)."""
    types = data.draw(TYPES)
    policy = data.draw(POLICY)
    hold_ticks = data.draw(st.integers(1, 4))
    rows = rows_of(types)
    n, m = len(types), rows[-1][1]
    st_ = state(types, good=[0.0] * m, seen=[0.0] * n, latched=0.0)
    for k in range(data.draw(st.integers(1, 10))):
        f = list(np.linspace(-5.0, 5.0, m) + k)
        for i in data.draw(st.lists(st.integers(0, m - 1), max_size=2)):
            f[i] = data.draw(st.sampled_from([math.nan, math.inf, 1e4, -1e4]))
        fresh = data.draw(st.lists(st.booleans(), min_size=n, max_size=n))
        given = commands(n, 10.0 * k)
        latch = {"y": list(np.arange(7.0) - k), "q": list(np.arange(NV) * k)}
        _, _, stop = check_against_oracle(types, f, fresh, st_, policy, hold_ticks, 200.0,
                                          given, latch)
        if stop[1] != STOP_NONE:
            break
        st_ = oracle_update(f, oracle_classify(f, fresh, st_["good"], st_["seen"], rows,
                                               200.0),
                            st_, rows, policy, dict(latch, a=given["a"], alpha=given["alpha"]))


# ---------------------------------------------------------------- edge cases
CONTACTS = [("finger", "finger", "finger"), ("hand", "hand"), ("hand", "finger", "finger"),
            ("finger", "hand")]


def _one(types, f, fresh=None, policy="hold_last", hold_ticks=3, jump=200.0, **state_kw):
    n = len(types)
    fresh = [True] * n if fresh is None else fresh
    return check_against_oracle(types, f, fresh, state(types, **state_kw), policy,
                                hold_ticks, jump, commands(n, 100.0),
                                {"y": [7.0] * 7, "q": [8.0] * NV})


@pytest.mark.parametrize("types", CONTACTS, ids="-".join)
def test_a_non_finite_entry_flags_only_its_own_contact(types):
    rows = rows_of(types)
    for i, (a, b) in enumerate(rows):
        for r in (a, b - 1):  # the first and the last row of each contact
            for bad in (math.nan, math.inf, -math.inf):
                f = state(types)["good"]
                f[r] = bad
                status, _, _ = _one(types, f)
                assert status == [FAULT_NAN if j == i else FAULT_OK for j in range(len(rows))]


@pytest.mark.parametrize("types", CONTACTS, ids="-".join)
def test_precedence_nan_then_stale_then_spike(types):
    n = len(types)
    a, b = rows_of(types)[0]
    f = state(types)["good"]
    f[a] += 1e4  # a spike ...
    assert _one(types, f)[0][0] == FAULT_SPIKE
    assert _one(types, f, fresh=[False] + [True] * (n - 1))[0][0] == FAULT_STALE  # ... stale
    f[b - 1] = math.nan
    assert _one(types, f, fresh=[False] + [True] * (n - 1))[0][0] == FAULT_NAN  # ... NaN
    # Without a good sample there is nothing to jump from; NaN still counts.
    assert _one(types, f, seen=[0.0] * n)[0][0] == FAULT_NAN
    f[b - 1] = 0.0
    assert _one(types, f, seen=[0.0] * n)[0][0] == FAULT_OK


@pytest.mark.parametrize("types", CONTACTS, ids="-".join)
def test_a_jump_of_exactly_the_limit_is_not_a_spike(types):
    for i, (a, b) in enumerate(rows_of(types)):
        for r in range(a, b):
            for jump, want in ((200.0, FAULT_OK), (np.nextafter(200.0, 1e9), FAULT_SPIKE)):
                good = [0.0] * rows_of(types)[-1][1]
                f = list(good)
                f[r] = -jump
                assert _one(types, f, good=good)[0][i] == want


@pytest.mark.parametrize("types", CONTACTS, ids="-".join)
def test_hold_last_stops_on_the_tick_past_hold_ticks_and_without_a_good_sample(types):
    n = len(types)
    last = n - 1
    f = state(types)["good"]
    fresh = [True] * last + [False]  # the last sensor stale
    count = [0.0] * n
    for c, want in ((1.0, (-1, STOP_NONE)), (2.0, (-1, STOP_NONE)),
                    (3.0, (last, STOP_HELD_TOO_LONG))):
        count[last] = c
        _, action, stop = _one(types, f, fresh, count=count, hold_ticks=3)
        assert (action, stop) == (ACTION_HOLD_LAST, want)
    count[last] = 0.0
    seen = [1.0] * last + [0.0]
    assert _one(types, f, fresh, count=count, seen=seen)[2] == (last, STOP_NO_GOOD_SAMPLE)
    # Held too long is named before no good sample; the first faulty sensor first.
    count[last] = 3.0
    assert _one(types, f, fresh, count=count, seen=seen)[2] == (last, STOP_HELD_TOO_LONG)
    assert _one(types, f, [False] * n, count=[3.0] * n, seen=seen)[2] == (
        0, STOP_HELD_TOO_LONG)
    assert _one(types, f, [False] * n, seen=[0.0] * n)[2] == (0, STOP_NO_GOOD_SAMPLE)
    # hold_ticks 0: the first faulty tick is already too long.
    assert _one(types, f, fresh, hold_ticks=0)[2] == (last, STOP_HELD_TOO_LONG)


@pytest.mark.parametrize("types", CONTACTS, ids="-".join)
def test_stop_names_the_first_faulty_sensor_and_safe_hold_never_stops(types):
    n = len(types)
    f = state(types)["good"]
    assert _one(types, f, [False] * n, policy="stop")[1:] == (ACTION_HOLD_LAST,
                                                              (0, STOP_POLICY))
    assert _one(types, f, policy="stop")[1:] == (ACTION_NONE, (-1, STOP_NONE))
    for hold in (0.0, 1.0):
        assert _one(types, f, [False] * n, policy="safe_hold", hold=hold,
                    count=[99.0] * n, seen=[0.0] * n)[1:] == (ACTION_SAFE_HOLD,
                                                              (-1, STOP_NONE))
    # Latched, no fault: still safe hold.
    assert _one(types, f, policy="safe_hold", hold=1.0)[1] == ACTION_SAFE_HOLD


def test_raise_if_stopped_raises_the_messages_of_each_reason():
    status = np.array([FAULT_OK, FAULT_NAN])
    raise_if_stopped(np.array([-1, STOP_NONE]), status, 1.0, 5, H)  # nothing
    for reason, words in ((STOP_POLICY, "on_sensor_fault: stop"),
                          (STOP_HELD_TOO_LONG, "held the last good sample for 0.0025 s "
                                               "(sensor_fault_hold_max_s): stop"),
                          (STOP_NO_GOOD_SAMPLE, "no good sample to hold yet: stop")):
        with pytest.raises(SensorFaultStop) as e:
            raise_if_stopped(np.array([1, reason]), status, 1.25, 5, H)
        assert (e.value.sensor, e.value.fault, e.value.time) == (2, FAULT_NAN, 1.25)
        assert str(e.value) == ("sensor fault: hand 2 F/T sensor non-finite at "
                                f"t = 1.2500 s; {words}")


def test_monitor_params_refuses_what_the_constructor_refused():
    with pytest.raises(ValueError, match=r"on_sensor_fault = 'panic': expected one of "
                                         r"\['stop', 'hold_last', 'safe_hold'\]"):
        monitor_params(("hand", "hand"), "panic", H)
    for hold, jump in ((0.0, 200.0), (0.05, -1.0), (math.nan, 200.0)):
        with pytest.raises(ValueError, match="sensor_fault_hold_max_s = .* and "
                                             "sensor_fault_jump_limit_N = .*: expected > 0"):
            monitor_params(("hand", "hand"), "stop", H, hold, jump)
    p = monitor_params(("hand", "finger", "finger"), "hold_last", H, 0.0025, 150.0)
    assert p.rows.dtype == np.int64 and p.rows.tolist() == [[0, 6], [6, 9], [9, 12]]
    assert (p.policy, p.hold_ticks, p.jump_limit, p.period_s) == (POLICY_HOLD_LAST, 5,
                                                                  150.0, H)


# ---------------------------------------------------------------- the system
SYS_TYPES = ("hand", "finger", "finger")


def _system_ports(mon):
    return (mon.object_pose_desired_output, mon.joint_position_desired_output,
            mon.relative_acceleration_output, mon.relative_angular_acceleration_output)


@pytest.fixture(params=["safe_hold", "hold_last", "stop"])
def monitor(request):
    policy = request.param
    params = monitor_params(SYS_TYPES, policy, H, hold_max_s=3 * H, jump_limit_N=200.0)
    mon = SensorFaultMonitor.from_params(SYS_TYPES, NV, params)
    return policy, mon, mon.CreateDefaultContext()


def test_from_params_builds_the_same_system_as_the_constructor(monitor):
    policy, mon, _ = monitor
    old = SensorFaultMonitor(SYS_TYPES, NV, policy, H, 3 * H, 200.0)
    assert old.params.rows.tolist() == mon.params.rows.tolist()
    assert (old.params.policy, old.params.hold_ticks) == (mon.params.policy,
                                                          mon.params.hold_ticks)
    for get, count in (("get_input_port", mon.num_input_ports()),
                       ("get_output_port", mon.num_output_ports())):
        for i in range(count):
            a, b = getattr(old, get)(i), getattr(mon, get)(i)
            assert (a.get_name(), a.size()) == (b.get_name(), b.size())
    with pytest.raises(ValueError, match="MonitorParams.rows"):
        SensorFaultMonitor.from_params(("hand", "hand"), NV, mon.params)


def test_the_system_steps_as_the_oracle(monitor):
    """Fixed inputs, one EvalUniquePeriodicDiscreteUpdate per tick (after the
    initialization event), every output and the state compared with the oracle."""
    policy, mon, ctx = monitor
    rows = rows_of(SYS_TYPES)
    n, m = len(SYS_TYPES), rows[-1][1]
    L = mon.state_layout
    base = np.linspace(-30.0, 30.0, m)
    # (sample change, fresh) per tick: clean, clean, sensor 2 stale, sensor 3 NaN, sensor
    # 1 spike, clean, then sensor 2 stale for longer than hold_max_s (3 ticks).
    plan = [({}, [1, 1, 1]), ({0: 1.0}, [1, 1, 1]), ({}, [1, 0, 1]),
            ({10: math.nan}, [1, 1, 1]), ({2: 500.0}, [1, 1, 1]), ({}, [1, 1, 1])] + \
        [({}, [1, 0, 1])] * 4
    st_ = None
    for k, (change, fresh) in enumerate(plan):
        f = base + 0.25 * k
        for r, v in change.items():
            f[r] = v if math.isnan(v) else f[r] + v
        given = commands(n, 10.0 * k)
        arm = np.concatenate([np.arange(NV) * 0.1 + k, np.full(NV, -3.0)])
        y_est = np.arange(7.0) * 0.01 - k
        mon.hand_wrench_input.FixValue(ctx, f)
        mon.fresh_input.FixValue(ctx, np.array(fresh, float))
        mon.object_pose_desired_input.FixValue(ctx, given["y"])
        mon.joint_position_desired_input.FixValue(ctx, given["q"])
        mon.relative_acceleration_input.FixValue(ctx, given["a"])
        mon.relative_angular_acceleration_input.FixValue(ctx, given["alpha"])
        mon.object_pose_estimated_input.FixValue(ctx, y_est)
        mon.arm_state_input.FixValue(ctx, arm)
        if st_ is None:  # the initialization event: from the zero state
            ctx.SetDiscreteState(np.full(L.size, 7.0))  # whatever the context holds
            zero = unpack(L, L.new())
            want = oracle_update(f.tolist(), oracle_classify(
                f.tolist(), fresh, [7.0] * m, [7.0] * n, rows, 200.0), zero, rows, policy,
                dict(y=list(y_est), q=list(arm[:NV]), a=given["a"], alpha=given["alpha"]))
            mon.ExecuteInitializationEvents(ctx)
            got = unpack(L, np.array(ctx.get_discrete_state_vector().value()))
            for key in want:
                np.testing.assert_array_equal(got[key], want[key], err_msg=key)
            st_ = got
            continue
        status = oracle_classify(f.tolist(), fresh, st_["good"], st_["seen"], rows, 200.0)
        action, stop = oracle_action(status, st_, policy, mon.params.hold_ticks)
        np.testing.assert_array_equal(mon.status_output.Eval(ctx), status)
        latch = dict(y=list(y_est), q=list(arm[:NV]), a=given["a"], alpha=given["alpha"])
        for port, (key, value) in zip(_system_ports(mon),
                                      oracle_commands(st_, action, given, latch).items()):
            np.testing.assert_array_equal(port.Eval(ctx), value, err_msg=key)
        if stop[1] != STOP_NONE:
            for port in (mon.hand_wrench_output, mon.action_output):
                with pytest.raises(SensorFaultStop) as e:
                    port.Eval(ctx)
                assert (e.value.sensor, e.value.fault) == (stop[0] + 1, status[stop[0]])
            assert policy != "safe_hold"
            assert k == (2 if policy == "stop" else 9)  # hold_last: the fourth stale tick
            return
        assert mon.action_output.Eval(ctx)[0] == action
        np.testing.assert_array_equal(mon.hand_wrench_output.Eval(ctx),
                                      oracle_checked(f.tolist(), status, st_["good"], rows))
        x = np.array(mon.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value())
        want = oracle_update(f.tolist(), status, st_, rows, policy, latch)
        got = unpack(L, x)
        for key in want:
            np.testing.assert_array_equal(got[key], want[key], err_msg=f"tick {k}: {key}")
        ctx.SetDiscreteState(x)
        ctx.SetTime(ctx.get_time() + H)
        st_ = got
    assert policy == "safe_hold"
    assert st_["hold"] == 1.0
