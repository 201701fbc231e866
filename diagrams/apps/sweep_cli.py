"""Robustness sweep on Dask: N randomized variants of a scenario (see diagrams/apps/sweep.py).

Locally (an embedded LocalCluster on all cores):
    python scripts/sweep.py --n 200
On an existing Dask cluster (each worker needs this project installed, pip install -e
".[sweep]", the same as this machine):
    python scripts/sweep.py --n 200 --scheduler tcp://HOST:8786
A worker that dies mid-run has its run redone elsewhere; a killed sweep is continued with
--resume (finished runs are kept, none is computed twice). Runs use the fused controller
stack unless --controller-stack modular (the same numbers). Outputs in --out (default
results/sweep/): runs/run_NNNN.json (one per run, written when it finishes),
sweep_config.json, sweep.csv, sweep_summary.json (with a "benchmark": runs per hour and the
time per run), fig_sweep.png.
"""

import argparse
import pathlib
import sys

# The checkout (for the default results/ folders).
ROOT = pathlib.Path(__file__).resolve().parents[2]

from diagrams.scenario.options import CONTROLLER_STACKS


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", metavar="NAME", default="paper_position_only",
                   help="scenario name, in the shipped scenarios or --config (default: "
                        "%(default)s)")
    p.add_argument("--config", metavar="FILE.yaml",
                   help="scenario file (default: the shipped scenarios/*.yaml); a file "
                        "holding one scenario at its top level is swept as that scenario")
    p.add_argument("--n", type=int, default=200, help="number of runs (200)")
    p.add_argument("--seed", type=int, default=0, help="sweep seed (0)")
    p.add_argument("--duration", type=float, default=4.0, help="simulated s per run (4)")
    p.add_argument("--out", metavar="DIR", default=str(ROOT / "results" / "sweep"),
                   help="output folder: runs/, sweep.csv, sweep_summary.json, fig_sweep.png "
                        "(default: results/sweep/)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler")
    p.add_argument("--workers", type=int, default=None, help="local workers (all cores)")
    p.add_argument("--resume", action="store_true", help="keep finished runs, do the rest")
    p.add_argument("--controller-stack", choices=CONTROLLER_STACKS, default="fused",
                   help="the controller's diagram: fused (default, faster) or modular (one "
                        "system per equation); the same numbers")
    args = p.parse_args(argv)
    try:  # the [sweep] extra, checked before any work
        import dask.distributed  # noqa: F401
    except ImportError as e:
        print(f"error: the sweep runs on Dask, which is not installed ({e}); install the "
              f"[sweep] extra: pip install -e \".[sweep]\" (from the repository's root)",
              file=sys.stderr)
        return 2

    from diagrams.scenario.fields import scenario_names, shipped_scenario_files
    from diagrams.apps.sweep import SweepError, run_sweep
    from diagrams.world.validation import ScenarioError, load_runs

    try:
        runs = load_runs(args.config, [args.scenario] if args.config is None else None)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    name = runs[0][0]
    if args.config:
        path = pathlib.Path(args.config)
    else:  # the shipped file that holds the scenario
        path = next(f for f in shipped_scenario_files() if name in scenario_names(f))
    single = args.config is not None and name == path.stem
    if args.n < 1 or args.duration <= 0:
        print("error: --n must be >= 1 and --duration > 0", file=sys.stderr)
        return 2
    try:
        rows, executed = run_sweep(path.read_text(), None if single else name, args.n,
                                   args.seed, args.duration, pathlib.Path(args.out),
                                   args.scheduler, args.workers, args.resume,
                                   controller_stack=args.controller_stack)
    except (FileExistsError, SweepError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # RunsFailed, or the cluster went away
        print(f"error: {type(e).__name__}: {e}\nthe finished runs are kept in {args.out}: "
              f"--resume retries the others", file=sys.stderr)
        return 1
    stable = sum(r["stable"] for r in rows)
    print(f"{len(rows)} runs ({executed} run now): {stable} stable, {len(rows) - stable} "
          f"diverged; results in {args.out}")
    return 0 if stable == len(rows) else 1
