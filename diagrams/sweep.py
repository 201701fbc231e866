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

Each run's result is written atomically to runs/run_NNNN.json as soon as it finishes, so a
killed sweep loses nothing and --resume skips the runs already written.
"""

import csv
import json
import os
import pathlib

import numpy as np

from diagrams.files import atomic_path, write_text_atomic
from diagrams.metrics import settling_time
from diagrams.plant import object_model_mass
from diagrams.run import simulate
from diagrams.scenario import ExternalWrench, load_scenario_text, robot_of

PUSH_START_S = 1.0
PUSH_DURATION_S = 1.0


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


def run_variant(scenario_yaml: str, scenario_name: str | None, v: dict, duration: float):
    """One run (executed on a Dask worker): returns its result row."""
    sc = load_scenario_text(scenario_yaml, scenario_name)
    nominal = (sc.object_mass_kg if sc.object_mass_kg is not None
               else object_model_mass(robot_of(sc)))
    apply_variant(sc, v, nominal_mass=nominal)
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
        "wall_time_s": s.get("wall_time_s"),
    })
    return row


def run_sweep(scenario_yaml, scenario_name, n, seed, duration, out: pathlib.Path,
              scheduler=None, workers=None, resume=False, log=print):
    """Runs the sweep; returns (rows, number of runs executed now)."""
    from dask.distributed import Client, LocalCluster, as_completed

    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    todo = []
    for i in range(n):
        path = runs_dir / f"run_{i:04d}.json"
        if path.exists():
            if not resume:
                raise FileExistsError(f"{path} exists: pass --resume to keep finished runs, "
                                      f"or choose another --out")
            continue
        todo.append(draw_variant(seed, i))
    executed = 0
    if todo:
        cluster = None
        if scheduler:
            client = Client(scheduler)
        else:
            cluster = LocalCluster(n_workers=workers or os.cpu_count(), threads_per_worker=1,
                                   processes=True, dashboard_address=None)
            client = Client(cluster)
        try:
            futures = [client.submit(run_variant, scenario_yaml, scenario_name, v, duration,
                                     pure=False, key=f"sweep-run-{v['index']}") for v in todo]
            for future in as_completed(futures):
                row = future.result()
                write_text_atomic(runs_dir / f"run_{row['index']:04d}.json", json.dumps(row))
                executed += 1
                log(f"  run {row['index']:4d} done ({executed}/{len(todo)}): "
                    f"{'stable' if row['stable'] else 'DIVERGED'}")
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    rows = [json.loads((runs_dir / f"run_{i:04d}.json").read_text()) for i in range(n)]
    write_outputs(rows, out)
    return rows, executed


def _stat(rows, key):
    vals = [r[key] for r in rows if r["stable"] and r.get(key) is not None
            and np.isfinite(r[key])]
    if not vals:
        return {"worst": None, "median": None}
    return {"worst": float(np.max(vals)), "median": float(np.median(vals))}


def write_outputs(rows, out: pathlib.Path):
    """sweep.csv, sweep_summary.json and fig_sweep.png from the rows of every run."""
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
