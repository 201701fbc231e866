"""End to end (docs/getting-started.md "What a run produces"): every shipped scenario runs briefly and writes
a complete folder."""

import json
import subprocess
import sys

import numpy as np
import pytest

from diagrams.scenario.fields import scenario_names, shipped_scenario_files
from diagrams.results.metrics import settling_time
from diagrams.apps.run import LOG_KEYS_DOC
from scripts import run_experiment

SUMMARY_KEYS = {
    "scenario", "task", "grasp", "sim_time_s", "wall_time_s", "joints_final_deg",
    "joint_targets_deg", "object_position_drift_max_m", "object_rotation_final_deg",
    "interaction_force_final_N", "interaction_force_target_N",
    "interaction_force_settling_s", "internal_force_other_max_N", "diverged",
}


@pytest.mark.parametrize("name", [n for f in shipped_scenario_files() for n in scenario_names(f)])
def test_every_scenario_runs_and_writes_its_folder(tmp_path, name):
    status = run_experiment.main(["--scenario", name, "--duration", "0.05", "--out",
                                  str(tmp_path), "--no-replay", "--no-progress"])
    assert status == 0
    folder = tmp_path / name
    for f in ["fig3_object_pose.png", "fig4_joint_angles.png", "fig5_interaction_force.png",
              "log.npz", "diagram.dot", "summary.json"]:
        assert (folder / f).is_file(), f
    summary = json.loads((folder / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    # every key it holds is declared (diagrams/results/summary_keys.py: the reference)
    from diagrams.results.summary_keys import undeclared

    assert undeclared(summary) == [], name
    assert summary["scenario"] == name
    assert summary["sim_time_s"] == pytest.approx(0.05, abs=1e-3)
    assert not summary["diverged"]
    # The paper's 14 arm joints, 4 per finger, 7 per Panda arm (fingers locked).
    n_joints = {"two_hands": 14, "three_fingers": 12, "panda_pair": 14}[summary["grasp"]]
    assert len(summary["joints_final_deg"]) == n_joints
    log = np.load(folder / "log.npz")
    contact = {"object_contact_wrench_true", "robot_contact_force_true"}
    faults = {"sensor_fault_status", "sensor_fault_action"}
    servo = {"joint_torque_applied"}  # the joint servo's torque, with controller admittance
    # the controller on the wire's (scripts/run_controller.py), never in-process
    wire = {"wire_status", "wire_tick_times_s", "wire_status_arrival_s", "wire_status_sent_s",
            "wire_command_published_s"}
    assert not wire & set(log.files)
    assert (set(LOG_KEYS_DOC) - {"internal_wrench_other"} - contact - faults - servo - wire
            <= set(log.files))
    assert ("joint_torque_applied" in log.files) == (summary.get("controller") == "admittance")
    assert (faults <= set(log.files)) == ("sensor_fault_ticks" in summary)
    # The true contact wrench is logged exactly when the scenario has an environment.
    assert (contact <= set(log.files)) == ("contact_force_final_N" in summary)
    assert all(log[k].shape[0] == log["t"].shape[0] for k in log.files)
    # No partial folders are left behind.
    assert [p.name for p in tmp_path.iterdir()] == [name]
    if "push" in name or name.startswith("reference_step"):
        assert (folder / "fig_response.png").is_file()


def test_replay_and_diagram_export(tmp_path):
    status = run_experiment.main(["--scenario", "paper_position_only", "--duration", "0.02",
                                  "--out", str(tmp_path), "--no-progress"])
    assert status == 0
    html = (tmp_path / "paper_position_only" / "replay.html").read_text()
    assert html.startswith("<") and "meshcat" in html.lower()
    dot = (tmp_path / "paper_position_only" / "diagram.dot").read_text()
    for system in ["controller", "hand_wrench_sensor", "object_state_estimator",
                   "wrench_estimator", "interaction_force_pi", "arm_kinematics", "plant"]:
        assert system in dot


def test_help_lists_the_flags():
    out = subprocess.run([sys.executable, "scripts/run_experiment.py", "--help"],
                         capture_output=True, text=True, check=True).stdout
    for flag in ["--scenario", "--config", "--out", "--duration", "--no-replay"]:
        assert flag in out


def test_settling_time():
    t = np.linspace(0, 1, 101)
    y = 20 * (1 - np.exp(-t / 0.1))
    # |y - 20| <= 0.4 once exp(-t/0.1) <= 0.02: t >= 0.1 ln 50 = 0.391
    assert settling_time(t, y, 20.0) == pytest.approx(0.40, abs=0.011)
    assert np.isnan(settling_time(t, 0 * t, 20.0))
