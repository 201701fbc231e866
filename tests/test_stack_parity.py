"""Parity of the two controller stacks on every shipped scenario: the modular diagram (one
LeafSystem per equation) and the fused tick (the same functions in one compiled call) are
two implementations of one ObjectImpedanceController; run for 0.5 s each, every logged
signal must agree sample for sample.

Tolerance: 1e-9 relative to each signal's largest magnitude (at least 1), for every signal.
Both stacks call the same compiled functions in the same order on the same inputs, so they
agree to rounding; the tolerance leaves room only for the order of a few Python-side float
operations (the integral update, the checked wrench copy)."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from diagrams.experiment.build import build_diagram
from diagrams.scenario.fields import scenario_names, shipped_scenario_files
from diagrams.world.validation import load_runs
from systems.sensor_faults import SensorFaultStop

DURATION_S = 0.5
RTOL = 1e-9

SHIPPED = [name for f in shipped_scenario_files() for name in scenario_names(f)]


def _run(scenario):
    """(experiment, log by key, the SensorFaultStop that ended the run or None)."""
    exp = build_diagram(scenario)
    sim = Simulator(exp.diagram)
    context = sim.get_mutable_context()
    exp.initialize(context)
    stop = None
    try:
        sim.Initialize()
        sim.AdvanceTo(DURATION_S)
    except SensorFaultStop as e:  # a stop policy ends the run: both stacks the same way
        stop = str(e)
    return exp, {name: logger.FindLog(context).data().copy()
                 for name, logger in exp.loggers.items()}, stop


def _shorter(scenario):
    """The scenario with its events moved into the first 0.5 s where they would come
    later (a push, a reference step, a joint step, a sensor fault), so that the parity run
    sees them."""
    sc = dataclasses.replace(scenario)
    sc.joint_target_time_s = min(sc.joint_target_time_s, 0.1)
    if sc.external_wrench is not None:
        sc.external_wrench = dataclasses.replace(sc.external_wrench, start_time_s=min(
            sc.external_wrench.start_time_s, 0.2))
    if sc.object_reference_step is not None:
        sc.object_reference_step = dataclasses.replace(sc.object_reference_step, time_s=min(
            sc.object_reference_step.time_s, 0.2))
    sc.sensor_faults = [dataclasses.replace(f, start_time_s=min(f.start_time_s, 0.25))
                        for f in sc.sensor_faults]
    return sc


# Shipped scenarios run again with the object-state filter (estimator: ekf; the shipped
# paper_position_only_ekf is in SHIPPED): with a fault monitor (the filter reads the checked
# wrenches), a push and an environment contact, both stacks from the same filter step.
EKF_VARIANTS = ["paper_sensor_dropout", "push_position_only", "press_force"]


@pytest.mark.parametrize("name", SHIPPED + [f"{n}+ekf" for n in EKF_VARIANTS])
def test_both_stacks_log_the_same_run(name):
    base, _, variant = name.partition("+")
    [(_, scenario)] = load_runs(None, [base], DURATION_S)
    if variant == "ekf":
        scenario = dataclasses.replace(scenario, estimator="ekf")
    scenario = _shorter(scenario)
    exp_m, log_m, stop_m = _run(dataclasses.replace(scenario, controller_stack="modular"))
    exp_f, log_f, stop_f = _run(dataclasses.replace(scenario, controller_stack="fused"))
    assert "interaction_force_pi" in exp_m.systems
    assert "fused_controller_tick" in exp_f.systems
    assert stop_m == stop_f
    assert set(log_m) == set(log_f)
    if scenario.sensor_faults:
        assert {"sensor_fault_status", "sensor_fault_action"} <= set(log_m)
    for key in log_m:
        assert log_m[key].shape == log_f[key].shape, key
        scale = max(1.0, float(np.nanmax(np.abs(log_m[key]))) if log_m[key].size else 1.0)
        np.testing.assert_allclose(log_f[key], log_m[key], rtol=0, atol=RTOL * scale,
                                   err_msg=f"{name}: {key}")
    samples = log_m["joint_torque_commanded"].shape[1]
    assert samples > 10 or stop_m, f"{name}: only {samples} samples"
