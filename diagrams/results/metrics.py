"""What a run's logs say: the numbers of summary.json, computed after the run from log.npz's
signals (docs/getting-started.md "What a run produces"), never inside a system.

- `summarize`: every key of summary.json;
- `settling_time` (diagrams/results/response.py, re-exported): the 2% settling time of a signal;
- `speed_limit_violation`, `MAX_SPEED`: the joint-speed divergence check;
- `internal_other`, `internal_other_wrench`, `internal_other_coordinates`: the internal
  wrench other than the squeeze per sample, through `systems/closed_chain.py`'s one
  implementation of the projection (`internal_other_components`, `internal_other_basis`).
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np
from pydrake.math import RotationMatrix

from diagrams.experiment.build import Experiment
from diagrams.results.contact_metrics import contact_metrics
from diagrams.results.controller_metrics import controller_metrics
from diagrams.results.response import response_metrics, settling_time
from systems.closed_chain import (
    ClosedChainError,
    contact_pairs,
    grasp_matrix,
    interaction_forces,
    internal_other_components,
    num_constraints,
    split_contacts,
)
from systems import kernel_cache, kernel_precompile
from systems.closed_chain import internal_other_coordinates as closed_chain_internal_other_coordinates
from systems.math.impedance import SAT_BIAS_CLIPPED, SAT_CLIPPED, SAT_PRIMARY, SAT_SECONDARY
from systems.math.so3 import quaternion_to_matrix
from systems.sensor_faults import ACTION_HOLD_LAST, ACTION_SAFE_HOLD, FAULT_NAMES

MAX_SPEED = 20.0  # rad/s: ten times anything these tasks command


def speed_limit_violation(exp: Experiment, log: dict) -> str:
    """Why the run counts as diverged because a joint moved faster than MAX_SPEED, or ""."""
    nq = len(exp.joint_names)
    speeds = np.abs(log["arm_state"][:, nq:])
    if speeds.size and speeds.max() > MAX_SPEED:
        k = int(np.argmax(speeds.max(axis=1) > MAX_SPEED))
        return (f"joint speed above {MAX_SPEED:g} rad/s at t = {log['t'][k]:.4f} s "
                "(unstable: check the controller rate, time step and bushing parameters)")
    return ""


def _grasp_at(types, log: dict, i: int):
    """(G, f, u) of log sample i for contacts of `types`: the grasp matrix of eq. (4) at the
    logged contact points about the estimated object point, the measured wrenches, and the
    unit vectors u_ij."""
    n = len(types)
    p = log["contact_positions"][i].reshape(n, 3)
    G = grasp_matrix(p - log["object_pose_estimated"][i, :3], types)
    f = log["hand_wrench_measured"][i]
    _, u = interaction_forces(split_contacts(f, types)[0], p)
    return G, f, u


def internal_other_wrench(contact_types, log: dict, stride: int = 1) -> np.ndarray:
    """Per sample (every `stride`-th), the internal wrench other than the squeeze,
    per-contact [force (N); torque (N m)] stacked (closed_chain.internal_other_components):
    (samples, constraints). Needs only the log and the contact types, so that figures can
    be redrawn from log.npz."""
    types = tuple(contact_types)
    pairs = contact_pairs(len(types))
    idx = range(0, len(log["t"]), stride)
    out = np.empty((len(idx), num_constraints(types)))
    for k, i in enumerate(idx):
        out[k] = _per_sample(lambda G, f, u: internal_other_components(G, f, u, pairs, types),
                             types, log, i, out.shape[1])
    return out


def _per_sample(fn, types, log, i, size):
    """fn(G, f, u) at log sample i, or NaN where the sample has no grasp (contacts that
    coincide or a non-finite log entry of a diverged run): a summary never fails on it."""
    try:
        return fn(*_grasp_at(types, log, i))
    except (ClosedChainError, np.linalg.LinAlgError, ValueError):
        return np.full(size, np.nan)


def internal_other(exp: Experiment, log: dict, stride: int = 1) -> np.ndarray:
    """Per sample (every `stride`-th), the largest |component| (N or N m, per contact) of the
    internal wrench other than the squeeze: closed_chain.internal_other_components."""
    w = internal_other_wrench(exp.world.grasp.contact_types, log, stride)
    return np.abs(w).max(axis=1) if w.size else np.empty(len(w))


def internal_other_coordinates(exp: Experiment, log: dict):
    """O^T f per sample (None when the grasp has no internal direction beside the
    squeezes): what the internal-wrench PI regulates, computed from the logs so that runs
    without the option pay nothing per tick."""
    types = exp.world.grasp.contact_types
    pairs = contact_pairs(len(types))
    k = max(num_constraints(types) - 6 - len(pairs), 0)
    if k == 0:
        return None
    kernel_precompile.wait_for(kernel_precompile.SUMMARY)  # a first run compiles it aside
    if not kernel_cache.kernel_is_cached("squeeze.internal_other_coordinates"):
        print("compiling the summary's internal-wrench kernel (once on this machine) ...",
              file=sys.stderr, flush=True)
    out = np.zeros((len(log["t"]), k))
    for i in range(len(log["t"])):
        out[i] = _per_sample(lambda G, f, u: closed_chain_internal_other_coordinates(
            G, f, u, types), types, log, i, k)
    return out


def sensor_fault_metrics(exp: Experiment, log: dict) -> dict:
    """The injected sensor faults, the ticks the monitor found each sensor faulty, and the
    actions it took as intervals ({} without sensor faults)."""
    sc = exp.scenario
    if not sc.sensor_faults or "sensor_fault_status" not in log:
        return {}
    t, status = log["t"], np.rint(log["sensor_fault_status"]).astype(int)
    action = np.rint(log["sensor_fault_action"][:, 0]).astype(int)
    names = {ACTION_HOLD_LAST: "hold_last", ACTION_SAFE_HOLD: "safe_hold"}
    actions = []
    k = 0
    while k < len(t):
        if action[k] == 0:
            k += 1
            continue
        j = k
        while j + 1 < len(t) and action[j + 1] == action[k]:
            j += 1
        bad = sorted({(i + 1, FAULT_NAMES[int(c)]) for r in range(k, j + 1)
                      for i, c in enumerate(status[r]) if c != 0})
        actions.append({"action": names[int(action[k])], "start_time_s": float(t[k]),
                        "end_time_s": float(t[j]), "ticks": int(j - k + 1),
                        "faults": [{"sensor": i, "fault": f} for i, f in bad]})
        k = j + 1
    return {
        "sensor_faults_injected": [
            {"sensor": f.sensor, "kind": f.kind, "start_time_s": f.start_time_s,
             "duration_s": f.duration_s if math.isfinite(f.duration_s) else None}
            for f in sc.sensor_faults],
        "on_sensor_fault": sc.on_sensor_fault,
        "sensor_fault_ticks": {str(i + 1): int(np.sum(status[:, i] != 0))
                               for i in range(status.shape[1])},
        "sensor_fault_actions": actions,
    }


def torque_limit_ticks(codes) -> dict:
    """How many ticks the torque limits acted, by what they did (math.impedance SAT_*)."""
    names = {SAT_CLIPPED: "clipped", SAT_SECONDARY: "secondary_scaled",
             SAT_PRIMARY: "primary_scaled", SAT_BIAS_CLIPPED: "bias_clipped"}
    codes = np.rint(codes).astype(int)
    return {name: int(np.sum(codes == code)) for code, name in names.items()}


def _last_time(t, flags):
    """The time of the last sample where `flags` holds (None if it never does)."""
    hits = np.flatnonzero(flags)
    return float(t[hits[-1]]) if len(hits) else None


# Drake's discrete plant enforces joint limits with a stiff compliant constraint: a joint
# pressed against its limit sits a few 1e-6 deg beyond it. Past this it has left its range.
JOINT_RANGE_TOLERANCE_DEG = 0.01


def joint_range_metrics(exp: Experiment, q) -> dict:
    """The joints' position limits (from the model; only joints that have them; deg, m for
    a prismatic joint), the smallest margin each kept over the run, the joints that came
    within JOINT_RANGE_TOLERANCE_DEG of a limit and those that went past it by more."""
    ranges, margins, left, touched = {}, {}, [], []
    for i, (name, joint) in enumerate(zip(exp.joint_names, exp.world.joints)):
        lo, hi = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
        if not (np.isfinite(lo) or np.isfinite(hi)):
            continue
        scale = 1.0 if joint.type_name() == "prismatic" else math.degrees(1.0)
        margin = float(np.min(np.minimum(q[:, i] - lo, hi - q[:, i]))) * scale
        ranges[name] = [float(lo * scale), float(hi * scale)]
        margins[name] = margin
        if margin < -JOINT_RANGE_TOLERANCE_DEG:
            left.append(name)
        if margin < JOINT_RANGE_TOLERANCE_DEG:
            touched.append(name)
    return {"joint_range_deg": ranges, "joint_limit_margin_min_deg": margins,
            "joints_at_limit": touched, "joints_out_of_range": left}


def _empty_summary(exp: Experiment, wall_s: float, reason: str) -> dict:
    """The summary of a run that logged fewer than two samples."""
    sc = exp.scenario
    nan = float("nan")
    targets = exp.controller_config.squeeze.target
    n_pairs = targets.shape[0]
    return {"scenario": "", "task": sc.task, "grasp": exp.world.grasp.name,
            "contact_types": list(exp.world.grasp.contact_types),
            "joint_names": list(exp.joint_names), "sim_time_s": 0.0,
            "wall_time_s": wall_s, "joints_final_deg": {}, "joint_targets_deg": {},
            "joint_errors_final_deg": {}, "object_position_drift_max_m": nan,
            "object_rotation_final_deg": nan, "interaction_force_final_N": [nan] * n_pairs,
            "interaction_force_target_N": [float(x) for x in targets],
            "interaction_force_settling_s": [None] * n_pairs,
            "internal_force_other_max_N": None, "response": [], "diverged": True,
            "diverged_reason": reason or "no samples were logged"}


def _internal_metrics(t, other) -> dict:
    """The internal_force_other_* keys from the per-sample largest component `other`
    (samples a NaN sensor fault left non-finite are skipped)."""
    ok = np.isfinite(other)
    late = ok & (t[: len(other)] >= 1.0)
    return {
        "internal_force_other_max_N": float(np.max(other[ok])) if np.any(ok) else None,
        "internal_force_other_final_N": float(other[-1]) if len(other) else None,
        "internal_force_other_max_after_1s_N": (float(np.max(other[late])) if np.any(late)
                                                else None),
    }


def summarize(exp: Experiment, log: dict, wall_s: float, diverged: bool, reason: str) -> dict:
    """summary.json of a run (docs/getting-started.md "What a run produces" lists the keys); "scenario" is
    left empty for the caller to fill; NaN becomes null."""
    sc = exp.scenario
    names = exp.joint_names
    nq = len(names)
    t = log["t"]
    if len(t) < 2:
        return _empty_summary(exp, wall_s, reason)
    q = log["arm_state"][:, :nq]
    obj = log["object_state_true"]
    p_true = obj[:, 4:7]
    drift = np.linalg.norm(p_true - p_true[0], axis=1)
    R0, RT = quaternion_to_matrix(obj[0, :4]), quaternion_to_matrix(obj[-1, :4])
    rot_final = math.degrees(RotationMatrix(R0.T @ RT).ToAngleAxis().angle())
    f = log["interaction_force_measured"]
    targets = list(exp.controller_config.squeeze.target)
    stiff = [names[i] for i in range(nq) if sc.gains.K_j.get(names[i], 0.0) != 0.0]
    q_ref = np.rad2deg(exp.q_target)
    finite = bool(np.all(np.isfinite(q))) and len(t) > 0
    other = internal_other(exp, log) if finite else np.array([])
    summary = {
        "scenario": "",
        "description": sc.description,
        "task": sc.task,
        "grasp": exp.world.grasp.name,
        "contact_types": list(exp.world.grasp.contact_types),
        "joint_names": list(names),
        "projector": sc.projector,
        "annihilator": sc.annihilator,
        "sim_time_s": float(t[-1]) if len(t) else 0.0,
        "wall_time_s": wall_s,
        "realtime_factor": (float(t[-1]) / wall_s) if len(t) and wall_s > 0 else None,
        "controller_rate_hz": sc.controller_rate_hz,
        "plant_time_step_s": sc.plant.time_step,
        "joints_final_deg": {n: float(np.rad2deg(q[-1, i])) for i, n in enumerate(names)},
        "joint_targets_deg": {n: float(q_ref[names.index(n)]) for n in stiff},
        "joint_errors_final_deg": {
            n: float(np.rad2deg(q[-1, names.index(n)]) - q_ref[names.index(n)]) for n in stiff},
        "object_position_drift_max_m": float(np.max(drift)),
        "object_position_drift_final_m": float(drift[-1]),
        "object_rotation_final_deg": rot_final,
        "interaction_force_final_N": [float(v) for v in f[-1]],
        "interaction_force_target_N": [float(v) for v in targets],
        "interaction_force_settling_s": [
            settling_time(t, f[:, k], targets[k]) for k in range(f.shape[1])],
        "interaction_force_peak_N": [float(v) for v in np.max(f, axis=0)],
        **_internal_metrics(t, other),
        "torque_saturated_ticks": int(np.sum(log["torque_saturated"][:, 0] > 0.5)),
        "torque_saturated_last_s": _last_time(t, log["torque_saturated"][:, 0] > 0.5),
        "torque_limit_ticks": torque_limit_ticks(log["torque_saturated"][:, 0]),
        "interaction_force_error_max_after_0_5_s_N": [
            float(np.max(np.abs(f[t >= 0.5, k] - targets[k]))) if np.any(t >= 0.5) else None
            for k in range(f.shape[1])],
        **joint_range_metrics(exp, q),
        "response": response_metrics(exp, log),
        **contact_metrics(exp, log),
        **sensor_fault_metrics(exp, log),
        **controller_metrics(exp, log),
        "diverged": bool(diverged or not finite),
        "diverged_reason": reason,
    }
    return json.loads(json.dumps(summary, default=float).replace("NaN", "null"))
