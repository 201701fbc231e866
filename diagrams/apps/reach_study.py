"""Reach study: how far can the secondary task push q1 under each primary task?

For each task (full pose, position only) and each q1 command from 5 to 90 deg in steps of
5 (q9 -> -10 deg as in the paper), runs the paper's experiment and records whether q1
converges to within 0.5 deg of its command while the primary task holds (object position
drift at most 5 mm; under full pose also a final rotation of at most 1 deg) and the run
stays stable. Writes reach.json ({"full_pose": {"q1_reach_max_deg": ...}, "position_only":
{...}}, plus every run's numbers) and fig_reach.png into --out (default results/reach/).
Runs in parallel on all cores, on the fused controller stack unless --controller-stack
modular (the same numbers, about 2.5 x slower).
"""

import argparse
import json
import os
import pathlib
import sys
from concurrent.futures import ProcessPoolExecutor

# The checkout (for the default results/ folders).
ROOT = pathlib.Path(__file__).resolve().parents[2]

TASKS = ["full_pose", "position_only"]
TOL_DEG = 0.5
DRIFT_MAX_M = 5e-3
ROTATION_MAX_DEG = 1.0

from diagrams.scenario.options import CONTROLLER_STACKS


def one_run(args):
    task, q1_cmd, duration, base, stack = args
    from diagrams.apps.run import simulate
    from diagrams.world.validation import load_runs

    sc = load_runs(None, [base])[0][1]
    sc.controller_stack = stack
    sc.task = task
    sc.joint_targets_deg = {"q1": float(q1_cmd), "q9": -10.0}
    s = simulate(sc, name=f"reach_{task}_{q1_cmd}", duration_s=duration, progress=False).summary
    q1 = s.get("joints_final_deg", {}).get("q1", float("nan"))
    holds = (not s["diverged"]) and s.get("object_position_drift_max_m", 1.0) <= DRIFT_MAX_M
    if task == "full_pose":
        holds = holds and s.get("object_rotation_final_deg", 180.0) <= ROTATION_MAX_DEG
    return {"task": task, "q1_command_deg": q1_cmd, "q1_final_deg": q1,
            "q9_final_deg": s.get("joints_final_deg", {}).get("q9", float("nan")),
            "converged": bool(holds and abs(q1 - q1_cmd) <= TOL_DEG),
            "primary_holds": bool(holds), "diverged": s["diverged"],
            "object_position_drift_max_m": s.get("object_position_drift_max_m"),
            "object_rotation_final_deg": s.get("object_rotation_final_deg")}


def _parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", metavar="DIR", default=str(ROOT / "results" / "reach"),
                   help="output folder for reach.json and fig_reach.png "
                        "(default: results/reach/)")
    p.add_argument("--scenario", metavar="NAME", default="paper_position_only",
                   help="the shipped scenario each run starts from; its task and q1/q9 "
                        "targets are replaced (default: %(default)s)")
    p.add_argument("--duration", type=float, default=6.0, help="simulated s per run (6)")
    p.add_argument("--step", type=float, default=5.0, help="q1 command step, deg (5)")
    p.add_argument("--max", type=float, default=90.0, help="largest q1 command, deg (90)")
    p.add_argument("--workers", metavar="N", type=int, default=os.cpu_count(),
                   help="parallel processes, one run each (default: all %(default)s cores)")
    p.add_argument("--controller-stack", choices=CONTROLLER_STACKS, default="fused",
                   help="the controller's diagram: fused (default, faster) or modular (one "
                        "system per equation); the same numbers")
    p.add_argument("--plot-only", action="store_true",
                   help="redraw fig_reach.png from an existing reach.json in --out")
    return p.parse_args(argv)


def _refusal(args) -> str:
    """Why the study cannot run on --scenario ('' when it can)."""
    from diagrams.scenario.fields import robot_of
    from diagrams.world.validation import ScenarioError, joint_names_of, load_runs

    try:
        (_, base), = load_runs(None, [args.scenario])
    except ScenarioError as e:
        return str(e)
    missing = [q for q in ("q1", "q9") if q not in joint_names_of(robot_of(base))]
    if missing:
        return (f"--scenario {args.scenario!r}: the reach study steps the paper's q1 and "
                f"q9; this robot has no joint {missing[0]!r}")
    return ""


def _study(args) -> dict:
    """reach.json's content: every command under each task, run in parallel."""
    import numpy as np

    commands = [float(c) for c in np.arange(args.step, args.max + 1e-9, args.step)]
    jobs = [(task, c, args.duration, args.scenario, args.controller_stack)
            for task in TASKS for c in commands]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(one_run, jobs))
    report = {}
    for task in TASKS:
        mine = [r for r in rows if r["task"] == task]
        ok = [r["q1_command_deg"] for r in mine if r["converged"]]
        report[task] = {"q1_reach_max_deg": max(ok) if ok else None,
                        "converged_commands_deg": ok, "runs": mine}
    report["settings"] = {"duration_s": args.duration, "tolerance_deg": TOL_DEG,
                          "drift_max_m": DRIFT_MAX_M, "rotation_max_deg": ROTATION_MAX_DEG,
                          "q9_command_deg": -10.0, "controller_stack": args.controller_stack}
    return report


def _figure(report: dict, path: pathlib.Path):
    """fig_reach.png: q1 reached and the true object's rotation against the command."""
    import matplotlib.pyplot as plt

    from diagrams.files import atomic_path

    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(6, 7), sharex=True)
    cmds = [r["q1_command_deg"] for r in report[TASKS[0]]["runs"]]
    ax.plot(cmds, cmds, "k:", lw=1, label="command")
    for task, style in zip(TASKS, ["o-", "s--"]):
        mine = report[task]["runs"]
        x = [r["q1_command_deg"] for r in mine]
        ax.plot(x, [r["q1_final_deg"] for r in mine], style,
                label=f"{task} (reach {report[task]['q1_reach_max_deg']} deg)")
        ax2.plot(x, [r["object_rotation_final_deg"] for r in mine], style, label=task)
    ax2.axhline(ROTATION_MAX_DEG, color="gray", ls=":", lw=1,
                label=f"full pose holds: rotation <= {ROTATION_MAX_DEG:g} deg")
    ax2.set_yscale("symlog", linthresh=1.0)
    ax.set_ylabel(f"q1 after {report['settings']['duration_s']:g} s (deg)")
    ax2.set_ylabel("true object rotation (deg)")
    ax2.set_xlabel("q1 command (deg)")
    ax.set_title("Reach of the secondary task under each primary task (q9 -> -10 deg)",
                 fontsize=9)
    ax.legend(fontsize=8)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)


def main(argv=None):
    args = _parse_args(argv)
    refusal = _refusal(args)
    if refusal:
        print(f"error: {refusal}", file=sys.stderr)
        return 2
    from diagrams.files import write_text_atomic

    out = pathlib.Path(args.out)
    if args.plot_only:
        report = json.loads((out / "reach.json").read_text())
    else:
        report = _study(args)
        out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out / "reach.json", json.dumps(report, indent=2))
    _figure(report, out / "fig_reach.png")
    for task in TASKS:
        print(f"{task}: largest q1 command reached within {TOL_DEG} deg: "
              f"{report[task]['q1_reach_max_deg']} deg")
    print(f"wrote {out / 'reach.json'}")
    return 0
