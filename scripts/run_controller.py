#!/usr/bin/env python
"""The controller on the robot's wire (docs/wire.md); the command line is
diagrams/wire/programs.py::controller_main. --out defaults to the checkout's results/."""

import os
import pathlib
import sys

os.environ.setdefault("MPLBACKEND", "Agg")
ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from diagrams.wire import programs  # noqa: E402

if __name__ == "__main__":
    sys.exit(programs.controller_main(default_out=ROOT / "results"))
