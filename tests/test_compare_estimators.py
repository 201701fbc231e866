"""scripts/compare_estimators.py's scoring and its writing of the docs (the runs themselves
are the scenarios', tested elsewhere)."""

import json
import math
import types

import numpy as np
import pytest

from diagrams.apps import compare_estimators as CE


def _quat_z(angle):
    return np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


def test_the_rms_errors_are_those_of_known_offsets_from_the_truth():
    t = np.arange(0.0, 1.0, 0.01)
    k = len(t)
    rng = np.random.default_rng(0)
    p = rng.normal(size=(k, 3)) * 0.1
    v, w = rng.normal(size=(k, 3)), rng.normal(size=(k, 3))
    true = np.hstack([np.tile(_quat_z(0.3), (k, 1)), p, w, v])  # [q; p; w; v]
    # offsets of known size: 2 mm along a fixed direction, 4 deg about z, 5 mm/s, ...
    u = np.array([0.6, 0.0, 0.8])
    pose = np.hstack([p + 2e-3 * u, np.tile(_quat_z(0.3 + math.radians(4.0)), (k, 1))])
    ydot = np.hstack([v + 5e-3 * u, w + math.radians(3.0) * u])
    F_true = rng.normal(size=(k, 6))
    F = F_true + np.concatenate([0.7 * u, 0.02 * u])
    log = {"t": t, "object_state_true": true, "object_pose_estimated": pose,
           "object_velocity_estimated": ydot, "object_external_wrench_estimated": F,
           "object_contact_wrench_true": F_true}
    e = CE.estimation_errors(types.SimpleNamespace(external_wrench=None), log)
    assert e["position_mm"] == pytest.approx(2.0, rel=1e-9)
    assert e["rotation_deg"] == pytest.approx(4.0, rel=1e-7)
    assert e["velocity_mm_s"] == pytest.approx(5.0, rel=1e-9)
    assert e["angular_velocity_deg_s"] == pytest.approx(3.0, rel=1e-9)
    assert e["force_N"] == pytest.approx(0.7, rel=1e-9)
    assert e["moment_N_m"] == pytest.approx(0.02, rel=1e-9)


def _result():
    errors = {k: 1.0 for k in ("position_mm", "rotation_deg", "velocity_mm_s",
                               "angular_velocity_deg_s", "force_N", "moment_N_m")}
    return {"command": "python scripts/compare_estimators.py --out DIR --sweep-runs 3",
            "errors": {"paper_position_only|sweep|fit": errors,
                       "paper_position_only|sweep|ekf": {k: 0.25 for k in errors}},
            "ratios_at_sweep_noise": {"paper_position_only": {k: 4.0 for k in errors}},
            "closed_loop": {}, "series": {},
            "sweep": {"paper_position_only|ekf": {"runs": 3, "stable": 2,
                                                  "diverged": {"1": "ObjectFilterDiverged"}}},
            "tick_cost": {"tick_fit_us": 20.0, "tick_ekf_us": 35.0, "filter_step_us": 15.0},
            "wall_time_s": 120.0}


def test_the_docs_get_the_tables_between_their_markers_and_nothing_else(tmp_path):
    page = tmp_path / "page.md"
    head, tail = "# Page\n\nhand-written before\n\n", "\n\nhand-written after\n"
    page.write_text(head + CE.DOCS_BEGIN + "\nold tables\n" + CE.DOCS_END + tail)
    fig = tmp_path / "fig.png"
    fig.write_bytes(b"not really a png")
    to = tmp_path / "images" / "fig_compare_estimators.png"
    to.parent.mkdir()
    CE.write_docs(_result(), fig, page=page, figure_to=to)
    text = page.read_text()
    assert text.startswith(head + CE.DOCS_BEGIN) and text.endswith(CE.DOCS_END + tail)
    assert "old tables" not in text
    assert "### Estimation errors" in text and "2 of 3 (the others: filter gate)" in text
    assert "--sweep-runs 3" in text and "2 min" in text
    assert to.read_bytes() == b"not really a png"
    # again: the same page (the markers stay, one pair)
    CE.write_docs(_result(), fig, page=page, figure_to=to)
    assert page.read_text() == text
    assert not list(tmp_path.rglob("*.tmp"))


def test_a_page_without_its_markers_is_refused_and_left_as_it_was(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("no markers here\n")
    fig = tmp_path / "fig.png"
    fig.write_bytes(b"x")
    with pytest.raises(SystemExit, match="expected one"):
        CE.write_docs(_result(), fig, page=page, figure_to=tmp_path / "out.png")
    assert page.read_text() == "no markers here\n"
    assert not (tmp_path / "out.png").exists()


def test_render_writes_the_tables_and_figure_again_from_a_json(tmp_path, capsys):
    src = tmp_path / "earlier.json"
    src.write_text(json.dumps(_result()))
    out = tmp_path / "out"
    assert CE.main(["--out", str(out), "--render", str(src)]) == 0
    assert json.loads((out / "compare_estimators.json").read_text()) == _result()
    assert "| paper_position_only | ekf | 2 of 3" in (out / "compare_estimators.md").read_text()
    assert (out / "fig_compare_estimators.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_negative_sweep_count_is_refused_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        CE.main(["--out", str(tmp_path), "--sweep-runs", "-1"])
    assert e.value.code == 2
    assert "--sweep-runs -1: expected a count >= 0" in capsys.readouterr().err
