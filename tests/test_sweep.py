"""The robustness sweep on a local Dask cluster (docs/faults.md "Robustness"): results per run,
atomic, written once, resumable; the fused and modular stacks give the same rows. The sweep
on a cluster of separate processes, with a worker and the client killed:
tests/test_sweep_cluster.py."""

import json

import pytest

from diagrams.scenario.fields import SCENARIOS_FILE
from diagrams.apps.sweep import (EXECUTION_KEYS, SweepError, draw_variant, run_sweep, run_variant,
                            write_once)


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
        # each run file points at the resolved scenario it ran: the variant applied
        from diagrams.world.validation import load_runs
        [(name, sc)] = load_runs(config=out / "runs" / row["scenario_file"])
        assert name == f"sweep_{i:04d}" and sc.duration_s == 0.05
        assert sc.sensor_noise.seed == row["noise_seed"]
        assert sc.external_wrench.wrench[:3] == row["push_N"]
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
    summary = json.loads((out / "sweep_summary.json").read_text())
    assert summary["benchmark"]["runs"] == 1 and summary["benchmark"]["runs_per_hour"] > 0
    assert rows[0]["controller_stack"] == "fused"  # the default
    # A half-written run (as a writer without atomic writes would leave it) and a killed
    # writer's temporary file: resume recomputes the one and removes the other.
    (out / "runs" / "run_0002.json").write_text(before[: len(before) // 2])
    (out / "runs" / ".run_0001.abc.json").write_text("{")
    rows, executed = run_sweep(text, "paper_position_only", 3, 0, 0.05, out, workers=1,
                               resume=True, log=lambda *a: None)
    assert executed == 1 and rows[2]["index"] == 2
    assert sorted(p.name for p in (out / "runs").iterdir()) == sorted(
        [f"run_{i:04d}.json" for i in range(3)] + [f"run_{i:04d}.scenario.yaml"
                                                  for i in range(3)])
    # Another sweep's settings are refused, not mixed in.
    for other in [dict(seed=1), dict(duration=0.1), dict(controller_stack="modular")]:
        args = dict(seed=0, duration=0.05) | other
        with pytest.raises(SweepError, match="another"):
            run_sweep(text, "paper_position_only", 3, args["seed"], args["duration"], out,
                      resume=True, log=lambda *a: None,
                      controller_stack=other.get("controller_stack", "fused"))
    # Its variants are checked too, should sweep_config.json be gone.
    (out / "sweep_config.json").unlink()
    with pytest.raises(SweepError, match="another sweep"):
        run_sweep(text, "paper_position_only", 3, 1, 0.05, out, resume=True,
                  log=lambda *a: None)


def test_a_run_is_written_once(tmp_path):
    path = tmp_path / "run_0000.json"
    assert write_once(path, '{"a": 1}')
    assert not write_once(path, '{"a": 2}')  # a rerun task's row does not replace it
    assert path.read_text() == '{"a": 1}'
    assert [p.name for p in tmp_path.iterdir()] == ["run_0000.json"]


def test_the_fused_and_modular_stacks_give_the_same_row():
    text = SCENARIOS_FILE.read_text()
    v = draw_variant(0, 1)
    fused = run_variant(text, "paper_position_only", v, 0.2, "fused")
    modular = run_variant(text, "paper_position_only", v, 0.2, "modular")
    assert fused.keys() == modular.keys()
    for k in set(fused) - set(EXECUTION_KEYS) - {"controller_stack"}:
        a, b = fused[k], modular[k]
        if isinstance(a, float) or isinstance(a, list):
            assert a == pytest.approx(b, rel=1e-9, abs=1e-12), k
        else:
            assert a == b, k


def test_a_failing_run_is_reported_after_the_others(tmp_path, monkeypatch):
    from dask.distributed import LocalCluster

    import diagrams.apps.sweep as sweep

    real = sweep.run_variant

    def flaky(yaml, name, v, duration, stack):
        if v["index"] == 1:
            raise RuntimeError("boom")
        return real(yaml, name, v, duration, stack)

    monkeypatch.setattr(sweep, "run_variant", flaky)  # a thread worker resolves it here
    text, out = SCENARIOS_FILE.read_text(), tmp_path / "sweep"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster:
        with pytest.raises(sweep.RunsFailed, match=r"1 of 3 runs failed \(\[1\]; run 1: "
                                                   r"RuntimeError: boom\)"):
            run_sweep(text, "paper_position_only", 3, 0, 0.05, out,
                      scheduler=cluster.scheduler_address, log=lambda *a: None)
        assert sorted(p.name for p in (out / "runs").iterdir()) == [
            "run_0000.json", "run_0000.scenario.yaml", "run_0002.json",
            "run_0002.scenario.yaml"]
        monkeypatch.setattr(sweep, "run_variant", real)
        rows, executed = run_sweep(text, "paper_position_only", 3, 0, 0.05, out,
                                   scheduler=cluster.scheduler_address, resume=True,
                                   log=lambda *a: None)
    assert executed == 1 and [r["index"] for r in rows] == [0, 1, 2]
