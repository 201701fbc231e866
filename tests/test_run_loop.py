"""The simulation loop of diagrams/apps/run.py: chunk boundaries counted in integers (the log ends
at the requested duration), and the progress output on a terminal and in a log file."""

import io
import math

import pytest

from diagrams.apps.run import Progress, chunk_boundaries, simulate


@pytest.mark.parametrize("duration", [1.0, 5.0, 6.0, 7.0, 8.0, 10.0, 0.3, 0.05, 0.25])
def test_chunks_end_at_the_duration_exactly(duration):
    ts = chunk_boundaries(duration, 0.1)
    assert ts[-1] == duration
    assert len(ts) == math.ceil(duration / 0.1 - 1e-9)
    steps = [b - a for a, b in zip([0.0] + ts, ts)]
    assert all(s > 0 for s in steps)
    # No sliver of a step at the end (what summing 0.1 in floating point produced).
    assert min(steps) > 0.04
    # Each boundary k * 0.1 computed from its integer k, not accumulated.
    assert all(t == (k + 1) * 0.1 for k, t in enumerate(ts[:-1]))


def test_a_short_run_logs_its_last_tick_at_the_duration():
    from diagrams.world.validation import load_runs

    sc = load_runs(None, ["paper_position_only"], 0.3)[0][1]
    r = simulate(sc, progress=False)
    assert r.summary["sim_time_s"] == 0.3
    assert abs(r.log["t"][-1] - 0.3) < 1e-9
    assert len(r.log["t"]) == round(0.3 * sc.controller_rate_hz) + 1


class _Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_progress_in_a_log_file_is_plain_rate_limited_lines():
    stream, clock = io.StringIO(), _Clock()
    bar = Progress(10.0, stream=stream, interval_s=5.0, clock=clock)
    for k in range(1, 101):  # 100 updates, 0.5 s of wall time apart: 50 s
        clock.now += 0.5
        bar.update(0.1 * k)
    bar.close()
    text = stream.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert len(lines) == 50 // 5 + 1  # one every 5 s, and the final line
    assert "sim  10.00/10.00 s" in lines[-1] and "wall   50.0 s" in lines[-1]


def test_progress_without_updates_still_ends_with_a_line():
    stream = io.StringIO()
    bar = Progress(1.0, stream=stream, clock=_Clock())
    bar.update(0.5)
    bar.close()
    assert stream.getvalue().count("\n") == 1 and "\r" not in stream.getvalue()


def test_progress_on_a_terminal_redraws_in_place():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    stream, clock = Tty(), _Clock()
    bar = Progress(1.0, stream=stream, clock=clock)
    for k in range(1, 11):
        clock.now += 0.1
        bar.update(0.1 * k)
    bar.close()
    assert stream.getvalue().count("\r") == 10 and stream.getvalue().endswith("\n")
