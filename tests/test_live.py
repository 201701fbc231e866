"""The live view (diagrams/apps/live.py, `run_experiment.py --meshcat`), headless: the diagram
with slider-driven references, sliders changing the reference ports, Ctrl-C still writing
the results, and the command line's checks. Nothing here needs a browser."""

import json
import signal

import numpy as np
import pytest
from pydrake.systems.framework import EventStatus

from diagrams.apps import cli
from diagrams.apps import live
from diagrams.apps.live import JointTargetSliders, ObjectPoseSliders, build_live, make_meshcat
from diagrams.world.validation import load_runs


@pytest.fixture(scope="module")
def scenario():
    return load_runs(names=["paper_position_only"])[0][1]


@pytest.fixture(scope="module")
def meshcat():
    return make_meshcat()


@pytest.fixture
def fresh(meshcat):
    """The shared Meshcat without the sliders of a previous test."""
    meshcat.DeleteAddedControls()
    meshcat.Delete()
    return meshcat


def test_meshcat_binds_to_localhost_by_default(meshcat):
    assert meshcat.web_url().startswith("http://localhost:")


def test_live_diagram_feeds_the_controller_from_sliders(scenario, fresh):
    view = build_live(scenario, fresh, realtime_rate=0.0)
    exp = view.experiment
    names = {s.get_name() for s in exp.diagram.GetSystems()}
    assert {"joint_target_sliders", "object_pose_sliders",
            "object_impedance_controller"} <= names
    # no step source of the scenario's: the sliders are the references
    assert isinstance(exp.systems["joint_position_desired"], JointTargetSliders)
    assert isinstance(exp.systems["object_pose_desired"], ObjectPoseSliders)
    assert exp.scenario.controller_stack == "fused"
    assert exp.reference_inputs == {}
    # the controller's reference inputs are wired to the sliders' outputs
    connections = exp.diagram.connection_map()
    stack = exp.systems["object_impedance_controller"]
    for port, source in [(stack.joint_position_desired_input, view.joint_sliders),
                         (stack.object_pose_desired_input, view.pose_sliders)]:
        assert connections[(stack, port.get_index())][0] is source
    # one slider per commanded joint, and x, y, z for a position-only task
    assert view.joint_sliders.slider_names == ["q1 target (deg)", "q9 target (deg)"]
    assert view.pose_sliders.slider_names == ["object x (m)", "object y (m)", "object z (m)"]
    assert fresh.GetSliderValue("q1 target (deg)") == pytest.approx(30.0)
    # the camera is framed and the reference signals are logged like any run's
    assert "set_target" in fresh.StaticHtml()
    assert {"joint_position_desired", "object_pose_desired"} <= set(exp.loggers)


def test_moving_a_slider_changes_the_reference_ports(scenario, fresh):
    view = build_live(scenario, fresh, realtime_rate=0.0)
    exp, sim = view.experiment, view.simulator
    context = sim.get_mutable_context()
    q_port, y_port = exp.ports["joint_position_desired"], exp.ports["object_pose_desired"]

    def value(port):
        return port.Eval(port.get_system().GetMyContextFromRoot(context))

    sim.Initialize()
    sim.AdvanceTo(0.02)
    q1 = exp.joint_names.index("q1")
    assert np.rad2deg(value(q_port)[q1]) == pytest.approx(30.0)
    y0 = value(y_port).copy()
    np.testing.assert_allclose(y0, exp.object_pose0, atol=1e-12)

    fresh.SetSliderValue("q1 target (deg)", 45.0)
    fresh.SetSliderValue("object x (m)", exp.object_pose0[0] + 0.05)
    sim.AdvanceTo(0.05)
    q = value(q_port)
    assert np.rad2deg(q[q1]) == pytest.approx(45.0)
    np.testing.assert_allclose(q[exp.joint_names.index("q9")], np.deg2rad(-10.0))
    y = value(y_port)
    assert y[0] == pytest.approx(y0[0] + 0.05)
    np.testing.assert_allclose(y[1:], y0[1:], atol=1e-12)
    # the controller saw it: the logged q* steps from 30 to 45 deg within the run
    logged = exp.loggers["joint_position_desired"].FindLog(context).data()[q1]
    assert np.rad2deg(logged[0]) == pytest.approx(30.0)
    assert np.rad2deg(logged[-1]) == pytest.approx(45.0)


def test_orientation_sliders_rotate_the_reference(scenario, fresh):
    import copy

    from pydrake.math import RollPitchYaw, RotationMatrix
    from pydrake.common.eigen_geometry import Quaternion

    sc = copy.deepcopy(scenario)
    sc.task = "full_pose"
    view = build_live(sc, fresh, realtime_rate=0.0)
    sliders = view.pose_sliders
    assert sliders.slider_names[3:] == ["object roll (deg)", "object pitch (deg)",
                                        "object yaw (deg)"]
    pose0 = view.experiment.object_pose0
    values = np.concatenate([pose0[:3], [0.0, 0.0, 30.0]])
    pose = sliders.value(values)
    R0 = RotationMatrix(Quaternion(pose0[3:] / np.linalg.norm(pose0[3:])))
    R = RotationMatrix(Quaternion(pose[3:]))
    np.testing.assert_allclose(
        R.matrix(), RollPitchYaw(0, 0, np.deg2rad(30)).ToRotationMatrix().matrix()
        @ R0.matrix(), atol=1e-12)


@pytest.mark.parametrize("interrupt", ["sigint", "keyboard_interrupt"])
def test_ctrl_c_still_writes_the_results(scenario, fresh, tmp_path, monkeypatch, interrupt,
                                         capsys):
    """main_live (what --meshcat runs), interrupted at 0.03 s simulated: by a SIGINT (the
    first Ctrl-C: the run stops after its chunk) or by a KeyboardInterrupt raised inside
    the simulation; either way the folder of the run so far is written."""
    built = build_live
    handler_before = signal.getsignal(signal.SIGINT)

    def build_with_interrupt(sc, meshcat, realtime_rate=1.0, stack="fused"):
        view = built(sc, meshcat, realtime_rate=0.0, stack=stack)
        fired = []

        def monitor(context):
            if context.get_time() >= 0.03 and not fired:
                fired.append(context.get_time())
                if interrupt == "sigint":
                    signal.raise_signal(signal.SIGINT)
                else:
                    raise KeyboardInterrupt
            return EventStatus.Succeeded()

        view.simulator.set_monitor(monitor)
        return view

    monkeypatch.setattr(live, "build_live", build_with_interrupt)
    monkeypatch.setattr(live, "make_meshcat", lambda host, port: fresh)
    out = tmp_path / "paper_position_only_live"
    status = live.main_live(scenario, "paper_position_only", out, duration_s=5.0)
    assert status == 0
    for name in ["log.npz", "summary.json", "replay.html", "diagram.dot",
                 "fig3_object_pose.png"]:
        assert (out / name).exists(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["live"]["stopped_by"] == "ctrl-c"
    assert summary["live"]["controller_stack"] == "fused"
    assert 0.03 <= summary["sim_time_s"] <= 0.1  # stopped right after, not at 5 s
    log = np.load(out / "log.npz")
    assert log["t"][-1] >= 0.02 and {"joint_position_desired", "object_pose_desired"} <= \
        set(log.files)
    assert "Ctrl-C" in capsys.readouterr().err or interrupt == "keyboard_interrupt"
    # the previous SIGINT handler is back
    assert signal.getsignal(signal.SIGINT) is handler_before


def test_cli_meshcat_runs_one_scenario(capsys):
    status = cli.main(["--meshcat", "--scenario", "paper_position_only",
                       "--scenario", "paper_full_pose"])
    assert status == 2
    assert "--meshcat runs one scenario" in capsys.readouterr().err
    args = cli.parse_args(["--meshcat"])
    assert args.meshcat and args.meshcat_host == "localhost" and args.meshcat_port is None


# One shipped scenario of each kind the batch run runs that the live view once refused or
# broke on: sensor faults under each policy (the fused stack had no monitor), Drake's own
# kinematics and bushing calls, the Panda pair, contact with a table, three fingers.
LIVE_KINDS = ["paper_sensor_dropout", "paper_sensor_nan",
              "panda_position_only", "panda_press_force", "three_finger_position_only"]


@pytest.mark.parametrize("name", LIVE_KINDS)
def test_live_view_runs_what_the_batch_run_runs(name, fresh):
    [(_, sc)] = load_runs(names=[name])
    view = build_live(sc, fresh, realtime_rate=0.0)
    result = live.run_live(view, name=name, duration_s=0.05, stream=open("/dev/null", "w"))
    assert result.summary["sim_time_s"] == pytest.approx(0.05) or result.summary["diverged"]
    assert not result.summary["diverged"], result.summary["diverged_reason"]


def test_live_view_runs_drake_kinematics(scenario, fresh):
    import dataclasses

    sc = dataclasses.replace(scenario, kinematics="drake", bushing_model="drake")
    view = build_live(sc, fresh, realtime_rate=0.0)
    assert view.experiment.scenario.controller_stack == "fused"
    result = live.run_live(view, name="drake", duration_s=0.05, stream=open("/dev/null", "w"))
    assert not result.summary["diverged"], result.summary["diverged_reason"]
