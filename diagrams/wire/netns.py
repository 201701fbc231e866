"""The two programs as two processes over UDP multicast on the loopback interface of a
private network namespace (`unshare -n`): nothing leaves the namespace, and everything in it
ends with it. Used by the real-time and fault tests; also a command:

    python -m diagrams.wire.netns --scenario panda_position_only --duration 20 --out DIR \\
        [--station-arg=--plant-time-step=0.001] [--kill station|controller --kill-after S]

`run_pair` calls `unshare -n` on this module (the inner side): it brings lo up with
multicast and a route for 224.0.0.0/4, starts the controller, waits until it is ready,
starts the station, optionally SIGKILLs one of them after `kill_after_s` of wall time, waits
for both (each bounded), and writes what happened to OUT/netns.json. Raises RuntimeError
with the reason when the namespace cannot be made.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent.parent
URL = "udpm://239.255.76.67:7667?ttl=0"


def _setup_loopback():
    for cmd in (["ip", "link", "set", "lo", "up"], ["ip", "link", "set", "lo", "multicast", "on"],
                ["ip", "route", "add", "224.0.0.0/4", "dev", "lo"]):
        subprocess.run(cmd, check=True, capture_output=True, timeout=10)


def _scenario_args(scenario: str) -> list:
    """--scenario NAME, or --config FILE for a scenario file (named after the file)."""
    return ["--config", scenario] if scenario.endswith(".yaml") else ["--scenario", scenario]


def _name(scenario: str) -> str:
    return pathlib.Path(scenario).stem if scenario.endswith(".yaml") else scenario


def _program(name, scenario, duration, out, extra):
    return [sys.executable, str(ROOT / "scripts" / f"run_{name}.py"),
            *_scenario_args(scenario), "--lcm-url", URL, "--duration", str(duration),
            "--out", str(out), "--no-progress", *extra]


def _inner(args) -> int:
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _setup_loopback()
    env = dict(os.environ, MPLBACKEND="Agg")
    logs = {r: open(out / f"{r}.log", "w") for r in ("controller", "station")}
    procs = {}
    result = {"killed": None, "kill_wall_s": None}
    try:
        procs["controller"] = subprocess.Popen(
            _program("controller", args.scenario, args.duration, out, args.controller_arg),
            stdout=logs["controller"], stderr=subprocess.STDOUT, env=env, cwd=ROOT)
        deadline = time.monotonic() + 120
        while "ready" not in (out / "controller.log").read_text():
            if procs["controller"].poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("the controller did not get ready: "
                                   + (out / "controller.log").read_text()[-2000:])
            time.sleep(0.1)
        procs["station"] = subprocess.Popen(
            _program("station", args.scenario, args.duration, out, args.station_arg),
            stdout=logs["station"], stderr=subprocess.STDOUT, env=env, cwd=ROOT)
        if args.kill:
            # Wait until the station runs (its first line), then kill after kill_after_s.
            deadline = time.monotonic() + 120
            while "station:" not in (out / "station.log").read_text():
                if time.monotonic() > deadline:
                    raise RuntimeError("the station did not start")
                time.sleep(0.05)
            time.sleep(args.kill_after)
            procs[args.kill].send_signal(signal.SIGKILL)
            result.update(killed=args.kill,
                          kill_wall_s=time.clock_gettime(time.CLOCK_MONOTONIC))
        for role in ("station", "controller"):
            try:
                result[f"{role}_rc"] = procs[role].wait(timeout=args.timeout)
            except subprocess.TimeoutExpired:
                procs[role].kill()
                result[f"{role}_rc"] = "timeout"
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
        for f in logs.values():
            f.close()
    for role in ("controller", "station"):
        result[f"{role}_log"] = (out / f"{role}.log").read_text()
        path = out / f"{_name(args.scenario)}_{role}" / "summary.json"
        result[f"{role}_summary"] = json.loads(path.read_text()) if path.exists() else None
    (out / "netns.json").write_text(json.dumps(result, indent=2))
    return 0


def run_pair(scenario: str, duration: float, out, station_args=(), controller_args=(),
             kill: str | None = None, kill_after_s: float = 1.0, timeout_s: float = 240.0
             ) -> dict:
    """Both programs in a private network namespace (module docstring); returns
    OUT/netns.json's content. Bounded: the whole thing is killed after timeout_s."""
    out = pathlib.Path(out)
    cmd = ["unshare", "-n", sys.executable, "-m", "diagrams.wire.netns", "--inner",
           "--scenario", scenario, "--duration", str(duration), "--out", str(out),
           "--timeout", str(timeout_s)]
    cmd += [f"--station-arg={a}" for a in station_args]
    cmd += [f"--controller-arg={a}" for a in controller_args]
    if kill:
        cmd += ["--kill", kill, "--kill-after", str(kill_after_s)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True, env=dict(os.environ, MPLBACKEND="Agg"))
    try:
        text, _ = proc.communicate(timeout=timeout_s + 60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)
        raise RuntimeError(f"the namespace run did not end within {timeout_s + 60:g} s")
    text = text.decode(errors="replace")
    if proc.returncode != 0:
        raise RuntimeError(f"the private network namespace could not be made or run "
                           f"(unshare -n ...: exit {proc.returncode}): {text[-3000:]}")
    return json.loads((out / "netns.json").read_text())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", required=True)
    p.add_argument("--duration", type=float, required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--station-arg", action="append", default=[])
    p.add_argument("--controller-arg", action="append", default=[])
    p.add_argument("--kill", choices=("station", "controller"))
    p.add_argument("--kill-after", type=float, default=1.0)
    p.add_argument("--timeout", type=float, default=240.0)
    p.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.inner:
        return _inner(args)
    r = run_pair(args.scenario, args.duration, args.out, args.station_arg,
                 args.controller_arg, args.kill, args.kill_after, args.timeout)
    print(json.dumps({k: v for k, v in r.items() if not k.endswith("_log")}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
