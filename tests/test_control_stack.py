"""The fused controller tick (controller_stack: fused) against the modular diagram: the same
functions in one compiled call must give the same run, sample for sample, here on variants
the shipped scenarios do not have (numerical annihilator with the plain projector, sensor
noise with a filter and an integral gain, Drake's kinematics and bushing calls);
tests/test_stack_parity.py runs every shipped scenario."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from diagrams.experiment.build import build_diagram
from diagrams.scenario.fields import InternalWrenchGains, load_scenario
from diagrams.scenario.fields import SCENARIOS_DIR


def _run(scenario, duration):
    exp = build_diagram(scenario)
    sim = Simulator(exp.diagram)
    context = sim.get_mutable_context()
    exp.initialize(context)
    sim.Initialize()
    sim.AdvanceTo(duration)
    return exp, {name: logger.FindLog(context).data().copy()
                 for name, logger in exp.loggers.items()}


def _noisy(scenario):
    noise = dataclasses.replace(scenario.sensor_noise, force_std_N=0.2, torque_std_N_m=0.01,
                                force_bias_N=[0.3, -0.2, 0.1], wrench_filter_cutoff_hz=200.0,
                                joint_velocity_std_rad_per_s=0.01, seed=3)
    gains = dataclasses.replace(scenario.gains, k_I=2.0)
    return dataclasses.replace(scenario, sensor_noise=noise, gains=gains)


CASES = {
    "paper": lambda: load_scenario("paper_position_only"),
    "full_pose_numerical_plain": lambda: dataclasses.replace(
        load_scenario("paper_full_pose"), annihilator="numerical", projector="plain"),
    "noise_filter_integral": lambda: _noisy(load_scenario("paper_position_only")),
    "internal_wrench": lambda: dataclasses.replace(
        load_scenario("paper_position_only"),
        internal_wrench=InternalWrenchGains(enabled=True)),
    "push": lambda: load_scenario("push_position_only"),
    "three_fingers": lambda: load_scenario("three_finger_position_only",
                                           SCENARIOS_DIR / "three_finger.yaml"),
    "drake_backends_with_faults": lambda: dataclasses.replace(
        load_scenario("paper_sensor_dropout"), kinematics="drake", bushing_model="drake"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_fused_stack_reproduces_the_modular_diagram(case):
    modular = CASES[case]()
    duration = 0.6 if case == "push" else 0.25
    if case == "push":
        modular.external_wrench.start_time_s = 0.3
    fused = dataclasses.replace(modular, controller_stack="fused")
    exp_m, log_m = _run(modular, duration)
    exp_f, log_f = _run(fused, duration)
    assert "fused_controller_tick" in exp_f.systems and "controller" in exp_m.systems
    assert "fused_controller_tick" not in exp_m.systems
    assert set(log_m) == set(log_f)
    for name in log_m:
        assert log_m[name].shape == log_f[name].shape, name
        scale = max(1.0, float(np.abs(log_m[name]).max()))
        np.testing.assert_allclose(log_f[name], log_m[name], rtol=0, atol=1e-12 * scale,
                                   err_msg=name)
    # and the run did something: the squeeze servo moved f12 off zero
    assert np.abs(log_m["interaction_force_measured"]).max() > 1.0


def test_fused_stack_names_a_non_finite_input():
    """A NaN joint velocity is reported by name before any math (or Drake) sees it."""
    from systems.faults import NonFiniteSignal

    scenario = dataclasses.replace(load_scenario("paper_position_only"),
                                   controller_stack="fused")
    exp = build_diagram(scenario)
    stack = exp.controller
    ctx = stack.CreateDefaultContext()
    x_arm = np.concatenate([exp.q0, np.zeros(len(exp.q0))])
    x_arm[20] = np.nan
    stack.arm_state_input.FixValue(ctx, x_arm)
    stack.hand_wrench_input.FixValue(ctx, np.zeros(stack.hand_wrench_input.size()))
    stack.object_pose_desired_input.FixValue(ctx, [0, 0.5, -0.4, 1, 0, 0, 0])
    stack.joint_position_desired_input.FixValue(ctx, exp.q0)
    with pytest.raises(NonFiniteSignal, match="arm_state_measured"):
        stack.joint_torque_output.Eval(ctx)
