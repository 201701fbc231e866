#!/usr/bin/env python
"""Runs the paper's experiment (Section VII) or any scenario, and writes its results folder.

With no arguments: the paper's experiment (two-hand grasp, position-only task, q1 -> 30 deg,
q9 -> -10 deg, f12* = 20 N) and its full-pose comparison, into results/paper_position_only/
and results/paper_full_pose/.

Exit status: 0 done, 1 a run diverged, 2 bad input (nothing written).

The command line lives in diagrams/apps/cli.py (also the installed console script
`object-impedance-run`); this wrapper runs it from a checkout, with --out defaulting to the
checkout's results/.
"""

import os
import pathlib
import sys

os.environ.setdefault("MPLBACKEND", "Agg")
ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from diagrams.apps import cli  # noqa: E402
from diagrams.apps.cli import DEFAULT_SCENARIOS  # noqa: E402,F401


def parse_args(argv):
    return cli.parse_args(argv, default_out=ROOT / "results")


def main(argv=None):
    return cli.main(argv, default_out=ROOT / "results")


if __name__ == "__main__":
    sys.exit(main())
