#!/usr/bin/env python
"""Redraws a run folder's figures from its log.npz and summary.json, without running it again.

The program is diagrams/apps/plot_run.py; `python scripts/plot_run.py --help` lists its flags."""

import os
import pathlib
import sys

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from diagrams.apps.plot_run import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
