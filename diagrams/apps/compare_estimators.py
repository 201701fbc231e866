"""The paper's estimates (`estimator: fit`: the rigid fit and its twist (19), the
quasi-static wrench (18)) and the object-state filter (`estimator: ekf`) side by side
(`scripts/compare_estimators.py --out DIR`; docs/estimators.md shows its table and figure).

1. Estimation errors: the paper's experiment, the push and the contact press under the
   sweep's sensor noise (F/T 0.5 N and 0.05 N m, joint velocities 0.01 rad/s), 2x and 5x
   that, and the sweep's noise with an F/T bias (0.5 N and 0.05 N m on every axis of both
   sensors): the RMS errors of the estimated pose (position, rotation angle), twist
   (linear, angular) and external wrench (force, moment about O) against the true object,
   from the logs (the true state and, for scoring only, the push and the true contact
   wrench; the controller never sees them). The filter's sensor noise terms are its
   defaults scaled with the sensors' noise (SCALED: the default's derivation applied to
   the noise at hand; the wrench's random walk models the world, not a sensor, and stays);
   the bias is not in its model.
2. The closed loop with each estimator, noise-free: the paper's experiment (q1, q9, drift,
   f12), the push (peak and final displacement), the contact press (normal force).
3. The randomized sweep's stable count with each (the paper's law and with the
   internal-wrench PI; the sweep's variants, its 200 by default (--sweep-runs), with the
   joint-velocity noise added).
4. The cost of one controller tick (fused stack) with each, and their difference: what
   the filter adds to a tick.

Writes DIR/compare_estimators.json, DIR/compare_estimators.md and
DIR/fig_compare_estimators.png; with --write-docs also the tables into docs/estimators.md
(between its markers) and the figure into docs/images; --render JSON writes them again
from an earlier run's JSON without running anything.
"""

import argparse
import json
import math
import pathlib
import re
import shutil
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
NOISE = {"force_std_N": 0.5, "torque_std_N_m": 0.05, "joint_velocity_std_rad_per_s": 0.01}
LEVELS = {"sweep": (1.0, False), "2x": (2.0, False), "5x": (5.0, False),
          "sweep + bias": (1.0, True)}
ESTIMATORS = ("fit", "ekf")
SCENARIOS = (("paper_position_only", "paper.yaml", 4.0), ("push_position_only", "paper.yaml", 3.0),
             ("press_force", "contact.yaml", 4.0))
SKIP_S = 0.05  # the first ticks: both start from the fit
# The filter's noise terms scaled with the sensors' noise: the sensors' own and the grasp's
# deformation, which the noise drives (the paper's law leaves the internal wrench other
# than the squeeze to drift). Not the wrench's random walk: it models the external wrench
# (the sweep's pushes), not a sensor.
SCALED = ("force_std_N", "torque_std_N_m", "joint_velocity_std_rad_per_s",
          "contact_position_std_m", "contact_rotation_std_rad",
          "contact_velocity_std_m_per_s", "contact_angular_velocity_std_rad_per_s")


def _scenario(name, file, duration, estimator, level=None):
    from diagrams.scenario.fields import SCENARIOS_DIR, load_scenario

    sc = load_scenario(name, SCENARIOS_DIR / file)
    sc.duration_s = float(duration)
    sc.estimator = estimator
    sc.controller_stack = "fused"
    sc.output.replay = False
    if level is not None:
        scale, bias = LEVELS[level]
        n = sc.sensor_noise
        n.force_std_N = NOISE["force_std_N"] * scale
        n.torque_std_N_m = NOISE["torque_std_N_m"] * scale
        n.joint_velocity_std_rad_per_s = NOISE["joint_velocity_std_rad_per_s"] * scale
        n.seed = 7
        if bias:
            n.force_bias_N = [0.5, 0.5, 0.5]
            n.torque_bias_N_m = [0.05, 0.05, 0.05]
        f = sc.object_filter
        for key in SCALED:
            setattr(f, key, getattr(f, key) * scale)
    return sc


def _quat_matrix(q):
    from scipy.spatial.transform import Rotation
    return Rotation.from_quat(np.asarray(q)[:, [1, 2, 3, 0]]).as_matrix()


def _true_external_wrench(sc, log):
    """The push (scenario) and the true contact wrench (log), [force; moment about O] in
    the world frame, at the log's times."""
    t = log["t"]
    F = np.zeros((len(t), 6))
    push = sc.external_wrench
    if push is not None:
        on = (t >= push.start_time_s) & (t < push.start_time_s + push.duration_s)
        w = np.asarray(push.wrench, float)
        if push.frame == "object":
            R = _quat_matrix(log["object_state_true"][:, 0:4])
            w = np.concatenate([np.einsum("kij,j->ki", R, w[:3]),
                                np.einsum("kij,j->ki", R, w[3:])], axis=1)
        F[on] += w if w.ndim == 1 else w[on]
    if "object_contact_wrench_true" in log:
        F += log["object_contact_wrench_true"]
    return F


def estimation_errors(sc, log) -> dict:
    """RMS errors of the logged estimates against the true object (after SKIP_S)."""
    t = log["t"]
    keep = t >= SKIP_S
    true = log["object_state_true"][keep]
    R_true = _quat_matrix(true[:, 0:4])
    p_true, w_true, v_true = true[:, 4:7], true[:, 7:10], true[:, 10:13]
    pose = log["object_pose_estimated"][keep]
    R_est = _quat_matrix(pose[:, 3:7])
    dR = np.einsum("kji,kjl->kil", R_true, R_est)
    angle = np.arccos(np.clip((np.trace(dR, axis1=1, axis2=2) - 1) / 2, -1, 1))
    ydot = log["object_velocity_estimated"][keep]
    F = log["object_external_wrench_estimated"][keep]
    F_true = _true_external_wrench(sc, log)[keep]

    def rms(a):
        return float(np.sqrt(np.mean(np.sum(np.atleast_2d(a) ** 2, axis=-1))))

    return {"position_mm": 1e3 * rms(pose[:, :3] - p_true),
            "rotation_deg": math.degrees(float(np.sqrt(np.mean(angle ** 2)))),
            "velocity_mm_s": 1e3 * rms(ydot[:, :3] - v_true),
            "angular_velocity_deg_s": math.degrees(rms(ydot[:, 3:] - w_true)),
            "force_N": rms(F[:, :3] - F_true[:, :3]),
            "moment_N_m": rms(F[:, 3:] - F_true[:, 3:])}


def _run(args):
    """One run (a worker's task): (key, its summary's numbers, errors or None)."""
    from diagrams.apps.run import simulate

    key, name, file, duration, estimator, level = args
    sc = _scenario(name, file, duration, estimator, level)
    res = simulate(sc, name=name, progress=False)
    s = res.summary
    out = {"diverged": s["diverged"], "diverged_reason": s.get("diverged_reason", "")}
    for k in ("joint_errors_final_deg", "joints_final_deg", "object_position_drift_max_m",
              "object_position_drift_final_m", "interaction_force_final_N",
              "contact_normal_force_final_N", "contact_normal_force_peak_N",
              "internal_force_other_max_N", "realtime_factor"):
        if k in s:
            out[k] = s[k]
    for r in s.get("response", []) or []:
        out["push_peak_m"], out["push_final_m"] = r["peak_m"], r["final_m"]
        out["push_eq1_peak_m"], out["push_eq23_peak_m"] = r["eq1_peak_m"], r["eq23_peak_m"]
    errors = None
    if level is not None and len(res.log["t"]) > 10:
        errors = estimation_errors(sc, res.log)
    series = None
    if level == "sweep" and name == "push_position_only":
        t = res.log["t"]
        series = {"t": t[::4].tolist(),
                  "F_est_x": res.log["object_external_wrench_estimated"][::4, 0].tolist(),
                  "F_true_x": _true_external_wrench(sc, res.log)[::4, 0].tolist(),
                  "v_est_x": res.log["object_velocity_estimated"][::4, 0].tolist(),
                  "v_true_x": res.log["object_state_true"][::4, 10].tolist()}
    return key, out, errors, series


def _sweep_task(args):
    from diagrams.apps.sweep import draw_variant, run_variant
    from diagrams.scenario.fields import load_scenario, resolved_scenario_yaml

    base, estimator, index, seed, duration = args
    sc = load_scenario(base)
    sc.estimator = estimator
    sc.sensor_noise.joint_velocity_std_rad_per_s = NOISE["joint_velocity_std_rad_per_s"]
    text = resolved_scenario_yaml(sc, base)
    row = run_variant(text, base, draw_variant(seed, index), duration)
    return (base, estimator), index, bool(row["stable"]), row.get("diverged_reason", "")


def tick_cost(rounds=60, number=200) -> dict:
    """Median cost (us) of one fused controller tick with each estimator (the tick's
    compiled call at a recorded state of the paper's experiment, repeated), and the
    filter's share, their difference. CPU time of batches of `number` calls, the two
    estimators' batches alternated in one sitting (a shared machine's load then weighs on
    both alike), the first tenth of the rounds dropped (warm-up)."""
    from diagrams.experiment.build import build_diagram
    from pydrake.systems.analysis import Simulator
    from systems import tick as T

    calls = {}
    for estimator in ESTIMATORS:
        sc = _scenario("paper_position_only", "paper.yaml", 0.3, estimator)
        exp = build_diagram(sc)
        sim = Simulator(exp.diagram)
        ctx = sim.get_mutable_context()
        exp.initialize(ctx)
        sim.Initialize()
        sim.AdvanceTo(0.3)
        tick = exp.diagram.GetSubsystemByName("object_impedance_controller") \
            .GetSubsystemByName("fused_controller_tick")
        c = tick.GetMyContextFromRoot(ctx)
        args = tick.tick_arguments(c, np.empty(tick.model.out.size))
        T.controller_tick(*args)
        calls[estimator] = (args, exp, sim)  # the diagram and context kept alive
    batches = {e: [] for e in ESTIMATORS}
    for _ in range(rounds):
        for estimator in ESTIMATORS:
            args = calls[estimator][0]
            t0 = time.process_time()
            for _ in range(number):
                T.controller_tick(*args)
            batches[estimator].append((time.process_time() - t0) / number)
    out = {f"tick_{e}_us": 1e6 * statistics.median(b[rounds // 10:])
           for e, b in batches.items()}
    out["filter_step_us"] = out["tick_ekf_us"] - out["tick_fit_us"]
    return out


def _fmt(v, digits=3):
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def markdown(result, heading="##") -> str:
    lines = [f"{heading} Estimation errors (RMS against the true object)", "",
             "| scenario | noise | estimator | position (mm) | rotation (deg) | velocity (mm/s) "
             "| angular velocity (deg/s) | force (N) | moment (N m) |",
             "|---|---|---|---|---|---|---|---|---|"]
    stopped = result.get("diverged_runs", {})
    for key, e in result["errors"].items():
        name, level, est = key.split("|")
        why = stopped.get(key)
        if why is not None:
            t = re.search(r"t = ([0-9.]+) s", why)
            kind = ("filter gate" if "ObjectFilterDiverged" in why else
                    "non-finite" if "NonFinite" in why else "unstable")
            est = f"{est} (stopped at {t.group(1) if t else '?'} s: {kind})"
        if e is None:
            lines.append(f"| {name} | {level} | {est} | - | - | - | - | - | - |")
            continue
        lines.append(f"| {name} | {level} | {est} | " + " | ".join(_fmt(e[k]) for k in (
            "position_mm", "rotation_deg", "velocity_mm_s", "angular_velocity_deg_s",
            "force_N", "moment_N_m")) + " |")
    lines += ["", "A run that stopped is scored up to its stop.", ""]
    lines += ["", "Ratios fit / ekf at the sweep's noise (> 1: the filter is better):", "",
              "| scenario | position | rotation | velocity | angular velocity | force | moment |",
              "|---|---|---|---|---|---|---|"]
    for name, r in result["ratios_at_sweep_noise"].items():
        lines.append(f"| {name} | " + " | ".join(_fmt(r[k]) for k in (
            "position_mm", "rotation_deg", "velocity_mm_s", "angular_velocity_deg_s",
            "force_N", "moment_N_m")) + " |")
    lines += ["", f"{heading} Closed loop, noise-free", "",
              "| scenario | estimator | result |", "|---|---|---|"]
    for key, s in result["closed_loop"].items():
        name, est = key.split("|")
        if s["diverged"]:
            text = "diverged: " + s["diverged_reason"]
        elif name == "paper_position_only":
            j = s["joints_final_deg"]
            text = (f"q1 {j['q1']:.2f} deg, q9 {j['q9']:.2f} deg, drift max "
                    f"{1e3 * s['object_position_drift_max_m']:.3f} mm, f12 "
                    f"{s['interaction_force_final_N'][0]:.3f} N")
        elif name == "push_position_only":
            text = (f"peak {1e3 * s['push_peak_m']:.1f} mm, final {1e3 * s['push_final_m']:.1f}"
                    f" mm (eq. 1: peak {1e3 * s['push_eq1_peak_m']:.1f} mm; eq. 23, M_o + m: "
                    f"{1e3 * s['push_eq23_peak_m']:.1f} mm)")
        else:
            text = (f"normal force final {s['contact_normal_force_final_N']:.3f} N, peak "
                    f"{s['contact_normal_force_peak_N']:.0f} N")
        lines.append(f"| {name} | {est} | {text} |")
    lines += ["", f"{heading} Randomized sweep (the sweep's variants, joint-velocity noise 0.01 rad/s "
              "added)", "", "| law | estimator | stable |", "|---|---|---|"]
    for key, s in result["sweep"].items():
        base, est = key.split("|")
        kinds = sorted({("filter gate" if "ObjectFilterDiverged" in r else "diverged")
                        for r in s["diverged"].values()})
        lines.append(f"| {base} | {est} | {s['stable']} of {s['runs']}"
                     + (f" (the others: {', '.join(kinds)})" if kinds else "") + " |")
    if not result["sweep"]:
        lines.append("| (not run) | | |")
    c = result["tick_cost"]
    lines += ["", f"{heading} Cost of one fused controller tick (median CPU time, the two "
              "alternated)", "",
              f"fit {c['tick_fit_us']:.1f} us, ekf {c['tick_ekf_us']:.1f} us: the filter adds "
              f"{c['filter_step_us']:.1f} us to the tick (`filter_step_us`, their difference).",
              ""]
    return "\n".join(lines)


def figure(result, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    keys = ["velocity_mm_s", "force_N", "position_mm"]
    titles = ["twist: linear velocity RMS (mm/s)", "external force RMS (N)",
              "position RMS (mm)"]
    levels = list(LEVELS)
    for ax, k, title in zip(axes[:2], keys[:2], titles[:2]):
        for est, style in (("fit", "o-"), ("ekf", "s-")):
            for name, _, _ in SCENARIOS:
                vals = [(result["errors"].get(f"{name}|{lv}|{est}") or {}).get(k, np.nan)
                        for lv in levels]
                ax.plot(levels, vals, style, label=f"{est}: {name}")
        ax.set_yscale("log")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    s = result.get("series", {})
    ax = axes[2]
    if s:
        for est, color in (("fit", "C0"), ("ekf", "C1")):
            if est in s:
                ax.plot(s[est]["t"], s[est]["F_est_x"], color=color, lw=0.6,
                        label=f"{est}: estimated F_x")
        ref = s.get("ekf") or s.get("fit")
        ax.plot(ref["t"], ref["F_true_x"], "k", lw=1.5, label="true F_x (the push)")
        ax.set_title("the push at the sweep's noise: F_x (N)")
        ax.set_xlabel("t (s)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


DOCS_PAGE = ROOT / "docs" / "estimators.md"
DOCS_FIGURE = ROOT / "docs" / "images" / "fig_compare_estimators.png"
DOCS_BEGIN = "<!-- BEGIN generated by scripts/compare_estimators.py --write-docs -->"
DOCS_END = "<!-- END generated by scripts/compare_estimators.py -->"


def write_docs(result, figure_path, page=DOCS_PAGE, figure_to=DOCS_FIGURE):
    """The tables (markdown(), third-level headings) into `page` between DOCS_BEGIN and
    DOCS_END, and the figure to `figure_to`; each file written whole or not at all."""
    from diagrams.files import atomic_path, replace_between, write_text_atomic

    body = (f"(`{result.get('command', '')}`; this machine, 2 cores shared with other work, "
            f"{result['wall_time_s'] / 60:.0f} min.)\n\n{markdown(result, heading='###')}")
    try:
        text = replace_between(page.read_text(), DOCS_BEGIN, DOCS_END, body, str(page))
    except ValueError as e:
        raise SystemExit(str(e)) from None
    with atomic_path(figure_to) as tmp:
        shutil.copyfile(figure_path, tmp)
    write_text_atomic(page, text)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--sweep-runs", type=int, default=200,
                   help="variants of the randomized sweep per law and estimator (200, the "
                        "sweep's own count; about 35 min for all four with 2 workers here)")
    p.add_argument("--sweep-duration", type=float, default=4.0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--skip-sweep", action="store_true")
    p.add_argument("--sweep-from", metavar="JSON",
                   help="take the sweep's counts from an earlier compare_estimators.json")
    p.add_argument("--write-docs", action="store_true",
                   help="also write the tables into docs/estimators.md (between its markers) "
                        "and the figure into docs/images")
    p.add_argument("--render", metavar="JSON",
                   help="run nothing: write the tables and the figure (and with --write-docs "
                        "the docs) again from an earlier compare_estimators.json")
    args = p.parse_args(argv)
    if args.sweep_runs < 0:
        p.error(f"--sweep-runs {args.sweep_runs}: expected a count >= 0")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.render:
        result = json.loads(pathlib.Path(args.render).read_text())
        return _write(result, out, args.write_docs)
    tasks = []
    for name, file, duration in SCENARIOS:
        for level in LEVELS:
            for est in ESTIMATORS:
                tasks.append((f"{name}|{level}|{est}", name, file, duration, est, level))
        for est in ESTIMATORS:
            full = {"paper_position_only": 10.0}.get(name, duration)
            tasks.append((f"closed|{name}|{est}", name, file, full, est, None))
    flags = [f"--sweep-runs {args.sweep_runs}", f"--sweep-duration {args.sweep_duration:g}"]
    flags += ["--skip-sweep"] if args.skip_sweep else []
    flags += [f"--sweep-from {args.sweep_from}"] if args.sweep_from else []
    result = {"command": "python scripts/compare_estimators.py --out DIR " + " ".join(flags),
              "noise": NOISE, "levels": {k: list(v) for k, v in LEVELS.items()},
              "errors": {}, "closed_loop": {}, "series": {}, "sweep": {}}
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        for key, summary, errors, series in pool.map(_run, tasks):
            print(f"  {key}: {'diverged' if summary['diverged'] else 'ok'}", flush=True)
            if key.startswith("closed|"):
                result["closed_loop"][key[len("closed|"):]] = summary
            else:
                result["errors"][key] = None if summary["diverged"] and errors is None \
                    else errors
                if summary["diverged"]:
                    result.setdefault("diverged_runs", {})[key] = summary["diverged_reason"]
            if series is not None:
                result["series"][key.split("|")[2]] = series
        if not args.skip_sweep:
            sweep_tasks = [(base, est, i, 0, args.sweep_duration)
                           for base in ("paper_position_only",
                                        "paper_position_only_internal_wrench")
                           for est in ESTIMATORS for i in range(args.sweep_runs)]
            for (base, est), index, stable, reason in pool.map(_sweep_task, sweep_tasks):
                s = result["sweep"].setdefault(f"{base}|{est}",
                                               {"runs": 0, "stable": 0, "diverged": {}})
                s["runs"] += 1
                s["stable"] += int(stable)
                if not stable:
                    s["diverged"][index] = reason
                done = sum(v["runs"] for v in result["sweep"].values())
                if done % 50 == 0 or done == len(sweep_tasks):
                    print(f"  sweep: {done} of {len(sweep_tasks)} runs", flush=True)
    if args.sweep_from:
        result["sweep"] = json.loads(pathlib.Path(args.sweep_from).read_text())["sweep"]
    ratios = {}
    for name, _, _ in SCENARIOS:
        a, b = (result["errors"].get(f"{name}|sweep|{e}") for e in ESTIMATORS)
        if a and b:
            ratios[name] = {k: a[k] / b[k] if b[k] > 0 else None for k in a}
    result["ratios_at_sweep_noise"] = ratios
    result["tick_cost"] = tick_cost()
    result["wall_time_s"] = time.perf_counter() - t0
    return _write(result, out, args.write_docs)


def _write(result, out, docs):
    (out / "compare_estimators.json").write_text(json.dumps(result, indent=1))
    (out / "compare_estimators.md").write_text(markdown(result))
    figure(result, out / "fig_compare_estimators.png")
    if docs:
        write_docs(result, out / "fig_compare_estimators.png")
    print(markdown(result))
    return 0
