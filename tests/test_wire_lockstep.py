"""The controller on the wire, in one process over memq:// (diagrams/wire/lockstep.py):
the gravity split between the controller node and the simulated Panda driver, and the
closed loop against the in-process run of the same scenario at the same controller rate
(1 kHz, fused stack). Deterministic."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from diagrams.results.metrics import summarize
from diagrams.apps.run import simulate
from diagrams.world.validation import load_runs
from diagrams.wire.channels import (WireLayout, check_command, command_message, frozen,
                                    ft_message)
from diagrams.wire.controller_node import add_gravity_split
from diagrams.wire.lockstep import run_lockstep
from diagrams.wire.panda_driver import MODE_IDLE, SimulatedPandaDriver
from diagrams.wire.programs import _with_plant_step
from diagrams.world.simulated_robot import add_simulated_robot
from drake import lcmt_panda_command

DURATION = 2.0


def _scenario(name):
    return load_runs(names=[name], duration=DURATION)[0][1]


@pytest.fixture(scope="module")
def panda_world():
    sc = _scenario("panda_position_only")
    robot = add_simulated_robot(DiagramBuilder(), sc)
    return sc, robot


def test_layout_names_arms_and_channels(panda_world):
    _, robot = panda_world
    L = WireLayout.of(robot.joint_names, robot.world.grasp.contact_types)
    assert L.arms == ("RIGHT", "LEFT")
    assert L.status_channel(0) == "PANDA_STATUS_RIGHT" and L.ft_channel(1) == "FT_LEFT"
    humanoid = add_simulated_robot(DiagramBuilder(), _scenario("paper_position_only"))
    assert WireLayout.of(humanoid.joint_names, ("hand", "hand")).arms == ("ARM1", "ARM2")
    with pytest.raises(ValueError, match="7-joint arms"):
        WireLayout.of(["a"] * 6, ("hand",))


def _driver_context(robot, x, commands):
    L = WireLayout.of(robot.joint_names, robot.world.grasp.contact_types)
    driver = SimulatedPandaDriver(robot.robot_plant, L, 1e-3)
    ctx = driver.CreateDefaultContext()
    driver.arm_state_input.FixValue(ctx, x)
    for a, port in enumerate(driver.command_inputs):
        msg = commands[a] if commands else frozen(lcmt_panda_command)()
        port.FixValue(ctx, msg)
    return driver, ctx


def test_driver_holds_the_arms_against_gravity_at_rest(panda_world):
    """With zero commanded torque (and before any command) the driver's torque is the
    robot's gravity compensation -tau_g(q) (CalcGravityGeneralizedForces of an independent
    context): the arms are held."""
    _, robot = panda_world
    plant = robot.robot_plant
    pc = plant.CreateDefaultContext()
    q = np.deg2rad(np.linspace(-30, 40, 14))
    plant.SetPositions(pc, q)
    tau_g = plant.CalcGravityGeneralizedForces(pc)
    x = np.concatenate([q, np.zeros(14)])
    zero = [command_message(1000, np.zeros(7)) for _ in range(2)]
    driver, ctx = _driver_context(robot, x, zero)
    np.testing.assert_allclose(driver.torque_output.Eval(ctx), -tau_g, atol=1e-12)
    driver, ctx = _driver_context(robot, x, None)  # no command yet: idle, held
    assert np.all(driver.modes(ctx) == MODE_IDLE)
    np.testing.assert_allclose(driver.torque_output.Eval(ctx), -tau_g, atol=1e-12)
    assert np.abs(tau_g).max() > 1.0  # gravity matters at this posture


def test_driver_idle_and_safe_torques_through_its_cxx_gravity(panda_world):
    """Before any command, idle_torque "hold" applies the safe state's g(q) - M(q) v / T_d
    (no load configured here) and "zero" applies nothing: the firmware's Python part gives
    the torque besides gravity, Drake's InverseDynamics adds g(q) in C++ (the sum against
    an independent CalcGravityGeneralizedForces and CalcMassMatrix)."""
    _, robot = panda_world
    plant = robot.robot_plant
    rng = np.random.default_rng(7)
    q, v = rng.uniform(-1, 1, 14), rng.uniform(-0.5, 0.5, 14)
    pc = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(pc, np.concatenate([q, v]))
    expected = (-plant.CalcGravityGeneralizedForces(pc)
                - plant.CalcMassMatrix(pc) @ v / 1e-3)
    L = WireLayout.of(robot.joint_names, robot.world.grasp.contact_types)
    for idle, want in (("hold", expected), ("zero", np.zeros(14))):
        driver = SimulatedPandaDriver(plant, L, 1e-3, idle_torque=idle)
        ctx = driver.CreateDefaultContext()
        driver.arm_state_input.FixValue(ctx, np.concatenate([q, v]))
        for port in driver.command_inputs:
            port.FixValue(ctx, frozen(lcmt_panda_command)())
        assert np.all(driver.modes(ctx) == MODE_IDLE)
        np.testing.assert_allclose(driver.torque_output.Eval(ctx), want, rtol=1e-12,
                                   atol=1e-9)
        np.testing.assert_array_equal(driver.commanded_output.Eval(ctx), np.zeros(14))


def test_controller_sends_tau_without_gravity_and_the_sum_is_tau(panda_world):
    """The node's command is tau - g_ctrl(q) (g_ctrl = -tau_g of the controller plant, by
    Drake's InverseDynamics in gravity-compensation mode); the driver adds its own g(q):
    the applied torque is the controller's tau."""
    _, robot = panda_world
    rng = np.random.default_rng(3)
    q, v = rng.uniform(-1, 1, 14), rng.uniform(-0.5, 0.5, 14)
    tau = rng.uniform(-20, 20, 14)
    builder = DiagramBuilder()
    # the controller plant is built the same way as the driver's robot plant
    adder, gravity = add_gravity_split(builder, robot.robot_plant)
    builder.ExportInput(adder.get_input_port(0), "tau")
    builder.ExportInput(gravity.get_input_port_estimated_state(), "state")
    builder.ExportOutput(adder.get_output_port(), "without_gravity")
    split = builder.Build()
    sc = split.CreateDefaultContext()
    split.GetInputPort("tau").FixValue(sc, tau)
    split.GetInputPort("state").FixValue(sc, np.concatenate([q, v]))
    without = split.GetOutputPort("without_gravity").Eval(sc)
    pc = robot.robot_plant.CreateDefaultContext()
    robot.robot_plant.SetPositions(pc, q)
    tau_g = robot.robot_plant.CalcGravityGeneralizedForces(pc)
    np.testing.assert_allclose(without, tau + tau_g, atol=1e-11)
    msgs = [command_message(2000, without[7 * a: 7 * a + 7]) for a in range(2)]
    assert all(m.utime == 2000 and not check_command(m) for m in msgs)
    driver, dc = _driver_context(robot, np.concatenate([q, v]), msgs)
    np.testing.assert_allclose(driver.torque_output.Eval(dc), tau, atol=1e-11)


# Tolerances of the lockstep closed loop against the in-process run (2 s, 1 kHz, fused),
# about two to three times what was measured (docs/wire.md "Lockstep"), with the station's
# timing model (`sample: after_step`, the Panda's cycle: the command answering the messages
# of t_k drives the plant's step from t_k, as the in-process run's zero-order hold does).
# What is left is the station's sensors at the plant's rate (0.5 ms) where the in-process
# run's sample at the controller's. The Panda pair at 1 kHz oscillates in both runs (its
# left arm's joints 1 and 3 saturate; the squeeze swings 16.5 to 25 N over the last 0.5 s
# in both), so its final squeeze is a phase of that oscillation: the test compares the
# squeeze's mean over the last 0.5 s there (measured 21.07 N on the wire, 21.05 N
# in-process) instead of its final value.
#
# before_step, the real-time station's timing (docs/wire.md "Timing"): the status of t_k
# carries x(t_k) and its command acts from the next plant step, t_k + 0.5 ms (half a wire
# tick later than the in-process run's): on the humanoid, measured q1 29.9734 against
# 29.9644 deg, drift 0.198 against 0.176 mm, rotation 47.817 against 47.844 deg, squeeze
# 20.00003 against 20.00063 N. The Panda pair's scenario, already oscillating at 1 kHz,
# diverges with that half tick (drift 297 mm by 4 s): not compared (docs/wire.md).
TOLERANCES = {
    ("paper_position_only", "after_step"): dict(
        stiff_deg=0.01, joints_deg=1.0, drift_m=2e-7, rot_deg=0.1, squeeze_final_N=0.001),
    ("panda_position_only", "after_step"): dict(
        stiff_deg=0.1, joints_deg=0.4, drift_m=2e-4, rot_deg=0.2, squeeze_mean_last_N=0.1),
    ("paper_position_only", "before_step"): dict(
        stiff_deg=0.03, joints_deg=1.0, drift_m=6e-5, rot_deg=0.1, squeeze_final_N=0.002),
}
SQUEEZE_WINDOW_S = 0.5


@pytest.mark.parametrize("name,sample", sorted(TOLERANCES))
def test_lockstep_reproduces_the_in_process_run(name, sample):
    sc = _scenario(name)
    run = run_lockstep(sc, DURATION, idle_torque="zero", sample=sample)
    assert run.error == ""
    log = dict(run.node_log)
    n = min(len(log["t"]), len(run.station_log["t"]))
    log = {k: v[:n] for k, v in log.items()}
    log["object_state_true"] = run.station_log["object_state_true"][:n]
    wire = summarize(run.node.experiment, log, run.wall_s, False, "")
    ref_run = simulate(dataclasses.replace(sc, controller_rate_hz=1000.0,
                                           controller_stack="fused"), name, progress=False)
    ref = ref_run.summary
    tol = TOLERANCES[name, sample]
    assert not wire["diverged"] and not ref["diverged"]
    assert wire["sim_time_s"] == pytest.approx(DURATION)
    stiff = list(ref["joint_targets_deg"])
    for j, a in wire["joints_final_deg"].items():
        b = ref["joints_final_deg"][j]
        assert abs(a - b) <= (tol["stiff_deg"] if j in stiff else tol["joints_deg"]), (j, a, b)
    assert abs(wire["object_position_drift_max_m"] - ref["object_position_drift_max_m"]) \
        <= tol["drift_m"]
    assert abs(wire["object_rotation_final_deg"] - ref["object_rotation_final_deg"]) \
        <= tol["rot_deg"]
    if "squeeze_final_N" in tol:
        assert np.max(np.abs(np.subtract(wire["interaction_force_final_N"],
                                         ref["interaction_force_final_N"]))) \
            <= tol["squeeze_final_N"]
    else:
        def mean_last(t, f):
            return f[t >= t[-1] - SQUEEZE_WINDOW_S].mean(axis=0)

        a = mean_last(log["t"], log["interaction_force_measured"])
        b = mean_last(ref_run.log["t"], ref_run.log["interaction_force_measured"])
        assert np.max(np.abs(a - b)) <= tol["squeeze_mean_last_N"], (a, b)
    w = run.loop.wire_summary()
    assert w["wire_ticks"] == int(round(DURATION * 1000)) + 1
    assert w["wire_stale_ticks"] == 0 and w["wire_refused"] == {}


def test_the_command_answering_a_status_drives_the_steps_to_the_next_status():
    """The station's timing model (after_step, the Panda's cycle; docs/wire.md "Timing"):
    status(k) -> command(k) -> the plant's steps to t_{k+1} with command(k) -> status(k+1).
    Checked on what went over the wire (a listener on the same memq) against the station's
    log, which is taken at each t_k before the plant's step at t_k: the command answering
    the status of t_{k-1} is the one in effect for the step at t_k, and the status of t_k
    carries the state that step made (the log's at t_{k+1}). With before_step the status
    of t_k carries the state before that step: the second check fails."""
    from drake import lcmt_panda_command, lcmt_panda_status
    from pydrake.lcm import DrakeLcm

    lcm = DrakeLcm("memq://")
    commands, statuses = {}, {}

    def on_command(data):
        m = lcmt_panda_command.decode(data)
        commands[m.utime] = np.array(m.joint_torque)

    def on_status(data):
        m = lcmt_panda_status.decode(data)
        statuses[m.utime] = np.array(m.joint_position)

    lcm.Subscribe("PANDA_COMMAND_RIGHT", on_command)
    lcm.Subscribe("PANDA_STATUS_RIGHT", on_status)
    # The plant at one step per wire tick (the real-time configuration), so that the log's
    # samples are the states between the steps.
    sc = _with_plant_step(_scenario("panda_position_only"), 1e-3)
    run = run_lockstep(sc, 0.03, lcm=lcm)
    assert run.error == ""
    t = run.station_log["t"]
    in_effect = run.station_log["joint_torque_commanded_wire"][:, :7]
    q_log = run.station_log["arm_state"][:, :7]
    checked = 0
    for k in range(1, len(t) - 1):
        u_prev, u = int(round(t[k - 1] * 1e6)), int(round(t[k] * 1e6))
        if u_prev in commands:
            np.testing.assert_array_equal(in_effect[k], commands[u_prev])
            np.testing.assert_array_equal(statuses[u], q_log[k + 1])
            assert np.abs(q_log[k + 1] - q_log[k]).max() > 0  # the arms move: it tells
            checked += 1
    assert checked >= 20


def test_malformed_messages_are_refused_counted_and_handled_as_sensor_faults():
    """The station's injected wrong-size status and NaN F/T message, in lockstep: each is
    refused (never used: the held joint state stays finite), counted once per message, and
    its tick is a sensor fault (a refused status: every hand stale; a refused F/T: that
    hand), which hold_last holds; bytes that are no message are refused too, no crash."""
    from pydrake.lcm import DrakeLcm

    from diagrams.wire.controller_node import (WIRE_REFUSED, ControllerLoop,
                                               build_controller_node)
    from diagrams.wire.panda_driver import WireFault

    sc = dataclasses.replace(_scenario("panda_position_only"), on_sensor_fault="hold_last")
    faults = [WireFault("wrong_size", "PANDA_STATUS_LEFT", 0.100, 0.002),
              WireFault("nan", "FT_RIGHT", 0.150, 0.001)]
    run = run_lockstep(sc, 0.2, faults=faults)
    assert run.error == ""
    assert run.loop.wire_summary()["wire_refused"] == {
        "PANDA_STATUS_LEFT": {"wrong size": 2}, "FT_RIGHT": {"non-finite": 1}}
    log = run.node_log
    t, wire, status = log["t"], log["wire_status"], log["sensor_fault_status"]
    refused = np.nonzero(wire == WIRE_REFUSED)
    assert sorted(zip(np.round(t[refused[0]], 4), refused[1])) == [
        (0.1, 1), (0.101, 1), (0.15, 2)]  # [status RIGHT, LEFT, F/T RIGHT, LEFT]
    for tk, sensors in ((0.1, [0, 1]), (0.101, [0, 1]), (0.15, [0])):
        k = int(np.argmin(np.abs(t - tk)))
        assert np.all(status[k, sensors] == 1), (tk, status[k])
        assert log["sensor_fault_action"][k, 0] == 1  # hold_last
    assert np.all(np.isfinite(log["arm_state"]))
    # Bytes that do not decode as the channel's message.
    lcm = DrakeLcm("memq://")
    node = build_controller_node(sc, duration_s=0.01)
    loop = ControllerLoop(node, lcm)
    L = node.layout
    lcm.Publish(L.status_channel(0), b"not an lcm message at all")  # wrong fingerprint
    good = ft_message(1000, np.zeros(6)).encode()
    lcm.Publish(L.ft_channel(1), good[:-5])  # the right type, truncated
    lcm.Publish("OBJECT_IMPEDANCE_REFERENCE", b"\x01")
    loop.poll(0)
    assert loop.refused == {L.status_channel(0): {"not decodable": 1},
                            L.ft_channel(1): {"not decodable": 1},
                            "OBJECT_IMPEDANCE_REFERENCE": {"not decodable": 1}}


def test_realtime_priority_raises_the_lcm_receive_thread_too():
    """`--realtime-priority` sets SCHED_FIFO on the given LCM threads as well as the main
    thread (sched_setscheduler(0) alone leaves every other thread at the normal
    priority). Restores the normal scheduler afterwards."""
    import os
    import threading

    from diagrams.wire.programs import _priority

    started, stop = threading.Event(), threading.Event()
    tid = []

    def body():
        tid.append(threading.get_native_id())
        started.set()
        stop.wait(10)

    thread = threading.Thread(target=body)
    thread.start()
    started.wait(10)
    try:
        text = _priority(1, tid)
        if "refused" in text:
            pytest.fail(f"SCHED_FIFO could not be set here: {text}")
        assert os.sched_getscheduler(tid[0]) == os.SCHED_FIFO
        assert os.sched_getscheduler(0) == os.SCHED_FIFO
    finally:
        for t in (0, *tid):
            os.sched_setscheduler(t, os.SCHED_OTHER, os.sched_param(0))
        stop.set()
        thread.join()


@pytest.mark.parametrize("program,argv,expected", [
    ("station", ["--sample", "before_step", "--plant-time-step", "0.001"],
     "--sample before_step with 1 plant step(s) a wire tick"),
    ("station", ["--command-deadline-ms", "1.5"], "--command-deadline-ms 1.5: expected"),
    ("station", ["--cpu", "4096"], "--cpu 4096: expected one of this process's CPUs"),
    ("controller", ["--cpu", "-1"], "--cpu -1: expected one of this process's CPUs"),
])
def test_the_programs_refuse_bad_flags_in_one_line(program, argv, expected, capsys):
    """Refused before any LCM or diagram is made: exit 2, one line naming the value."""
    from diagrams.wire.programs import controller_main, station_main

    main = station_main if program == "station" else controller_main
    assert main(["--scenario", "paper_position_only", "--duration", "0.01", *argv]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert len(err) == 1 and expected in err[0], err
