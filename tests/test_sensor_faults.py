"""Faults of the hands' F/T sensors (systems/sensor_faults.py, docs/faults.md "Sensor faults"):
the injector (the F/T driver misbehaving), the monitor (what the controller does about a
bad sample), the shipped closed-loop scenarios, the stop paths of simulate(), and the
refusal of bad `sensor_faults` entries on the command line."""

import math
import textwrap

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from diagrams.apps.run import simulate
from diagrams.world.validation import load_runs
from scripts import run_experiment
from systems.closed_chain import interaction_forces
from systems.sensor_faults import (ACTION_HOLD_LAST, ACTION_NONE, ACTION_SAFE_HOLD,
                                   FAULT_NAN, FAULT_OK, FAULT_SPIKE, FAULT_STALE, SensorFault,
                                   SensorFaultInjector, SensorFaultMonitor, SensorFaultStop)

H = 5e-4  # the controller tick
TYPES = ("hand", "hand")
ROWS = (slice(0, 6), slice(6, 12))
NQ = 4


def _other(sensor):
    return ROWS[2 - sensor]


# ---------------------------------------------------------------- the injector
def _injector(*faults):
    inj = SensorFaultInjector(TYPES, list(faults), H)
    return inj, inj.CreateDefaultContext()


def _wrench():
    return np.arange(1.0, 13.0) * np.array([1, -1] * 6)


@pytest.mark.parametrize("kind, value", [("dropout", []), ("nan", []),
                                         ("spike", [5, -5, 1, 0.1, 0.2, 0.3]),
                                         ("bias", [1, 2, 3, 0, 0, 0])])
@pytest.mark.parametrize("t", [0.0, 0.9999, 1.02, 5.0])
def test_injector_outside_the_window_passes_the_sample_through(kind, value, t):
    inj, ctx = _injector(SensorFault(sensor=1, kind=kind, start_time_s=1.0, duration_s=0.02,
                                     value=list(value)))
    x = _wrench()
    inj.hand_wrench_input.FixValue(ctx, x)
    ctx.SetTime(t)
    np.testing.assert_array_equal(inj.hand_wrench_output.Eval(ctx), x)
    np.testing.assert_array_equal(inj.fresh_output.Eval(ctx), [1.0, 1.0])


@pytest.mark.parametrize("sensor", [1, 2])
def test_injector_dropout_repeats_the_last_sample_sent(sensor):
    # A ramp, different on every row, so a frozen row cannot look like a live one.
    times = [0.0, 1.0]
    slopes = np.arange(1.0, 13.0) * 1000.0
    offsets = np.arange(12.0) + 0.5
    source_traj = PiecewisePolynomial.FirstOrderHold(
        times, np.column_stack([offsets, offsets + slopes]))
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(source_traj))
    # The window starts between ticks 9 and 10, so tick 10 is the first faulty one and
    # tick 9's sample is the last one sent; it ends between ticks 14 and 15.
    inj = builder.AddSystem(SensorFaultInjector(
        TYPES, [SensorFault(sensor=sensor, kind="dropout", start_time_s=9.5 * H,
                            duration_s=5 * H)], H))
    builder.Connect(source.get_output_port(), inj.hand_wrench_input)
    diagram = builder.Build()
    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    ctx = inj.GetMyContextFromRoot(root)
    rows, other = ROWS[sensor - 1], _other(sensor)

    sim.AdvanceTo(8 * H)  # before the window: everything follows the input
    np.testing.assert_allclose(inj.hand_wrench_output.Eval(ctx),
                               source_traj.value(8 * H).ravel(), rtol=1e-12)
    np.testing.assert_array_equal(inj.fresh_output.Eval(ctx), [1.0, 1.0])

    pre_window = source_traj.value(9 * H).ravel()
    for k in (10, 12, 14):  # in the window
        sim.AdvanceTo(k * H)
        now = source_traj.value(k * H).ravel()
        out = inj.hand_wrench_output.Eval(ctx)
        np.testing.assert_allclose(out[rows], pre_window[rows], rtol=1e-12)
        assert np.all(np.abs(out[rows] - now[rows]) > 0.4)  # really frozen, not live
        np.testing.assert_allclose(out[other], now[other], rtol=1e-12)
        fresh = np.ones(2)
        fresh[sensor - 1] = 0.0
        np.testing.assert_array_equal(inj.fresh_output.Eval(ctx), fresh)

    sim.AdvanceTo(17 * H)  # after the window: live again, fresh again
    np.testing.assert_allclose(inj.hand_wrench_output.Eval(ctx),
                               source_traj.value(17 * H).ravel(), rtol=1e-12)
    np.testing.assert_array_equal(inj.fresh_output.Eval(ctx), [1.0, 1.0])


@pytest.mark.parametrize("sensor", [1, 2])
def test_injector_nan_makes_that_sensors_rows_nan(sensor):
    inj, ctx = _injector(SensorFault(sensor=sensor, kind="nan", start_time_s=1.0,
                                     duration_s=0.005))
    x = _wrench()
    inj.hand_wrench_input.FixValue(ctx, x)
    ctx.SetTime(1.002)
    out = inj.hand_wrench_output.Eval(ctx)
    assert np.all(np.isnan(out[ROWS[sensor - 1]]))
    np.testing.assert_array_equal(out[_other(sensor)], x[_other(sensor)])
    # NaN samples still come with a new sequence number: the driver is not stale.
    np.testing.assert_array_equal(inj.fresh_output.Eval(ctx), [1.0, 1.0])


@pytest.mark.parametrize("kind", ["spike", "bias"])
@pytest.mark.parametrize("sensor", [1, 2])
def test_injector_spike_and_bias_add_the_value_to_that_sensor_only(kind, sensor):
    v = np.array([30.0, -20.0, 10.0, 1.0, -2.0, 0.5])
    inj, ctx = _injector(SensorFault(sensor=sensor, kind=kind, start_time_s=1.0,
                                     duration_s=0.01, value=list(v)))
    x = _wrench()
    inj.hand_wrench_input.FixValue(ctx, x)
    ctx.SetTime(1.005)
    out = inj.hand_wrench_output.Eval(ctx)
    rows, other = ROWS[sensor - 1], _other(sensor)
    np.testing.assert_allclose(out[rows], x[rows] + v, rtol=1e-15)
    np.testing.assert_array_equal(out[other], x[other])
    np.testing.assert_array_equal(inj.fresh_output.Eval(ctx), [1.0, 1.0])


def test_injector_bias_with_infinite_duration_stays_on():
    v = np.array([4.0, 0.0, -1.0, 0.0, 0.2, 0.0])
    inj, ctx = _injector(SensorFault(sensor=2, kind="bias", start_time_s=0.5,
                                     duration_s=math.inf, value=list(v)))
    x = _wrench()
    inj.hand_wrench_input.FixValue(ctx, x)
    ctx.SetTime(0.4999)
    np.testing.assert_array_equal(inj.hand_wrench_output.Eval(ctx), x)
    for t in (0.5, 10.0, 1e6):
        ctx.SetTime(t)
        out = inj.hand_wrench_output.Eval(ctx)
        np.testing.assert_allclose(out[6:], x[6:] + v, rtol=1e-15)
        np.testing.assert_array_equal(out[:6], x[:6])


# ---------------------------------------------------------------- the monitor
Y_DES = np.array([0.1, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0])
Q_DES = np.array([0.5, -0.5, 0.25, 0.0])
A_IN = np.array([1.0, 2.0, 3.0, -1.0, -2.0, -3.0])
AL_IN = np.array([0.1, 0.2, 0.3, -0.1, -0.2, -0.3])
Y_EST = np.array([0.11, 0.19, 0.31, 0.99, 0.01, 0.0, 0.0])
ARM = np.concatenate([[0.45, -0.55, 0.2, 0.05], [1.0, 2.0, 3.0, 4.0]])


def _monitor(action, hold_max_s=0.05, jump=200.0):
    m = SensorFaultMonitor(TYPES, NQ, action, H, hold_max_s, jump)
    ctx = m.CreateDefaultContext()
    _fix(m, ctx, _wrench(), [1, 1])
    m.object_pose_desired_input.FixValue(ctx, Y_DES)
    m.joint_position_desired_input.FixValue(ctx, Q_DES)
    m.relative_acceleration_input.FixValue(ctx, A_IN)
    m.relative_angular_acceleration_input.FixValue(ctx, AL_IN)
    m.object_pose_estimated_input.FixValue(ctx, Y_EST)
    m.arm_state_input.FixValue(ctx, ARM)
    return m, ctx


def _fix(m, ctx, wrench, fresh):
    m.hand_wrench_input.FixValue(ctx, np.asarray(wrench, float))
    m.fresh_input.FixValue(ctx, np.asarray(fresh, float))


def _tick(m, ctx):
    """One periodic update of the monitor's state (the time advances one tick)."""
    x = np.array(m.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value())
    ctx.SetDiscreteState(x)
    ctx.SetTime(ctx.get_time() + H)


def test_classify_flags_stale_nonfinite_and_spikes():
    m, _ = _monitor("hold_last", jump=200.0)
    good = _wrench()
    seen = np.ones(2)
    ok = [FAULT_OK, FAULT_OK]
    np.testing.assert_array_equal(m.classify(good + 1.0, [1, 1], good, seen), ok)
    np.testing.assert_array_equal(m.classify(good, [0, 1], good, seen), [FAULT_STALE, FAULT_OK])
    np.testing.assert_array_equal(m.classify(good, [1, 0], good, seen), [FAULT_OK, FAULT_STALE])
    for row, value, expected in [(8, np.nan, [FAULT_OK, FAULT_NAN]),
                                 (2, np.inf, [FAULT_NAN, FAULT_OK]),
                                 (11, -np.inf, [FAULT_OK, FAULT_NAN])]:
        f = good.copy()
        f[row] = value
        np.testing.assert_array_equal(m.classify(f, [1, 1], good, seen), expected)
    # A jump above jump_limit_N from the last good sample is a spike, below it is not,
    # in either direction, on any row.
    for row, jump, expected in [(3, 200.5, [FAULT_SPIKE, FAULT_OK]),
                                (3, 199.5, ok),
                                (7, -250.0, [FAULT_OK, FAULT_SPIKE]),
                                (7, -150.0, ok),
                                (0, 1e4, [FAULT_SPIKE, FAULT_OK])]:
        f = good.copy()
        f[row] += jump
        np.testing.assert_array_equal(m.classify(f, [1, 1], good, seen), expected)
    # The jump is measured from the last good sample, not from zero.
    far = good + 500.0
    np.testing.assert_array_equal(m.classify(far + 100.0, [1, 1], far, seen), ok)
    # No good sample yet: nothing to jump from.
    f = good.copy()
    f[0] += 1e4
    np.testing.assert_array_equal(m.classify(f, [1, 1], np.zeros(12), [0.0, 1.0]), ok)


def test_hold_last_stands_in_the_last_good_sample_for_the_faulty_rows():
    m, ctx = _monitor("hold_last")
    g = _wrench()
    _fix(m, ctx, g, [1, 1])
    np.testing.assert_array_equal(m.hand_wrench_output.Eval(ctx), g)
    assert m.action_output.Eval(ctx)[0] == ACTION_NONE
    _tick(m, ctx)  # g is now the last good sample of both sensors

    # Sensor 1 stale, with a sample that differs from g (a "repeat" of something else).
    w2 = g + np.linspace(1.0, 12.0, 12)
    _fix(m, ctx, w2, [0, 1])
    out = m.hand_wrench_output.Eval(ctx)
    np.testing.assert_array_equal(out[ROWS[0]], g[ROWS[0]])
    np.testing.assert_array_equal(out[ROWS[1]], w2[ROWS[1]])
    np.testing.assert_array_equal(m.status_output.Eval(ctx), [FAULT_STALE, FAULT_OK])
    assert m.action_output.Eval(ctx)[0] == ACTION_HOLD_LAST
    # The references and the squeeze command pass through under hold_last.
    np.testing.assert_array_equal(m.object_pose_desired_output.Eval(ctx), Y_DES)
    np.testing.assert_array_equal(m.joint_position_desired_output.Eval(ctx), Q_DES)
    np.testing.assert_array_equal(m.relative_acceleration_output.Eval(ctx), A_IN)
    np.testing.assert_array_equal(m.relative_angular_acceleration_output.Eval(ctx), AL_IN)
    _tick(m, ctx)

    # Next tick: sensor 2 NaN, sensor 1 fresh again. Sensor 2 holds its last good sample
    # (w2's rows: good at the last tick), sensor 1 passes the new sample.
    w3 = g + 3.0
    w3[9] = np.nan
    _fix(m, ctx, w3, [1, 1])
    out = m.hand_wrench_output.Eval(ctx)
    np.testing.assert_array_equal(out[ROWS[0]], w3[ROWS[0]])
    np.testing.assert_array_equal(out[ROWS[1]], w2[ROWS[1]])
    np.testing.assert_array_equal(m.status_output.Eval(ctx), [FAULT_OK, FAULT_NAN])
    _tick(m, ctx)

    # A spike on sensor 1: held at the last good (w3's rows); a faulty tick does not
    # replace the last good sample, so the same spike next tick is held at w3 again.
    w4 = w3.copy()
    w4[9] = 0.0
    w4[1] += 500.0
    for _ in range(2):
        _fix(m, ctx, w4, [1, 1])
        out = m.hand_wrench_output.Eval(ctx)
        np.testing.assert_array_equal(out[ROWS[0]], w3[ROWS[0]])
        np.testing.assert_array_equal(out[ROWS[1]], w4[ROWS[1]])
        np.testing.assert_array_equal(m.status_output.Eval(ctx), [FAULT_SPIKE, FAULT_OK])
        _tick(m, ctx)


@pytest.mark.parametrize("sensor, fault", [(1, FAULT_STALE), (2, FAULT_NAN)])
def test_hold_last_stops_after_hold_max_s_of_consecutive_faulty_ticks(sensor, fault):
    hold_ticks = 5
    m, ctx = _monitor("hold_last", hold_max_s=hold_ticks * H)
    g = _wrench()
    _fix(m, ctx, g, [1, 1])
    _tick(m, ctx)

    def faulty():
        f, fresh = g.copy(), np.ones(2)
        if fault == FAULT_STALE:
            fresh[sensor - 1] = 0.0
        else:
            f[ROWS[sensor - 1].start + 2] = np.nan
        _fix(m, ctx, f, fresh)

    # hold_ticks faulty, one good, hold_ticks faulty again: "consecutive" restarts.
    for run in range(2):
        for _ in range(hold_ticks):
            faulty()
            out = m.hand_wrench_output.Eval(ctx)
            np.testing.assert_array_equal(out, g)
            assert m.action_output.Eval(ctx)[0] == ACTION_HOLD_LAST
            _tick(m, ctx)
        if run == 0:
            _fix(m, ctx, g, [1, 1])
            assert m.action_output.Eval(ctx)[0] == ACTION_NONE
            _tick(m, ctx)
    # One more: hold_max_s exceeded.
    faulty()
    t = ctx.get_time()
    with pytest.raises(SensorFaultStop) as e:
        m.hand_wrench_output.Eval(ctx)
    assert (e.value.sensor, e.value.fault) == (sensor, fault)
    assert e.value.time == pytest.approx(t)
    name = "stale (dropout)" if fault == FAULT_STALE else "non-finite"
    assert f"hand {sensor}" in str(e.value) and name in str(e.value)
    assert "sensor_fault_hold_max_s" in str(e.value)
    with pytest.raises(SensorFaultStop):
        m.action_output.Eval(ctx)


def test_stop_raises_at_the_first_faulty_tick():
    m, ctx = _monitor("stop")
    g = _wrench()
    ctx.SetTime(0.25)
    _fix(m, ctx, g, [1, 1])
    np.testing.assert_array_equal(m.hand_wrench_output.Eval(ctx), g)
    assert m.action_output.Eval(ctx)[0] == ACTION_NONE
    _tick(m, ctx)
    _fix(m, ctx, g, [1, 0])
    with pytest.raises(SensorFaultStop) as e:
        m.hand_wrench_output.Eval(ctx)
    assert (e.value.sensor, e.value.fault) == (2, FAULT_STALE)
    assert e.value.time == pytest.approx(0.25 + H)
    assert "hand 2" in str(e.value) and "stale (dropout)" in str(e.value)
    assert "on_sensor_fault: stop" in str(e.value)
    with pytest.raises(SensorFaultStop):
        m.action_output.Eval(ctx)
    spike = g.copy()
    spike[0] += 1e3
    _fix(m, ctx, spike, [1, 1])
    with pytest.raises(SensorFaultStop) as e:
        m.hand_wrench_output.Eval(ctx)
    assert (e.value.sensor, e.value.fault) == (1, FAULT_SPIKE)


def _references(m, ctx):
    return (m.object_pose_desired_output.Eval(ctx).copy(),
            m.joint_position_desired_output.Eval(ctx).copy(),
            m.relative_acceleration_output.Eval(ctx).copy(),
            m.relative_angular_acceleration_output.Eval(ctx).copy())


def _assert_references(got, expected):
    for a, b in zip(got, expected):
        np.testing.assert_array_equal(a, b)


def test_safe_hold_latches_the_references_at_the_first_faulty_tick():
    m, ctx = _monitor("safe_hold")
    g = _wrench()
    # Without a fault: the inputs pass through, over several ticks.
    for _ in range(3):
        _assert_references(_references(m, ctx), (Y_DES, Q_DES, A_IN, AL_IN))
        assert m.action_output.Eval(ctx)[0] == ACTION_NONE
        _tick(m, ctx)

    # The first faulty tick (sensor 1 stale): the estimated pose, the measured joint
    # positions and the squeeze command of this tick.
    _fix(m, ctx, g + 1.0, [0, 1])
    latched = (Y_EST, ARM[:NQ], A_IN, AL_IN)
    _assert_references(_references(m, ctx), latched)
    assert m.action_output.Eval(ctx)[0] == ACTION_SAFE_HOLD
    np.testing.assert_array_equal(m.hand_wrench_output.Eval(ctx)[ROWS[0]], g[ROWS[0]])
    _tick(m, ctx)

    # Everything moves on and the fault clears: the latch stays, tick after tick.
    m.object_pose_desired_input.FixValue(ctx, Y_DES + 1.0)
    m.joint_position_desired_input.FixValue(ctx, Q_DES + 1.0)
    m.relative_acceleration_input.FixValue(ctx, A_IN + 1.0)
    m.relative_angular_acceleration_input.FixValue(ctx, AL_IN + 1.0)
    m.object_pose_estimated_input.FixValue(ctx, Y_EST + 1.0)
    m.arm_state_input.FixValue(ctx, ARM + 1.0)
    _fix(m, ctx, g, [1, 1])
    for _ in range(4):
        _assert_references(_references(m, ctx), latched)
        assert m.action_output.Eval(ctx)[0] == ACTION_SAFE_HOLD
        np.testing.assert_array_equal(m.status_output.Eval(ctx), [FAULT_OK, FAULT_OK])
        _tick(m, ctx)


def test_safe_hold_never_faulty_passes_through_and_other_actions_never_latch():
    for action in ("safe_hold", "hold_last"):
        m, ctx = _monitor(action)
        for k in range(4):
            m.object_pose_estimated_input.FixValue(ctx, Y_EST + k)
            m.arm_state_input.FixValue(ctx, ARM + k)
            m.object_pose_desired_input.FixValue(ctx, Y_DES + k)
            m.relative_acceleration_input.FixValue(ctx, A_IN + k)
            if action == "hold_last" and k == 2:  # a fault under hold_last: no latch
                _fix(m, ctx, _wrench(), [0, 1])
            else:
                _fix(m, ctx, _wrench(), [1, 1])
            _assert_references(_references(m, ctx), (Y_DES + k, Q_DES, A_IN + k, AL_IN))
            _tick(m, ctx)


# ---------------------------------------------------------------- the closed loop
DURATION = 1.3


def _true_wrenches_and_f12(result):
    """The true bushing wrenches and the true squeeze f12 at every logged tick, from the
    logged plant state (the arms' and the object's): what the faulty sensor hides."""
    exp, log = result.experiment, result.log
    world = exp.world
    plant = world.plant
    pc = plant.CreateDefaultContext()
    sensor = exp.systems["hand_wrench_sensor"]
    nq = len(world.joints)
    f_true = np.zeros_like(log["hand_wrench_measured"])
    f12 = np.zeros(len(log["t"]))
    for k in range(len(log["t"])):
        arm = log["arm_state"][k]
        for i, joint in enumerate(world.joints):
            joint.set_angle(pc, arm[i])
            joint.set_angular_rate(pc, arm[nq + i])
        plant.SetPositionsAndVelocities(pc, world.object_instance, log["object_state_true"][k])
        f = sensor.true_wrench(pc)
        f_true[k] = f
        f_ij, _ = interaction_forces(np.vstack([f[0:3], f[6:9]]),
                                     log["contact_positions"][k].reshape(-1, 3))
        f12[k] = f_ij[0]
    return f_true, f12


@pytest.fixture(scope="module")
def shipped_runs():
    out = {}
    for name in ("paper_sensor_dropout", "paper_sensor_nan"):
        (n, sc), = load_runs(None, [name])
        sc.output.replay = sc.output.figures = False
        out[name] = (sc, simulate(sc, name=n, duration_s=DURATION, progress=False))
    return out


@pytest.mark.parametrize("name, kind, fault_name", [
    ("paper_sensor_dropout", "dropout", "stale (dropout)"),
    ("paper_sensor_nan", "nan", "non-finite")])
def test_shipped_sensor_fault_scenario_holds_the_grasp(shipped_runs, name, kind, fault_name):
    sc, result = shipped_runs[name]
    s, log = result.summary, result.log
    (fault,) = sc.sensor_faults
    assert (fault.kind, fault.sensor, sc.on_sensor_fault) == (kind, 1, "hold_last")
    start, end = fault.start_time_s, fault.start_time_s + fault.duration_s
    assert start == pytest.approx(1.0)

    assert s["diverged"] is False, s.get("diverged_reason")
    assert s["sim_time_s"] == pytest.approx(DURATION)
    assert "sensor_fault_stop" not in s

    t = log["t"]
    rows = slice(0, 6)
    in_fault = (t >= start - 1e-9) & (t < end - 1e-9)
    # The fault really reached the controller's input side.
    raw = log["hand_wrench_measured"][in_fault, rows]
    if kind == "nan":
        assert np.all(np.isnan(raw))
    else:
        assert np.all(raw == raw[0])

    # The squeeze stays within 10 % of its target through the fault window, both as the
    # controller measures it (from the checked wrenches) and as it truly is.
    target = s["interaction_force_target_N"][0]
    assert target == pytest.approx(20.0)
    window = (t >= 1.0 - 1e-9) & (t <= 1.1 + 1e-9)
    assert np.sum(window) >= 200
    f12_measured = log["interaction_force_measured"][window, 0]
    assert np.all(np.abs(f12_measured - target) <= 0.1 * target), f12_measured
    f_true, f12_true = _true_wrenches_and_f12(result)
    # The reconstruction of the true wrenches is the sensor's own reading when no fault
    # is active (so the check below is on the real squeeze).
    clean = ~((t >= start - H / 2) & (t <= end + H))
    np.testing.assert_allclose(f_true[clean], log["hand_wrench_measured"][clean], atol=1e-6)
    assert np.all(np.abs(f12_true[window] - target) <= 0.1 * target), f12_true[window]

    # The object does not move by more than 2 mm.
    p = log["object_state_true"][:, 4:7]
    k0 = int(np.argmax(t >= start - 1e-9))
    assert np.max(np.linalg.norm(p[k0:] - p[k0], axis=1)) <= 2e-3
    assert s["object_position_drift_max_m"] <= 2e-3

    # The monitor found the sensor faulty at exactly the fault's ticks, and held it.
    ticks = round(fault.duration_s * sc.controller_rate_hz)
    assert ticks == round(fault.duration_s / sc.controller_period_s)
    assert s["sensor_fault_ticks"] == {"1": ticks, "2": 0}
    assert s["on_sensor_fault"] == "hold_last"
    assert s["sensor_faults_injected"] == [{"sensor": 1, "kind": kind, "start_time_s": start,
                                            "duration_s": fault.duration_s}]
    (action,) = s["sensor_fault_actions"]
    assert action["action"] == "hold_last"
    assert action["start_time_s"] == pytest.approx(1.0, abs=1e-9)
    assert action["ticks"] == ticks
    assert action["end_time_s"] == pytest.approx(start + (ticks - 1) * H, abs=1e-9)
    assert action["faults"] == [{"sensor": 1, "fault": fault_name}]


def _dropout_at(start_s, duration_s, action, hold_max_s=None):
    (n, sc), = load_runs(None, ["paper_sensor_dropout"])
    sc.output.replay = sc.output.figures = False
    sc.sensor_faults = [SensorFault(sensor=1, kind="dropout", start_time_s=start_s,
                                    duration_s=duration_s)]
    sc.on_sensor_fault = action
    if hold_max_s is not None:
        sc.sensor_fault_hold_max_s = hold_max_s
    return sc, simulate(sc, name=f"{n}_{action}", duration_s=DURATION, progress=False)


def test_on_sensor_fault_stop_ends_the_run_at_the_fault():
    start = 0.3
    sc, result = _dropout_at(start, 0.02, "stop")
    s = result.summary
    assert s["diverged"] is True
    reason = s["diverged_reason"]
    assert "SensorFaultStop" in reason and "hand 1" in reason, reason
    assert "stale (dropout)" in reason and "on_sensor_fault: stop" in reason, reason
    assert f"t = {start:.4f} s" in reason, reason
    assert s["sensor_fault_stop"] == {"action": "stop", "time_s": pytest.approx(start),
                                      "sensor": 1, "fault": "stale (dropout)"}
    assert s["sensor_fault_actions"][-1] == s["sensor_fault_stop"]
    assert start - 2 * H <= s["sim_time_s"] <= start + 1e-9
    assert result.log["t"][-1] < start + 1e-9


def test_hold_last_longer_than_hold_max_s_stops_after_hold_max_s():
    start, hold = 0.3, 0.01
    sc, result = _dropout_at(start, 0.05, "hold_last", hold_max_s=hold)
    s = result.summary
    assert s["diverged"] is True
    reason = s["diverged_reason"]
    assert "hand 1" in reason and "stale (dropout)" in reason, reason
    assert "sensor_fault_hold_max_s" in reason, reason
    stop = s["sensor_fault_stop"]
    assert (stop["action"], stop["sensor"], stop["fault"]) == ("stop", 1, "stale (dropout)")
    assert stop["time_s"] == pytest.approx(start + hold, abs=H / 2)
    # Before it: hold_last for hold_max_s worth of ticks.
    held = s["sensor_fault_actions"][0]
    assert held["action"] == "hold_last"
    assert held["start_time_s"] == pytest.approx(start, abs=1e-9)
    assert held["ticks"] == round(hold / sc.controller_period_s)
    assert s["sensor_fault_actions"][-1] == stop


# ---------------------------------------------------------------- refused scenarios
REFUSED = [
    ("unknown_kind", "sensor_faults: [{sensor: 1, kind: glitch}]",
     ["sensor_faults[0].kind", "glitch", "dropout"]),
    ("sensor_out_of_range", "sensor_faults: [{sensor: 3, kind: dropout}]",
     ["sensor_faults[0].sensor", "3", "1..2"]),
    ("sensor_zero", "sensor_faults: [{sensor: 0, kind: nan}]",
     ["sensor_faults[0].sensor", "1..2"]),
    ("negative_duration", "sensor_faults: [{sensor: 1, kind: dropout, duration_s: -0.01}]",
     ["sensor_faults[0].duration_s", "-0.01", ">= 0"]),
    ("spike_without_value", "sensor_faults: [{sensor: 1, kind: spike}]",
     ["sensor_faults[0].value", "6 finite numbers"]),
    ("spike_short_value", "sensor_faults: [{sensor: 1, kind: spike, value: [1, 2, 3]}]",
     ["sensor_faults[0].value", "6 finite numbers"]),
    ("second_entry_bad", "sensor_faults:\n  - {sensor: 1, kind: dropout}\n"
     "  - {sensor: 2, kind: bias, value: [1, 2, 3, 4, 5, .nan]}",
     ["sensor_faults[1].value", "6 finite numbers"]),
    ("on_sensor_fault_unknown",
     "sensor_faults: [{sensor: 1, kind: dropout}]\non_sensor_fault: panic",
     ["on_sensor_fault", "panic", "hold_last"]),
    ("hold_zero", "sensor_faults: [{sensor: 1, kind: dropout}]\nsensor_fault_hold_max_s: 0",
     ["sensor_fault_hold_max_s", "0"]),
]


@pytest.mark.parametrize("case, text, words", REFUSED, ids=[c[0] for c in REFUSED])
def test_bad_sensor_faults_are_refused(tmp_path, capsys, case, text, words):
    config = tmp_path / f"{case}.yaml"
    config.write_text(textwrap.dedent(text) + "\n")
    out = tmp_path / "results"
    status = run_experiment.main(["--config", str(config), "--out", str(out), "--no-replay",
                                  "--no-progress"])
    err = capsys.readouterr().err
    assert status == 2, err
    assert err.startswith("error: ") and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    for w in words:
        assert w in err, f"{w!r} not in {err!r}"
    assert not out.exists(), "a refused scenario must write nothing"
    assert not any(tmp_path.glob(".results.partial-*"))
