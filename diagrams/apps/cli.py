"""Runs the paper's experiment (Section VII) or any scenario, and writes its results folder.

With no arguments: the paper's experiment (two-hand grasp, position-only task, q1 -> 30 deg,
q9 -> -10 deg, f12* = 20 N) and its full-pose comparison, into results/paper_position_only/
and results/paper_full_pose/.

Exit status: 0 done, 1 a run diverged, 2 bad input (nothing written).
"""

# The command line of `python scripts/run_experiment.py` (a thin wrapper) and of the
# installed console script `object-impedance-run` ([project.scripts] in pyproject.toml).

import argparse
import contextlib
import logging
import os
import pathlib
import sys
import warnings

os.environ.setdefault("MPLBACKEND", "Agg")

DEFAULT_SCENARIOS = ["paper_position_only", "paper_full_pose"]


def parse_args(argv, default_out="results"):
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", action="append", metavar="NAME",
                   help="scenario name in the scenario file (repeatable); default: "
                        + " and ".join(DEFAULT_SCENARIOS) + "; 'all' runs every scenario")
    p.add_argument("--config", metavar="FILE.yaml",
                   help="scenario file to read instead of scenarios/paper.yaml; a file holding "
                        "one scenario at its top level (no names) is run as that scenario")
    p.add_argument("--out", metavar="DIR", default=str(default_out),
                   help="parent folder of the run folders (default: results/)")
    p.add_argument("--duration", metavar="S", type=float,
                   help="simulated duration in seconds, overriding the scenario's duration_s")
    p.add_argument("--no-replay", action="store_true",
                   help="skip the Meshcat recording (replay.html)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--meshcat", action="store_true",
                   help="live view (diagrams/apps/live.py): run one scenario (default "
                        "paper_position_only) at real time in Meshcat, fused controller "
                        "stack, with sliders for its joint targets and object reference; "
                        "runs until Ctrl-C (or --duration), then writes OUT/<scenario>_live/")
    p.add_argument("--meshcat-host", metavar="HOST", default="localhost",
                   help="host the live view's Meshcat server binds to (default: localhost)")
    p.add_argument("--meshcat-port", metavar="PORT", type=int,
                   help="its port (default: the first free one from 7000)")
    return p.parse_args(argv)


@contextlib.contextmanager
def _held_messages():
    """Holds Drake's log records (a model file's parser warnings) and Python warnings while
    the scenarios load: they are shown once the scenarios are accepted, and dropped when one
    is refused, whose message is then the only line on stderr. Held at the handlers, so
    that the filters on the way (diagrams/world/robot.py folds a file's parser warnings into one
    line) still apply."""
    drake_log = logging.getLogger("drake")
    held = _Hold()
    handlers, propagate = drake_log.handlers[:], drake_log.propagate
    drake_log.handlers, drake_log.propagate = [held], False
    ok = False
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("default")
            yield
        ok = True
    finally:
        drake_log.handlers, drake_log.propagate = handlers, propagate
        if ok:
            for record in held.records:
                drake_log.callHandlers(record)
            for w in caught:
                warnings.showwarning(w.message, w.category, w.filename, w.lineno)


class _Hold(logging.Handler):
    def __init__(self):
        super().__init__(logging.NOTSET)
        self.records = []

    def emit(self, record):
        self.records.append(record)


def main(argv=None, default_out="results"):
    """The run: `default_out` is --out's default (the console script: results/ in the
    current folder; scripts/run_experiment.py: the checkout's results/)."""
    args = parse_args(sys.argv[1:] if argv is None else argv, default_out)
    from diagrams.world.validation import ScenarioError, load_runs

    try:
        with _held_messages():
            runs = load_runs(args.config, args.scenario or DEFAULT_SCENARIOS
                             if args.config is None else args.scenario, args.duration)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    if args.meshcat:
        if len(runs) > 1 and args.scenario:
            print("error: --meshcat runs one scenario; got "
                  + ", ".join(name for name, _ in runs), file=sys.stderr)
            return 2
        from diagrams.apps.live import main_live

        name, scenario = runs[0]
        return main_live(scenario, name, pathlib.Path(args.out) / f"{name}_live",
                         host=args.meshcat_host, port=args.meshcat_port,
                         duration_s=args.duration)

    from diagrams.apps.report import run_many

    return run_many(runs, pathlib.Path(args.out), replay=not args.no_replay,
                    progress=not args.no_progress)


def console_main():
    """The console script `object-impedance-run`."""
    sys.exit(main())
