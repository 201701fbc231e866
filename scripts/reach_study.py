#!/usr/bin/env python
"""Reach study: how far can the secondary task push q1 under each primary task?

The program is diagrams/apps/reach_study.py; `python scripts/reach_study.py --help` lists its flags."""

import os
import pathlib
import sys

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from diagrams.apps.reach_study import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
