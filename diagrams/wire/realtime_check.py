"""The real-time measurement of the wire (docs/wire.md "Real time"): the station and the
controller as two processes over UDP multicast on loopback, in a private network namespace
(diagrams/wire/netns.py), at 1 kHz; prints the controller's wire numbers and the
real-time factors against the issue's targets (the controller's latency p99 <= 0.5 ms, at
least 99.9 % of its commands out before the next status, both processes at >= 0.99 of real
time, the whole run) and exits 1 when a target is not met.

The station's timing (`--sample`, run_station.py's): before_step (the default here: the
robot's cycle, the scenario's own plant step, the answer acting from the first plant step
that begins after it arrives; the fraction of ticks whose answer acted from the tick's
second plant step is reported beside the targets) or after_step (the world waits for the
answer before the step it drives, at 1 ms plant steps; then the station's deadline counts
too, since a late answer is held a whole tick). A measurement of this machine, not a test:
the suite's tests/test_wire_realtime.py runs the same pair and checks what it records,
never its timing."""

import argparse
import json
import pathlib
import tempfile

from diagrams.wire.netns import run_pair

# Both processes under SCHED_FIFO, as libfranka's RealtimeConfig::kEnforce runs the
# Panda's controller; under after_step the world's plant at 1 ms steps (one per wire tick).
STATION = ["--realtime-priority=50"]
AFTER_STEP_PLANT = ["--plant-time-step=0.001"]
CONTROLLER = ["--realtime-priority=60"]
TARGETS = {"wire_latency_p99_us": 500.0, "on_time_fraction": 0.999, "realtime_factor": 0.99}


def verdict(result: dict) -> dict:
    """The measured numbers and whether each target is met."""
    c, s = result.get("controller_summary") or {}, result.get("station_summary") or {}
    ticks = c.get("wire_ticks") or 0
    on_time = 1.0 - c.get("wire_missed_deadlines", ticks) / ticks if ticks else 0.0
    p99 = c.get("wire_latency_p99_us")
    rate = s.get("target_realtime_rate") or 1.0
    rtf = [s.get("realtime_factor") or 0.0, c.get("realtime_factor") or 0.0]
    # The station's side of the deadline (the Panda's cycle, docs/wire.md "Timing"): the
    # commands that were in by its deadline, of the ticks it waited for one (all but the
    # first two: they run before its clock starts).
    station_ticks = round((s.get("sim_time_s") or 0.0) * (s.get("wire_rate_hz") or 1e3)) - 1
    late = s.get("commands_late")
    station_on_time = (1.0 - late / station_ticks) if late is not None and station_ticks > 0 \
        else 0.0
    # after_step assumes the answer in before the plant's step that it drives: a late one
    # is held a tick, so both sides' deadlines count. before_step (the robot's: the world
    # does not wait) applies each answer from the first plant step that begins after it
    # arrived; the deadline is the controller's (its command before the next
    # status), and the fraction that acted from the tick's first such step is reported.
    after = s.get("sample", "after_step") == "after_step"
    deadlines = min(on_time, station_on_time) if after else on_time
    return {"ran_to_the_end": result.get("station_rc") == 0 and result.get("controller_rc") == 0,
            "wire_ticks": ticks, "wire_latency_p50_us": c.get("wire_latency_p50_us"),
            "wire_latency_p99_us": p99, "wire_latency_max_us": c.get("wire_latency_max_us"),
            "on_time_fraction": on_time, "realtime_factor_station": rtf[0],
            "realtime_factor_controller": rtf[1],
            "latency_met": p99 is not None and p99 <= TARGETS["wire_latency_p99_us"],
            "station_on_time_fraction": station_on_time,
            # both sides: the controller's command before the next status, and in by the
            # station's deadline (a late one is held: the loop a tick behind)
            "deadlines_met": deadlines >= TARGETS["on_time_fraction"],
            "sample": s.get("sample"),
            "station_command_applied_from_step_counts":
                s.get("command_applied_from_step_counts"),
            "station_commands_late": late,
            "station_command_round_trip_p50_us": s.get("command_round_trip_p50_us"),
            "station_command_round_trip_p99_us": s.get("command_round_trip_p99_us"),
            "station_command_round_trip_all_p50_us": s.get("command_round_trip_all_p50_us"),
            "station_command_round_trip_all_p99_us": s.get("command_round_trip_all_p99_us"),
            "station_tick_p50_us": s.get("station_tick_p50_us"),
            "station_tick_p99_us": s.get("station_tick_p99_us"),
            "stopped": c.get("wire_stop"),
            # at a --realtime-rate R below 1: against 0.99 R (a measurement, not the target)
            "realtime_met": min(rtf) >= TARGETS["realtime_factor"] * rate}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="paper_position_only",
                   help="a shipped scenario or a scenario file (default paper_position_only; "
                        "the Panda pair's diverges with any delay, docs/wire.md)")
    p.add_argument("--duration", type=float, default=20.0, help="simulated s (20)")
    p.add_argument("--out", metavar="DIR", help="the two run folders (default: a temp dir)")
    p.add_argument("--realtime-rate", type=float, default=1.0, metavar="R",
                   help="both programs at R x real time (default 1: the target's; below 1 a "
                        "measurement of what this machine sustains, never the target met)")
    p.add_argument("--command-deadline-ms", type=float, metavar="MS",
                   help="after_step: the station's deadline for a command (default: "
                        "run_station.py's)")
    p.add_argument("--sample", choices=("before_step", "after_step"), default="before_step",
                   help="the station's timing (run_station.py --sample)")
    p.add_argument("--pin", action="store_true",
                   help="the station on CPU 0 and the controller on CPU 1 (--cpu)")
    args = p.parse_args(argv)
    if not args.realtime_rate > 0:
        p.error(f"--realtime-rate {args.realtime_rate:g}: expected a positive rate")
    out = pathlib.Path(args.out or tempfile.mkdtemp(prefix="wire-realtime-"))
    rate = [f"--realtime-rate={args.realtime_rate:g}"]
    deadline = ([f"--command-deadline-ms={args.command_deadline_ms:g}"]
                if args.command_deadline_ms is not None else [])
    station = STATION + [f"--sample={args.sample}"] + (
        AFTER_STEP_PLANT if args.sample == "after_step" else []) + (
        ["--cpu=0"] if args.pin else [])
    v = verdict(run_pair(args.scenario, args.duration, out, station + rate + deadline,
                         CONTROLLER + rate + (["--cpu=1"] if args.pin else []),
                         timeout_s=args.duration / min(args.realtime_rate, 1.0) * 3 + 120))
    v["realtime_rate_asked"] = args.realtime_rate
    print(json.dumps(v, indent=2))
    met = (v["ran_to_the_end"] and v["latency_met"] and v["deadlines_met"] and v["realtime_met"]
           and args.realtime_rate == 1.0)
    print(f"real-time targets {'met' if met else 'NOT met'}; run folders in {out}")
    return 0 if met else 1
