"""Running a scenario: simulate, then write the results folder atomically.

A run's folder holds log.npz, summary.json, the figures, diagram.dot (+ .svg when Graphviz's
``dot`` is installed) and replay.html. Everything is written into a temporary sibling folder
that is renamed into place only when complete, so an interrupted or failed run never leaves
a folder that looks finished.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.systems.analysis import Simulator

from diagrams.experiment import Experiment, build_diagram
from diagrams.response import response_metrics
from diagrams.scenario import Scenario
from systems.rotations import quaternion_to_matrix
from systems.closed_chain import (
    contact_pairs,
    grasp_matrix,
    interaction_forces,
    internal_other_basis,
    split_contacts,
    squeeze_directions,
)

LOG_KEYS_DOC = {
    "t": "controller-tick sample times (s), shared by every signal below",
    "arm_state": "[q (rad); qdot (rad/s)] of the robot's joints, in joint order (q1..q14)",
    "joint_position_desired": "q* (rad), one per joint",
    "object_state_true": "true object state [quat wxyz; p (m); w (rad/s); v (m/s)] (ground truth)",
    "object_pose_estimated": "estimated [p (m); quat wxyz]",
    "object_velocity_estimated": "eq. (19) [v (m/s); w (rad/s)]",
    "object_pose_desired": "y* [p (m); quat wxyz]",
    "hand_wrench_measured": "f: [f_i (N); t_i (N m)] per hand, [f_i] per finger, frame N",
    "interaction_force_measured": "f_ij per contact pair (N), eq. (15)",
    "object_external_wrench_estimated": "F of eq. (18) [force (N); moment (N m)]",
    "joint_torque_commanded": "tau (N m), one per joint",
    "torque_saturated": "1 when a joint torque hit its limit",
    "contact_positions": "contact points p_i (m, frame N) from forward kinematics",
    # derived after the run (not logged), where the grasp has internal directions beside
    # the squeezes (two hands):
    "internal_wrench_other": "O^T f: coordinates of the measured wrenches on the unit "
                             "internal directions other than the squeeze (N or N m), "
                             "closed_chain.internal_other_basis",
}


@dataclass
class RunResult:
    experiment: Experiment
    log: dict
    summary: dict
    out_dir: pathlib.Path | None = None
    notes: list = field(default_factory=list)


def _progress(t, duration, wall, stream=sys.stderr):
    frac = min(t / duration, 1.0) if duration > 0 else 1.0
    bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
    rtf = t / wall if wall > 0 else float("nan")
    stream.write(f"\r  [{bar}] sim {t:6.2f}/{duration:.2f} s  wall {wall:6.1f} s  "
                 f"real-time factor {rtf:5.2f}")
    stream.flush()


def simulate(scenario: Scenario, name: str = "", duration_s: float | None = None,
             meshcat=None, progress: bool = True, chunk_s: float = 0.1) -> RunResult:
    """Builds and runs the scenario; returns the logs and the summary (nothing written)."""
    duration = scenario.duration_s if duration_s is None else float(duration_s)
    exp = build_diagram(scenario, meshcat=meshcat)
    sim = Simulator(exp.diagram)
    context = sim.get_mutable_context()
    exp.initialize(context)
    if meshcat is not None:
        meshcat.StartRecording(frames_per_second=30.0, set_visualizations_while_recording=False)
    diverged, reason = False, ""
    wall0 = time.perf_counter()
    t = 0.0
    try:
        sim.Initialize()
        while t < duration - 1e-12:
            t = min(t + chunk_s, duration)
            sim.AdvanceTo(t)
            state = exp.world.plant.GetPositionsAndVelocities(
                exp.world.plant.GetMyContextFromRoot(context))
            if not np.all(np.isfinite(state)) or np.max(np.abs(state)) > 1e6:
                diverged, reason = True, f"plant state non-finite or above 1e6 at t = {t:.3f} s"
                break
            if progress:
                _progress(t, duration, time.perf_counter() - wall0)
    except (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
        # NonFiniteSignal, a degenerate grasp (ClosedChainError), a singular matrix, or
        # Drake's own errors (bushing gimbal lock): stop, keep the logs so far, report.
        diverged = True
        reason = (f"simulation stopped at t = {context.get_time():.4f} s: "
                  f"{type(e).__name__}: {e}")
    wall = time.perf_counter() - wall0
    if progress:
        sys.stderr.write("\n")
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    log = collect_log(exp, context)
    other = internal_other_coordinates(exp, log)
    if other is not None:
        log["internal_wrench_other"] = other
    if not diverged:
        reason = speed_limit_violation(exp, log)
        diverged = bool(reason)
    summary = summarize(exp, log, wall, diverged, reason)
    summary["scenario"] = name
    return RunResult(exp, log, summary)


def collect_log(exp: Experiment, context) -> dict:
    out = {}
    t_ref = None
    for name, logger in exp.loggers.items():
        log = logger.FindLog(context)
        t, data = log.sample_times().copy(), log.data().T.copy()
        if t_ref is None:
            t_ref = t
        n = min(len(t_ref), len(t))
        out[name] = data[:n]
        t_ref = t_ref[:n]
    # Keep the samples up to the first non-finite (or absurdly large) one: what a diverged
    # run had until then.
    n = len(t_ref)
    for name in exp.loggers:
        with np.errstate(invalid="ignore"):
            bad = np.nonzero(~(np.abs(out[name][:n]) < 1e9).all(axis=1))[0]
        if len(bad):
            n = int(bad[0])
    for name in exp.loggers:
        out[name] = out[name][:n]
    out["t"] = t_ref[:n]
    return out


MAX_SPEED = 20.0  # rad/s: ten times anything these tasks command


def speed_limit_violation(exp: Experiment, log: dict) -> str:
    nq = len(exp.joint_names)
    speeds = np.abs(log["arm_state"][:, nq:])
    if speeds.size and speeds.max() > MAX_SPEED:
        k = int(np.argmax(speeds.max(axis=1) > MAX_SPEED))
        return (f"joint speed above {MAX_SPEED:g} rad/s at t = {log['t'][k]:.4f} s "
                "(unstable: check the controller rate, time step and bushing parameters)")
    return ""


def internal_other(exp: Experiment, log: dict, stride: int = 1) -> np.ndarray:
    """Per sample, the largest |component| (N or N m, per contact) of the internal wrench
    other than the squeeze: closed_chain.internal_other_components, batched over samples."""
    types = exp.world.grasp.contact_types
    n = len(types)
    pairs = contact_pairs(n)
    idx = np.arange(0, len(log["t"]), stride)
    p = log["contact_positions"][idx].reshape(len(idx), n, 3)
    r = p - log["object_pose_estimated"][idx, None, :3]
    f = log["hand_wrench_measured"][idx]
    G = np.stack([grasp_matrix(ri, types) for ri in r])  # (N, m, 6)
    Gt = np.swapaxes(G, 1, 2)
    f_int = f - (G @ np.linalg.solve(Gt @ G, Gt @ f[..., None]))[..., 0]
    i, j = np.array(pairs).T
    u = p[:, j] - p[:, i]
    u /= np.linalg.norm(u, axis=2, keepdims=True)
    s = np.stack([squeeze_directions(uk, pairs, types) for uk in u])  # (N, pairs, m)
    ss = s @ np.swapaxes(s, 1, 2)
    coeff = np.linalg.solve(ss, (s @ f_int[..., None]))
    other = f_int - (np.swapaxes(s, 1, 2) @ coeff)[..., 0]
    return np.abs(other).max(axis=1)


def internal_other_coordinates(exp: Experiment, log: dict):
    """O^T f per sample (None when the grasp has no internal direction beside the
    squeezes): what the internal-wrench PI regulates, computed from the logs so that runs
    without the option pay nothing per tick."""
    types = exp.world.grasp.contact_types
    n = len(types)
    pairs = contact_pairs(n)
    m = sum(6 if t == "hand" else 3 for t in types)
    k = max(m - 6 - len(pairs), 0)
    if k == 0:
        return None
    out = np.zeros((len(log["t"]), k))
    for i in range(len(log["t"])):
        p = log["contact_positions"][i].reshape(n, 3)
        G = grasp_matrix(p - log["object_pose_estimated"][i, :3], types)
        f = log["hand_wrench_measured"][i]
        _, u = interaction_forces(split_contacts(f, types)[0], p, pairs)
        O = internal_other_basis(G, squeeze_directions(u, pairs, types), types)
        out[i] = O.T @ f
    return out


def settling_time(t, y, target, band=0.02) -> float:
    """First time after which |y - target| stays within band * |target| (nan if never)."""
    tol = band * abs(target) if target != 0 else band
    outside = np.nonzero(np.abs(y - target) > tol)[0]
    if len(outside) == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return float("nan")
    return float(t[outside[-1] + 1])


def summarize(exp: Experiment, log: dict, wall_s: float, diverged: bool, reason: str) -> dict:
    sc = exp.scenario
    names = exp.joint_names
    nq = len(names)
    t = log["t"]
    if len(t) < 2:
        nan = float("nan")
        n_pairs = len(exp.systems["interaction_force_pi"].pairs)
        return {"scenario": "", "task": sc.task, "grasp": sc.grasp, "sim_time_s": 0.0,
                "wall_time_s": wall_s, "joints_final_deg": {}, "joint_targets_deg": {},
                "joint_errors_final_deg": {}, "object_position_drift_max_m": nan,
                "object_rotation_final_deg": nan, "interaction_force_final_N": [nan] * n_pairs,
                "interaction_force_target_N": list(exp.systems["interaction_force_pi"].target_N),
                "interaction_force_settling_s": [None] * n_pairs,
                "internal_force_other_max_N": None, "response": [], "diverged": True,
                "diverged_reason": reason or "no samples were logged"}
    q = log["arm_state"][:, :nq]
    obj = log["object_state_true"]
    p_true = obj[:, 4:7]
    drift = np.linalg.norm(p_true - p_true[0], axis=1)
    R0, RT = quaternion_to_matrix(obj[0, :4]), quaternion_to_matrix(obj[-1, :4])
    rot_final = math.degrees(RotationMatrix(R0.T @ RT).ToAngleAxis().angle())
    f = log["interaction_force_measured"]
    targets = list(exp.systems["interaction_force_pi"].target_N)
    stiff = [names[i] for i in range(nq) if sc.gains.K_j.get(names[i], 0.0) != 0.0]
    q_ref = np.rad2deg(exp.q_target)
    finite = bool(np.all(np.isfinite(q))) and len(t) > 0
    other = internal_other(exp, log) if finite else np.array([])
    summary = {
        "scenario": "",
        "description": sc.description,
        "task": sc.task,
        "grasp": sc.grasp,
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
        "internal_force_other_max_N": float(np.max(other)) if len(other) else None,
        "internal_force_other_final_N": float(other[-1]) if len(other) else None,
        "internal_force_other_max_after_1s_N": (
            float(np.max(other[t[: len(other)] >= 1.0])) if np.any(t >= 1.0) and len(other)
            else None),
        "torque_saturated_ticks": int(np.sum(log["torque_saturated"][:, 0] > 0.5)),
        "response": response_metrics(exp, log),
        "diverged": bool(diverged or not finite),
        "diverged_reason": reason,
    }
    return json.loads(json.dumps(summary, default=float).replace("NaN", "null"))


def write_results(result: RunResult, out_dir: pathlib.Path, replay_html: str | None = None,
                  comparison: RunResult | None = None, figures: bool = True) -> pathlib.Path:
    """Writes everything into a temporary folder, then renames it to out_dir."""
    out_dir = pathlib.Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = pathlib.Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.partial-", dir=out_dir.parent))
    try:
        np.savez_compressed(tmp / "log.npz", **result.log)
        (tmp / "log_keys.json").write_text(json.dumps(
            {k: v for k, v in LOG_KEYS_DOC.items() if k in result.log}, indent=2))
        dot = result.experiment.diagram.GetGraphvizString(max_depth=1)
        (tmp / "diagram.dot").write_text(dot)
        if shutil.which("dot"):
            subprocess.run(["dot", "-Tsvg", str(tmp / "diagram.dot"), "-o",
                            str(tmp / "diagram.svg")], check=True, capture_output=True)
        else:
            result.notes.append("Graphviz 'dot' is not installed: wrote diagram.dot only "
                                "(apt-get install graphviz for diagram.svg)")
        if replay_html is not None:
            (tmp / "replay.html").write_text(replay_html)
        if figures:
            from diagrams import figures as fig

            fig.make_all(result, tmp, comparison)
        (tmp / "summary.json").write_text(json.dumps(result.summary, indent=2))
        tmp.chmod(0o755)
        if out_dir.exists():
            old = out_dir.with_name(f".{out_dir.name}.old-{os.getpid()}")
            out_dir.rename(old)
            tmp.rename(out_dir)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    result.out_dir = out_dir
    return out_dir
