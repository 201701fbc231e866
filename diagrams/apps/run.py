"""Running a scenario: simulate, then write the results folder atomically.

A run's folder holds log.npz, summary.json, the figures, diagram.dot and
diagram_controller.dot (the same without the loggers; each + .svg when Graphviz's ``dot`` is
installed) and replay.html. Everything is written into a temporary sibling folder
that is renamed into place only when complete, so an interrupted or failed run never leaves
a folder that looks finished.
"""

from __future__ import annotations

import json
import math
import pathlib
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator

from diagrams.results.figures import make_all as make_figures
from diagrams.files import atomic_folder
from diagrams.experiment.build import Experiment, build_diagram
from diagrams.results.metrics import internal_other_coordinates, speed_limit_violation, summarize
from diagrams.scenario.fields import Scenario, resolved_scenario_yaml
from diagrams.results.diagram_graph import controller_graphviz
from diagrams.results.view import frame_camera
from systems.sensor_faults import FAULT_NAMES, SensorFaultStop

LOG_KEYS_DOC = {
    "t": "controller-tick sample times (s), shared by every signal below",
    "arm_state": "[q (rad); qdot (rad/s)] of the robot's driven joints, in the order of "
                 "summary.json's joint_names (q1..q14 on the paper's arms)",
    "joint_position_desired": "q* (rad), one per joint",
    "object_state_true": "true object state [quat wxyz; p (m); w (rad/s); v (m/s)] (ground truth)",
    "object_pose_estimated": "estimated [p (m); quat wxyz]",
    "object_velocity_estimated": "eq. (19) [v (m/s); w (rad/s)]",
    "object_pose_desired": "y* [p (m); quat wxyz]",
    "hand_wrench_measured": "f: [f_i (N); t_i (N m)] per hand, [f_i] per finger, frame N",
    "interaction_force_measured": "f_ij per contact pair (N), eq. (15)",
    "object_external_wrench_estimated": "F of eq. (18) [force (N); moment (N m)]",
    "joint_torque_commanded": "tau (N m), one per joint (with controller admittance the "
                              "servo's feedforward, zero)",
    "joint_torque_applied": "with controller admittance: the joint servo's torque (N m), "
                            "the torque that drives the plant (systems/joint_servo.py)",
    "torque_saturated": "what the torque limits did this tick (math.impedance SAT_*): 0 none, "
                        "1 clipped, 2 the secondary task scaled, 3 the primary scaled, 4 the "
                        "bias clipped; with controller qp the QP's outcome "
                        "(math.task_priority_qp QP_*: 5 a torque bound active, 6 joint-limit "
                        "bounds relaxed, 7 secondary failed, 8 fallback, 9 force "
                        "distribution failed)",
    "contact_positions": "contact points p_i (m, frame N) from forward kinematics",
    "object_contact_wrench_true": "with an environment: the true contact wrench on the "
                                  "object [force (N); moment about O (N m)], world frame, "
                                  "from Drake's ContactResults (ground truth, for checking "
                                  "only)",
    "sensor_fault_status": "with sensor_faults: per sensor, what the monitor found this tick "
                           "(0 ok, 1 stale (dropout), 2 non-finite, 3 spike)",
    "sensor_fault_action": "with sensor_faults: the monitor's action this tick (0 none, "
                           "1 hold_last, 2 safe_hold)",
    "robot_contact_force_true": "with an environment: the sum of |f| (N) over the contacts "
                                "touching the robot (0 when its collisions are filtered)",
    # the controller on the robot's wire (scripts/run_controller.py, docs/wire.md):
    "wire_status": "per status channel, then per F/T channel, at each tick: 0 fresh, 1 "
                   "stale, 2 refused",
    "wire_tick_times_s": "the wire ticks the controller ran and published (simulated s; a "
                         "late loop skips to the newest status)",
    "wire_status_arrival_s": "per published tick and arm: when its status arrived "
                             "(CLOCK_MONOTONIC s; nan: stale)",
    "wire_status_sent_s": "per published tick and arm: when the station sent that status "
                          "(its robot_utime, CLOCK_MONOTONIC s)",
    "wire_command_published_s": "per published tick: when its commands were published "
                                "(CLOCK_MONOTONIC s); the latency is this minus the arrival",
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


class Progress:
    """The run's progress on `stream` (default stderr). On a terminal: one bar redrawn in
    place with \\r. Otherwise (a log file, a pipe): a plain line at most every interval_s of
    wall time, and a final line from close()."""

    def __init__(self, duration, stream=None, interval_s=5.0, clock=time.perf_counter):
        self.duration, self.interval_s, self.clock = duration, interval_s, clock
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.wall0 = clock()
        self.last_line = self.wall0
        self.t = 0.0

    def _text(self, t, wall):
        frac = min(t / self.duration, 1.0) if self.duration > 0 else 1.0
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        rtf = t / wall if wall > 0 else float("nan")
        return (f"  [{bar}] sim {t:6.2f}/{self.duration:.2f} s  wall {wall:6.1f} s  "
                f"real-time factor {rtf:5.2f}")

    def update(self, t):
        self.t = t
        now = self.clock()
        if self.tty:
            self.stream.write("\r" + self._text(t, now - self.wall0))
        elif now - self.last_line >= self.interval_s:
            self.stream.write(self._text(t, now - self.wall0) + "\n")
            self.last_line = now
        else:
            return
        self.stream.flush()

    def close(self):
        if self.tty:
            self.stream.write("\n")
        else:
            self.stream.write(self._text(self.t, self.clock() - self.wall0) + "\n")
        self.stream.flush()


def chunk_boundaries(duration: float, chunk_s: float) -> list[float]:
    """The times simulate() advances to: k * chunk_s for k = 1, 2, ... counted in integers
    (no accumulated rounding), the last one `duration` exactly. Summing chunk_s in floating
    point instead ends 1e-16 short of `duration`, and Drake then stops one controller tick
    early (a 10 s run logged its last sample at 9.9995 s)."""
    if duration <= 0:
        return []
    n = max(1, math.ceil(duration / chunk_s - 1e-9))
    return [k * chunk_s for k in range(1, n)] + [float(duration)]


# What stops a run and is reported as its divergence (simulate's except clause says which).
RUN_ERRORS = (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError)


def simulate(scenario: Scenario, name: str = "", duration_s: float | None = None,
             meshcat=None, progress: bool = True, chunk_s: float = 0.1) -> RunResult:
    """Builds the scenario (`build_diagram`, its warm-up tick inside the run's error
    handling), simulates it for duration_s (default: the scenario's) in chunks of chunk_s,
    stopping early on a non-finite or exploding state or a NonFiniteSignal (also at the
    initial state), and returns the logs and the summary (nothing is written: see
    `write_results`). With a Meshcat, the run is recorded for replay."""
    duration = scenario.duration_s if duration_s is None else float(duration_s)
    # The warm-up tick runs in Experiment.initialize below, inside the run's error handling.
    exp = build_diagram(scenario, meshcat=meshcat, warm_up=False)
    sim = Simulator(exp.diagram)
    context = sim.get_mutable_context()
    diverged, reason, stop = False, "", None
    try:
        # The initial state, and the warm-up tick (one controller evaluation at it, which
        # build_diagram does while building): a non-finite signal there is a run that
        # diverges at t = 0, reported as one, not a traceback.
        exp.initialize(context)
    except RUN_ERRORS as e:
        diverged = True
        reason = f"the initial state does not evaluate (t = 0): {type(e).__name__}: {e}"
    if meshcat is not None:
        frame_camera(meshcat, exp, context)  # the robot and object in view, floor below
        meshcat.StartRecording(frames_per_second=30.0, set_visualizations_while_recording=False)
    wall0 = time.perf_counter()
    bar = Progress(duration) if progress else None
    t = 0.0
    try:
        if not diverged:
            sim.Initialize()
        for t in chunk_boundaries(duration, chunk_s) if not diverged else []:
            sim.AdvanceTo(t)
            state = exp.world.plant.GetPositionsAndVelocities(
                exp.world.plant.GetMyContextFromRoot(context))
            if not np.all(np.isfinite(state)) or np.max(np.abs(state)) > 1e6:
                diverged, reason = True, f"plant state non-finite or above 1e6 at t = {t:.3f} s"
                break
            if bar is not None:
                bar.update(t)
    except RUN_ERRORS as e:
        # NonFiniteSignal, a degenerate grasp (ClosedChainError), a singular matrix, a
        # sensor fault the controller stops on (SensorFaultStop), or Drake's own errors
        # (bushing gimbal lock): stop, keep the logs so far, report.
        diverged = True
        reason = (f"simulation stopped at t = {context.get_time():.4f} s: "
                  f"{type(e).__name__}: {e}")
        if isinstance(e, SensorFaultStop):
            stop = {"action": "stop", "time_s": float(e.time), "sensor": e.sensor,
                    "fault": FAULT_NAMES[e.fault]}
    wall = time.perf_counter() - wall0
    if bar is not None:
        bar.close()
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    result = finish_run(exp, context, name, wall, diverged, reason)
    if stop is not None:
        result.summary["sensor_fault_stop"] = stop
        result.summary.setdefault("sensor_fault_actions", []).append(stop)
    return result


def finish_run(exp: Experiment, context, name: str, wall_s: float, diverged: bool,
               reason: str) -> RunResult:
    """The RunResult of a run that has stopped: the logs, the derived internal-wrench
    coordinates, the speed-limit check (a run that did not diverge may still have blown
    up) and the summary."""
    log = collect_log(exp, context)
    other = internal_other_coordinates(exp, log)
    if other is not None:
        log["internal_wrench_other"] = other
    if not diverged:
        reason = speed_limit_violation(exp, log)
        diverged = bool(reason)
    summary = summarize(exp, log, wall_s, diverged, reason)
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
    # An injected NaN fault makes the raw sensor reading non-finite by design: it is not a
    # divergence (the monitor's checked wrenches are what the controller uses).
    faulty = ({"hand_wrench_measured"} if any(f.kind == "nan" for f in
                                               exp.scenario.sensor_faults) else set())
    for name in exp.loggers:
        if name in faulty:
            continue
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
    with atomic_folder(out_dir) as tmp:
        np.savez_compressed(tmp / "log.npz", **result.log)
        (tmp / "log_keys.json").write_text(json.dumps(
            {k: v for k, v in LOG_KEYS_DOC.items() if k in result.log}, indent=2))
        dot = result.experiment.diagram.GetGraphvizString(max_depth=2)  # inside the controller
        (tmp / "diagram.dot").write_text(dot)
        # The same diagram without its loggers, readable on one screen.
        (tmp / "diagram_controller.dot").write_text(
            controller_graphviz(result.experiment.diagram))
        if shutil.which("dot"):
            for stem in ("diagram", "diagram_controller"):
                subprocess.run(["dot", "-Tsvg", str(tmp / f"{stem}.dot"), "-o",
                                str(tmp / f"{stem}.svg")], check=True, capture_output=True)
        else:
            result.notes.append("Graphviz 'dot' is not installed: wrote diagram.dot and "
                                "diagram_controller.dot only (apt-get install graphviz for "
                                "the .svg files)")
        if replay_html is not None:
            (tmp / "replay.html").write_text(replay_html)
        if figures:
            make_figures(result, tmp, comparison)
        (tmp / "summary.json").write_text(json.dumps(result.summary, indent=2))
        # What ran, resolved (robot and environment expanded): `run_experiment.py --config
        # <this folder>/scenario.yaml` runs it again.
        (tmp / "scenario.yaml").write_text(resolved_scenario_yaml(
            result.experiment.scenario, result.summary.get("scenario") or out_dir.name))
    result.out_dir = out_dir
    return out_dir
