"""Torque limits that keep the task priority (math.impedance.prioritized_torque): the
secondary (null-space) torque is given up before the primary one, by scaling; checked
against its defining properties on random data, and in closed loop against per-joint
clipping on the paper's experiment."""

import numpy as np
import pytest

from systems.math.impedance import (
    SAT_BIAS_CLIPPED,
    SAT_PRIMARY,
    SAT_SECONDARY,
    largest_scale,
    prioritized_torque,
    within_limits,
)


def _spd(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


def _case(rng, n=7):
    M = _spd(rng, n)
    return (M, rng.normal(size=n), rng.normal(size=n) * 3, rng.normal(size=n),
            rng.normal(size=n))


@pytest.mark.parametrize("seed", range(20))
def test_largest_scale_is_the_largest_feasible(seed):
    rng = np.random.default_rng(seed)
    n = 6
    limit = rng.uniform(1, 3, n)
    a = rng.uniform(-1, 1, n) * limit  # feasible at s = 0
    b = rng.normal(size=n) * 5
    s = largest_scale(a, b, limit)
    assert 0.0 <= s <= 1.0
    assert np.all(np.abs(a + s * b) <= limit + 1e-12)
    if s < 1.0:  # a little more breaks a limit
        assert np.any(np.abs(a + (s + 1e-6) * b) > limit)


@pytest.mark.parametrize("seed", range(20))
def test_the_secondary_is_scaled_first_and_the_primary_kept(seed):
    rng = np.random.default_rng(seed)
    M, qdd_p, qdd, c, tau_f = _case(rng)
    tau_b, tau_p, tau_n = c - tau_f, M @ qdd_p, M @ (qdd - qdd_p)
    # Limits that hold the bias and the primary but not the whole torque.
    limit = np.abs(tau_b + tau_p) + rng.uniform(0.05, 0.5, len(c))
    if within_limits(tau_b + tau_p + tau_n, limit):
        pytest.skip("this draw does not bind")
    tau, code = prioritized_torque(M, qdd_p, qdd, c, tau_f, limit)
    assert code == SAT_SECONDARY
    assert np.all(np.abs(tau) <= limit + 1e-9)
    # tau = tau_b + tau_p + alpha tau_n: the primary untouched, the secondary scaled.
    alpha = float(np.linalg.lstsq(tau_n[:, None], tau - tau_b - tau_p, rcond=None)[0][0])
    assert np.allclose(tau, tau_b + tau_p + alpha * tau_n, atol=1e-9)
    assert 0.0 <= alpha < 1.0
    assert np.any(np.abs(tau_b + tau_p + (alpha + 1e-6) * tau_n) > limit)


def test_the_primary_is_scaled_only_when_it_alone_exceeds():
    rng = np.random.default_rng(3)
    M, qdd_p, qdd, c, tau_f = _case(rng)
    tau_b, tau_p = c - tau_f, M @ qdd_p
    limit = np.abs(tau_b) + 0.01  # the bias fits, the primary does not
    assert not within_limits(tau_b + tau_p, limit)
    tau, code = prioritized_torque(M, qdd_p, qdd, c, tau_f, limit)
    assert code == SAT_PRIMARY
    beta = float(np.linalg.lstsq(tau_p[:, None], tau - tau_b, rcond=None)[0][0])
    assert np.allclose(tau, tau_b + beta * tau_p, atol=1e-9)  # no secondary left
    assert 0.0 <= beta < 1.0
    assert np.all(np.abs(tau) <= limit + 1e-9)


def test_a_bias_beyond_the_limits_is_clipped():
    rng = np.random.default_rng(4)
    M, qdd_p, qdd, c, tau_f = _case(rng)
    limit = 0.5 * np.abs(c - tau_f)
    tau, code = prioritized_torque(M, qdd_p, qdd, c, tau_f, limit)
    assert code == SAT_BIAS_CLIPPED
    assert np.allclose(tau, np.clip(c - tau_f, -limit, limit))


def test_priority_keeps_the_grasp_where_clipping_loses_it():
    """The paper's step under 100 N m limits for 1 s: both modes bind; with the priority
    kept the object's position and the squeeze hold better than with per-joint clipping,
    and no joint is clipped."""
    from diagrams.apps.run import simulate
    from diagrams.world.validation import load_runs

    out = {}
    for name in ("paper_torque_limited_clip", "paper_torque_limited_priority"):
        (_, sc), = load_runs(None, [name])
        sc.output.replay = False
        sc.output.figures = False
        out[sc.torque_limit_mode] = simulate(sc, name=name, duration_s=1.0,
                                             progress=False).summary
    clip, prio = out["clip"], out["priority"]
    assert clip["torque_limit_ticks"]["clipped"] > 0
    assert prio["torque_limit_ticks"]["clipped"] == 0
    assert prio["torque_limit_ticks"]["secondary_scaled"] > 0
    assert not prio["diverged"]
    assert prio["object_position_drift_max_m"] < 0.2 * clip["object_position_drift_max_m"]
    assert (prio["interaction_force_error_max_after_0_5_s_N"][0]
            < 0.2 * clip["interaction_force_error_max_after_0_5_s_N"][0])
