"""The two programs as two processes over UDP multicast on loopback, in a private network
namespace made by the test (diagrams/wire/netns.py; CI runs as root), at 1 kHz for 20 s:
the controller's wire numbers in its summary.json and the real-time targets (docs/wire.md
"Real time"). If the namespace cannot be made the test fails with the reason."""

import pytest

from diagrams.wire.netns import run_pair

DURATION = 20.0
# The world's plant at 1 ms steps (one per wire tick), both processes under SCHED_FIFO as
# libfranka's RealtimeConfig::kEnforce runs the Panda's controller.
STATION = ["--plant-time-step=0.001", "--realtime-priority=50"]
CONTROLLER = ["--realtime-priority=60"]


@pytest.fixture(scope="module")
def realtime_run(tmp_path_factory):
    return run_pair("panda_position_only", DURATION, tmp_path_factory.mktemp("rt"),
                    STATION, CONTROLLER, timeout_s=180)


def test_both_programs_run_to_the_end_and_write_their_folders(realtime_run):
    r = realtime_run
    assert r["station_rc"] == 0, r["station_log"][-2000:]
    assert r["controller_rc"] == 0, r["controller_log"][-2000:]
    s = r["controller_summary"]
    for key in ("wire_ticks", "wire_latency_p50_us", "wire_latency_p99_us",
                "wire_latency_max_us", "wire_missed_deadlines", "joints_final_deg",
                "object_position_drift_max_m", "interaction_force_final_N"):
        assert key in s
    assert s["ground_truth_from"].endswith("log.npz")
    assert s["wire_ticks"] >= DURATION * 1000 - s["wire_warmup_ticks"]


def test_latency_and_deadlines_meet_the_targets(realtime_run):
    s = realtime_run["controller_summary"]
    assert s["wire_latency_p99_us"] <= 500.0, s
    assert 1.0 - s["wire_missed_deadlines"] / s["wire_ticks"] >= 0.999, s


def test_both_processes_keep_real_time(realtime_run):
    assert realtime_run["station_summary"]["realtime_factor"] >= 0.99
    assert realtime_run["controller_summary"]["realtime_factor"] >= 0.99
