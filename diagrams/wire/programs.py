"""The two programs on the robot's wire (docs/wire.md): `station_main` (scripts/run_station.py)
and `controller_main` (scripts/run_controller.py). Both take run_experiment.py's flags
where they apply (--scenario, --config, --duration, --out, --no-progress) and --lcm-url.

Exit status: 0 done; 1 the run stopped (the controller: a sensor fault it stops on, the
station lost; the station: the controller never came); 2 bad input.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import pathlib
import sys
import time

os.environ.setdefault("MPLBACKEND", "Agg")


def _common(p: argparse.ArgumentParser, default_out):
    p.add_argument("--scenario", metavar="NAME",
                   help="a scenario of the shipped files or of --config (required without "
                        "--config; a --config file holding one scenario runs as that one)")
    p.add_argument("--config", metavar="FILE.yaml", help="read scenarios from this file")
    p.add_argument("--lcm-url", metavar="URL", default="udpm://239.255.76.67:7667?ttl=0",
                   help="LCM URL (default: LCM's multicast group, ttl 0: this host only)")
    p.add_argument("--duration", metavar="S", type=float,
                   help="simulated seconds, overriding the scenario's duration_s")
    p.add_argument("--out", metavar="DIR", default=str(default_out),
                   help="parent of the run folder (default: results/)")
    p.add_argument("--no-progress", action="store_true", help="no progress line")
    p.add_argument("--wire-rate-hz", type=float, default=1000.0,
                   help="the wire's rate: status, F/T and commands (default: the Panda's 1000)")
    p.add_argument("--realtime-rate", type=float, default=1.0, metavar="R",
                   help="simulated seconds per wall second (default 1: real time); both "
                        "programs must be given the same (the controller's deadlines are "
                        "wire periods of wall time, period / R)")
    p.add_argument("--realtime-priority", type=int, default=0, metavar="P",
                   help="run under SCHED_FIFO priority P (1-99; 0: the normal scheduler), as "
                        "libfranka's RealtimeConfig::kEnforce does")
    p.add_argument("--cpu", type=int, metavar="N",
                   help="pin the program (its main thread and LCM's receive thread) to CPU N "
                        "(default: not pinned)")


def _load(args):
    from diagrams.world.validation import ScenarioError, load_runs

    if args.scenario is None and args.config is None:
        print("error: --scenario NAME (or --config FILE.yaml) is required", file=sys.stderr)
        return None
    if args.cpu is not None and args.cpu not in os.sched_getaffinity(0):
        print(f"error: --cpu {args.cpu}: expected one of this process's CPUs, "
              f"{sorted(os.sched_getaffinity(0))}", file=sys.stderr)
        return None
    try:
        runs = load_runs(args.config, [args.scenario] if args.scenario else None,
                         args.duration)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return None
    if len(runs) != 1:
        print(f"error: one scenario at a time; {args.config} holds "
              f"{', '.join(n for n, _ in runs)}", file=sys.stderr)
        return None
    return runs[0]


def _tasks() -> set:
    return set(os.listdir("/proc/self/task"))


def _lcm(url: str):
    """(DrakeLcm on url, the threads its construction started): LCM receives on a thread of
    its own, which a SCHED_FIFO process must raise too (`_priority`)."""
    from pydrake.lcm import DrakeLcm

    before = _tasks()
    lcm = DrakeLcm(url)
    return lcm, sorted(int(t) for t in _tasks() - before)


def _pin(cpu, lcm_threads=()) -> str:
    """The main thread and LCM's receive threads on CPU `cpu` (None: not pinned), as
    real-time setups isolate their loops' CPUs. (Here, the station on CPU 0 and the
    controller on CPU 1 gained nothing: docs/wire.md "Real time".)"""
    if cpu is None:
        return ""
    try:
        for tid in (0, *lcm_threads):
            os.sched_setaffinity(tid, {int(cpu)})
        return f", CPU {cpu}"
    except OSError as e:
        return f", not pinned (CPU {cpu} refused: {e})"


def _priority(p: int, lcm_threads=()) -> str:
    """SCHED_FIFO priority p for the main thread and LCM's receive threads. The receive
    thread matters as much: at the normal priority, on a loaded machine, it waited for the
    CPU behind other processes, so a message sent on time reached the loop milliseconds
    late (sched_setscheduler(0) sets the calling thread only)."""
    if p <= 0:
        return "normal"
    try:
        for tid in (0, *lcm_threads):
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(p))
        return f"SCHED_FIFO {p}" + (" (and LCM's receive thread)" if lcm_threads else "")
    except (PermissionError, OSError) as e:
        return f"normal (SCHED_FIFO refused: {e})"


class _Progress:
    def __init__(self, duration, enabled, role):
        self.duration, self.enabled, self.role = duration, enabled, role
        self.wall0 = self.last = time.perf_counter()

    def update(self, t):
        now = time.perf_counter()
        if self.enabled and now - self.last >= 5.0:
            self.last = now
            wall = now - self.wall0
            print(f"  {self.role}: sim {t:6.2f}/{self.duration:.2f} s  wall {wall:6.1f} s  "
                  f"real-time factor {t / wall if wall > 0 else float('nan'):5.2f}",
                  file=sys.stderr, flush=True)


def _send_intervals(sends) -> dict:
    """The wall time between the station's ticks as sent (ms)."""
    import numpy as np

    d = np.diff(np.asarray(sends[2:], float)) * 1e3  # from the paced ticks on
    if d.size == 0:
        return {}
    return {"send_interval_median_ms": float(np.median(d)),
            "send_interval_p99_ms": float(np.percentile(d, 99)),
            "send_interval_max_ms": float(d.max())}


def _durations(name, samples) -> dict:
    """p50 / p99 / max (us) of durations in seconds."""
    import numpy as np

    a = np.asarray(samples, float)
    if a.size == 0:
        return {}
    return {f"{name}_p50_us": float(np.percentile(a, 50) * 1e6),
            f"{name}_p99_us": float(np.percentile(a, 99) * 1e6),
            f"{name}_max_us": float(a.max() * 1e6)}


def _round_trip(samples) -> dict:
    """From each status' sending to its command's arrival at the station, the ticks
    answered by their deadline (us)."""
    return _durations("command_round_trip", [d for d in samples if math.isfinite(d)])


def _round_trip_all(loop, sends, period) -> dict:
    """From each status' sending (tick k: sends[k]) to its command's arrival at the
    station, every tick answered at all (late ones too; us): where the deadline falls."""
    import numpy as np

    from diagrams.wire.channels import us

    d = []
    for k, sent in enumerate(sends):
        arrived = loop.arrivals.get(us(k * period))
        if arrived is not None and not any(math.isnan(a) for a in arrived):
            d.append(max(arrived) - sent)
    if not d:
        return {}
    a = np.asarray(d) * 1e6
    return {"command_round_trip_all_ticks": len(d),
            "command_round_trip_all_p50_us": float(np.percentile(a, 50)),
            "command_round_trip_all_p99_us": float(np.percentile(a, 99)),
            "command_round_trip_all_max_us": float(a.max())}


def _applied_steps(applied, substeps) -> dict:
    """before_step: how many ticks' commands acted from each plant step of their tick (1:
    the first after the step computed while the controller computes; `substeps`: the next
    tick's first, or later)."""
    if not applied:
        return {}
    counts = {str(j): 0 for j in range(1, substeps + 1)}
    for j in applied:
        counts[str(j)] += 1
    return {"command_applied_from_step_counts": counts,
            "plant_steps_per_wire_tick": substeps}


def _station_parser(default_out) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description="The station: the simulated world of a scenario "
                                "and a simulated Panda driver per arm on the robot's wire.")
    _common(p, default_out)
    p.add_argument("--wire-fault", action="append", default=[], metavar="SPEC",
                   help="a fault of the wire, KIND:CHANNEL:START_S:DURATION_S[:DELAY_S], KIND "
                        "drop | delay | wrong_size | nan (repeatable)")
    p.add_argument("--missed-commands", type=int, default=5, metavar="N",
                   help="the driver's safe state after N wire ticks without a new command "
                        "(default 5)")
    p.add_argument("--idle-torque", choices=("hold", "zero"), default="hold",
                   help="before the first command: hold (gravity compensation and damping; "
                        "default) or zero")
    p.add_argument("--sample", choices=("before_step", "after_step"), default="after_step",
                   help="the station's timing: after_step (default; the Panda's cycle: the "
                        "command answering the messages of t_k drives the plant's step from "
                        "t_k to t_k+1, the in-process run's sampling) or before_step (the "
                        "messages of t_k sampled before the plant's step at t_k, their command "
                        "acting from the step after it: a tick's delay at 1 ms steps)")
    p.add_argument("--command-deadline-ms", type=float, default=0.5, metavar="MS",
                   help="after_step: how long after a status the station waits for its "
                        "command (simulated ms; default 0.5: the rest of the 1 ms tick is the "
                        "station's step); a later command misses its cycle, the last one is "
                        "held and the tick counted in commands_late")
    p.add_argument("--plant-time-step", type=float, metavar="S",
                   help="the world plant's time step, overriding the scenario's (e.g. 0.001: "
                        "one plant step per wire tick, half the station's work)")
    return p


def _with_plant_step(scenario, time_step):
    """The scenario with the world plant's time step overridden (None: as it is)."""
    if not time_step:
        return scenario
    import copy
    import dataclasses

    plant = copy.deepcopy(scenario.plant)
    plant.time_step = float(time_step)
    return dataclasses.replace(scenario, plant=plant)


def _wait_until(lcm, until: float, done=lambda: False):
    """Takes the messages as they arrive (LCM's queue handled, in short sleeps) until the
    wall time `until` (perf_counter) or until done() holds."""
    while not done():
        rest = until - time.perf_counter()
        if rest <= 0:
            return
        if rest > 1.5e-3:
            lcm.HandleSubscriptions(1)
        else:
            lcm.HandleSubscriptions(0)
            time.sleep(min(rest, 2e-5))


def _run_station_ticks(loop, lcm, n: int, period: float, rate: float, progress,
                       deadline_s: float, stats: dict):
    """Ticks 2..n of the station at `rate` x real time, filling `stats` as it goes (so
    that a run the world's divergence ends still reports them): "wall" (s from tick 1 to
    the last), "late" (ticks sent late), "missed" (ticks whose command came after its
    deadline), "round_trip" (the wall time from each status' sending to its last arm's
    command, s; nan: late), "busy" (the station's own time a tick: its steps and the
    messages made, s), "applied_step" (before_step: per tick, the plant step of the tick
    from which its command acted, 1 at best; m, the steps a tick, when it came later).

    after_step (docs/wire.md "Timing"): the messages of t_{k-1} are sent at their tick's
    wall time; the station waits for their answer, at most `deadline_s` (of simulated
    time) after the sending; then it steps to t_k with the newest command (a late one: the
    last one held, counted), makes the messages of t_k, and sends them when t_k is due.

    before_step (the robot's: the world does not wait): right after the messages of
    t_{k-1} are sent the station takes the plant's step from t_{k-1} with the command in
    effect, while the controller computes; before each later step of the tick, from
    t_{k-1} + j h, it takes the commands that have arrived, waiting for the answer at
    most until that step's wall time, j h after the messages' sending: the answer acts
    from the first step that begins after it arrived. Then the messages of t_k are
    made, sent when t_k is due, and the log of t_k is taken (off the path to them)."""
    round_trip, busy = stats.setdefault("round_trip", []), stats.setdefault("busy", [])
    applied = stats.setdefault("applied_step", [])
    stats.update(late=0, missed=0, wall=0.0)
    pub = loop.station.publisher
    after = pub.sample == "after_step"
    pub.defer = True
    # The first two ticks allocate the context's caches (22 and 2 ms here): they run
    # before the real-time clock starts.
    loop.advance(0)
    pub.send()
    loop.advance(1)
    pub.send()
    wall0 = time.perf_counter() - period / rate
    mono0 = time.clock_gettime(time.CLOCK_MONOTONIC) - period / rate
    sent, sent_at = pub.send_wall_s[-1], time.perf_counter()
    m, h = loop.substeps, loop.plant_step
    for k in range(2, n + 1):
        due = wall0 + k * period / rate
        if after:
            # The answer to tick k - 1 (sent at due - period / rate), until its deadline.
            _wait_until(lcm, due - (period - deadline_s) / rate,
                        lambda k=k: loop.answered(k - 1))
            if loop.answered(k - 1):
                round_trip.append(max(loop.command_arrival) - sent)
            else:
                stats["missed"] += 1
                round_trip.append(float("nan"))
            start = time.perf_counter()
            loop.advance(k)
            pub.encode(mono0 + k * period / rate)  # stamped with when it is due
            busy.append(time.perf_counter() - start)
        else:
            # The step from t_{k-1} + j h is due j h after the messages of t_{k-1} were
            # actually sent: a station that ran late (a stall of the machine) still gives
            # the controller its time to answer. (Counting from the tick's due time
            # instead, a late station's steps go on without the answers and the loop runs
            # a tick behind, which these scenarios do not survive; the price is a station
            # that catches up only by its steps' own speed: docs/wire.md "Real time".)
            t_prev = (k - 1) * period
            work = 0.0
            took = m
            for j in range(m):
                if j >= 1 and took == m:
                    _wait_until(lcm, sent_at + j * h / rate, lambda k=k: loop.answered(k - 1))
                    if loop.answered(k - 1):
                        took = j
                        if j == 1:
                            round_trip.append(max(loop.command_arrival) - sent)
                else:
                    lcm.HandleSubscriptions(0)
                start = time.perf_counter()
                loop.advance_to(t_prev + (j + 1) * h if j + 1 < m else k * period)
                work += time.perf_counter() - start
            if took != 1:
                stats["missed"] += 1
                round_trip.append(float("nan"))
            applied.append(took)
            start = time.perf_counter()
            pub.encode(mono0 + k * period / rate)
            busy.append(work + time.perf_counter() - start)
        _wait_until(lcm, due)
        if time.perf_counter() - due > period / rate:
            stats["late"] += 1
        pub.send()
        sent, sent_at = pub.send_wall_s[-1], time.perf_counter()
        if not after:
            loop.log_tick()
        stats["wall"] = time.perf_counter() - wall0 - period / rate
        progress.update(k * period)


def station_main(argv=None, default_out="results") -> int:
    args = _station_parser(default_out).parse_args(argv)
    run = _load(args)
    if run is None:
        return 2
    name, scenario = run
    scenario = _with_plant_step(scenario, args.plant_time_step)

    from diagrams.wire.panda_driver import WireFault
    from diagrams.wire.station import (StationLoop, build_station, station_summary,
                                       write_station_folder)
    period_ms = 1e3 / args.wire_rate_hz
    steps = period_ms * 1e-3 / scenario.plant.time_step
    if args.sample == "before_step" and steps < 2 - 1e-9:
        # An answer could then never act within its tick: the step it would drive is the one
        # computed while the controller computes.
        print(f"error: --sample before_step with {steps:g} plant step(s) a wire tick (plant "
              f"time step {scenario.plant.time_step:g} s, wire period {period_ms:g} ms): "
              f"expected at least 2", file=sys.stderr)
        return 2
    if not 0.0 < args.command_deadline_ms < period_ms:
        print(f"error: --command-deadline-ms {args.command_deadline_ms:g}: expected more than 0 "
              f"and less than the wire period, {period_ms:g} ms", file=sys.stderr)
        return 2
    try:
        faults = [WireFault.parse(s) for s in args.wire_fault]
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    lcm, lcm_threads = _lcm(args.lcm_url)
    station = build_station(scenario, lcm, wire_rate_hz=args.wire_rate_hz, faults=faults,
                            missed_limit=args.missed_commands, idle_torque=args.idle_torque,
                            sample=args.sample)
    loop = StationLoop(station, lcm)
    duration = scenario.duration_s
    period = station.wire_period_s
    priority = _priority(args.realtime_priority, lcm_threads) + _pin(args.cpu, lcm_threads)
    progress = _Progress(duration, not args.no_progress, "station")
    print(f"station: {name} on {args.lcm_url}, {len(station.layout.arms)} arms "
          f"({', '.join(station.layout.arms)}), {1 / period:g} Hz, {priority}",
          file=sys.stderr, flush=True)
    gc.collect()
    gc.disable()
    from systems.faults import NonFiniteSignal

    stats, stopped = {}, ""
    try:
        _run_station_ticks(loop, lcm, int(round(duration / period)), period,
                           args.realtime_rate, progress, args.command_deadline_ms * 1e-3,
                           stats)
    except NonFiniteSignal as e:  # the simulated world diverged: its logs so far
        stopped = f"the simulated world diverged: {e}"
        print(f"station: stopped: {stopped}", file=sys.stderr, flush=True)
    gc.enable()
    wall, late, missed = stats["wall"], stats["late"], stats["missed"]
    round_trip, busy = stats["round_trip"], stats["busy"]
    log = loop.log()
    dc = station.driver.GetMyContextFromRoot(loop.context)
    summary = station_summary(station, log, wall, {
        "driver_last_command_s": dict(zip(station.layout.arms, (
            float(u) * 1e-6 for u in station.driver.last_command_utime(dc)))),
        "driver_last_command_taken_s": dict(zip(station.layout.arms, (
            float(t) for t in station.driver.last_command_taken_s(dc)))),
        "driver_missed_limit_ticks": args.missed_commands,
        **_send_intervals(station.publisher.send_wall_s),
        "scenario": name, "lcm_url": args.lcm_url, "scheduler": priority,
        "target_realtime_rate": args.realtime_rate,
        "ticks_started_late": late,
        "stopped": stopped,
        "commands_refused": loop.refused,
        "command_deadline_ms": args.command_deadline_ms,
        "commands_late": missed,
        "commands_late_note": (
            "ticks whose command had not arrived by its deadline (the station stepped with "
            "the last command held)" if args.sample == "after_step" else
            "ticks whose answer came after the tick's first plant step was due (half a "
            "tick after the messages' sending): it acted from a later step"),
        "sample": args.sample,
        **_applied_steps(stats.get("applied_step", []), loop.substeps),
        **_round_trip(round_trip),
        **_round_trip_all(loop, station.publisher.send_wall_s, period),
        **_durations("station_tick", busy),
        # the longest ticks: their wire tick (simulated s) and their time (us)
        "station_tick_longest": [[(int(i) + 2) * period, float(busy[i]) * 1e6] for i in
                                 sorted(range(len(busy)), key=busy.__getitem__)[-5:][::-1]],
        "wire_faults": [vars(f) for f in faults]})
    out = write_station_folder(pathlib.Path(args.out) / f"{name}_station", station, log,
                               summary)
    rtf = summary["realtime_factor"]
    print(f"station: {summary['sim_time_s']:g} of {duration:g} s in {wall:.2f} s (real-time "
          f"factor {'n/a' if rtf is None else f'{rtf:.3f}'}); wrote {out}", file=sys.stderr,
          flush=True)
    return 1 if stopped else 0


def _merge_truth(log: dict, station_dir: pathlib.Path, wait_s: float) -> str:
    """object_state_true (and the contact ground truth) from the station's log.npz, matched
    by time; returns where the truth came from."""
    import numpy as np

    path = station_dir / "log.npz"
    end = time.perf_counter() + wait_s
    while not path.exists() and time.perf_counter() < end:
        time.sleep(0.2)
    if path.exists():
        truth = dict(np.load(path))
        ts = truth["t"]
        idx = np.searchsorted(ts, log["t"] - 1e-9)
        ok = (idx < len(ts))
        idx = np.minimum(idx, len(ts) - 1)
        ok &= np.abs(ts[idx] - log["t"]) < 1e-7
        n = int(np.argmin(ok)) if not ok.all() else len(ok)
        for key in list(log):
            log[key] = log[key][:n]
        for key in ("object_state_true", "object_contact_wrench_true",
                    "robot_contact_force_true"):
            if key in truth:
                log[key] = truth[key][idx[:n]]
        return str(path)
    # No station log: the estimate stands in (marked in the summary).
    pose = log["object_pose_estimated"]
    vel = log["object_velocity_estimated"]
    log["object_state_true"] = np.column_stack([pose[:, 3:7], pose[:, :3], vel[:, 3:6],
                                                vel[:, :3]])
    return "estimated (no station log.npz: the summary's object numbers are the estimate's)"


def _controller_parser(default_out) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description="The controller on the robot's wire: the object "
                                "impedance controller fed by the LCM subscribers.")
    _common(p, default_out)
    p.add_argument("--stack", choices=("fused", "modular"), default="fused",
                   help="the controller stack (default fused: ~50 us a tick)")
    p.add_argument("--lost-after-ms", type=float, default=8.0,
                   help="no status for this long (wall): stop and exit 1 (default 8)")
    p.add_argument("--station-out", metavar="DIR",
                   help="the station's run folder, for the ground truth (default: "
                        "OUT/<scenario>_station)")
    p.add_argument("--truth-wait-s", type=float, default=60.0,
                   help="how long to wait for the station's log after the run (default 60)")
    p.add_argument("--warmup-ticks", type=int, default=20,
                   help="status ticks handled without publishing at the start (the first "
                        "ticks of a new context allocate; default 20)")
    p.add_argument("--first-timeout-s", type=float, default=120.0,
                   help="how long to wait for the first status (default 120)")
    return p


def controller_main(argv=None, default_out="results") -> int:
    args = _controller_parser(default_out).parse_args(argv)
    run = _load(args)
    if run is None:
        return 2
    name, scenario = run
    import numpy as np

    from diagrams.results.metrics import summarize
    from diagrams.apps.run import RunResult, write_results
    from diagrams.wire.controller_node import (ControllerLoop, WireLost,
                                               build_controller_node, node_log)
    lcm, lcm_threads = _lcm(args.lcm_url)
    node = build_controller_node(scenario, wire_rate_hz=args.wire_rate_hz,
                                 stack=args.stack)
    loop = ControllerLoop(node, lcm, lost_after_s=args.lost_after_ms * 1e-3,
                          warmup_ticks=args.warmup_ticks)
    duration = scenario.duration_s
    # Compile / load the kernels now, not in the first tick.
    node.experiment.systems["object_impedance_controller"]  # noqa: B018
    priority = _priority(args.realtime_priority, lcm_threads) + _pin(args.cpu, lcm_threads)
    print(f"controller: {name} on {args.lcm_url}, {node.config.stack} stack, "
          f"{1 / node.period_s:g} Hz, {priority}; ready", file=sys.stderr, flush=True)
    gc.collect()
    gc.disable()
    stopped, code = "", 0
    try:
        loop.run_realtime(duration, first_timeout_s=args.first_timeout_s,
                          realtime_rate=args.realtime_rate)
    except WireLost as e:
        stopped, code = str(e), 1
    except RuntimeError as e:  # SensorFaultStop, a diverged controller
        stopped, code = f"stopped at t = {loop.context.get_time():.4f} s: {e}", 1
    gc.enable()
    if stopped:
        print(f"controller: {stopped}", file=sys.stderr, flush=True)
    recs = loop.records
    wall = (recs[-1].publish - recs[0].publish) if len(recs) > 1 else 0.0
    log = node_log(node, loop.context)
    ran = np.array([r.t for r in loop.records])
    station_dir = pathlib.Path(args.station_out) if args.station_out else \
        pathlib.Path(args.out) / f"{name}_station"
    truth = _merge_truth(log, station_dir, 0.0 if code else args.truth_wait_s)
    log["wire_tick_times_s"] = ran  # the ticks the controller ran (a late one skips)
    # What the wire's numbers are computed from (ControllerLoop.wire_summary), per tick.
    n_arms = node.layout.num_arms
    log["wire_status_arrival_s"] = np.array([r.arrivals for r in recs], float).reshape(-1, n_arms)
    log["wire_status_sent_s"] = np.array([r.sends for r in recs], float).reshape(-1, n_arms)
    log["wire_command_published_s"] = np.array([r.publish for r in recs], float)
    summary = summarize(node.experiment, log, wall, bool(code), stopped)
    summary.update(scenario=name, role="controller", lcm_url=args.lcm_url,
                   target_realtime_rate=args.realtime_rate,
                   scheduler=priority, ground_truth_from=truth, **loop.wire_summary())
    if stopped:
        summary["wire_stop"] = stopped
    result = RunResult(node.experiment, log, summary)
    out = write_results(result, pathlib.Path(args.out) / f"{name}_controller")
    w = loop.wire_summary()
    fmt = (lambda v: "n/a" if v is None else f"{v:.0f}")
    print(f"controller: {w['wire_ticks']} ticks, latency p50 {fmt(w['wire_latency_p50_us'])} "
          f"p99 {fmt(w['wire_latency_p99_us'])} max {fmt(w['wire_latency_max_us'])} us, "
          f"{w['wire_missed_deadlines']} missed deadlines; wrote {out}",
          file=sys.stderr, flush=True)
    return code
