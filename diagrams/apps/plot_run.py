"""Redraws a run folder's figures from its log.npz and summary.json, without running it again.

The figures are drawn by the same code as a run's (diagrams/results/figures.py, `make_all`) and
written atomically (a reader sees the old file or the whole new one). As after
`run_experiment.py` with both runs, paper_position_only's Fig. 4 overlays the full-pose run
of a sibling paper_full_pose/ folder, and paper_position_only_internal_wrench/ gets
fig_internal_wrench_comparison.png when a sibling paper_position_only_60s/ exists.

Exit status: 0 done, 2 bad input (not a run folder; nothing written).
"""

import argparse
import pathlib
import sys

# The checkout (for the default results/ folders).
ROOT = pathlib.Path(__file__).resolve().parents[2]

# A run folder's name -> the sibling whose run Fig. 4 overlays (diagrams/apps/report.py's pairing)
FIG4_COMPARISON = {"paper_position_only": "paper_full_pose"}
# A run folder's name -> the sibling it is compared with in fig_internal_wrench_comparison.png
INTERNAL_COMPARISON = {"paper_position_only_internal_wrench": "paper_position_only_60s"}


def parse_args(argv):
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", metavar="RUN_DIR",
                   help="a run's results folder (holding log.npz and summary.json), "
                        "e.g. results/paper_position_only")
    p.add_argument("--compare", metavar="DIR",
                   help="a run folder whose commanded joints Fig. 4 overlays (dash-dot); "
                        "default: the sibling paper_full_pose/ for paper_position_only/")
    p.add_argument("--no-compare", action="store_true",
                   help="no overlay in Fig. 4, even for paper_position_only/")
    p.add_argument("--out", metavar="DIR",
                   help="folder to write the figures into (default: RUN_DIR itself)")
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    from diagrams.results.figures import RunDirError, fig_internal_comparison, load_run, make_all
    from diagrams.files import atomic_path

    run_dir = pathlib.Path(args.run_dir)
    try:
        run = load_run(run_dir)
        comparison = None
        if args.compare is not None and not args.no_compare:
            comparison = load_run(args.compare)
        elif not args.no_compare and run_dir.resolve().name in FIG4_COMPARISON:
            sibling = run_dir.resolve().parent / FIG4_COMPARISON[run_dir.resolve().name]
            if (sibling / "log.npz").is_file():
                comparison = load_run(sibling)
        internal = None
        if run_dir.resolve().name in INTERNAL_COMPARISON:
            sibling = run_dir.resolve().parent / INTERNAL_COMPARISON[run_dir.resolve().name]
            if (sibling / "log.npz").is_file():
                internal = load_run(sibling)
    except RunDirError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = pathlib.Path(args.out) if args.out else run_dir
    out.mkdir(parents=True, exist_ok=True)
    written = make_all(run, out, comparison)
    if internal is not None:
        path = out / "fig_internal_wrench_comparison.png"
        with atomic_path(path) as tmp:
            fig_internal_comparison(internal, run, tmp)
        written.append(path)
    if not written:
        print(f"{run_dir}: fewer than two samples logged: no figures", file=sys.stderr)
    for p in written:
        print(p)
    return 0
