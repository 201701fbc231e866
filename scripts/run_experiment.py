#!/usr/bin/env python
"""Runs the paper's experiment (Section VII) or any scenario, and writes its results folder.

With no arguments: the paper's experiment (two-hand grasp, position-only task, q1 -> 30 deg,
q9 -> -10 deg, f12* = 20 N) and its full-pose comparison, into results/paper_position_only/
and results/paper_full_pose/.

Exit status: 0 done, 1 a run diverged, 2 bad input (nothing written).
"""

import argparse
import os
import pathlib
import sys

os.environ.setdefault("MPLBACKEND", "Agg")
ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

DEFAULT_SCENARIOS = ["paper_position_only", "paper_full_pose"]


def parse_args(argv):
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", action="append", metavar="NAME",
                   help="scenario name in the scenario file (repeatable); default: "
                        + " and ".join(DEFAULT_SCENARIOS) + "; 'all' runs every scenario")
    p.add_argument("--config", metavar="FILE.yaml",
                   help="scenario file to read instead of scenarios/paper.yaml; a file holding "
                        "one scenario at its top level (no names) is run as that scenario")
    p.add_argument("--out", metavar="DIR", default=str(ROOT / "results"),
                   help="parent folder of the run folders (default: results/)")
    p.add_argument("--duration", metavar="S", type=float,
                   help="simulated duration in seconds, overriding the scenario's duration_s")
    p.add_argument("--no-replay", action="store_true",
                   help="skip the Meshcat recording (replay.html)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    from diagrams.validation import ScenarioError, load_runs

    try:
        runs = load_runs(args.config, args.scenario or DEFAULT_SCENARIOS if args.config is None
                         else args.scenario, args.duration)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    from diagrams.report import run_many

    return run_many(runs, pathlib.Path(args.out), replay=not args.no_replay,
                    progress=not args.no_progress)


if __name__ == "__main__":
    sys.exit(main())
