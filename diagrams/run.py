"""Running a scenario: simulate, then write the results folder atomically.

A run's folder holds log.npz, summary.json, the figures, diagram.dot (+ .svg when Graphviz's
``dot`` is installed) and replay.html. Everything is written into a temporary sibling folder
that is renamed into place only when complete, so an interrupted or failed run never leaves
a folder that looks finished.
"""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator

from diagrams.figures import make_all as make_figures
from diagrams.experiment import Experiment, build_diagram
from diagrams.metrics import internal_other_coordinates, speed_limit_violation, summarize
from diagrams.scenario import Scenario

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
    """One run: its Experiment, its logs (log.npz's arrays), its summary (summary.json),
    the folder it was written to, and notes for the console."""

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
    """Builds the scenario (`build_diagram`), simulates it for duration_s (default: the
    scenario's) in chunks of chunk_s, stopping early on a non-finite or exploding state or a
    NonFiniteSignal, and returns the logs and the summary (nothing is written: see
    `write_results`). With a Meshcat, the run is recorded for replay."""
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
    """Every logged signal of `exp` in `context` (the root diagram's) as log.npz holds it:
    one (samples, size) array per key of exp.loggers and the sample times "t", cut at the
    first non-finite sample."""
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
            make_figures(result, tmp, comparison)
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
