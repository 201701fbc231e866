#!/usr/bin/env python
"""The paper's estimates (19), (18) and the object-state filter side by side: estimation
errors under sensor noise, the closed loop, the randomized sweep, the tick's cost (see
diagrams/apps/compare_estimators.py). `python scripts/compare_estimators.py --out DIR`."""

import os
import pathlib
import sys

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from diagrams.apps.compare_estimators import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
