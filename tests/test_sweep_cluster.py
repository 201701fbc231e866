"""The robustness sweep on a real Dask cluster, with faults (docs/faults.md "Robustness").

A `dask scheduler` and two `dask worker` processes from the venv's CLI on 127.0.0.1, as on
a cluster; `scripts/sweep.py --scheduler` run as a subprocess against them. One test kills
a worker (SIGKILL, its whole process group: the machine is gone) while it runs a task; the
other kills the client mid-sweep and resumes it. Both compare every run's row with a local
sweep's (the embedded LocalCluster, the same seed, n and duration): the tasks are pure, so
a task rerun elsewhere gives the same numbers.
"""

import csv
import json
import math
import os
import pathlib
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field

import pytest

pytest.importorskip("distributed")

from diagrams.scenario.fields import SCENARIOS_FILE  # noqa: E402
from diagrams.apps.sweep import EXECUTION_KEYS, draw_variant, run_variant  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent
SWEEP = ROOT / "scripts" / "sweep.py"
DASK = pathlib.Path(sys.executable).parent / "dask"
N, DURATION, SEED = 6, 0.3, 0
SWEEP_ARGS = ["--n", str(N), "--duration", str(DURATION), "--seed", str(SEED)]
START_TIMEOUT_S = 60.0
SWEEP_TIMEOUT_S = 180.0

pytestmark = pytest.mark.skipif(not DASK.is_file(), reason=f"no dask CLI at {DASK}")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def spawn(args, log: pathlib.Path) -> subprocess.Popen:
    """A process in a session (and so a process group) of its own, output to `log`."""
    with open(log, "wb") as f:
        return subprocess.Popen([str(a) for a in args], stdout=f, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, cwd=log.parent,
                                start_new_session=True)


def kill_group(proc: subprocess.Popen, sig=signal.SIGKILL):
    try:
        os.killpg(proc.pid, sig)
    except ProcessLookupError:
        pass


def stop(proc: subprocess.Popen):
    """SIGTERM to the process group, SIGKILL after 10 s; waits at most 10 s more."""
    if proc.poll() is None:
        kill_group(proc, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass
    kill_group(proc, signal.SIGKILL)  # children left behind by the leader too
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        pass


def wait_for(condition, timeout_s, what, poll_s=0.02):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(poll_s)
    raise TimeoutError(f"timed out after {timeout_s} s waiting for {what}")


@dataclass
class Cluster:
    address: str
    scheduler: subprocess.Popen
    workers: dict = field(default_factory=dict)  # name -> the `dask worker` process


@pytest.fixture
def cluster(tmp_path, warm_kernels):
    """A scheduler and two single-threaded workers (w0, w1), separate processes on
    127.0.0.1, stopped at the end whatever happened."""
    from dask.distributed import Client

    procs = []
    try:
        port = free_port()
        address = f"tcp://127.0.0.1:{port}"
        sched_dir = tmp_path / "scheduler"
        sched_dir.mkdir()
        scheduler = spawn([DASK, "scheduler", "--host", "127.0.0.1", "--port", port,
                           "--no-dashboard", "--dashboard-address", "127.0.0.1:0"],
                          sched_dir / "log.txt")
        procs.append(scheduler)

        def accepting():
            assert scheduler.poll() is None, (sched_dir / "log.txt").read_text()
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                return True
            except OSError:
                return False

        wait_for(accepting, START_TIMEOUT_S, "the scheduler", poll_s=0.1)
        c = Cluster(address, scheduler)
        for name in ("w0", "w1"):
            d = tmp_path / name
            d.mkdir()
            c.workers[name] = spawn([DASK, "worker", address, "--name", name, "--nthreads", 1,
                                     "--nworkers", 1, "--host", "127.0.0.1", "--no-dashboard",
                                     "--local-directory", d, "--death-timeout", 60],
                                    d / "log.txt")
            procs.append(c.workers[name])
        with Client(address, timeout=START_TIMEOUT_S) as client:
            client.wait_for_workers(2, timeout=START_TIMEOUT_S)
        yield c
    finally:
        for p in reversed(procs):
            stop(p)


@pytest.fixture(scope="module")
def warm_kernels():
    """One short run here first, so that the numba kernels are compiled once (a fresh
    clone) rather than by every worker at the same time."""
    run_variant(SCENARIOS_FILE.read_text(), "paper_position_only", draw_variant(SEED, 0), 0.01)


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory, warm_kernels):
    """The same sweep on the embedded LocalCluster: (exit code, rows by index, csv rows)."""
    out = tmp_path_factory.mktemp("local") / "sweep"
    done = subprocess.run([sys.executable, SWEEP, *SWEEP_ARGS, "--workers", "2", "--out", out],
                          capture_output=True, text=True, timeout=SWEEP_TIMEOUT_S)
    assert done.returncode in (0, 1), done.stderr
    return done.returncode, read_runs(out), read_csv(out)


def read_runs(out: pathlib.Path) -> dict:
    files = sorted((out / "runs").glob("*.json"))
    assert [f.name for f in files] == [f"run_{i:04d}.json" for i in range(N)]
    # nothing else but the resolved scenario each run file points at
    assert sorted(f.name for f in (out / "runs").iterdir() if f.suffix != ".json") == [
        f"run_{i:04d}.scenario.yaml" for i in range(N)]
    rows = {}
    for f in files:
        row = json.loads(f.read_text())
        rows[row["index"]] = row
    assert sorted(rows) == list(range(N))
    return rows


def read_csv(out: pathlib.Path) -> list:
    with open(out / "sweep.csv", newline="") as f:
        return list(csv.DictReader(f))


def same(a, b) -> bool:
    """Equal values, numbers to floating precision (NaN equal to NaN)."""
    if isinstance(a, str) and isinstance(b, str):
        try:
            a, b = json.loads(a), json.loads(b)  # a CSV cell: a number or a list
        except ValueError:
            return a == b
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None:
        return a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=1e-12,
                                                                 abs_tol=1e-12)
    return a == b


def assert_same_results(rows, csv_rows, local):
    _, local_rows, local_csv = local
    for i in range(N):
        a, b = rows[i], local_rows[i]
        assert a.keys() == b.keys()
        diff = [k for k in a if k not in EXECUTION_KEYS and not same(a[k], b[k])]
        assert not diff, f"run {i}: {[(k, a[k], b[k]) for k in diff]}"
    assert len(csv_rows) == len(local_csv) == N
    for a, b in zip(csv_rows, local_csv):
        diff = [k for k in a if k not in EXECUTION_KEYS and not same(a[k], b[k])]
        assert not diff, f"sweep.csv row {a['index']}: {diff}"


def start_sweep(out: pathlib.Path, address: str, *extra, log="client_log.txt"):
    out.mkdir(parents=True, exist_ok=True)
    return spawn([sys.executable, SWEEP, *SWEEP_ARGS, "--scheduler", address, "--out", out,
                  *extra], out / log)


def finish(proc: subprocess.Popen, log: pathlib.Path) -> str:
    try:
        proc.wait(timeout=SWEEP_TIMEOUT_S)
    finally:
        stop(proc)
    return log.read_text()


def test_a_worker_killed_mid_run_loses_nothing(cluster, local_sweep, tmp_path):
    import dask
    from dask.distributed import Client

    out = tmp_path / "cluster_sweep"
    sweep = start_sweep(out, cluster.address)
    try:
        with Client(cluster.address, timeout=START_TIMEOUT_S) as client:
            # The scheduler reruns a task whose worker died, up to allowed-failures times
            # (3 by default) before it gives up on it (KilledWorker).
            assert client.run_on_scheduler(dask.config.get,
                                           "distributed.scheduler.allowed-failures") == 3
            info = client.scheduler_info()["workers"]
            name_of = {addr: w["name"] for addr, w in info.items()}
            pid_of = {name_of[addr]: pid for addr, pid in client.run(os.getpid).items()}

            def running():  # a worker executing one of the sweep's tasks
                for addr, tasks in client.call_stack().items():
                    keys = [str(k) for k in tasks if str(k).startswith("sweep-")]
                    if keys:
                        return name_of[addr], keys[0]
                assert sweep.poll() is None, (out / "client_log.txt").read_text()
                return None

            victim, key = wait_for(running, SWEEP_TIMEOUT_S, "a task to start")
            written = len(list((out / "runs").glob("run_*.json")))
            kill_group(cluster.workers[victim])
            cluster.workers[victim].wait(timeout=10)
        assert written < N
        log = finish(sweep, out / "client_log.txt")
    finally:
        stop(sweep)
    assert sweep.returncode == local_sweep[0], log
    assert f"{N} runs ({N} run now)" in log
    rows = read_runs(out)  # every run exactly once, nothing half-written beside them
    killed_index = int(key.rsplit("-", 1)[1])
    # The task the killed worker was running was rerun on the other worker.
    survivor = next(n for n in cluster.workers if n != victim)
    assert rows[killed_index]["worker"].endswith(f":{pid_of[survivor]}")
    assert {r["worker"].rsplit(":", 1)[1] for r in rows.values()} <= {
        str(pid_of[victim]), str(pid_of[survivor])}
    assert_same_results(rows, read_csv(out), local_sweep)


def test_a_killed_client_resumes_without_recomputing(cluster, local_sweep, tmp_path):
    out = tmp_path / "cluster_sweep"
    runs = out / "runs"
    sweep = start_sweep(out, cluster.address)
    try:
        wait_for(lambda: len(list(runs.glob("run_*.json"))) >= 2 or sweep.poll() is not None,
                 SWEEP_TIMEOUT_S, "two runs written")
        kill_group(sweep)
        sweep.wait(timeout=10)
    finally:
        stop(sweep)
    assert sweep.returncode == -signal.SIGKILL, (out / "client_log.txt").read_text()
    kept = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in runs.glob("run_*.json")}
    assert 2 <= len(kept) < N
    for p in runs.glob("run_*.json"):  # a complete row, as written
        assert json.loads(p.read_text())["index"] == int(p.stem.split("_")[1])

    resume = start_sweep(out, cluster.address, "--resume", log="resume_log.txt")
    log = finish(resume, out / "resume_log.txt")
    assert resume.returncode == local_sweep[0], log
    missing = sorted(set(range(N)) - {int(n[4:8]) for n in kept})
    assert f"{N} runs ({len(missing)} run now)" in log
    done = sorted(int(line.split()[1]) for line in log.splitlines()
                  if line.strip().startswith("run ") and " done (" in line)
    assert done == missing  # exactly the runs the killed client had not written
    # The finished runs were not rewritten (an atomic rewrite would change the inode).
    assert {n: (runs / n).stat().st_ino for n in kept} == {n: v[0] for n, v in kept.items()}
    assert {n: (runs / n).stat().st_mtime_ns for n in kept} == {n: v[1]
                                                                for n, v in kept.items()}
    rows = read_runs(out)
    assert_same_results(rows, read_csv(out), local_sweep)
    # A resume with nothing left does nothing.
    again = subprocess.run([sys.executable, SWEEP, *SWEEP_ARGS, "--scheduler", cluster.address,
                            "--out", out, "--resume"], capture_output=True, text=True,
                           timeout=SWEEP_TIMEOUT_S)
    assert f"{N} runs (0 run now)" in again.stdout, again.stderr
