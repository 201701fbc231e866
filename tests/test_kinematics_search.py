"""The kinematics search (diagrams/apps/kinematics_search.py): candidate models,
the quasi-static screening's known answers on the shipped arms, its agreement with a real
controller run on one cheap candidate, and the trajectory bookkeeping."""

import math
import pathlib

import numpy as np
import pytest

from diagrams.apps import kinematics_runs as kr
from diagrams.apps import kinematics_search as ks

ROOT = pathlib.Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def sdf_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("kinematics_search")


def _sdf(candidate, folder):
    path = folder / f"{candidate.name}.sdf"
    path.write_text(ks.humanoid_sdf(candidate))
    return path


@pytest.fixture(scope="module")
def shipped_screen(sdf_dir):
    return ks.screen(ks.SHIPPED, _sdf(ks.SHIPPED, sdf_dir))


def test_shipped_candidate_is_the_shipped_model():
    assert ks.humanoid_sdf(ks.SHIPPED) == (ROOT / "models" / "humanoid_two_arm.sdf").read_text()
    assert ks.SHIPPED.q9_axis == "-y"


def test_candidates_enumerate_the_text():
    cands = ks.candidates()
    assert len(cands) == len(set(cands)) == 2 * 4 * 4 * 6 * 2
    assert ks.SHIPPED in cands
    assert all(c.right_axes()[0].tolist() == [1.0, 0.0, 0.0] for c in cands)  # q1 about +x
    # Mirror: x kept, y and z flipped; copy: the same axes.
    m = ks.Candidate(left="mirror").left_axes()
    assert [a.tolist() for a in m[:3]] == [[1, 0, 0], [0, -1, 0], [0, 0, -1]]
    c = ks.Candidate(left="copy").left_axes()
    assert [a.tolist() for a in c[:3]] == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    # Sign variants that are reparametrisations share a class; q9's axis separates.
    assert ks.Candidate("+x-y-z", left="copy").class_key == ks.SHIPPED.class_key
    assert ks.Candidate(left="copy").class_key != ks.SHIPPED.class_key


def test_shipped_arms_meet_a_and_full_pose_reaches_the_targets(shipped_screen):
    r = shipped_screen
    assert r["a_hands_on_object"] and r["a_gap_mm"] < 1e-6 and r["a_gap_deg"] < 1e-6
    # q9 = -10 deg moves the shipped left elbow out (the text): 0.4 m/rad along -x.
    assert r["q9_minus_moves_elbow_out_m_per_rad"] == pytest.approx(0.4)
    w = r["c_screen"]["inertia_weighted"]
    assert w["q1_deg"] == pytest.approx(30.0, abs=0.01)
    assert w["q9_deg"] == pytest.approx(-10.0, abs=0.01)
    # q1 sits on an unstable balance at the start (the README's 1.3 s plateau); q9 is driven.
    assert w["q1"]["start"] == "unstable balance" and w["q1"]["escape_rate_per_s"] > 0
    assert w["q9"]["start"] == "driven"
    # The plain projector's contact-force leak: the README's 10 s run ends at 30.31 / -10.80.
    p = r["c_screen"]["plain"]
    assert p["q1_deg"] == pytest.approx(30.31, abs=0.1)
    assert p["q9_deg"] == pytest.approx(-10.80, abs=0.1)
    # (b): a q1-only step pulls the left elbow toward the torso at first (the text's
    # observation; the shipped arms' 3 s run: 47 mm in at the peak, back out by 3 s).
    assert r["b_screen"]["toward_torso"]
    assert r["b_screen"]["left_elbow_xdot_m_per_s"] == pytest.approx(math.pi / 5,
                                                                     rel=1e-3)


def test_sign_variants_of_a_class_screen_alike(sdf_dir, shipped_screen):
    variant = ks.Candidate("+x-y-z", left="copy")
    r = ks.screen(variant, _sdf(variant, sdf_dir))
    for proj in ("inertia_weighted", "plain"):
        for j in ("q1_deg", "q9_deg"):
            assert r["c_screen"][proj][j] == pytest.approx(
                shipped_screen["c_screen"][proj][j], abs=1e-6)
    assert r["b_screen"]["left_elbow_xdot_m_per_s"] == pytest.approx(
        shipped_screen["b_screen"]["left_elbow_xdot_m_per_s"], rel=1e-6)


def test_an_elbow_about_y_fails_a(sdf_dir):
    c = ks.Candidate(elbow="+y")
    r = ks.screen(c, _sdf(c, sdf_dir))
    assert not r["a_hands_on_object"] and r["a_gap_mm"] > 100


def test_screening_matches_a_full_pose_run_on_the_x_z_y_shoulder(sdf_dir):
    """x-z-y shoulder: q1 has a maximum at the start along the self-motion, a stable stall
    at 0; q9 is driven to -10. A 2 s real-controller run agrees within 1 deg."""
    c = ks.Candidate(shoulder="+x+z+y")
    path = _sdf(c, sdf_dir)
    r = ks.screen(c, path)["c_screen"]["inertia_weighted"]
    assert r["q1"]["start"] == "stable balance"
    run = kr.simulate_job(path, "c_weighted", 2.0)
    assert not run["diverged"]
    assert abs(run["q1_deg"][-1] - r["q1_deg"]) < 1.0
    assert abs(run["q9_deg"][-1] - r["q9_deg"]) < 1.0


def test_plateau_and_reach_bookkeeping():
    t = np.arange(0.0, 10.0 + 1e-9, 0.01)
    # q1 waits near 0 until 3 s, then rises to 30 along an exponential departure.
    q1 = np.where(t < 3.0, 0.01 * np.exp(1.5 * t), 30.0 * (1 - np.exp(-(t - 3.0) * 3)))
    q1 = np.maximum(q1, 0.01 * np.exp(1.5 * t).clip(max=1.0))
    run = {"t": t.tolist(), "q1_deg": q1.tolist(), "q9_deg": (-10 + 0 * t).tolist(),
           "duration_s": 10.0, "diverged": False}
    p = kr.plateau(run, "q1")
    assert p is not None and p["ends"] == "escapes"
    assert 2.5 < p["end_s"] < 3.2
    assert kr.plateau(run, "q9") is None  # at its target from the start
    s = kr.trajectory_summary(run)
    assert s["q9"]["10s"] == pytest.approx(-10.0)
    assert kr.reaches(run)
    stall = dict(run, q1_deg=[0.0] * len(t))
    assert kr.plateau(stall, "q1")["ends"] == "lasts to the end of the run"
    assert not kr.reaches(stall)
    assert math.isclose(kr.value_at(run, "q9_deg", 4.0), -10.0)
