#!/usr/bin/env python
"""The controllers side by side: the paper's law, the task-priority QP and the object
admittance on the shipped scenarios (a table in JSON and Markdown, overlay figures).

The program is diagrams/apps/compare_controllers.py; `python scripts/compare_controllers.py
--help` lists its flags (--out DIR, --duration S to cap every run)."""

import os
import pathlib
import sys

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from diagrams.apps.compare_controllers import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
