"""The summary keys of the controllers beside the paper's law (`controller: qp |
admittance`) and of the friction cones (a scenario with `friction_coefficient`), computed
from the logs after the run. A shipped scenario of the paper's law without a friction
coefficient gets none of them (its summary.json is unchanged)."""

from __future__ import annotations

import numpy as np

from systems.closed_chain import split_contacts
from systems.math.task_priority_qp import QP_CODE_NAMES, cone_violation, contact_frames

# Above this (N) a measured force is outside its friction cone.
CONE_TOLERANCE_N = 1e-6


def joint_torque_driving(log):
    """The joint torque that drives the plant: the servo's (``joint_torque_applied``, with
    `controller: admittance`) where the run has one, else the controller's command."""
    return log["joint_torque_applied"] if "joint_torque_applied" in log else \
        log["joint_torque_commanded"]


def torque_limit_violations(exp, log) -> int:
    """Ticks on which the joint torque that drives the plant (joint_torque_driving)
    exceeded its limit by more than 1e-9 N m."""
    limit = exp.controller_config.control.limit
    if not exp.controller_config.control.has_limit:
        return 0
    tau = joint_torque_driving(log)
    return int(np.sum(np.any(np.abs(tau) > limit + 1e-9, axis=1)))


def torque_limit_active_ticks(exp, log) -> int:
    """Ticks on which a joint torque that drives the plant was at its limit (within
    1e-9 N m): where the admittance's servo clipped its torque (its clip keeps every
    torque within the limits, so violations stay 0 there; this counts what it cost)."""
    limit = exp.controller_config.control.limit
    if not exp.controller_config.control.has_limit:
        return 0
    tau = joint_torque_driving(log)
    return int(np.sum(np.any(np.abs(tau) >= limit - 1e-9, axis=1)))


def friction_cone_violations(contact_types, mu, log):
    """(ticks with a measured contact force outside its cone by more than
    CONE_TOLERANCE_N, the largest excess |f_t| - mu f_n (N)): the exact cones, normals
    toward the contacts' centroid (math.task_priority_qp.contact_frames)."""
    f, p = log["hand_wrench_measured"], log["contact_positions"]
    n = len(contact_types)
    worst = np.empty(len(f))
    for k in range(len(f)):
        lin, _ = split_contacts(f[k], contact_types)
        worst[k] = cone_violation(lin, contact_frames(p[k].reshape(n, 3)), mu)
    return int(np.sum(worst > CONE_TOLERANCE_N)), float(np.max(worst)) if len(worst) else None


def controller_metrics(exp, log) -> dict:
    sc = exp.scenario
    out = {}
    if sc.controller != "paper":
        out["controller"] = sc.controller
        out["torque_limit_violation_ticks"] = torque_limit_violations(exp, log)
    if sc.controller == "admittance":
        out["torque_limit_active_ticks"] = torque_limit_active_ticks(exp, log)
    if sc.controller == "qp":
        codes = np.rint(log["torque_saturated"][:, 0]).astype(int)
        out["qp_ticks"] = {name: int(np.sum(codes == code))
                           for code, name in QP_CODE_NAMES.items()}
    types = tuple(exp.world.grasp.contact_types)
    if sc.friction_coefficient is not None and "finger" in types:
        ticks, worst = friction_cone_violations(types, sc.friction_coefficient, log)
        out["friction_cone_violation_ticks"] = ticks
        out["friction_cone_excess_max_N"] = worst
    return out
