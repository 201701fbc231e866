"""The wire's faults, each with the two programs as real processes in a private network
namespace (diagrams/wire/netns.py): messages missing, late and malformed; the station
killed; the controller killed (docs/wire.md "Faults")."""

import dataclasses
import json
import pathlib

import numpy as np
import pytest

from diagrams.wire.netns import run_pair

# Real processes on a shared 2-core machine: their timing decides some assertions. Once
# about one run in four failed here; after the controller node's rework and the LCM
# thread's SCHED_FIFO, 5 of 5 runs on this code passed under a load of about 8 (10 of 11
# over the work, docs/wire.md "Faults"), so they are in the default run again; the marker
# still selects (or leaves out) the ~75 s they take.
pytestmark = pytest.mark.wire_processes

# The Panda pair's experiment with on_sensor_fault: hold_last (50 ms), written as a
# scenario file of its own; the world's plant at 1 ms steps (one per wire tick).
WIRE_FAULTS = ["drop:FT_RIGHT:0.5:0.003", "wrong_size:PANDA_STATUS_LEFT:0.7:0.002",
               "nan:FT_LEFT:0.8:0.001", "delay:PANDA_STATUS_RIGHT:0.9:0.002:0.003",
               "drop:PANDA_STATUS_RIGHT:1.2:0.001"]
# At half real time: these tests are about the faults' handling, not this machine's speed
# (tests/test_wire_realtime.py runs at 1.0); the controller's deadlines scale with it.
STATION = ["--plant-time-step=0.001", "--realtime-priority=50", "--realtime-rate=0.5"]
CONTROLLER = ["--realtime-priority=60", "--realtime-rate=0.5"]


@pytest.fixture(scope="module")
def hold_last_scenario(tmp_path_factory):
    from pydrake.common.yaml import yaml_dump_typed

    from diagrams.scenario.fields import Scenario
    from diagrams.world.validation import load_runs

    sc = load_runs(names=["panda_position_only"])[0][1]
    path = tmp_path_factory.mktemp("scenario") / "panda_hold_last.yaml"
    path.write_text(yaml_dump_typed(dataclasses.replace(sc, on_sensor_fault="hold_last"),
                                    schema=Scenario))
    return str(path)


@pytest.fixture(scope="module")
def faulty_run(tmp_path_factory, hold_last_scenario):
    out = tmp_path_factory.mktemp("faults")
    r = run_pair(hold_last_scenario, 1.5, out,
                 [f"--wire-fault={f}" for f in WIRE_FAULTS] + STATION, CONTROLLER,
                 timeout_s=150)
    r["out"] = out
    return r


def test_malformed_messages_are_refused_and_counted(faulty_run):
    r = faulty_run
    assert r["controller_rc"] == 0, r["controller_log"][-2000:]
    refused = r["controller_summary"]["wire_refused"]
    assert refused["PANDA_STATUS_LEFT"] == {"wrong size": 2}
    assert refused["FT_LEFT"] == {"non-finite": 1}
    assert r["station_summary"]["messages"]["corrupted"] == 3


def test_missing_late_and_refused_messages_are_stale_at_their_tick(faulty_run):
    """Each faulty message makes its sensor (a status: every sensor) stale at its own tick
    or the next one the controller ran (a late controller ticks at the newest status, and
    a newer F/T sample is fresh), and hold_last holds: the run goes on."""
    log = np.load(pathlib.Path(faulty_run["out"]) / "panda_hold_last_controller" / "log.npz")
    t, status = log["t"], log["sensor_fault_status"]
    action = log["sensor_fault_action"][:, 0]
    ran = log["wire_tick_times_s"]  # a late controller skips to the newest status
    observed = 0
    for spec in WIRE_FAULTS:
        kind, channel, start, duration = spec.split(":")[:4]
        start, duration = float(start), float(duration)
        sensors = [0, 1] if channel.startswith("PANDA_STATUS") else (
            [0] if channel.endswith("RIGHT") else [1])
        # The ticks the controller ran while the fault lasted (its messages' ticks).
        ticks = ran[(ran >= start - 1e-6) & (ran < start + duration - 1e-6)]
        if len(ticks) == 0:
            continue
        observed += 1
        k = np.searchsorted(t, ticks - 1e-7)
        assert np.all(status[k][:, sensors] == 1), (spec, ticks, status[k])  # at its tick
        assert np.all(action[k] == 1), spec  # hold_last
    assert observed >= 3, ran[(ran > 0.49) & (ran < 1.21)]
    s = faulty_run["controller_summary"]
    assert not s["diverged"] and s["sim_time_s"] == pytest.approx(1.5)


def test_station_killed_controller_stops_within_10_ms(tmp_path, hold_last_scenario):
    r = run_pair(hold_last_scenario, 10.0, tmp_path, STATION, CONTROLLER, kill="station",
                 kill_after_s=2.0, timeout_s=150)
    assert r["controller_rc"] == 1, r["controller_log"][-2000:]
    lines = [ln for ln in r["controller_log"].splitlines()
             if ln.startswith("controller: lost")]
    assert len(lines) == 1 and "PANDA_STATUS_RIGHT, PANDA_STATUS_LEFT" in lines[0]
    s = r["controller_summary"]
    silent = s["wire_last_publish_s"] - s["wire_last_status_arrival_s"]
    assert 0 <= silent <= 0.010, s
    assert s["wire_lost_at_s"] - s["wire_last_status_arrival_s"] <= 0.010


def test_controller_killed_driver_holds_the_arms_and_the_object(tmp_path):
    """The humanoid's paper_sensor_dropout (hold_last), its plant at the scenario's 0.5 ms
    steps, at 0.4 real time (the station then keeps its ticks here). The Panda pair's run
    is not used: on the wire with real processes its 1 kHz loop oscillates (docs/wire.md)."""
    rate = ["--realtime-rate=0.4"]
    r = run_pair("paper_sensor_dropout", 4.0, tmp_path, ["--realtime-priority=50"] + rate,
                 ["--realtime-priority=60"] + rate, kill="controller", kill_after_s=3.5,
                 timeout_s=150)
    assert r["killed"] == "controller" and r["controller_rc"] == -9, r["controller_log"][-2000:]
    assert r["station_rc"] == 0, r["station_log"][-2000:]
    s = r["station_summary"]
    for arm in ("ARM1", "ARM2"):
        safe = s["driver_safe_state"][arm]
        noticed = safe["safe_state_from_s"] - s["driver_last_command_taken_s"][arm]
        assert 0 < noticed <= 0.010, (arm, safe, s["driver_last_command_taken_s"])
        assert safe["object_height_window_s"] >= 1.99
        assert safe["object_height_change_2s_after_m"] < 0.01, safe
    (tmp_path / "station_summary.json").write_text(json.dumps(s, indent=2))
