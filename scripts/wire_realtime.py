#!/usr/bin/env python
"""The wire's real-time measurement: station and controller as two processes at 1 kHz.

The program is diagrams/wire/realtime_check.py; `python scripts/wire_realtime.py --help`
lists its flags."""

import os
import pathlib
import sys

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from diagrams.wire.realtime_check import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
