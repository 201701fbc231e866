"""The robustness sweep on a local Dask cluster (README "Robustness"): results per run,
atomic, resumable."""

import json

import pytest

from diagrams.scenario import SCENARIOS_FILE
from diagrams.sweep import draw_variant, run_sweep


def test_variants_are_seeded_and_within_the_stated_ranges():
    assert draw_variant(3, 7) == draw_variant(3, 7)
    assert draw_variant(3, 7) != draw_variant(3, 8)
    for i in range(50):
        v = draw_variant(0, i)
        assert 0.5 <= v["mass_factor"] <= 1.5
        assert 0.5 <= v["stiffness_factor"] <= 2.0
        assert 0.8 <= v["believed_mass_factor"] <= 1.2
        assert sum(x * x for x in v["push_N"]) ** 0.5 <= 10.0


def test_small_sweep_and_resume(tmp_path):
    text = SCENARIOS_FILE.read_text()
    out = tmp_path / "sweep"
    rows, executed = run_sweep(text, "paper_position_only", 3, 0, 0.05, out, workers=2,
                               log=lambda *a: None)
    assert executed == 3 and len(rows) == 3
    for i in range(3):
        row = json.loads((out / "runs" / f"run_{i:04d}.json").read_text())
        assert row["index"] == i and "stable" in row and "object_drift_max_m" in row
    summary = json.loads((out / "sweep_summary.json").read_text())
    assert summary["runs"] == 3 and summary["stable"] + summary["diverged"] == 3
    assert (out / "sweep.csv").read_text().count("\n") == 4
    assert (out / "fig_sweep.png").is_file()
    # Nothing left half-written.
    assert not [p for p in out.rglob(".*") if p.is_file()]
    # A rerun without --resume refuses to overwrite; with it, only missing runs execute.
    with pytest.raises(FileExistsError):
        run_sweep(text, "paper_position_only", 3, 0, 0.05, out, workers=1, log=lambda *a: None)
    before = (out / "runs" / "run_0000.json").read_text()
    (out / "runs" / "run_0001.json").unlink()
    rows, executed = run_sweep(text, "paper_position_only", 3, 0, 0.05, out, workers=1,
                               resume=True, log=lambda *a: None)
    assert executed == 1 and len(rows) == 3
    assert (out / "runs" / "run_0000.json").read_text() == before
