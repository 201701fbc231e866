"""Robustness sweep: N randomized variants of a scenario, run on Dask.

Each variant i draws, from a generator seeded by (seed, i):
- the true object mass, from -50% to +50% of the nominal;
- the bushing force stiffness, a factor in [0.5, 2] of the scenario's (its stable range at
  the 0.5 ms step; damping kept, torque stiffness scaled alike);
- force/torque sensor noise (std up to 0.5 N, 0.05 N m) and bias (up to 0.5 N per axis);
- the controller's believed object mass, within -20% to +20% of the true one;
- an external push on the object: a random direction, 0 to 10 N, on from 1 s for 1 s.

The interaction-force error and settling are taken on 25 ms moving averages of f_ij (the
sensor noise alone exceeds the 2% band sample by sample).

Faults. A run is a task that is a pure function of (scenario, variant, duration, controller
stack): the variant carries its own noise seed, so a task that Dask reruns after its worker
died (the scheduler's `allowed-failures`, 3 by default, reruns it elsewhere) gives the same
row. The client, not the workers, writes each row, to runs/run_NNNN.json, as soon as its
task finishes: written to a temporary file and hard-linked into place, so a reader sees no
file or the whole one and a row already recorded is never replaced (a run is recorded
exactly once). A killed client loses only the runs in flight; --resume keeps every complete
run file (one whose variant is the one this sweep draws for its index and which holds every
result key), recomputes the rest, and refuses to mix sweeps (sweep_config.json: the
scenario, seed, duration and controller stack). Workers need not share a file system with
the client.
"""

import csv
import hashlib
import json
import os
import pathlib
import socket
import statistics
import tempfile
import time

import numpy as np

from diagrams.files import atomic_path, current_umask, write_text_atomic
from diagrams.results.response import settling_time
from diagrams.world.plant import object_model_mass
from diagrams.apps.run import simulate
from diagrams.scenario.fields import ExternalWrench, load_scenario_text, resolved_scenario_yaml, robot_of

PUSH_START_S = 1.0
PUSH_DURATION_S = 1.0
DEFAULT_CONTROLLER_STACK = "fused"  # the same numbers as "modular" (docs/faults.md "Robustness")


class SweepError(ValueError):
    """The sweep cannot start as asked: its --out holds another sweep's runs, or the
    scenario cannot run on the chosen controller stack."""


class RunsFailed(RuntimeError):
    """Runs whose task raised (or whose workers kept dying: Dask's KilledWorker); the
    other runs are recorded, and --resume retries these."""


# The keys of a row that say how its run was executed, not what it gave: they differ from
# one execution of the same task to the next (timings, the worker). Every other key is a
# pure function of the task's inputs.
EXECUTION_KEYS = ("wall_time_s", "task_time_s", "setup_time_s", "worker")
# What a complete run file holds besides the variant's own keys.
RESULT_KEYS = ("stable", "diverged_reason", "joint_error_max_deg", "object_drift_max_m",
               "object_drift_final_m", "interaction_force_error_N",
               "interaction_force_settling_s", "internal_force_other_max_N", "sim_time_s",
               "controller_stack") + EXECUTION_KEYS


def draw_variant(seed: int, index: int) -> dict:
    """Variant `index` of a sweep seeded `seed` (the same for the same pair, anywhere)."""
    rng = np.random.default_rng((int(seed), int(index)))
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    return {
        "index": int(index),
        "mass_factor": float(rng.uniform(0.5, 1.5)),
        "stiffness_factor": float(rng.uniform(0.5, 2.0)),
        "force_std_N": float(rng.uniform(0.0, 0.5)),
        "torque_std_N_m": float(rng.uniform(0.0, 0.05)),
        "force_bias_N": rng.uniform(-0.5, 0.5, 3).tolist(),
        "believed_mass_factor": float(rng.uniform(0.8, 1.2)),
        "push_N": (float(rng.uniform(0.0, 10.0)) * direction).tolist(),
        "noise_seed": int(rng.integers(0, 2**31 - 1)),
    }


def apply_variant(scenario, v: dict, nominal_mass: float):
    """Sets variant `v`'s masses, bushing stiffness, sensor noise and push in `scenario`."""
    sc = scenario
    sc.object_mass_kg = nominal_mass * v["mass_factor"]
    sc.controller_object_mass_kg = sc.object_mass_kg * v["believed_mass_factor"]
    b = sc.bushing
    b.force_stiffness_N_per_m = [k * v["stiffness_factor"] for k in b.force_stiffness_N_per_m]
    b.torque_stiffness_N_m_per_rad = [
        k * v["stiffness_factor"] for k in b.torque_stiffness_N_m_per_rad]
    n = sc.sensor_noise
    n.force_std_N, n.torque_std_N_m = v["force_std_N"], v["torque_std_N_m"]
    n.force_bias_N, n.seed = list(v["force_bias_N"]), v["noise_seed"]
    sc.external_wrench = ExternalWrench(start_time_s=PUSH_START_S, duration_s=PUSH_DURATION_S,
                                        wrench=list(v["push_N"]) + [0.0, 0.0, 0.0],
                                        frame="world")
    return sc


_NOMINAL_MASS: dict = {}


def _nominal_mass(scenario_yaml, scenario_name, sc) -> float:
    """The scenario's object mass, or its model's; the model parsed once per process
    (about 0.1 s a run otherwise)."""
    if sc.object_mass_kg is not None:
        return sc.object_mass_kg
    key = (scenario_yaml, scenario_name)
    if key not in _NOMINAL_MASS:
        _NOMINAL_MASS[key] = object_model_mass(robot_of(sc))
    return _NOMINAL_MASS[key]


def variant_scenario(scenario_yaml: str, scenario_name: str | None, v: dict, duration: float,
                     controller_stack: str = DEFAULT_CONTROLLER_STACK):
    """The scenario one run of the sweep runs: the base with variant `v` applied, for
    `duration` s on `controller_stack` (a pure function of its arguments)."""
    sc = load_scenario_text(scenario_yaml, scenario_name)
    sc.controller_stack = controller_stack
    nominal = _nominal_mass(scenario_yaml, scenario_name, sc)
    apply_variant(sc, v, nominal_mass=nominal)
    sc.duration_s = float(duration)
    return sc


def scenario_path(runs_dir: pathlib.Path, index: int) -> pathlib.Path:
    """The resolved scenario of run `index` (its row's ``scenario_file`` names it)."""
    return runs_dir / f"run_{index:04d}.scenario.yaml"


def run_variant(scenario_yaml: str, scenario_name: str | None, v: dict, duration: float,
                controller_stack: str = DEFAULT_CONTROLLER_STACK):
    """One run (a task on a Dask worker): returns its result row. A pure function of its
    arguments but for EXECUTION_KEYS."""
    start = time.perf_counter()
    sc = variant_scenario(scenario_yaml, scenario_name, v, duration, controller_stack)
    result = simulate(sc, name=f"sweep_{v['index']:04d}", duration_s=duration, progress=False)
    s = result.summary
    errors = s.get("joint_errors_final_deg", {})
    f_target = s.get("interaction_force_target_N", [np.nan])
    # With sensor noise a single sample of f_ij says little: use 25 ms moving averages.
    t, f = result.log["t"], result.log["interaction_force_measured"]
    window = max(1, int(round(0.025 / sc.controller_period_s)))
    kernel = np.ones(window) / window
    smooth = (np.stack([np.convolve(f[:, k], kernel, mode="valid") for k in range(f.shape[1])],
                       axis=1) if len(t) > window else f)
    ts = t[window - 1:] if len(t) > window else t
    f_final = smooth[-1] if len(smooth) else [np.nan]
    settle = [settling_time(ts, smooth[:, k], f_target[k]) if len(smooth) else None
              for k in range(f.shape[1])]
    settle = [None if x is None or not np.isfinite(x) else x for x in settle]
    row = dict(v)
    row.update({
        "stable": not s["diverged"],
        "diverged_reason": s.get("diverged_reason", ""),
        "joint_error_max_deg": max((abs(e) for e in errors.values()), default=float("nan")),
        "object_drift_max_m": s.get("object_position_drift_max_m", float("nan")),
        "object_drift_final_m": s.get("object_position_drift_final_m", float("nan")),
        "interaction_force_error_N": float(np.max(np.abs(np.subtract(f_final, f_target)))),
        "interaction_force_settling_s": (max(settle) if settle and None not in settle
                                         else None),
        "internal_force_other_max_N": s.get("internal_force_other_max_N"),
        "sim_time_s": s.get("sim_time_s"),
        "controller_stack": controller_stack,
    })
    task = time.perf_counter() - start
    wall = s.get("wall_time_s")
    row.update({
        # Simulator.AdvanceTo alone; the whole task; the rest: diagram build with its
        # warm-up tick, scenario parsing, log collection and the summary.
        "wall_time_s": wall,
        "task_time_s": task,
        "setup_time_s": task - wall if wall is not None else None,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    })
    return row


def run_path(runs_dir: pathlib.Path, index: int) -> pathlib.Path:
    return runs_dir / f"run_{index:04d}.json"


def read_complete_run(path: pathlib.Path, seed: int, index: int) -> dict | None:
    """The row in `path` if it is the complete result of run `index` (it parses and holds
    every result key), else None. Raises SweepError when it is complete but of another
    sweep (its variant is not draw_variant(seed, index))."""
    try:
        row = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(row, dict) or any(k not in row for k in RESULT_KEYS):
        return None
    variant = json.loads(json.dumps(draw_variant(seed, index)))  # as a JSON file holds it
    if any(row.get(k) != x for k, x in variant.items()):
        raise SweepError(f"{path} is run {index} of another sweep (not seed {seed}): choose "
                         f"another --out")
    return row


def write_once(path: pathlib.Path, text: str) -> bool:
    """Writes `text` to `path` unless `path` exists: a temporary file beside it, synced,
    then hard-linked to `path` (which fails if another writer got there first), so a
    reader sees no file or the whole one and a file once written is never replaced.
    True when this call wrote it."""
    path = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~current_umask())
        try:
            os.link(tmp, path)
        except FileExistsError:
            return False
        except OSError:  # a file system without hard links: replace if still absent
            if path.exists():
                return False
            os.replace(tmp, path)
        return True
    finally:
        pathlib.Path(tmp).unlink(missing_ok=True)


def sweep_config(scenario_yaml, scenario_name, seed, duration, controller_stack) -> dict:
    """What makes two sweeps the same sweep (their run i then is the same task)."""
    return {"scenario_sha256": hashlib.sha256(scenario_yaml.encode()).hexdigest(),
            "scenario": scenario_name, "seed": int(seed), "duration_s": float(duration),
            "controller_stack": controller_stack}


def _task_key(config: dict, index: int) -> str:
    digest = hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]
    return f"sweep-{digest}-{index:04d}"


def _prepare(out: pathlib.Path, config: dict, n: int, seed: int, resume: bool, log) -> list:
    """The runs folder made ready (a killed writer's temporary files removed, the config
    written, incomplete runs removed); returns the variants still to run. Raises
    FileExistsError when `out` holds runs and not `resume`, SweepError when they are of
    another sweep."""
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    for stale in runs_dir.glob(".run_*"):  # temporary files of a killed writer
        stale.unlink(missing_ok=True)
    config_path = out / "sweep_config.json"
    present = sorted(runs_dir.glob("run_*.json"))
    if present and not resume:
        raise FileExistsError(f"{present[0]} exists: pass --resume to keep finished runs, "
                              f"or choose another --out")
    old = json.loads(config_path.read_text()) if config_path.exists() else None
    if present and old is not None and old != config:
        diff = [k for k in config if old.get(k) != config[k]]
        raise SweepError(f"{out} holds runs of a sweep with another "
                         f"{', '.join(f'{k} ({old.get(k)!r})' for k in diff)}: choose "
                         f"another --out")
    write_text_atomic(config_path, json.dumps(config, indent=2))
    todo = []
    for i in range(n):
        path = run_path(runs_dir, i)
        if path.exists():
            if read_complete_run(path, seed, i) is not None:
                continue
            log(f"  run {i:4d}: {path.name} is incomplete: recomputing it")
            path.unlink()
        todo.append(draw_variant(seed, i))
    return todo


def _record(runs_dir: pathlib.Path, row: dict, variant: dict, scenario_yaml, scenario_name,
            duration, controller_stack) -> bool:
    """Writes a finished run: its resolved scenario first, so that a row on disk always
    points at one, then the row; False when the row was already there (kept)."""
    index = row["index"]
    scenario_file = scenario_path(runs_dir, index)
    write_once(scenario_file, resolved_scenario_yaml(variant_scenario(
        scenario_yaml, scenario_name, variant, duration, controller_stack),
        f"sweep_{index:04d}"))
    row["scenario_file"] = scenario_file.name
    return write_once(run_path(runs_dir, index), json.dumps(row))


def _execute(todo: list, config: dict, runs_dir: pathlib.Path, scenario_yaml, scenario_name,
             duration, controller_stack, scheduler, workers, log) -> tuple[int, list]:
    """The runs of `todo` on a Dask cluster (the scheduler's, else a local one), each
    recorded as it finishes; returns (runs executed, their rows). RunsFailed after the
    others when a run's task failed."""
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=workers or os.cpu_count(), threads_per_worker=1,
                               processes=True, dashboard_address=None)
        client = Client(cluster)
    failed, executed, timings = {}, 0, []
    try:
        by_index = {v["index"]: v for v in todo}
        futures = {client.submit(run_variant, scenario_yaml, scenario_name, v, duration,
                                 controller_stack, pure=False,
                                 key=_task_key(config, v["index"])): v["index"]
                   for v in todo}
        for future in as_completed(futures):
            try:
                row = future.result()
            except Exception as e:  # noqa: BLE001 - recorded, the others go on
                failed[futures[future]] = f"{type(e).__name__}: {e}"
                log(f"  run {futures[future]:4d} FAILED: {failed[futures[future]]}")
                continue
            wrote = _record(runs_dir, row, by_index[row["index"]], scenario_yaml,
                            scenario_name, duration, controller_stack)
            executed += 1
            timings.append(row)
            log(f"  run {row['index']:4d} done ({executed}/{len(todo)}): "
                f"{'stable' if row['stable'] else 'DIVERGED'}, {row['task_time_s']:.1f} s "
                f"on {row['worker']}" + ("" if wrote else " (already recorded: kept)"))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    if failed:
        first = min(failed)
        raise RunsFailed(f"{len(failed)} of {len(todo)} runs failed ({sorted(failed)}; "
                         f"run {first}: {failed[first]}); the {executed} others are "
                         f"recorded")
    return executed, timings


def run_sweep(scenario_yaml, scenario_name, n, seed, duration, out: pathlib.Path,
              scheduler=None, workers=None, resume=False, log=print,
              controller_stack=DEFAULT_CONTROLLER_STACK):
    """Runs the sweep; returns (rows, number of runs executed now). Raises FileExistsError
    when `out` holds runs and not `resume`, SweepError when they are of another sweep,
    RunsFailed after the other runs when a run's task failed."""
    started = time.perf_counter()
    runs_dir = out / "runs"
    config = sweep_config(scenario_yaml, scenario_name, seed, duration, controller_stack)
    todo = _prepare(out, config, n, seed, resume, log)
    executed, timings = 0, []
    if todo:
        log(f"  {n - len(todo)} of {n} runs already done; computing {len(todo)}")
        executed, timings = _execute(todo, config, runs_dir, scenario_yaml, scenario_name,
                                     duration, controller_stack, scheduler, workers, log)
    rows = [json.loads(run_path(runs_dir, i).read_text()) for i in range(n)]
    bench = benchmark(timings, time.perf_counter() - started)
    write_outputs(rows, out, bench)
    if bench:
        log(benchmark_line(bench))
    return rows, executed


def benchmark(rows, elapsed_s: float) -> dict | None:
    """Throughput of the runs executed now: runs per hour of the sweep's wall clock
    (cluster start included), and per run the medians of the task, the simulation and the
    setup (diagram build with its warm-up tick, logs and summary) times on the workers."""
    if not rows:
        return None

    def med(key):
        vals = [r[key] for r in rows if r.get(key) is not None]
        return float(statistics.median(vals)) if vals else None

    return {"runs": len(rows), "elapsed_s": float(elapsed_s),
            "runs_per_hour": 3600.0 * len(rows) / elapsed_s if elapsed_s > 0 else None,
            "workers": len({r["worker"] for r in rows}),
            "task_time_median_s": med("task_time_s"), "sim_wall_median_s": med("wall_time_s"),
            "setup_time_median_s": med("setup_time_s"),
            "setup_time_max_s": max((r["setup_time_s"] for r in rows
                                     if r.get("setup_time_s") is not None), default=None),
            "controller_stack": rows[0].get("controller_stack")}


def benchmark_line(b: dict) -> str:
    return (f"benchmark: {b['runs']} runs in {b['elapsed_s']:.0f} s on {b['workers']} "
            f"workers: {b['runs_per_hour']:.0f} runs/hour; per run (median) "
            f"{b['task_time_median_s']:.2f} s, of which simulation "
            f"{b['sim_wall_median_s']:.2f} s and setup (diagram build + warm-up, logs, "
            f"summary) {b['setup_time_median_s']:.2f} s (max {b['setup_time_max_s']:.2f} s: "
            f"a worker's first run loads the compiled kernels); {b['controller_stack']} stack")


def _stat(rows, key):
    vals = [r[key] for r in rows if r["stable"] and r.get(key) is not None
            and np.isfinite(r[key])]
    if not vals:
        return {"worst": None, "median": None}
    return {"worst": float(np.max(vals)), "median": float(np.median(vals))}


def write_outputs(rows, out: pathlib.Path, bench: dict | None = None):
    """sweep.csv, sweep_summary.json (with `bench`, the throughput of the runs executed
    now, when given) and fig_sweep.png from the rows of every run."""
    keys = list(rows[0].keys()) if rows else []
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    for r in rows:
        w.writerow({k: (json.dumps(v) if isinstance(v, list) else v) for k, v in r.items()})
    write_text_atomic(out / "sweep.csv", buf.getvalue())
    summary = {
        "runs": len(rows),
        "stable": sum(r["stable"] for r in rows),
        "diverged": sum(not r["stable"] for r in rows),
        "diverged_runs": [r["index"] for r in rows if not r["stable"]],
    }
    for key in ["joint_error_max_deg", "object_drift_max_m", "object_drift_final_m",
                "interaction_force_error_N", "interaction_force_settling_s",
                "internal_force_other_max_N"]:
        summary[key] = _stat(rows, key)
    if bench:
        summary["benchmark"] = bench
    write_text_atomic(out / "sweep_summary.json", json.dumps(summary, indent=2))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stable = [r for r in rows if r["stable"]]
    fig, axs = plt.subplots(2, 2, figsize=(9, 6))
    panels = [("joint_error_max_deg", "final joint error max (deg)", 1.0),
              ("object_drift_final_m", "final object drift (mm)", 1e3),
              ("interaction_force_error_N", "final |f12 - f12*| (N)", 1.0),
              ("interaction_force_settling_s", "f12 2% settling (s)", 1.0)]
    for ax, (key, label, scale) in zip(axs.ravel(), panels):
        vals = [scale * r[key] for r in stable if r.get(key) is not None]
        ax.hist(vals, bins=20)
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
    fig.suptitle(f"Robustness sweep: {summary['stable']} stable, {summary['diverged']} diverged "
                 f"of {summary['runs']}", fontsize=10)
    fig.tight_layout()
    with atomic_path(out / "fig_sweep.png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return summary
