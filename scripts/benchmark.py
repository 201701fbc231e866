#!/usr/bin/env python
"""Benchmark: our controller against Drake's C++ InverseDynamicsController and the plant's floor.

The program is diagrams/apps/benchmark.py; `python scripts/benchmark.py --help` lists its flags."""

import os
import pathlib
import sys

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from diagrams.apps.benchmark import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
