"""The real-time run of the wire: the station and the controller as two processes over UDP
multicast on the loopback interface of a private network namespace (diagrams/wire/netns.py;
it fails with the reason when the namespace cannot be made), at the Panda's 1 kHz in real
time for 20 s, the station in its real-time timing (`--sample before_step`: the world does
not wait for the controller, docs/wire.md "Timing").

What the run records is checked here: the controller's wire numbers in summary.json
recomputed from the per-tick times it logged, the station's account of when each answer
acted, the paper's experiment met over the wire. Whether this machine meets the timing
targets (latency p99 <= 0.5 ms, 99.9 % on time, real-time factor >= 0.99) is not asserted:
tests make no timed assertions on a shared machine; scripts/wire_realtime.py measures them
(docs/wire.md "Real time" has its numbers)."""

import dataclasses
import math

import numpy as np
import pytest

from diagrams.wire.netns import run_pair

pytestmark = pytest.mark.wire_processes

DURATION = 20.0
RATE_HZ = 1000.0
# As scripts/wire_realtime.py runs them (diagrams/wire/realtime_check.py).
STATION = ["--sample=before_step", "--realtime-priority=50"]
# The controller gives the station up after 100 ms of silence, not 8: a stall of the shared
# machine is not the station lost (tests/test_wire_faults.py kills it, at the default).
CONTROLLER = ["--realtime-priority=60", "--lost-after-ms=100"]


@pytest.fixture(scope="module")
def realtime_run(tmp_path_factory):
    """The paper's experiment with on_sensor_fault: hold_last (a stall of the shared
    machine is then a sensor fault that the policy rides out, as a deployment would set it,
    rather than the end of the run), written as a scenario file of its own."""
    from pydrake.common.yaml import yaml_dump_typed

    from diagrams.scenario.fields import Scenario
    from diagrams.world.validation import load_runs

    sc = load_runs(names=["paper_position_only"])[0][1]
    path = tmp_path_factory.mktemp("scenario") / "paper_hold_last.yaml"
    path.write_text(yaml_dump_typed(dataclasses.replace(sc, on_sensor_fault="hold_last"),
                                    schema=Scenario))
    out = tmp_path_factory.mktemp("realtime")
    r = run_pair(str(path), DURATION, out, STATION, CONTROLLER, timeout_s=3 * DURATION + 150)
    r["out"] = out
    r["log"] = dict(np.load(out / "paper_hold_last_controller" / "log.npz"))
    return r


def test_both_programs_run_the_whole_20_s_at_1_khz(realtime_run):
    r = realtime_run
    assert r["controller_rc"] == 0, r["controller_log"][-2000:]
    assert r["station_rc"] == 0, r["station_log"][-2000:]
    c, s = r["controller_summary"], r["station_summary"]
    assert s["sim_time_s"] == pytest.approx(DURATION)
    assert s["wire_rate_hz"] == RATE_HZ and c["wire_rate_hz"] == RATE_HZ
    assert s["target_realtime_rate"] == 1.0 and c["target_realtime_rate"] == 1.0
    assert s["sample"] == "before_step"
    ran = r["log"]["wire_tick_times_s"]
    # Every published tick is a wire tick, in order, to the end of the run.
    assert ran[-1] == pytest.approx(DURATION)
    assert np.all(np.diff(ran) > 0)
    assert np.allclose(np.round(ran * RATE_HZ), ran * RATE_HZ, atol=1e-6)
    assert c["wire_ticks"] == len(ran)
    assert c["wire_ticks"] + c["wire_warmup_ticks"] + c["wire_join_retries"] <= \
        round(DURATION * RATE_HZ) + 1
    # Both real-time factors are recorded (their target is the script's, not asserted).
    for summary in (c, s):
        assert summary["realtime_factor"] > 0


def test_the_wire_numbers_are_those_of_the_logged_times(realtime_run):
    """summary.json's wire_latency_* and wire_missed_deadlines, recomputed from the per-tick
    times the controller logged: a status' arrival to its command's publication (each
    arm's), and a command late when it was published after the next tick's status was
    sent."""
    c, log = realtime_run["controller_summary"], realtime_run["log"]
    arrival, sent = log["wire_status_arrival_s"], log["wire_status_sent_s"]
    published = log["wire_command_published_s"]
    assert arrival.shape == sent.shape == (c["wire_ticks"], 2)
    assert published.shape == (c["wire_ticks"],)
    latency = (published[:, None] - arrival)[np.isfinite(arrival)]
    assert np.all(latency > 0)
    for key, q in (("p50", 50), ("p99", 99), ("max", 100)):
        assert c[f"wire_latency_{key}_us"] == pytest.approx(
            np.percentile(latency, q) * 1e6, rel=1e-9)
    assert c["wire_latency_p50_us"] <= c["wire_latency_p99_us"] <= c["wire_latency_max_us"]
    missed = 0
    for k in range(len(published) - 1):
        nxt = sent[k + 1][np.isfinite(sent[k + 1])]
        if nxt.size and published[k] >= nxt.min():
            missed += 1
    assert c["wire_missed_deadlines"] == missed
    assert c["wire_on_time_fraction"] == pytest.approx(1 - missed / (len(published) - 1))


def test_the_station_accounts_for_when_each_answer_acted(realtime_run):
    """before_step: each tick's answer acted from the tick's second plant step (it came
    while the first was computed) or later; the counts cover every timed tick, and those
    that missed the second step are the station's commands_late."""
    s = realtime_run["station_summary"]
    steps = s["plant_steps_per_wire_tick"]
    assert steps == round(1e-3 / s["plant_time_step_s"]) == 2
    counts = s["command_applied_from_step_counts"]
    assert set(counts) == {str(j) for j in range(1, steps + 1)}
    timed = round(DURATION * RATE_HZ) - 1  # ticks 2..n: the first two are before the clock
    assert sum(counts.values()) == timed
    assert s["commands_late"] == timed - counts["1"]
    assert counts["1"] > 0


def test_the_paper_experiment_is_met_over_the_wire(realtime_run):
    """The paper's numbers (docs/reproduction.md) from the controller's run, its object from the
    station's ground truth: q1 at 30 deg and q9 at -10 deg, the squeeze at 20 N, the object
    held within 1 mm of where it was."""
    c = realtime_run["controller_summary"]
    assert c["ground_truth_from"].endswith("log.npz")
    assert not c["diverged"]
    assert c["joints_final_deg"]["q1"] == pytest.approx(30.0, abs=0.05)
    assert c["joints_final_deg"]["q9"] == pytest.approx(-10.0, abs=0.05)
    assert c["interaction_force_final_N"][0] == pytest.approx(20.0, abs=0.2)
    assert c["object_position_drift_max_m"] <= 1e-3
    assert math.isfinite(c["object_rotation_final_deg"])
