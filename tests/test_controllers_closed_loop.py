"""The controllers beside the paper's law in closed loop (docs/controllers.md): the
task-priority QP reproduces the paper's experiment and holds the object's task under
80 and 50 N m torque limits (where clipping the paper's law tears the grasp), exceeding
no limit; the admittance gives the push's second-order response and reaches the joint
targets. Physical tolerances on the logs of full runs (about 15 s of wall time each)."""

import dataclasses

import numpy as np
import pytest

from diagrams.apps.run import simulate
from diagrams.world.validation import load_runs, validate


def _run(name, duration=None, **fields):
    (_, sc), = load_runs(names=[name])
    sc = validate(dataclasses.replace(sc, **fields), name)
    return simulate(sc, name=name, duration_s=duration, progress=False).summary


def _paper_targets_met(s):
    assert not s["diverged"], s["diverged_reason"]
    err = s["joint_errors_final_deg"]
    assert abs(err["q1"]) <= 0.5 and abs(err["q9"]) <= 0.5
    assert s["object_position_drift_max_m"] <= 1e-3
    assert abs(s["interaction_force_final_N"][0] - 20.0) <= 0.2


def test_qp_reproduces_the_paper_experiment():
    s = _run("paper_position_only", controller="qp")
    _paper_targets_met(s)
    assert s["qp_ticks"]["fallback_to_paper"] == 0
    assert s["torque_limit_violation_ticks"] == 0


@pytest.mark.parametrize("limit", [80.0, 50.0])
def test_qp_holds_the_task_under_torque_limits(limit):
    s = _run("paper_position_only", controller="qp", torque_limit_N_m=limit)
    _paper_targets_met(s)
    assert s["torque_limit_violation_ticks"] == 0
    assert s["qp_ticks"]["torque_bound_active"] > 0  # the limits did bind
    assert s["qp_ticks"]["fallback_to_paper"] == 0


def test_admittance_push_is_the_second_order_response():
    s = _run("push_position_only", controller="admittance")
    assert not s["diverged"], s["diverged_reason"]
    (x,) = [r for r in s["response"] if r["axis"] == "x"]
    assert abs(x["final_m"] - 0.05) <= 0.01 * 0.05
    assert x["rms_vs_eq23_m"] < x["rms_vs_eq1_m"]


def test_admittance_reaches_the_joint_targets_under_position_only():
    s = _run("paper_position_only", controller="admittance")
    _paper_targets_met(s)


def test_qp_friction_cones_raise_the_squeeze_where_the_target_is_too_low():
    """Three fingers, f* = 1 N: the sphere's weight needs more normal force than that
    within mu = 0.5, so the QP's squeeze rises above f* and the measured forces stay in
    their exact cones after the initial state's first 10 ms (the weight preloaded with no
    squeeze); the paper's law holds 1 N, outside the cones."""
    from diagrams.results.controller_metrics import CONE_TOLERANCE_N
    from systems.closed_chain import split_contacts
    from systems.math.task_priority_qp import cone_violation, contact_frames

    out = {}
    for controller in ("qp", "paper"):
        (_, sc), = load_runs(names=["three_finger_position_only"])
        sc = validate(dataclasses.replace(sc, controller=controller, friction_coefficient=0.5,
                                          interaction_force_target_N=[1.0, 1.0, 1.0]), "t")
        r = simulate(sc, name="t", duration_s=0.5, progress=False)
        log, types = r.log, ("finger",) * 3
        late = np.flatnonzero(log["t"] > 0.01)
        excess = [cone_violation(split_contacts(log["hand_wrench_measured"][k], types)[0],
                                 contact_frames(log["contact_positions"][k].reshape(3, 3)),
                                 0.5) for k in late]
        out[controller] = (max(excess), r.summary["interaction_force_final_N"])
    assert out["qp"][0] <= CONE_TOLERANCE_N
    assert min(out["qp"][1]) > 2.0  # above the 1 N target: the cones bound
    assert out["paper"][0] > 0.5  # the law without cones: outside them


@pytest.mark.parametrize("target", [5.0, 1.0])
def test_qp_keeps_every_tick_in_the_cones_from_a_squeezed_initial_state(target):
    """From `initial_state.preload_squeeze_N: [5]` (the world starts inside the cones: the
    sphere's weight and a 5 N squeeze) the measured forces never leave their exact cones
    (beyond 1e-6 N), from t = 0 on, whether the target is 5 N or 1 N (then the QP lowers
    the squeeze only to what the cones allow); counted by the summary's metric and
    checked here against cone_violation on every logged tick."""
    from diagrams.results.controller_metrics import CONE_TOLERANCE_N, friction_cone_violations
    from systems.closed_chain import split_contacts
    from systems.math.task_priority_qp import cone_violation, contact_frames

    (_, sc), = load_runs(names=["three_finger_position_only"])
    init = dataclasses.replace(sc.initial_state, preload_squeeze_N=[5.0])
    sc = validate(dataclasses.replace(sc, controller="qp", friction_coefficient=0.5,
                                      interaction_force_target_N=[target] * 3,
                                      initial_state=init), "t")
    r = simulate(sc, name="t", duration_s=0.3, progress=False)
    log, types = r.log, ("finger",) * 3
    excess = [cone_violation(split_contacts(log["hand_wrench_measured"][k], types)[0],
                             contact_frames(log["contact_positions"][k].reshape(3, 3)), 0.5)
              for k in range(len(log["t"]))]
    assert max(excess) <= CONE_TOLERANCE_N
    assert friction_cone_violations(types, 0.5, log)[0] == 0
    np.testing.assert_allclose(log["interaction_force_measured"][0], 5.0, atol=1e-6)


def test_admittance_logs_the_servo_torque_and_counts_its_limits():
    """With the admittance the plant is driven by the joint servo: its torque is logged
    (joint_torque_applied) and the torque-limit counts read it, not the controller's zero
    feedforward; the counts are recomputed here from the log."""
    limit = 50.0
    (_, sc), = load_runs(names=["paper_position_only"])
    sc = validate(dataclasses.replace(sc, controller="admittance", torque_limit_N_m=limit),
                  "paper_position_only")
    r = simulate(sc, name="paper_position_only", duration_s=1.0, progress=False)
    tau, s = r.log["joint_torque_applied"], r.summary
    assert tau.shape == r.log["joint_torque_commanded"].shape
    assert np.all(r.log["joint_torque_commanded"] == 0.0)  # the feedforward
    assert np.max(np.abs(tau)) > 1.0  # the servo holds the arms against gravity
    assert s["torque_limit_violation_ticks"] == int(np.sum(np.any(
        np.abs(tau) > limit + 1e-9, axis=1)))
    assert s["torque_limit_active_ticks"] == int(np.sum(np.any(
        np.abs(tau) >= limit - 1e-9, axis=1)))
