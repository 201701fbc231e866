#!/usr/bin/env python
"""Kinematics search for the paper's missing Fig. 2.

The program is diagrams/apps/kinematics_report.py; `python scripts/kinematics_search.py --help` lists its flags."""

import os
import pathlib
import sys

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from diagrams.apps.kinematics_report import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
