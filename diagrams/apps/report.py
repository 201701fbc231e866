"""Running several scenarios and reporting them against the paper's Section VII."""

import pathlib
import sys

from diagrams.results.figures import fig_internal_comparison, fig_joint_angles
from diagrams.files import atomic_path
from diagrams.apps.run import simulate, write_results

PAPER = {
    "paper_position_only": "joints reach 30 / -10 deg with no steady-state error; "
                           "position held; object rotates; f12 -> 20 N",
    # One line: why ours differ and where the docs explain it.
    "paper_full_pose": "joints stall at q1 = 1 deg, q9 = -6 deg on the paper's own arms, whose "
                       "Fig. 2 is missing; our reconstructed arms reach 30 / -10 "
                       "(docs/reproduction.md \"Faithful where it can be\", "
                       "docs/robots.md \"The robot\")",
}


# Fig. 4 of a position-only run gets the full-pose run of the same step as an overlay.
FIG4_PAIRS = {"paper_position_only": "paper_full_pose",
              "panda_position_only": "panda_full_pose"}


def _row(name, s):
    j = s["joints_final_deg"]
    f = s["interaction_force_final_N"]
    settle = s["interaction_force_settling_s"]
    other = s["internal_force_other_max_N"]
    # The commanded joints (those with stiffness): q1 and q9 in the paper.
    joints = "  ".join(f"{n} {j.get(n, float('nan')):7.2f}" for n in s["joint_targets_deg"])
    return (f"{name:38s} {joints}"
            f"  drift {1e3 * s['object_position_drift_max_m']:7.2f} mm"
            f"  rot {s['object_rotation_final_deg']:6.1f} deg"
            f"  f {', '.join(f'{v:.2f}' for v in f)} N"
            f"  settle {', '.join('n/a' if v is None else f'{v:.3f}' for v in settle)} s"
            f"  other {'n/a' if other is None else f'{other:.2f}'}"
            f"{'  DIVERGED' if s['diverged'] else ''}")


def run_many(runs, out: pathlib.Path, replay=True, progress=True) -> int:
    """Runs [(name, Scenario)], writes each folder under `out`, prints the results against
    the paper; returns the exit status (0 done, 1 a run diverged)."""
    meshcat = None
    if replay:
        from pydrake.geometry import Meshcat, MeshcatParams

        meshcat = Meshcat(MeshcatParams(host="localhost"))  # only records: no outside access
    results = {}
    status = 0
    for name, scenario in runs:
        print(f"{name}: {scenario.description}", file=sys.stderr)
        viz = meshcat if scenario.output.replay else None
        if viz is not None:
            viz.Delete()
            viz.DeleteRecording()
        result = simulate(scenario, name=name, meshcat=viz, progress=progress)
        html = viz.StaticHtml() if viz is not None else None
        write_results(result, out / name, replay_html=html,
                      figures=scenario.output.figures)
        for note in result.notes:
            if note not in _said:
                print(note, file=sys.stderr)
                _said.add(note)
        results[name] = result
        if result.summary["diverged"]:
            print(f"  diverged: {result.summary['diverged_reason']}", file=sys.stderr)
            status = 1
    # The paper's Fig. 4 shows the full-pose comparison beside the position-only run.
    for position_only, full_pose in FIG4_PAIRS.items():
        if position_only in results and full_pose in results:
            with atomic_path(out / position_only / "fig4_joint_angles.png") as tmp:
                fig_joint_angles(results[position_only], tmp, results[full_pose])
    if "paper_position_only_60s" in results and "paper_position_only_internal_wrench" in results:
        folder = out / "paper_position_only_internal_wrench"
        with atomic_path(folder / "fig_internal_wrench_comparison.png") as tmp:
            fig_internal_comparison(results["paper_position_only_60s"],
                                    results["paper_position_only_internal_wrench"], tmp)
    print("\nResults (final values; drift = max |p(t) - p(0)| of the true object):")
    for name, r in results.items():
        print(_row(name, r.summary))
        if name in PAPER:
            print(f"{'':38s} paper: {PAPER[name]}")
        print(f"{'':38s} -> {r.out_dir}")
    return status


_said = set()
