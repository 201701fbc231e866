#!/usr/bin/env python
"""Robustness sweep on Dask: N randomized variants of a scenario (see diagrams/apps/sweep.py).

The program is diagrams/apps/sweep_cli.py; `python scripts/sweep.py --help` lists its flags."""

import os
import pathlib
import sys

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from diagrams.apps.sweep_cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
