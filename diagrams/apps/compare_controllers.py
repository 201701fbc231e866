"""The controllers side by side (`scripts/compare_controllers.py --out DIR`): the paper's
law, the task-priority QP and the object admittance (`controller: paper | qp | admittance`)
on the paper's experiment (position only, full pose), the push, the torque-limited runs at
120, 80 and 50 N m (the paper's law clipped and with `torque_limit_mode: priority`), the
contact press and slide, three fingers (the squeeze target 5 N, and 1 N where the friction
cones bind, both from a grasp that starts squeezed at 5 N, `initial_state.
preload_squeeze_N`, inside the cones; and 1 N from the shipped unsqueezed start), and the
Panda pair.

Writes DIR/controllers.json (every cell's numbers and the solver benchmark),
DIR/controllers.md (the table, as in docs/controllers.md) and one overlay figure per
scenario, DIR/<scenario>.png (the stiff joints' errors, the object's drift and the
interaction forces over time, one line per controller). Each cell is one run of the
shipped scenario with the fields of its row changed (`controller`, the torque limit, the
friction coefficient, the squeeze target), for its full duration unless `--duration`
caps it; the tick is timed separately (diagrams/apps/tick_probe.py: `--tick-samples`
states recorded from a run of 0.5 s, each tick from a fresh state).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import pathlib
import sys
import time

import numpy as np

# (row label, shipped scenario, field overrides, controllers)
ALL = ("paper", "qp", "admittance")
PAPER_PRIORITY = "paper (priority)"
ROWS = [
    ("paper experiment, position only", "paper_position_only", {}, ALL),
    ("paper experiment, full pose", "paper_full_pose", {}, ALL),
    ("push 10 N", "push_position_only", {}, ALL),
    ("torque limit 120 N m", "paper_position_only", {"torque_limit_N_m": 120.0},
     ALL + (PAPER_PRIORITY,)),
    ("torque limit 80 N m", "paper_position_only", {"torque_limit_N_m": 80.0},
     ALL + (PAPER_PRIORITY,)),
    ("torque limit 50 N m", "paper_position_only", {"torque_limit_N_m": 50.0},
     ALL + (PAPER_PRIORITY,)),
    ("contact press", "press_force", {}, ALL),
    ("contact slide", "slide", {}, ALL),
    ("three fingers, f* = 5 N", "three_finger_position_only",
     {"friction_coefficient": 0.5, "preload_squeeze_N": [5.0]}, ALL),
    ("three fingers, f* = 1 N (cones bind)", "three_finger_position_only",
     {"friction_coefficient": 0.5, "interaction_force_target_N": [1.0, 1.0, 1.0],
      "preload_squeeze_N": [5.0]}, ALL),
    ("three fingers, f* = 1 N, unsqueezed start", "three_finger_position_only",
     {"friction_coefficient": 0.5, "interaction_force_target_N": [1.0, 1.0, 1.0]},
     ("paper", "qp")),
    ("three fingers, f* = 5 N, squeeze time constant 0.5 s", "three_finger_position_only",
     {"friction_coefficient": 0.5, "squeeze_time_constant_s": 0.5}, ("admittance",)),
    ("Panda pair, position only", "panda_position_only", {}, ALL),
]


def _fields(controller: str, overrides: dict, base=None) -> dict:
    """The row's fields for one controller; the admittance cannot serve the internal-wrench
    PI (validation refuses the pair), so on a scenario that enables it (the Panda pair) its
    cell runs with it off (the cell's `fields` say so)."""
    fields = dict(overrides)
    if "preload_squeeze_N" in fields:  # a field of initial_state
        fields["initial_state"] = dataclasses.replace(
            base.initial_state, preload_squeeze_N=fields.pop("preload_squeeze_N"))
    if "squeeze_time_constant_s" in fields:  # a field of the admittance's
        fields["admittance"] = dataclasses.replace(
            base.admittance, squeeze_time_constant_s=fields.pop("squeeze_time_constant_s"))
    if controller == PAPER_PRIORITY:
        fields.update(controller="paper", torque_limit_mode="priority")
    else:
        fields["controller"] = controller
    if controller == "admittance" and base is not None and base.internal_wrench.enabled:
        fields["internal_wrench"] = dataclasses.replace(base.internal_wrench, enabled=False)
    return fields


def cell_numbers(result, tick) -> dict:
    """One cell's columns from a RunResult (summary and logs) and its tick timing."""
    from diagrams.results.controller_metrics import (
        friction_cone_violations,
        torque_limit_violations,
    )

    s, log, exp = result.summary, result.log, result.experiment
    errors = s.get("joint_errors_final_deg") or {}
    targets = s.get("interaction_force_target_N") or []
    final = s.get("interaction_force_final_N") or []
    out = {
        "diverged": s.get("diverged"), "diverged_reason": s.get("diverged_reason"),
        "sim_time_s": s.get("sim_time_s"),
        "joint_errors_final_deg": errors,
        "joint_error_max_deg": max((abs(v) for v in errors.values()), default=None),
        "drift_max_mm": 1e3 * s["object_position_drift_max_m"]
        if s.get("object_position_drift_max_m") is not None else None,
        "rotation_final_deg": s.get("object_rotation_final_deg"),
        "squeeze_error_final_N": max((abs(f - t) for f, t in zip(final, targets)),
                                     default=None),
        "squeeze_final_N": final,
        "internal_other_final": s.get("internal_force_other_final_N"),
        "torque_limit_violation_ticks": torque_limit_violations(exp, log)
        if len(log.get("t", [])) else None,
        "tick_median_us": tick.get("median_us") if tick else None,
        "tick_p99_us": tick.get("p99_us") if tick else None,
    }
    sc = exp.scenario
    types = tuple(exp.world.grasp.contact_types)
    if sc.friction_coefficient is not None and "finger" in types and len(log.get("t", [])):
        out["friction_cone_violation_ticks"], out["friction_cone_excess_max_N"] = \
            friction_cone_violations(types, sc.friction_coefficient, log)
    if s.get("qp_ticks") is not None:
        out["qp_ticks"] = s["qp_ticks"]
    for r in s.get("response") or []:
        if r.get("axis") == "x":
            out["push"] = {k: r[k] for k in ("final_m", "peak_m", "rms_vs_eq1_m",
                                             "rms_vs_eq23_m")}
    for k in ("contact_normal_force_final_N", "contact_normal_force_target_N"):
        if s.get(k) is not None:
            out[k] = s[k]
    if s.get("slide"):
        out["slide_lag_m"] = s["slide"].get("lag_m")
    return out


def _series(result):
    """Downsampled time series for the overlay figures."""
    log, exp = result.log, result.experiment
    t = log["t"]
    if len(t) < 2:
        return None
    k = max(1, len(t) // 1000)
    names = exp.joint_names
    stiff = [i for i, n in enumerate(names) if exp.scenario.gains.K_j.get(n, 0.0) != 0.0]
    q = log["arm_state"][::k, :len(names)]
    p = log["object_state_true"][::k, 4:7]
    return {"t": t[::k], "joint_errors_deg": np.rad2deg(q[:, stiff] - exp.q_target[stiff]),
            "stiff": [names[i] for i in stiff],
            "drift_mm": 1e3 * np.linalg.norm(p - log["object_state_true"][0, 4:7], axis=1),
            "f_ij": log["interaction_force_measured"][::k]}


COLORS = {"paper": "tab:blue", "qp": "tab:green", "admittance": "tab:purple",
          PAPER_PRIORITY: "tab:orange"}


def overlay_figure(label, series: dict, path, diverged: dict | None = None):
    """One figure per scenario: the stiff joints' errors (one line style per joint), the
    drift and the interaction forces, one colour per controller; a diverged run is drawn
    up to where it stopped, the axes scaled to the runs that did not diverge."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    diverged = diverged or {}
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.6))
    ranges = [[], [], []]
    for controller, s in series.items():
        if s is None:
            continue
        color = COLORS.get(controller)
        name = controller + (" (diverged)" if diverged.get(controller) else "")
        styles = ["-", "--", ":", "-."]
        for k in range(s["joint_errors_deg"].shape[1]):
            axes[0].plot(s["t"], s["joint_errors_deg"][:, k], styles[k % 4], color=color,
                         lw=1.2, label=f"{name}: {s['stiff'][k]}")
        axes[1].plot(s["t"], s["drift_mm"], color=color, lw=1.2, label=name)
        axes[2].plot(s["t"], s["f_ij"], color=color, lw=1.0)
        if not diverged.get(controller):
            for a, y in enumerate((s["joint_errors_deg"], s["drift_mm"], s["f_ij"])):
                if np.size(y):
                    ranges[a] += [float(np.nanmin(y)), float(np.nanmax(y))]
    for ax, r in zip(axes, ranges):
        if r:
            lo, hi = min(r), max(r)
            pad = 0.1 * (hi - lo) if hi > lo else 1.0
            ax.set_ylim(lo - pad, hi + pad)
        ax.grid(alpha=0.3)
    axes[0].set(title="stiff joints' errors q - q* (deg)", xlabel="t (s)")
    axes[1].set(title="object drift |p - p(0)| (mm)", xlabel="t (s)")
    axes[2].set(title="interaction forces f_ij (N)", xlabel="t (s)")
    axes[0].legend(fontsize=7)
    axes[1].legend(fontsize=8)
    fig.suptitle(label)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def solver_benchmark(repeats: int = 2000) -> dict:
    """The candidates on this QP (the paper's experiment with 80 N m limits at t = 0.3 s,
    QP1: 14 variables, 14 bounds, 14 torque rows): DAQP, quadprog, and pydrake's OSQP and
    Clarabel through MathematicalProgram (their times include building the program, as a
    per-tick use would), and the whole cascade with DAQP (cold and warm started) and
    quadprog. Times in us, the best of three batches."""
    from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver
    from pydrake.systems.analysis import Simulator

    from diagrams.experiment.build import build_diagram
    from diagrams.world.validation import load_runs, validate
    import systems.math.task_priority_qp as T

    (_, sc), = load_runs(names=["paper_position_only"])
    sc = validate(dataclasses.replace(sc, controller="qp", torque_limit_N_m=80.0), "bench")
    exp = build_diagram(sc)
    sim = Simulator(exp.diagram)
    ctx = sim.get_mutable_context()
    exp.initialize(ctx)
    sim.Initialize()
    sim.AdvanceTo(0.3)
    law = exp.systems["controller"]
    lc = law.GetMyContextFromRoot(ctx)
    kin, est = law.arm_kinematics_input.Eval(lc), law.grasp_estimate_input.Eval(lc)
    p = law.params
    Jh, rhs, qdd_ns, M, b, *_ = T.task_terms(
        kin.buffer, kin.layout.offsets, est.buffer, est.layout.offsets, p.hand, p.nv,
        law.external_wrench_input.Eval(lc), law.hand_wrench_input.Eval(lc),
        law.relative_acceleration_input.Eval(lc).reshape(-1, 3),
        law.relative_angular_acceleration_input.Eval(lc).reshape(-1, 3),
        law.object_pose_desired_input.Eval(lc), law.joint_position_desired_input.Eval(lc),
        p.M_o_inv, p.F_star, p.B_o, p.K_o, p.SpS, p.S_perp, p.B_j, p.K_j, p.M_j_inv,
        p.has_M_j, p.mode)
    W = M
    lim = np.full(p.nv, 80.0)
    qlo, qhi = T.joint_limit_bounds(kin.q, kin.v, law.qp.joint_lower, law.qp.joint_upper,
                                    law.qp.horizon_s, law.qp.margin_rad)
    args = (Jh, rhs, qdd_ns, M, b, W, law.eps, -lim, lim, qlo, qhi)
    H1, g1, A, lo, hi = T.primary_problem(Jh, rhs, M, b, W, law.eps, -lim, lim, True,
                                          qlo, qhi)
    nv = p.nv

    def best(fn, n):
        fn()
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            times.append((time.perf_counter() - t0) / n * 1e6)
        return min(times)

    def drake(solver):
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(nv)
        prog.AddQuadraticCost(H1, g1, x, is_convex=True)
        prog.AddLinearConstraint(A, lo[nv:], hi[nv:], x)
        prog.AddBoundingBoxConstraint(np.maximum(lo[:nv], -1e20), np.minimum(hi[:nv], 1e20),
                                      x)
        result = solver.Solve(prog)
        return result.get_x_val()

    x_daqp = T.solve_qp(H1, g1, A, lo, hi, nv, 0, "daqp")[0]
    out = {"problem": "QP1 of the paper's experiment with 80 N m limits at t = 0.3 s: "
                      f"{nv} variables, {nv} bounds, {A.shape[0]} torque rows"}
    qp1 = {"daqp": best(lambda: T.solve_qp(H1, g1, A, lo, hi, nv, 0, "daqp"), repeats),
           "quadprog": best(lambda: T.solve_qp(H1, g1, A, lo, hi, nv, 0, "quadprog"),
                            repeats // 4)}
    agree = {"quadprog": float(np.abs(T.solve_qp(H1, g1, A, lo, hi, nv, 0, "quadprog")[0]
                                      - x_daqp).max())}
    for name, solver in (("osqp (pydrake)", OsqpSolver()),
                         ("clarabel (pydrake)", ClarabelSolver())):
        if solver.available():
            qp1[name] = best(lambda: drake(solver), max(repeats // 20, 20))
            agree[name] = float(np.abs(drake(solver) - x_daqp).max())
    warm = T.cascade(*args)[3]
    out.update(qp1_us=qp1, qp1_max_difference_from_daqp=agree, cascade_us={
        "daqp": best(lambda: T.cascade(*args), repeats),
        "daqp warm started": best(lambda: T.cascade(*args, warm=warm), repeats),
        "quadprog": best(lambda: T.cascade(*args, solver="quadprog"), repeats // 4)})
    return out


def _fmt(v, spec=".2f"):
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return "-"
    return format(v, spec)


def markdown_table(cells: list) -> str:
    head = ("| scenario | controller | joint error max (deg) | drift max (mm) | rotation "
            "(deg) | squeeze error (N) | internal other (N) | torque-limit violations | "
            "friction-cone violations | tick median / p99 (us) | notes |")
    lines = [head, "|" + "---|" * 11]
    for c in cells:
        n = c["numbers"]
        notes = []
        if c.get("refused"):
            lines.append(f"| {c['row']} | {c['controller']} | refused by validation: "
                         f"{c['refused']} |" + " |" * 9)
            continue
        if "internal_wrench" in c.get("fields", {}):
            notes.append("internal-wrench PI off (the admittance cannot serve it)")
        if "admittance" in c.get("fields", {}):
            notes.append("admittance.squeeze_time_constant_s 0.5")
        if "initial_state" in c.get("fields", {}):
            notes.append("starts squeezed (initial_state.preload_squeeze_N)")
        if n.get("diverged"):
            notes.append(f"diverged: {n.get('diverged_reason', '')[:90]}")
        if n.get("push"):
            pu = n["push"]
            notes.append(f"push final {1e3 * pu['final_m']:.2f} mm, RMS vs (23) "
                         f"{1e3 * pu['rms_vs_eq23_m']:.2f} / vs (1) "
                         f"{1e3 * pu['rms_vs_eq1_m']:.2f} mm")
        if n.get("contact_normal_force_final_N") is not None:
            notes.append(f"normal force {n['contact_normal_force_final_N']:.2f} N "
                         f"(target {_fmt(n.get('contact_normal_force_target_N'))})")
        if n.get("qp_ticks"):
            q = {k: v for k, v in n["qp_ticks"].items() if v}
            if q:
                notes.append("QP: " + ", ".join(f"{k} {v}" for k, v in q.items()))
        if n.get("squeeze_final_N") and len(n["squeeze_final_N"]) > 1:
            notes.append("f_ij " + "/".join(f"{v:.2f}" for v in n["squeeze_final_N"]) + " N")
        cone = n.get("friction_cone_violation_ticks")
        cone_s = "-" if cone is None else f"{cone} (max {n['friction_cone_excess_max_N']:.2f} N)"
        other = n.get("internal_other_final")
        other = max(other) if isinstance(other, list) and other else other
        tick = (f"{_fmt(n.get('tick_median_us'), '.0f')} / {_fmt(n.get('tick_p99_us'), '.0f')}")
        lines.append(
            f"| {c['row']} | {c['controller']} | {_fmt(n.get('joint_error_max_deg'), '.3f')} "
            f"| {_fmt(n.get('drift_max_mm'), '.3f')} | {_fmt(n.get('rotation_final_deg'), '.1f')} "
            f"| {_fmt(n.get('squeeze_error_final_N'), '.3f')} | {_fmt(other, '.3f')} "
            f"| {_fmt(n.get('torque_limit_violation_ticks'), 'd')} | {cone_s} | {tick} "
            f"| {'; '.join(notes)} |")
    return "\n".join(lines) + "\n"


def solver_table(bench: dict) -> str:
    lines = [f"Problem: {bench['problem']}.", "",
             "| solver | QP1 (us) | max difference from DAQP |", "|---|---|---|"]
    for name, us in bench["qp1_us"].items():
        diff = bench["qp1_max_difference_from_daqp"].get(name)
        lines.append(f"| {name} | {us:.0f} | {'-' if diff is None else f'{diff:.1e}'} |")
    lines += ["", "| the cascade (QP1 + QP2 + assembly) | us |", "|---|---|"]
    lines += [f"| {name} | {us:.0f} |" for name, us in bench["cascade_us"].items()]
    return "\n".join(lines) + "\n"


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="folder for the table and figures")
    ap.add_argument("--duration", type=float, default=None,
                    help="cap every run's simulated duration (s); default: each scenario's")
    ap.add_argument("--only", action="append", default=[],
                    help="run only the rows whose label contains this text (repeatable)")
    ap.add_argument("--controllers", default=",".join(ALL + (PAPER_PRIORITY,)),
                    help="comma-separated controllers to run (default: all)")
    ap.add_argument("--tick-samples", type=int, default=120,
                    help="ticks timed per cell (0: no timing)")
    ap.add_argument("--no-solver-benchmark", action="store_true")
    return ap.parse_args(argv)


def main(argv=None) -> int:
    from diagrams.experiment.build import build_diagram
    from diagrams.apps.run import simulate
    from diagrams.apps.tick_probe import record_states, time_ticks
    from diagrams.world.validation import ScenarioError, load_runs, validate

    args = _parse(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    wanted = set(args.controllers.split(","))
    cells, started = [], time.perf_counter()
    for label, name, overrides, controllers in ROWS:
        if args.only and not any(o in label for o in args.only):
            continue
        (_, base), = load_runs(names=[name])
        series, diverged = {}, {}
        for controller in controllers:
            if controller not in wanted:
                continue
            fields = _fields(controller, overrides, base)
            try:
                sc = validate(dataclasses.replace(base, **fields), name)
            except ScenarioError as e:  # recorded, the other cells still run
                cells.append({"row": label, "scenario": name, "controller": controller,
                              "fields": {k: str(v) for k, v in fields.items()},
                              "refused": str(e), "numbers": {"diverged": None}})
                print(f"{label:40s} {controller:17s} refused: {e}", flush=True)
                continue
            duration = sc.duration_s if args.duration is None else min(sc.duration_s,
                                                                        args.duration)
            t0 = time.perf_counter()
            result = simulate(sc, name=name, duration_s=duration, progress=False)
            tick = None
            if args.tick_samples:
                exp = build_diagram(sc)
                tick = time_ticks(exp, record_states(exp, 0.5, args.tick_samples))
            numbers = cell_numbers(result, tick)
            cells.append({"row": label, "scenario": name, "controller": controller,
                          "fields": {k: v if isinstance(v, (int, float, str, list)) else str(v)
                                     for k, v in fields.items()},
                          "duration_s": duration, "numbers": numbers})
            (out / "controllers.partial.json").write_text(json.dumps(
                {"cells": cells}, indent=1, default=float))
            series[controller] = _series(result)
            diverged[controller] = bool(numbers["diverged"])
            print(f"{label:40s} {controller:17s} {time.perf_counter() - t0:6.1f} s  "
                  f"joint err {_fmt(numbers['joint_error_max_deg'], '.3f')} deg  drift "
                  f"{_fmt(numbers['drift_max_mm'], '.3f')} mm  diverged {numbers['diverged']}",
                  flush=True)
        slug = name + "".join(f"_{k}_{v}" for k, v in overrides.items()
                              if k not in ("friction_coefficient", "preload_squeeze_N",
                                           "squeeze_time_constant_s")).replace(
            " ", "").replace("[", "").replace("]", "").replace(",", "-")
        slug += ("_unsqueezed" if "unsqueezed" in label else "") + (
            "_squeeze_tau" if "squeeze_time_constant_s" in overrides else "")
        overlay_figure(label, series, out / f"{slug}.png", diverged)
        np.savez_compressed(out / f"{slug}.npz", **{
            f"{c}/{k}": np.asarray(v) for c, sr in series.items() if sr is not None
            for k, v in sr.items()})
    bench = None if args.no_solver_benchmark else solver_benchmark()
    result = {"cells": cells, "solver_benchmark": bench,
              "duration_cap_s": args.duration, "wall_s": time.perf_counter() - started}
    (out / "controllers.json").write_text(json.dumps(result, indent=1, default=float))
    md = markdown_table(cells)
    if bench is not None:
        md += "\n" + solver_table(bench)
    (out / "controllers.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
