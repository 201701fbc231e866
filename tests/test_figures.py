"""Figures and what they compare with (docs/getting-started.md "What a run produces").

- the closed forms of eqs. (1) and (23) for a push of finite length (a pulse: two steps)
  against an independent numerical solution of the ODE, and against a real run;
- every output file gets the mode open() would give (mkstemp's 0600 was one bug);
- scripts/plot_run.py redraws a folder's figures from log.npz and summary.json alone, with
  the run's own code, and refuses a folder that is not a run's with exit status 2.
"""

import contextlib
import json
import os
import pathlib
import shutil
import stat

import numpy as np
import pytest
from PIL import Image
from scipy.integrate import solve_ivp

from diagrams.results.figures import FIGURES, RunData, load_run, make_all

# A push on a free object: every figure but the contact one (no environment).
FREE_OBJECT_FIGURES = [f for f in FIGURES if f != "fig_contact.png"]
from diagrams.files import atomic_path, current_umask, write_text_atomic
from diagrams.results.response import second_order_response, second_order_step, signed_peak

PUSH_N, T0, DUR = -5.0, 0.5, 1.5  # a push of -5 N along z from 0.5 s for 1.5 s
PUSH_YAML = f"""
finite_push:
  description: "{PUSH_N:g} N push along z from {T0:g} s for {DUR:g} s, position-only task"
  duration_s: 2.6
  joint_targets_deg: {{}}
  external_wrench:
    start_time_s: {T0}
    duration_s: {DUR}
    wrench: [0.0, 0.0, {PUSH_N}, 0.0, 0.0, 0.0]
    frame: world
  output: {{replay: false}}
"""


@contextlib.contextmanager
def umask(mask):
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def ode_response(t, M, B, K, force, t0, duration):
    """M x'' + B x' + K x = force on [t0, t0 + duration), from rest: solve_ivp, independent of
    diagrams/results/response.py's eigen-decomposition."""
    def rhs(tau, z):
        f = force if t0 <= tau < t0 + duration else 0.0
        return [z[1], (f - B * z[1] - K * z[0]) / M]

    edges = sorted({0.0, t0, min(t0 + duration, t[-1]), t[-1]})
    out = np.zeros(len(t))
    z = [0.0, 0.0]
    for a, b in zip(edges[:-1], edges[1:]):  # integrate piecewise across the force's jumps
        sel = (t >= a) & (t <= b)
        sol = solve_ivp(rhs, (a, b), z, t_eval=t[sel], rtol=1e-10, atol=1e-13,
                        max_step=1e-3, first_step=1e-6)
        out[sel] = sol.y[0]
        z = solve_ivp(rhs, (a, b), z, rtol=1e-10, atol=1e-13, max_step=1e-3).y[:, -1]
    return out


@pytest.mark.parametrize("M,B,K", [(3.0, 30.0, 200.0), (1.0, 30.0, 200.0), (1.0, 2.0, 200.0)])
def test_pulse_closed_form_matches_the_ode(M, B, K):
    t = np.linspace(0.0, 3.0, 3001)
    amp = PUSH_N / K
    x = second_order_response(t, M, B, K, amp, T0, DUR)
    ref = ode_response(t, M, B, K, PUSH_N, T0, DUR)
    assert np.max(np.abs(x - ref)) < 1e-7
    # a pulse is the difference of two steps, and returns to rest
    assert np.allclose(x, second_order_step(t - T0, M, B, K, amp)
                       - second_order_step(t - T0 - DUR, M, B, K, amp))
    assert np.all(x[t < T0] == 0.0)
    # an infinite duration is the step, which stays at the offset
    step = second_order_response(t, M, B, K, amp, T0)
    assert np.max(np.abs(step - ode_response(t, M, B, K, PUSH_N, T0, np.inf))) < 1e-7
    assert step[-1] == pytest.approx(amp, rel=0.1)


def test_peaks_keep_their_sign():
    assert signed_peak([0.0, -0.03, -0.025, 0.01]) == (-0.03, 1)
    assert signed_peak([0.0, 0.02, -0.01]) == (0.02, 1)
    assert signed_peak([]) == (None, None)


@pytest.mark.parametrize("mask,mode", [(0o022, 0o644), (0o027, 0o640), (0o002, 0o664)])
def test_atomic_writes_get_the_mode_open_would_give(tmp_path, mask, mode):
    with umask(mask):
        assert current_umask() == mask
        write_text_atomic(tmp_path / "a.json", "{}")
        with atomic_path(tmp_path / "b.png") as tmp:
            pathlib.Path(tmp).write_bytes(b"x")
        with open(tmp_path / "c.txt", "w") as f:  # what a plain open() gives
            f.write("x")
    for name in ["a.json", "b.png", "c.txt"]:
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == mode, name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.png", "c.txt"]


@pytest.fixture(scope="module")
def push_run(tmp_path_factory):
    """A short real run of a finite push, written by the normal run path (umask 022)."""
    from diagrams.apps.run import simulate, write_results
    from diagrams.world.validation import load_runs

    root = tmp_path_factory.mktemp("push")
    (root / "push.yaml").write_text(PUSH_YAML)
    ((name, sc),) = load_runs(root / "push.yaml", ["finite_push"])
    result = simulate(sc, name=name, progress=False)
    with umask(0o022):
        folder = write_results(result, root / "results" / name)
    return result, folder


def test_finite_push_follows_the_pulse_response_of_eq23(push_run):
    result, folder = push_run
    summary = json.loads((folder / "summary.json").read_text())
    (resp,) = summary["response"]
    assert resp["axis"] == "z" and resp["excitation"] == "push"
    assert resp["start_time_s"] == T0 and resp["duration_s"] == DUR
    amp = PUSH_N / resp["K_o_N_per_m"]
    assert resp["amplitude_m"] == pytest.approx(amp)
    # the peak keeps its sign: a push along -z moves the object down
    assert resp["peak_m"] < 0 and resp["eq1_peak_m"] < 0 and resp["eq23_peak_m"] < 0
    assert resp["peak_m"] == pytest.approx(resp["eq23_peak_m"], rel=0.03)
    assert resp["peak_time_s"] == pytest.approx(resp["eq23_peak_time_s"], abs=0.02)
    # after the push the object returns (0.6 s after release: the (23) overshoot, +1.6 mm),
    # as the pulse closed form does; a step would have stayed at -25 mm
    assert abs(resp["final_m"]) < 0.1 * abs(amp)
    assert resp["final_m"] == pytest.approx(resp["eq23_final_m"], abs=3e-4)
    assert resp["rms_vs_eq23_m"] < 3e-4
    assert resp["rms_vs_eq1_m"] > 3 * resp["rms_vs_eq23_m"]
    # against the independent ODE solution with M_o + m, on the logged samples
    log = result.log
    t = log["t"]
    i0 = int(np.searchsorted(t, T0))
    y = log["object_pose_estimated"][:, 2] - log["object_pose_estimated"][i0, 2]
    M = resp["M_o_kg"] + resp["eq23_added_mass_kg"]
    ref = ode_response(t, M, resp["B_o_N_s_per_m"], resp["K_o_N_per_m"], PUSH_N, T0, DUR)
    assert np.sqrt(np.mean((y[i0:] - ref[i0:]) ** 2)) < 3e-4
    step = ode_response(t, M, resp["B_o_N_s_per_m"], resp["K_o_N_per_m"], PUSH_N, T0, np.inf)
    assert np.sqrt(np.mean((y[i0:] - step[i0:]) ** 2)) > 10 * resp["rms_vs_eq23_m"]
    assert (folder / "fig_response.png").is_file()


def test_every_output_of_a_run_is_0644(push_run):
    _, folder = push_run
    assert stat.S_IMODE(folder.stat().st_mode) == 0o755
    files = list(folder.iterdir())
    assert {"summary.json", "log.npz", "fig4_joint_angles.png"} <= {p.name for p in files}
    for p in files:
        assert stat.S_IMODE(p.stat().st_mode) == 0o644, p.name


def test_the_overlaid_fig4_is_0644(push_run, tmp_path):
    # report.py rewrites paper_position_only's Fig. 4 (with the full-pose overlay) through
    # atomic_path: the file that was 0600
    from diagrams.results.figures import fig_joint_angles

    result, _ = push_run
    with umask(0o022):
        with atomic_path(tmp_path / "fig4_joint_angles.png") as tmp:
            fig_joint_angles(result, tmp, result)
    assert stat.S_IMODE((tmp_path / "fig4_joint_angles.png").stat().st_mode) == 0o644


def test_plot_run_redraws_the_figures_from_the_folder(push_run, tmp_path, capsys):
    from scripts import plot_run

    _, folder = push_run
    run_dir = tmp_path / "finite_push"
    shutil.copytree(folder, run_dir)
    before = {p.name: p.read_bytes() for p in run_dir.glob("*.png")}
    assert set(before) == set(FREE_OBJECT_FIGURES)
    for p in run_dir.glob("*.png"):
        p.unlink()
    with umask(0o022):
        assert plot_run.main([str(run_dir)]) == 0
    after = {p.name: p.read_bytes() for p in run_dir.glob("*.png")}
    assert set(after) == set(before)
    for name, data in after.items():
        old = Image.open(folder / name)
        new = Image.open(run_dir / name)
        assert new.size == old.size, name
        assert 0.9 < len(data) / len(before[name]) < 1.1, name
        # the same code draws them from the same numbers: the same bytes
        assert data == before[name], name
        assert stat.S_IMODE((run_dir / name).stat().st_mode) == 0o644
    assert str(run_dir / "fig_response.png") in capsys.readouterr().out
    # no temporary files are left behind
    assert not [p for p in run_dir.iterdir() if p.name.startswith(".")]


def test_plot_run_overlays_the_full_pose_sibling(push_run, tmp_path):
    from scripts import plot_run

    _, folder = push_run
    for name in ["paper_position_only", "paper_full_pose"]:
        shutil.copytree(folder, tmp_path / name, ignore=shutil.ignore_patterns("*.png"))
    assert plot_run.main([str(tmp_path / "paper_position_only")]) == 0
    with_overlay = (tmp_path / "paper_position_only" / "fig4_joint_angles.png").read_bytes()
    assert plot_run.main([str(tmp_path / "paper_position_only"), "--no-compare"]) == 0
    plain = (tmp_path / "paper_position_only" / "fig4_joint_angles.png").read_bytes()
    assert with_overlay != plain
    assert plain == (folder / "fig4_joint_angles.png").read_bytes()


def test_figures_from_a_run_result_and_from_its_folder_agree(push_run, tmp_path):
    result, folder = push_run
    loaded = load_run(folder)
    assert isinstance(loaded, RunData)
    assert set(loaded.log) == set(result.log)
    written = make_all(loaded, tmp_path)
    assert [p.name for p in written] == FREE_OBJECT_FIGURES
    for p in written:
        assert p.read_bytes() == (folder / p.name).read_bytes(), p.name


def test_plot_run_refuses_a_folder_that_is_not_a_run(push_run, tmp_path, capsys):
    from scripts import plot_run

    assert plot_run.main([str(tmp_path / "missing")]) == 2
    assert "not a folder" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert plot_run.main([str(empty)]) == 2
    err = capsys.readouterr().err
    assert "log.npz" in err and "summary.json" in err and "Traceback" not in err
    _, folder = push_run
    broken = tmp_path / "broken"
    shutil.copytree(folder, broken, ignore=shutil.ignore_patterns("*.png"))
    (broken / "summary.json").write_text("{not json")
    assert plot_run.main([str(broken)]) == 2
    assert "summary.json" in capsys.readouterr().err
    assert not list(broken.glob("*.png"))
    # --compare naming a bad folder is bad input too
    ok = tmp_path / "ok"
    shutil.copytree(folder, ok, ignore=shutil.ignore_patterns("*.png"))
    assert plot_run.main([str(ok), "--compare", str(empty)]) == 2
    assert not list(ok.glob("*.png"))
