"""The closed loop on the two-arm diagram, one short run per task type: the
selected object DOFs hold their impedance while the free ones move."""

import numpy as np
import pytest

from diagrams.apps.run import simulate
from systems.math.so3 import quaternion_to_matrix
from diagrams.scenario.fields import load_scenario

DURATION = 0.4


def _run(task, **changes):
    sc = load_scenario("paper_position_only")
    sc.task = task
    for k, v in changes.items():
        setattr(sc, k, v)
    return simulate(sc, name=f"test_{task}", duration_s=DURATION, progress=False)


def _position_change(log):
    p = log["object_state_true"][:, 4:7]
    return np.max(np.linalg.norm(p - p[0], axis=1))


def _rotation_change_deg(log):
    q = log["object_state_true"]
    R0 = quaternion_to_matrix(q[0, :4])
    angles = []
    for row in q[::20]:
        c = (np.trace(R0.T @ quaternion_to_matrix(row[:4])) - 1) / 2
        angles.append(np.degrees(np.arccos(np.clip(c, -1, 1))))
    return max(angles)


@pytest.fixture(scope="module")
def runs():
    return {task: _run(task) for task in ["position_only", "orientation_only", "full_pose"]}


def test_position_only_holds_position_and_frees_orientation(runs):
    r = runs["position_only"]
    assert not r.summary["diverged"]
    assert _position_change(r.log) < 1e-3
    assert _rotation_change_deg(r.log) > 5.0
    assert r.summary["joints_final_deg"]["q1"] > 10.0


def test_orientation_only_holds_orientation_and_frees_position(runs):
    r = runs["orientation_only"]
    assert not r.summary["diverged"]
    assert _rotation_change_deg(r.log) < 0.5
    assert _position_change(r.log) > 5e-3


def test_full_pose_holds_both(runs):
    r = runs["full_pose"]
    assert not r.summary["diverged"]
    assert _rotation_change_deg(r.log) < 0.5
    assert _position_change(r.log) < 1e-3
    # The joints still move in the arms' own null space (elbow self-motion).
    q9 = r.summary["joints_final_deg"]["q9"]
    assert q9 < -3.0


def test_squeeze_reaches_target_in_every_task(runs):
    for task, r in runs.items():
        f = r.log["interaction_force_measured"][:, 0]
        assert abs(f[-1] - 20.0) < 0.5, task


def test_push_follows_the_object_impedance():
    """A 10 N push on the position-only task: the estimated object point follows the
    closed-form second-order response of (1) with M_o + m (eq. 23: the quasi-static
    estimate (18) adds the object's inertia) and settles at F / K_o = 50 mm."""
    from diagrams.world.validation import load_runs

    name, sc = load_runs(None, ["push_position_only"])[0]
    r = simulate(sc, name=name, duration_s=2.0, progress=False)
    (resp,) = r.summary["response"]
    assert resp["axis"] == "x"
    assert resp["final_m"] == pytest.approx(10.0 / 200.0, rel=0.03)
    assert resp["rms_vs_eq23_m"] < 1e-3
    # M_o alone (eq. 1 as commanded) is measurably further off than eq. (23)
    assert resp["rms_vs_eq1_m"] > 3 * resp["rms_vs_eq23_m"]
