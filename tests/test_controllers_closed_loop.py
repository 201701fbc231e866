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


def test_admittance_on_the_panda_pair_holds_the_squeeze_without_chatter():
    """The Panda pair under the admittance with the matrix servo (the default): no
    period-2 chatter (with the diagonal servo f_12 alternated 16.1 / 23.9 N tick by tick and
    the clip acted on 19999 of 20001 ticks), f_12 within 0.05 N of 20 N over the last
    0.2 s of a 1.5 s run, tick-to-tick changes below 1e-3 N."""
    (_, sc), = load_runs(names=["panda_position_only"])
    sc = validate(dataclasses.replace(sc, controller="admittance", internal_wrench=(
        dataclasses.replace(sc.internal_wrench, enabled=False))), "panda")
    r = simulate(sc, name="panda", duration_s=1.5, progress=False)
    t, f = r.log["t"], r.log["interaction_force_measured"][:, 0]
    late = f[t > 1.3]
    assert np.max(np.abs(late - 20.0)) < 0.05
    assert np.max(np.abs(np.diff(late))) < 1e-3
    assert r.summary["torque_limit_active_ticks"] < 0.02 * len(t)


def test_admittance_squeeze_time_constant_gives_the_first_order_rise():
    """`admittance.squeeze_time_constant_s: 0.2` on the Panda pair (one squeeze mode): from
    f_12 = 0 the squeeze follows the closed form f* (1 - exp(-t / tau)): its time constant,
    fitted to log(1 - f / f*) over 0.1 to 0.8 s, within 15 % of tau (measured 0.21 to
    0.22 s: the quasi-static grasp stiffness the gain is derived from is about 10 % above
    the loop's, and the servo's lag adds to it; docs/controllers.md), the force within 1 N
    (5 % of f*) of the closed form from t = tau on (early, at 0.1 s, it lags by 1.9 N: the
    servo's and the grasp's transient), and at 5 tau within what a time constant 15 % above
    tau leaves.
    The old gain k_v = 2e-3 (m/s)/N gives this grasp a time constant near 0.03 s."""
    (_, sc), = load_runs(names=["panda_position_only"])
    tau = 0.2
    sc = validate(dataclasses.replace(
        sc, controller="admittance",
        internal_wrench=dataclasses.replace(sc.internal_wrench, enabled=False),
        admittance=dataclasses.replace(sc.admittance, squeeze_time_constant_s=tau)), "panda")
    r = simulate(sc, name="panda", duration_s=1.0, progress=False)
    t, f = r.log["t"], r.log["interaction_force_measured"][:, 0]
    k = (t >= 0.1) & (t <= 0.8)
    slope = np.polyfit(t[k], np.log(1.0 - f[k] / 20.0), 1)[0]
    assert abs(-1.0 / slope / tau - 1.0) < 0.15
    ref = 20.0 * (1 - np.exp(-t / tau))
    assert np.max(np.abs(f[t >= tau] - ref[t >= tau])) < 1.0  # measured 0.79 N
    # at 5 tau, what a time constant 15 % above tau leaves (0.26 N; measured 0.22 N)
    assert abs(f[np.searchsorted(t, 5 * tau)] - 20.0) < 20.0 * np.exp(-5 / 1.15)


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
