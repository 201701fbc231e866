"""Kinematics search for the paper's missing Fig. 2.

Enumerates the arm descriptions the text allows (diagrams/apps/kinematics_search.py: shoulder
axis order and signs with q1 about +x, elbow axis, wrist axis order, left arm mirror or
copy), and for every one: (a) the initial-grasp gap (diagrams/world/validation.py
initial_contact_gaps), (b) the left elbow's response to a q1-only step under position only,
(c) the full-pose steady state of q1 and q9 by the quasi-static screening, both projectors.
Sign variants that are reparametrisations fall into one class; one representative per class
meeting (a) is then run with the real controller (fused stack): (b) position only with
only q1 commanded (--b-duration s), (d) position only with both projectors and (c)'s check,
full pose with both projectors (--duration s each): q1, q9 at 1, 2, 4, 6, 10 s, the plateau
and what ends it. Writes kinematics_search.json and kinematics_search.md (the table, sorted
by the distance of the full-pose steady state to the paper's (1, -6) deg) and the
candidates' SDF files (candidates/) into --out, atomically.
"""

import argparse
import json
import math
import os
import pathlib
import sys
import time
from concurrent.futures import ProcessPoolExecutor

# The checkout (for the default results/ folders).
ROOT = pathlib.Path(__file__).resolve().parents[2]

from diagrams.apps import kinematics_runs as kr
from diagrams.apps import kinematics_search as ks
from diagrams.files import write_text_atomic

SIM_KINDS = ("b_q1_only", "d_weighted", "d_plain", "c_weighted", "c_plain")


def _screen_job(args):
    name, fields, sdf = args
    return name, ks.screen(ks.Candidate(**fields), sdf)


def _sim_job(args):
    name, sdf, kind, duration = args
    t0 = time.perf_counter()
    run = kr.simulate_job(sdf, kind, duration)
    run["wall_s"] = time.perf_counter() - t0
    return name, kind, run


def _fmt(v, digits=2):
    return "-" if v is None else f"{v:.{digits}f}"


def _pair(a, b, digits=2):
    return f"{_fmt(a, digits)} / {_fmt(b, digits)}"


def class_rows(screens: dict) -> list[dict]:
    """One row per class: its representative (the first variant meeting (a), else the
    first), the variants, and the spread of their screened steady states (deg)."""
    classes = {}
    for name, row in screens.items():
        classes.setdefault(row["class"], []).append(name)
    out = []
    for key, names in classes.items():
        ok = [n for n in names if screens[n]["a_hands_on_object"]]
        # the shipped arms represent their class; else the first variant meeting (a)
        rep = (ks.SHIPPED.name if ks.SHIPPED.name in ok else (ok or names)[0])
        spread = 0.0
        for proj in ("inertia_weighted", "plain"):
            for j in ("q1_deg", "q9_deg"):
                vals = [screens[n]["c_screen"][proj][j] for n in ok]
                if vals:
                    spread = max(spread, max(vals) - min(vals))
        out.append({"class": key, "representative": rep, "variants": sorted(names),
                    "variants_meeting_a": len(ok), "screen_spread_deg": spread})
    return out


def _distance(q1, q9):
    return math.hypot(q1 - ks.PAPER_FULL_POSE_DEG[0], q9 - ks.PAPER_FULL_POSE_DEG[1])


def assemble(screens, sims, args) -> dict:
    rows = []
    for cls in class_rows(screens):
        rep = screens[cls["representative"]]
        row = {**cls, "candidate": {k: rep[k] for k in ("shoulder", "elbow", "wrist", "left",
                                                        "q9_axis", "name")},
               "a_hands_on_object": rep["a_hands_on_object"],
               "a_gap_mm": rep["a_gap_mm"], "a_gap_deg": rep["a_gap_deg"]}
        if rep["a_hands_on_object"]:
            row["q9_minus_moves_elbow_out_m_per_rad"] = rep["q9_minus_moves_elbow_out_m_per_rad"]
            row["b_screen"] = rep["b_screen"]
            row["c_screen"] = rep["c_screen"]
            d = [rep["c_screen"][p]["distance_to_paper_deg"] for p in ("inertia_weighted", "plain")]
            row["distance_screen_deg"] = min(d)
        runs = sims.get(cls["representative"], {})
        if runs:
            row["sim"] = {}
            for kind, run in runs.items():
                summ = kr.trajectory_summary(run)
                summ["wall_s"] = run.get("wall_s")
                summ["object_position_drift_max_m"] = run.get("object_position_drift_max_m")
                summ["object_rotation_final_deg"] = run.get("object_rotation_final_deg")
                if kind.startswith("d_"):
                    summ["reaches_30_m10"] = kr.reaches(run)
                if kind == "b_q1_only" and run.get("left_elbow_x_m"):
                    x = run["left_elbow_x_m"]
                    summ["left_elbow_dx_final_mm"] = 1e3 * (x[-1] - x[0])
                    summ["left_elbow_dx_max_in_mm"] = 1e3 * (max(x) - x[0])
                    summ["left_elbow_dx_max_out_mm"] = 1e3 * (x[0] - min(x))
                    summ["toward_torso"] = bool(max(x) - x[0] > 1e-3)
                if kind.startswith("c_"):
                    proj = "inertia_weighted" if kind == "c_weighted" else "plain"
                    scr = rep["c_screen"][proj]
                    summ["screen_vs_sim_deg"] = {
                        "q1": summ["q1_final_deg"] - scr["q1_deg"],
                        "q9": summ["q9_final_deg"] - scr["q9_deg"]}
                    summ["distance_to_paper_deg"] = _distance(summ["q1_final_deg"],
                                                              summ["q9_final_deg"])
                if args_keep_traces(args):
                    summ["trace"] = {k: run[k] for k in ("t", "q1_deg", "q9_deg")}
                row["sim"][kind] = summ
        rows.append(row)
    rows.sort(key=lambda r: (not r["a_hands_on_object"], r.get("distance_screen_deg", 1e9),
                             r["class"]))
    verified = []
    for r in rows:
        for kind in ("c_weighted", "c_plain"):
            s = r.get("sim", {}).get(kind)
            if s and not s["diverged"]:
                e = s["screen_vs_sim_deg"]
                verified.append({"class": r["class"], "run": kind,
                                 "q1_error_deg": e["q1"], "q9_error_deg": e["q9"],
                                 "within_1_deg": abs(e["q1"]) <= 1 and abs(e["q9"]) <= 1,
                                 "settled": (s["q1_last_second_span_deg"] < 0.1
                                             and s["q9_last_second_span_deg"] < 0.1)})
    best = None
    for r in rows:
        ok_bd = (r["a_hands_on_object"] and r.get("sim", {}).get("b_q1_only", {}).get("toward_torso")
                 and r.get("sim", {}).get("d_weighted", {}).get("reaches_30_m10"))
        for kind in ("c_weighted", "c_plain"):
            s = r.get("sim", {}).get(kind)
            if not s:
                continue
            close = (abs(s["q1_final_deg"] - 1.0) <= 1.0 and abs(s["q9_final_deg"] + 6.0) <= 1.5)
            cand = {"class": r["class"], "run": kind, "q1_deg": s["q1_final_deg"],
                    "q9_deg": s["q9_final_deg"], "distance_deg": s["distance_to_paper_deg"],
                    "meets_a_b_d": bool(ok_bd), "within_1_and_1_5_deg": bool(close)}
            if best is None or cand["distance_deg"] < best["distance_deg"]:
                best = cand
    return {"settings": {"quick": args.quick, "duration_s": args.duration,
                         "b_duration_s": args.b_duration, "targets_deg": ks.TARGETS_DEG,
                         "paper_full_pose_deg": ks.PAPER_FULL_POSE_DEG,
                         "reach_tolerance_deg": ks.REACH_TOL_DEG,
                         "candidates_screened": len(screens), "classes": len(rows)},
            "classes": rows, "screen_vs_sim": verified, "closest_simulated": best,
            "variants": screens}


def args_keep_traces(args):
    return not args.no_traces


def _class_row(r: dict) -> str:
    """One candidate class's row of the main table."""
    gap = _pair(r["a_gap_mm"], r["a_gap_deg"], 1)
    sim = r.get("sim", {})
    b = sim.get("b_q1_only")
    b_txt = (f"{b['left_elbow_dx_max_in_mm']:+.0f} / {b['left_elbow_dx_final_mm']:+.0f}"
             if b and "left_elbow_dx_final_mm" in b else "-")
    b_txt += f" [{'in' if r['b_screen']['toward_torso'] else 'out'}]"
    cs = r["c_screen"]

    def scr(p):
        c = cs[p]
        tag = {"unstable balance": " (unstable start)", "stable balance": " (stall)"}.get(
            c["q1"]["start"], "")
        return _pair(c["q1_deg"], c["q9_deg"]) + tag

    def run(kind, reach=False):
        x = sim.get(kind)
        if not x:
            return "-"
        txt = _pair(x["q1_final_deg"], x["q9_final_deg"])
        if x["diverged"]:
            txt += " (diverged)"
        elif reach:
            txt += " ok" if x["reaches_30_m10"] else " no"
        return txt

    return (f"| {r['class']} | {gap} | {b_txt} | {scr('inertia_weighted')} | "
            f"{scr('plain')} | {run('c_weighted')} | {run('c_plain')} | "
            f"{run('d_weighted', True)} | {run('d_plain', True)} | "
            f"{_fmt(r.get('distance_screen_deg'))} |")


def _plateau_text(p) -> str:
    if p is None:
        return "none"
    text = (f"{p['length_s']:.2f} s at {p['level_deg']:.1f} deg from {p['start_s']:.2f} s, "
            f"{p['ends']}")
    if p.get("departure_growth_rate_per_s"):
        text += f" (departure grows at {p['departure_growth_rate_per_s']:.1f}/s)"
    return text


def _trajectory_lines(report: dict) -> list:
    """The full-pose trajectories table (empty without simulated full-pose runs)."""
    traj = [r for r in report["classes"] if r.get("sim", {}).get("c_weighted")]
    if not traj:
        return []
    lines = ["", "Full-pose trajectories (q1 / q9, deg) and the q1 plateau:", "",
             "| class | projector | 1 s | 2 s | 4 s | 6 s | 10 s | q1 plateau |",
             "|---|---|---|---|---|---|---|---|"]
    for r in traj:
        for kind, label in (("c_weighted", "W"), ("c_plain", "P")):
            x = r["sim"].get(kind)
            if not x:
                continue
            cells = [_pair(x["q1"].get(f"{t:g}s"), x["q9"].get(f"{t:g}s"))
                     for t in ks.TRAJECTORY_TIMES_S]
            lines.append(f"| {r['class']} | {label} | " + " | ".join(cells)
                         + f" | {_plateau_text(x['plateau_q1'])} |")
    return lines


def _comparison_lines(report: dict) -> list:
    """Screening against simulation, and the closest simulated end state."""
    lines = []
    if report["screen_vs_sim"]:
        lines += ["", "Screening vs simulation (simulated end value minus screened steady "
                  "state, deg):", "", "| class | run | q1 | q9 | within 1 deg | settled |",
                  "|---|---|---|---|---|---|"]
        for v in report["screen_vs_sim"]:
            lines.append(f"| {v['class']} | {v['run']} | {v['q1_error_deg']:+.2f} | "
                         f"{v['q9_error_deg']:+.2f} | {'yes' if v['within_1_deg'] else 'no'} | "
                         f"{'yes' if v['settled'] else 'no'} |")
    b = report.get("closest_simulated")
    if b:
        lines += ["", f"Closest simulated full-pose end state: {b['class']} ({b['run']}): "
                  f"q1 = {b['q1_deg']:.2f}, q9 = {b['q9_deg']:.2f} deg, "
                  f"{b['distance_deg']:.2f} deg from (1, -6); within 1 / 1.5 deg: "
                  f"{'yes' if b['within_1_and_1_5_deg'] else 'no'}; meets (a), (b), (d): "
                  f"{'yes' if b['meets_a_b_d'] else 'no'}."]
    return lines


def markdown(report: dict) -> str:
    """kinematics_search.md: the classes table, the trajectories, the comparison."""
    s = report["settings"]
    lines = [
        "Kinematics search: every candidate class, sorted by the distance of its "
        "full-pose steady state (screening, the nearer of the two projectors) to the "
        "paper's (q1, q9) = (1, -6) deg. q1 about +x; targets q1 -> 30, q9 -> -10 deg. "
        f"Simulated runs are {s['duration_s']:g} s ((b): {s['b_duration_s']:g} s) with the real "
        "controller (fused stack). W = inertia-weighted projector, P = the paper's plain one.",
        "",
        "| class | (a) gap mm / deg | (b) left elbow dx, sim peak / end (mm, + = toward "
        "torso) [screen] "
        "| (c) screen W: q1 / q9 | (c) screen P: q1 / q9 | (c) sim W at end | (c) sim P at end "
        "| (d) position only W at end | (d) position only P at end | distance (deg) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    failing = {}
    for r in report["classes"]:
        if not r["a_hands_on_object"]:
            gap = _pair(r["a_gap_mm"], r["a_gap_deg"], 1)
            failing.setdefault((r["candidate"]["elbow"], gap), []).append(r)
            continue
        lines.append(_class_row(r))
    for (elbow, gap), rs in sorted(failing.items()):
        lines.append(f"| elbow {elbow}: every shoulder, wrist and q9 axis ({len(rs)} classes) "
                     f"| {gap} (fails) | - | - | - | - | - | - | - | - |")
    lines += _trajectory_lines(report) + _comparison_lines(report)
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", metavar="DIR", required=True,
                   help="output folder for kinematics_search.json, kinematics_search.md "
                        "and candidates/")
    p.add_argument("--workers", metavar="N", type=int, default=min(2, os.cpu_count() or 1),
                   help="parallel processes (default: %(default)s)")
    p.add_argument("--quick", action="store_true",
                   help="three candidates, short runs (for tests): 2 s, (b) 1 s")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated s of the (c) and (d) runs (default 10; --quick 2)")
    p.add_argument("--b-duration", type=float, default=None,
                   help="simulated s of the (b) run (default 3; --quick 1)")
    p.add_argument("--simulate", metavar="N", type=int, default=None,
                   help="simulate the N classes nearest (1, -6) by the screening that meet "
                        "(a), plus the shipped arms' class (default: all of them; --quick 1)")
    p.add_argument("--no-traces", action="store_true",
                   help="leave the 10 ms q1/q9 traces out of the JSON")
    args = p.parse_args(argv)
    args.duration = args.duration or (2.0 if args.quick else 10.0)
    args.b_duration = args.b_duration or (1.0 if args.quick else 3.0)
    if args.simulate is None:
        args.simulate = 1 if args.quick else 10 ** 6
    out = pathlib.Path(args.out)
    cdir = out / "candidates"
    cdir.mkdir(parents=True, exist_ok=True)
    cands = ks.candidates(quick=args.quick)
    jobs = []
    for c in cands:
        sdf = cdir / f"{c.name}.sdf"
        write_text_atomic(sdf, ks.humanoid_sdf(c))
        jobs.append((c.name, {k: getattr(c, k) for k in ("shoulder", "elbow", "wrist", "left")},
                     str(sdf)))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        screens = dict(pool.map(_screen_job, jobs, chunksize=8))
        print(f"screened {len(screens)} candidates in {time.perf_counter() - t0:.0f} s",
              flush=True)
        classes = [c for c in class_rows(screens)
                   if screens[c["representative"]]["a_hands_on_object"]]
        classes.sort(key=lambda c: min(
            screens[c["representative"]]["c_screen"][p]["distance_to_paper_deg"]
            for p in ("inertia_weighted", "plain")))
        chosen = classes[:args.simulate]
        shipped = [c for c in classes if ks.SHIPPED.name in c["variants"]]
        if not args.quick and shipped and shipped[0] not in chosen:
            chosen.append(shipped[0])  # the shipped arms, for comparison
        sim_jobs = [(c["representative"], str(cdir / f"{c['representative']}.sdf"), kind,
                     args.b_duration if kind == "b_q1_only" else args.duration)
                    for c in chosen for kind in SIM_KINDS]
        print(f"{len(classes)} classes meet (a); simulating {len(chosen)} of them "
              f"({len(sim_jobs)} runs)", flush=True)
        sims = {}
        for name, kind, run in pool.map(_sim_job, sim_jobs):
            sims.setdefault(name, {})[kind] = run
            print(f"  {name} {kind}: q1 {run['q1_deg'][-1]:.2f} q9 {run['q9_deg'][-1]:.2f} "
                  f"({run['wall_s']:.0f} s)", flush=True)
    report = assemble(screens, sims, args)
    report["settings"]["command"] = " ".join(["python", "scripts/kinematics_search.py"]
                                             + (argv if argv is not None else sys.argv[1:]))
    report["settings"]["wall_s"] = time.perf_counter() - t0
    write_text_atomic(out / "kinematics_search.json", json.dumps(report, indent=1))
    write_text_atomic(out / "kinematics_search.md", markdown(report))
    b = report["closest_simulated"]
    if b:
        print(f"closest simulated: {b['class']} ({b['run']}) q1 {b['q1_deg']:.2f} "
              f"q9 {b['q9_deg']:.2f} deg, {b['distance_deg']:.2f} deg from (1, -6)")
    print(f"wrote {out / 'kinematics_search.json'} and {out / 'kinematics_search.md'}")
    return 0
