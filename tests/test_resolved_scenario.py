"""Every run folder writes the resolved scenario it ran (scenario.yaml), and that file
reproduces the run: `run_experiment.py --config <run>/scenario.yaml` gives the same
summary.json to 1e-9 (wall time aside)."""

import json

import numpy as np
import pytest

from diagrams.world.validation import load_runs
from scripts import run_experiment

WALL_KEYS = {"wall_time_s", "realtime_factor"}


def _close(a, b, path=""):
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            if k not in WALL_KEYS:
                _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert b == pytest.approx(a, rel=1e-9, abs=1e-12), path
    else:
        assert a == b, path


# A push (a pulse of finite length), the Panda pair (a robot description from a registry
# package, expanded into the file) with a table (an environment), and sensor faults.
@pytest.mark.parametrize("name, duration", [("push_position_only", "0.7"),
                                            ("panda_press_force", "0.3"),
                                            ("paper_sensor_dropout", "0.3")])
def test_the_run_folders_scenario_reproduces_the_run(tmp_path, name, duration):
    first, second = tmp_path / "first", tmp_path / "second"
    assert run_experiment.main(["--scenario", name, "--duration", duration, "--out",
                                str(first), "--no-replay", "--no-progress"]) == 0
    resolved = first / name / "scenario.yaml"
    text = resolved.read_text()
    assert "robot:" in text and "environment:" in text and "models:" in text
    [(again_name, sc)] = load_runs(config=resolved)
    assert again_name == name and sc.robot is not None
    assert run_experiment.main(["--config", str(resolved), "--out", str(second),
                                "--no-replay", "--no-progress"]) == 0
    a = json.loads((first / name / "summary.json").read_text())
    b = json.loads((second / name / "summary.json").read_text())
    _close(a, b)
    la, lb = np.load(first / name / "log.npz"), np.load(second / name / "log.npz")
    for key in la.files:
        np.testing.assert_array_equal(la[key], lb[key], err_msg=key)
    # and the file is the same when written again from the reloaded scenario
    assert (second / name / "scenario.yaml").read_text() == text
