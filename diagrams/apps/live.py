"""The live view: the experiment at real time in Meshcat, its references on sliders.

`run_experiment.py --meshcat` (diagrams/apps/cli.py) runs one scenario here instead of in
`diagrams.apps.run.simulate`. The experiment is `add_experiment(builder, scenario, meshcat,
reference_sources=False)` in a builder of this module's own: instead of the scenario's step
sources, two slider-driven systems feed the controller's inputs

- ``joint_position_desired`` (q*): `JointTargetSliders`, one Meshcat slider (deg) per
  commanded joint (the joints with a stiffness in ``gains.K_j``, or a target in
  ``joint_targets_deg``), starting at the scenario's targets; the other joints keep q0;
- ``object_pose_desired`` (y*): `ObjectPoseSliders`, x, y, z (m) of the object reference
  point and roll, pitch, yaw (deg, xyz Euler, applied to the initial orientation as
  ``object_reference_step`` does) for the DOFs the primary task controls, starting at the
  initial estimate.

Each samples its sliders at 50 Hz into its discrete state, so the controller (2 kHz) reads a
plain vector. The simulator runs at real time (`Simulator.set_target_realtime_rate`); the
live view uses the fused stack (`controller_stack: fused`, the same physics in one system):
unthrottled, with Meshcat drawing and 100 Hz loggers, it runs at about 4 x real time on the
2-core reference machine, the modular stack at about 1.4 x, which keeps up only while
nothing else loads the machine. Ctrl-C stops the run after the current 0.05 s chunk and
writes the results of the run so far (log.npz, summary.json, figures, replay.html) like any
run; a second Ctrl-C aborts at once. The Meshcat server binds to localhost unless a host is given.
"""

from __future__ import annotations

import copy
import signal
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder

from systems.leaf_system import WitnessFreeLeafSystem
from diagrams.experiment.build import Experiment, add_experiment, connect_references
from diagrams.scenario.options import FUSED
from diagrams.apps.run import RunResult, finish_run, write_results
from diagrams.scenario.fields import Scenario
from diagrams.results.view import frame_camera
from systems.closed_chain import task_selection

SLIDER_PERIOD_S = 0.02  # how often the reference systems read their sliders
CHUNK_S = 0.05  # simulated time between checks for Ctrl-C
LIVE_LOG_PERIOD_S = 0.01  # loggers at 100 Hz: an hour-long session stays small in memory
JOINT_RANGE_DEG = 180.0
POSITION_RANGE_M = 0.2
ROTATION_RANGE_DEG = 90.0


def make_meshcat(host: str = "localhost", port: int | None = None) -> Meshcat:
    """A Meshcat server bound to `host` (localhost unless the user names another; Drake's
    own default, "*", would listen on every interface)."""
    return Meshcat(MeshcatParams(host=host, port=port))


class _SliderReference(WitnessFreeLeafSystem):
    """A vector source whose value is a function of some Meshcat sliders, sampled every
    SLIDER_PERIOD_S (and at initialization) into its discrete state."""

    def __init__(self, meshcat: Meshcat, sliders: list, initial: np.ndarray, port_name: str):
        # sliders: [(name, min, max, step, initial value)]
        super().__init__()
        self._meshcat = meshcat
        self.slider_names = [s[0] for s in sliders]
        for name, lo, hi, step, value in sliders:
            meshcat.AddSlider(name, lo, hi, step, value)
        state = self.DeclareDiscreteState(BasicVector(np.asarray(initial, float)))
        self.DeclarePeriodicDiscreteUpdateEvent(SLIDER_PERIOD_S, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.output = self.DeclareStateOutputPort(port_name, state)

    def slider_values(self) -> np.ndarray:
        """The sliders' current values, in the order of `slider_names`."""
        return np.array([self._meshcat.GetSliderValue(n) for n in self.slider_names])

    def value(self, slider_values) -> np.ndarray:
        raise NotImplementedError

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector().SetFromVector(self.value(self.slider_values()))


class JointTargetSliders(_SliderReference):
    """q* (rad, every joint) from one slider per commanded joint, in degrees ("q1 target
    (deg)", ...); the other joints stay at q0."""

    def __init__(self, meshcat, joint_names, q0, q_start, commanded):
        self._q0 = np.asarray(q0, float).copy()
        self._index = [joint_names.index(n) for n in commanded]
        sliders = [(f"{n} target (deg)", -JOINT_RANGE_DEG, JOINT_RANGE_DEG, 0.5,
                    float(np.rad2deg(q_start[i]))) for n, i in zip(commanded, self._index)]
        initial = self._q0.copy()
        initial[self._index] = np.asarray(q_start, float)[self._index]
        super().__init__(meshcat, sliders, initial, "joint_position_desired")

    def value(self, slider_values):
        q = self._q0.copy()
        q[self._index] = np.deg2rad(slider_values)
        return q


class ObjectPoseSliders(_SliderReference):
    """y* = [p (m); quat wxyz] from sliders of the position ("object x (m)", ...) and of a
    rotation offset ("object roll (deg)", ...: xyz Euler angles, R* = RPY(offset) R0, as
    object_reference_step) of the initial reference pose0; only the DOFs the task controls
    get sliders, the others stay at pose0."""

    def __init__(self, meshcat, pose0, position=True, orientation=True):
        pose0 = np.asarray(pose0, float)
        self._p0 = pose0[:3].copy()
        self._R0 = RotationMatrix(_quaternion(pose0[3:])).matrix()
        self._position, self._orientation = position, orientation
        sliders = []
        if position:
            sliders += [(f"object {a} (m)", c - POSITION_RANGE_M, c + POSITION_RANGE_M,
                         0.005, c) for a, c in zip("xyz", self._p0)]
        if orientation:
            sliders += [(f"object {a} (deg)", -ROTATION_RANGE_DEG, ROTATION_RANGE_DEG, 1.0,
                         0.0) for a in ("roll", "pitch", "yaw")]
        super().__init__(meshcat, sliders, pose0, "object_pose_desired")

    def value(self, slider_values):
        values = list(slider_values)
        p = np.array(values[:3]) if self._position else self._p0
        rpy = np.array(values[-3:]) if self._orientation else np.zeros(3)
        R = RotationMatrix(RollPitchYaw(np.deg2rad(rpy))).matrix() @ self._R0
        return np.concatenate([p, RotationMatrix(R).ToQuaternion().wxyz()])


def _quaternion(wxyz):

    q = np.asarray(wxyz, float)
    return Quaternion(q / np.linalg.norm(q))


def commanded_joints(scenario: Scenario, joint_names) -> list:
    """The joints that get a slider: those with a stiffness or a target, in joint order."""
    named = {n for n, k in scenario.gains.K_j.items() if float(k) != 0.0}
    named |= set(scenario.joint_targets_deg)
    return [n for n in joint_names if n in named]


def live_scenario(scenario: Scenario, stack: str = FUSED) -> Scenario:
    """The scenario as the live view runs it: the given controller stack (fused by
    default; `controller: qp | admittance` run on the modular stack only, so they keep it),
    loggers at 100 Hz at most (`output.log_period_s` >= 0.01 s)."""
    sc = copy.deepcopy(scenario)
    sc.controller_stack = stack if sc.controller == "paper" else "modular"
    sc.output.log_period_s = max(sc.output.log_period_s, LIVE_LOG_PERIOD_S)
    return sc


@dataclass
class LiveView:
    """The live diagram and its handles."""

    experiment: Experiment
    simulator: Simulator
    meshcat: Meshcat
    joint_sliders: JointTargetSliders
    pose_sliders: ObjectPoseSliders
    notes: list = field(default_factory=list)

    @property
    def context(self):
        return self.simulator.get_mutable_context()


def build_live(scenario: Scenario, meshcat: Meshcat, realtime_rate: float = 1.0,
               stack: str = FUSED) -> LiveView:
    """The experiment with slider-driven references in a diagram of its own, initialized,
    the camera framed; `realtime_rate` 0 runs as fast as it can (tests)."""
    sc = live_scenario(scenario, stack)
    builder = DiagramBuilder()
    exp = add_experiment(builder, sc, meshcat, reference_sources=False)
    commanded = commanded_joints(sc, exp.joint_names)
    joints = builder.AddNamedSystem("joint_target_sliders", JointTargetSliders(
        meshcat, exp.joint_names, exp.q0, exp.q_target, commanded))
    S = _task_rows(sc)
    pose = builder.AddNamedSystem("object_pose_sliders", ObjectPoseSliders(
        meshcat, exp.object_pose0, position=bool(np.any(S[:, :3])),
        orientation=bool(np.any(S[:, 3:]))))
    connect_references(builder, exp, joints.output, pose.output)
    exp.diagram = builder.Build()
    exp.diagram.set_name("object_impedance_live")
    simulator = Simulator(exp.diagram)
    context = simulator.get_mutable_context()
    exp.initialize(context)
    frame_camera(meshcat, exp, context)
    simulator.set_target_realtime_rate(realtime_rate)
    return LiveView(exp, simulator, meshcat, joints, pose)


def _task_rows(scenario: Scenario) -> np.ndarray:

    return task_selection(scenario.task, scenario.selection_matrix or None).S


class _StopOnSigint:
    """While active, the first Ctrl-C (SIGINT) only sets `requested` (the run stops after
    the current chunk and writes its results); a second one raises KeyboardInterrupt."""

    def __init__(self, stream):
        self.requested = False
        self._stream = stream
        self._previous = None

    def _handler(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print("\nCtrl-C: stopping; writing the results of the run so far "
              "(Ctrl-C again to abort)", file=self._stream, flush=True)

    def __enter__(self):
        try:
            self._previous = signal.signal(signal.SIGINT, self._handler)
        except ValueError:  # not the main thread: KeyboardInterrupt is caught instead
            self._previous = None
        return self

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
        return False


def run_live(live: LiveView, name: str = "", duration_s: float | None = None,
             stream=None, report_period_s: float = 2.0) -> RunResult:
    """Runs the live view until Ctrl-C (or `duration_s` of simulated time, or a diverged
    state), printing the real-time factor every `report_period_s` of wall time, and
    returns the run so far as a RunResult (logs and summary, as `simulate` does; the
    summary's ``live`` entry says how it ran and how it ended)."""
    exp, sim, meshcat = live.experiment, live.simulator, live.meshcat
    stream = stream or sys.stderr
    context = sim.get_mutable_context()
    meshcat.StartRecording(frames_per_second=30.0, set_visualizations_while_recording=True)
    diverged, reason, stopped_by = False, "", "duration"
    wall0 = time.perf_counter()
    last_wall, last_t, k = wall0, 0.0, 0
    with _StopOnSigint(stream) as stop:
        try:
            sim.Initialize()
            while True:
                if stop.requested:
                    stopped_by = "ctrl-c"
                    break
                k += 1
                t = k * CHUNK_S
                if duration_s is not None and t >= duration_s - 1e-12:
                    t = float(duration_s)
                sim.AdvanceTo(t)
                state = exp.world.plant.GetPositionsAndVelocities(
                    exp.world.plant.GetMyContextFromRoot(context))
                if not np.all(np.isfinite(state)) or np.max(np.abs(state)) > 1e6:
                    diverged = True
                    reason = f"plant state non-finite or above 1e6 at t = {t:.3f} s"
                    break
                now = time.perf_counter()
                if now - last_wall >= report_period_s:
                    print(f"  live: sim {t:8.2f} s  wall {now - wall0:8.1f} s  real-time "
                          f"factor {(t - last_t) / (now - last_wall):5.2f} (last "
                          f"{now - last_wall:.0f} s), {t / (now - wall0):5.2f} overall",
                          file=stream, flush=True)
                    last_wall, last_t = now, t
                if duration_s is not None and t >= duration_s:
                    break
        except KeyboardInterrupt:
            stopped_by = "ctrl-c"
        except (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
            diverged = True
            reason = (f"simulation stopped at t = {context.get_time():.4f} s: "
                      f"{type(e).__name__}: {e}")
    wall = time.perf_counter() - wall0
    meshcat.StopRecording()
    meshcat.PublishRecording()
    t_end = context.get_time()
    print(f"  live: stopped ({stopped_by if not diverged else 'diverged'}) at sim {t_end:.2f} s"
          f" after {wall:.1f} s: real-time factor {t_end / wall if wall > 0 else 0:.2f}",
          file=stream, flush=True)
    # The final slider targets are the run's targets (summary joint_targets_deg, errors).
    exp.q_target = live.joint_sliders.value(live.joint_sliders.slider_values())
    result = finish_run(exp, context, name, wall, diverged, reason)
    summary, log = result.summary, result.log
    summary["live"] = {
        "controller_stack": exp.scenario.controller_stack,
        "target_realtime_rate": sim.get_target_realtime_rate(),
        "realtime_factor": t_end / wall if wall > 0 else None,
        "stopped_by": "diverged" if diverged else stopped_by,
        "log_period_s": exp.scenario.output.log_period_s,
        "final_slider_values": dict(
            zip(live.joint_sliders.slider_names + live.pose_sliders.slider_names,
                np.concatenate([live.joint_sliders.slider_values(),
                                live.pose_sliders.slider_values()]).tolist())),
    }
    return RunResult(exp, log, summary)


def main_live(scenario: Scenario, name: str, out_dir, host: str = "localhost",
              port: int | None = None, duration_s: float | None = None,
              stream=None) -> int:
    """`run_experiment.py --meshcat`: the live view of one scenario until Ctrl-C, then its
    results in `out_dir`. Returns the exit status (0 done, 1 diverged)."""
    stream = stream or sys.stderr
    meshcat = make_meshcat(host, port)
    print(f"{name}: {scenario.description}", file=stream)
    print(f"live view: open {meshcat.web_url()} in a browser; sliders under 'Open Controls'.\n"
          f"  controller_stack: fused (unthrottled about 4 x real time here; the modular "
          f"stack about 1.4 x, too little margin on a shared machine with a browser "
          f"drawing), at real time; Ctrl-C ends the run and writes {out_dir}",
          file=stream, flush=True)
    live = build_live(scenario, meshcat, realtime_rate=1.0)
    result = run_live(live, name=name, duration_s=duration_s, stream=stream)
    meshcat.DeleteAddedControls()  # the sliders would not work in the static replay
    write_results(result, out_dir, replay_html=meshcat.StaticHtml(),
                  figures=scenario.output.figures)
    print(f"  -> {result.out_dir}", file=stream)
    if result.summary["diverged"]:
        print(f"  diverged: {result.summary['diverged_reason']}", file=stream)
        return 1
    return 0
