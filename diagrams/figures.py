"""Figures of a run, from its logs (never from inside a system), after the paper's Figs. 3-5.

Every figure reads only a run's `log` (log.npz's arrays) and `summary` (summary.json's
dict): a `RunResult` of `diagrams.run` right after a run, or a `RunData` loaded from a
results folder by `load_run`, so that `scripts/plot_run.py` redraws a folder's figures
without running it again, with the same code as the run itself (`make_all`).
"""

from __future__ import annotations

import json
import math
import pathlib
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.patches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from pydrake.math import RollPitchYaw  # noqa: E402

from diagrams.files import atomic_path  # noqa: E402
from diagrams.metrics import internal_other_wrench  # noqa: E402
from diagrams.response import second_order_response  # noqa: E402
from systems.closed_chain import (  # noqa: E402
    CONTACT_SIZE,
    contact_pairs,
    contact_types_of,
    num_constraints,
)
from systems.math.so3 import quaternion_to_matrix  # noqa: E402

DPI = 110
LEGEND_FONT = 9
# The commanded joints: strong, distinct hues; their comparison run in a darker shade.
COMMANDED_COLORS = ["tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange"]
COMPARISON_COLORS = ["navy", "darkred", "darkgreen", "indigo", "saddlebrown"]


@dataclass
class RunData:
    """What the figures need of a run: log.npz's arrays and summary.json's dict (a
    `diagrams.run.RunResult` has the same two attributes and works as well)."""

    log: dict
    summary: dict


class RunDirError(ValueError):
    """A folder that is not a run's results folder (no readable log.npz / summary.json)."""


def load_run(run_dir) -> RunData:
    """The log and summary of a results folder, or a RunDirError saying what is missing."""
    run_dir = pathlib.Path(run_dir)
    if not run_dir.is_dir():
        raise RunDirError(f"{run_dir}: not a folder (expected a run's results folder, "
                          "e.g. results/paper_position_only)")
    missing = [f for f in ("log.npz", "summary.json") if not (run_dir / f).is_file()]
    if missing:
        raise RunDirError(f"{run_dir}: no {' and no '.join(missing)} (not a run's results "
                          "folder, or one written without logs)")
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError) as e:
        raise RunDirError(f"{run_dir / 'summary.json'}: unreadable ({e})") from e
    try:
        with np.load(run_dir / "log.npz") as z:
            log = {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise RunDirError(f"{run_dir / 'log.npz'}: unreadable ({e})") from e
    if not isinstance(summary, dict) or "t" not in log:
        raise RunDirError(f"{run_dir}: summary.json is not a run summary or log.npz has no 't'")
    return RunData(log, summary)


def joint_names(run) -> list:
    """The joint names in log order (summary "joint_names"; older summaries: the keys of
    "joints_final_deg", which are written in the same order)."""
    return list(run.summary.get("joint_names") or run.summary["joints_final_deg"])


def contact_types(run) -> tuple:
    """The grasp's contact types (summary "contact_types"; else from the grasp's name; else
    from the widths of the logged wrenches and contact points)."""
    s = run.summary
    if s.get("contact_types"):
        return tuple(s["contact_types"])
    try:
        return tuple(contact_types_of(s["grasp"]))
    except (KeyError, ValueError, TypeError):
        n = run.log["contact_positions"].shape[1] // 3
        per = run.log["hand_wrench_measured"].shape[1] // n
        kind = {v: k for k, v in CONTACT_SIZE.items()}[per]
        return (kind,) * n


def _title_name(s) -> str:
    return f"{s['task']} ({s['scenario']})" if s.get("scenario") else s["task"]


def _euler_deg(quats):
    """xyz Euler angles (Drake's roll-pitch-yaw), unwrapped, in degrees."""
    rpy = np.array([RollPitchYaw(quaternion_to_matrix(q)).vector() for q in quats])
    return np.rad2deg(np.unwrap(rpy, axis=0))


def fig_object_pose(run, path):
    """Fig. 3: the object's position and xyz Euler angles, true (solid, coloured) and
    estimated (black dashed, drawn on the true lines, which it follows within a few mm)."""
    log, s = run.log, run.summary
    t = log["t"]
    true = log["object_state_true"]
    est = log["object_pose_estimated"]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    colors = ["tab:red", "tab:green", "tab:blue"]
    stride = max(1, len(t) // 3000)
    e_true, e_est = _euler_deg(true[::stride, :4]), _euler_deg(est[::stride, 3:])
    for k, c in enumerate(colors):
        ax1.plot(t, true[:, 4 + k], color=c, lw=2)
        ax1.plot(t, est[:, k], color="k", ls="--", lw=1)
        ax2.plot(t[::stride], e_true[:, k], color=c, lw=2)
        ax2.plot(t[::stride], e_est[:, k], color="k", ls="--", lw=1)
    ax1.set_ylabel("object position (m)")
    ax2.set_ylabel("object orientation,\nxyz Euler angles (deg)")
    ax2.set_xlabel("time (s)")
    d_pos = 1e3 * np.max(np.linalg.norm(est[:, :3] - true[:, 4:7], axis=1))
    d_ang = np.max(np.abs(e_est - e_true))
    handles = [Line2D([], [], color=c, lw=2, label=a) for c, a in zip(colors, "xyz")]
    handles += [Line2D([], [], color="0.4", lw=2, label="true (solid)"),
                Line2D([], [], color="k", ls="--", lw=1,
                       label="estimated (black\ndashed): lies on the\ntrue lines, at most\n"
                             f"{d_pos:.1f} mm, {d_ang:.1f} deg\napart")]
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.80, 0.88),
               fontsize=LEGEND_FONT, frameon=False)
    ax1.set_title(f"Fig. 3: object pose, {_title_name(s)}\n"
                  f"max position drift {1e3 * s['object_position_drift_max_m']:.2f} mm, "
                  f"final rotation {s['object_rotation_final_deg']:.1f} deg", fontsize=10)
    fig.tight_layout(rect=(0, 0, 0.80, 1))
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _spread(values, gap):
    """`values` moved apart to at least `gap` from each other, each group of crowded values
    centred where its values were (for labels at the ends of lines)."""
    v = np.asarray(values, float)
    order = np.argsort(v)
    clusters = [[float(x)] for x in v[order]]  # original values, ascending

    def placed(c):
        return np.mean(c) + gap * (np.arange(len(c)) - (len(c) - 1) / 2)

    merged = True
    while merged:
        merged = False
        for i in range(len(clusters) - 1):
            if placed(clusters[i + 1])[0] - placed(clusters[i])[-1] < gap - 1e-12:
                clusters[i:i + 2] = [clusters[i] + clusters[i + 1]]
                merged = True
                break
    out = np.empty(len(v))
    out[order] = np.concatenate([placed(c) for c in clusters]) if len(v) else []
    return out


def fig_joint_angles(run, path, comparison=None):
    """Fig. 4: the commanded joints (those with stiffness K_j, q1 and q9 in the paper) bold
    in their own panel with their references (dotted, drawn on top), a comparison run's
    commanded joints overlaid (dash-dot, darker); the other joints thin and grey below,
    labelled at their ends."""
    log, s = run.log, run.summary
    t = log["t"]
    names = joint_names(run)
    nq = len(names)
    q = np.rad2deg(log["arm_state"][:, :nq])
    q_ref = np.rad2deg(log["joint_position_desired"])
    stiff = [n for n in names if n in s["joint_targets_deg"]]
    others = [n for n in names if n not in stiff]
    if stiff and others:
        fig, (ax, ax_o) = plt.subplots(2, 1, figsize=(8.5, 7.5), sharex=True,
                                       gridspec_kw={"height_ratios": [3, 2]})
    else:
        fig, ax = plt.subplots(figsize=(8.5, 5))
        ax_o = ax if others else None
    for k, n in enumerate(stiff):
        i = names.index(n)
        held = np.allclose(q_ref[:, i], q[0, i], atol=1e-6)
        ax.plot(t, q[:, i], color=COMMANDED_COLORS[k % 5], lw=3.2, alpha=0.8, zorder=2,
                label=f"{n} ({'held at its initial angle' if held else 'commanded'})")
    if comparison is not None and stiff:
        tc = comparison.log["t"]
        cnames = joint_names(comparison)
        qc = np.rad2deg(comparison.log["arm_state"][:, :len(cnames)])
        for k, n in enumerate(stiff):
            if n in cnames:
                ax.plot(tc, qc[:, cnames.index(n)], color=COMPARISON_COLORS[k % 5], ls="-.",
                        lw=1.8, zorder=3,
                        label=f"{n}, {comparison.summary['task']} run (comparison)")
    for k, n in enumerate(stiff):
        i = names.index(n)
        ax.plot(t, q_ref[:, i], color="k", ls=(0, (1, 1.5)), lw=2.0, zorder=4,
                label=f"{n} reference q* = {q_ref[-1, i]:.4g} deg")
    if stiff:
        ax.set_ylabel("commanded joints (deg)")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=LEGEND_FONT,
                  frameon=False)
    if ax_o is not None:
        # the other joints: no stiffness, so no reference; thin grey, named at their ends
        for n in others:
            ax_o.plot(t, q[:, names.index(n)], color="0.55", lw=1.0)
        if len(t):
            ends = [q[-1, names.index(n)] for n in others]
            lo, hi = ax_o.get_ylim()
            ys = _spread(ends, 0.045 * (hi - lo))
            for n, y_end, y in zip(others, ends, ys):
                ax_o.annotate(n, (t[-1], y_end), xytext=(1.015, y),
                              textcoords=ax_o.get_yaxis_transform(), annotation_clip=False,
                              fontsize=8, color="0.25", va="center",
                              arrowprops={"arrowstyle": "-", "color": "0.75", "lw": 0.6})
        ax_o.set_ylabel("other joints (deg):\nno stiffness, no reference"
                        if stiff else "joint angle (deg)")
    (ax_o if ax_o is not None else ax).set_xlabel("time (s)")
    what = ("joints with stiffness K_j bold, their references dotted (on top)" if stiff
            else "no joint has stiffness (no references)")
    if comparison is not None and stiff:
        what += f", {comparison.summary['task']} run dash-dot"
    ax.set_title(f"Fig. 4: joint angles, {_title_name(s)}:\n{what}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI, bbox_inches="tight")  # the legend and labels are outside
    plt.close(fig)


def fig_interaction_force(run, path, zoom_s=0.3):
    """Fig. 5: each interaction force f_ij (eq. 15) and its target, over the run and over
    its first zoom_s seconds."""
    log, s = run.log, run.summary
    t = log["t"]
    f = log["interaction_force_measured"]
    targets = s["interaction_force_target_N"]
    n = log["contact_positions"].shape[1] // 3
    pairs = contact_pairs(n)
    fig, (ax, az) = plt.subplots(1, 2, figsize=(10, 4.4),
                                 gridspec_kw={"width_ratios": [2, 1]})
    zoom = t <= t[0] + zoom_s if len(t) else t > 0
    handles = []
    for k, (i, j) in enumerate(pairs):
        for a, sel in [(ax, slice(None)), (az, zoom)]:
            a.plot(t[sel], f[sel, k], color=f"C{k}", lw=1.6)
        handles.append(Line2D([], [], color=f"C{k}", lw=1.6,
                              label=f"f{i + 1}{j + 1} (measured)"))
    # one target line (and 2% band) per distinct target value
    by_value = {}
    for k, (i, j) in enumerate(pairs):
        by_value.setdefault(float(targets[k]), []).append(f"f{i + 1}{j + 1}*")
    for value, labels in by_value.items():
        for a in (ax, az):
            a.axhline(value, color="k", ls=":", lw=1.3, zorder=3)
        az.axhspan(0.98 * value, 1.02 * value, color="0.6", alpha=0.25, lw=0)
        handles.append(Line2D([], [], color="k", ls=":", lw=1.3,
                              label=f"{', '.join(labels)} = {value:g} N (target)"))
    handles.append(matplotlib.patches.Patch(color="0.6", alpha=0.25,
                                            label="2% band around the target"))
    ax.set_xlabel("time (s)")
    az.set_xlabel("time (s)")
    ax.set_ylabel("interaction force (N), eq. (15)")
    az.set_title(f"first {zoom_s:g} s", fontsize=10)
    settle = s["interaction_force_settling_s"]
    ax.set_title("Fig. 5: interaction force; 2% settling "
                 + ", ".join("n/a" if v is None else f"{v:.3f} s" for v in settle), fontsize=10)
    fig.legend(handles=handles, loc="lower center", ncol=min(5, len(handles)),
               fontsize=LEGEND_FONT, frameon=False)
    fig.tight_layout(rect=(0, 0.09, 1, 1))
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def fig_internal_forces(run, path):
    """The internal wrench that eq. (15) leaves unregulated: of the measured contact
    wrenches projected on the internal directions other than the squeeze, the largest
    |force component| (N) and, for hands, the largest |torque component| (N m)."""
    log, s = run.log, run.summary
    t = log["t"]
    types = contact_types(run)
    stride = max(1, len(t) // 2000)
    w = internal_other_wrench(types, log, stride)
    ts = t[::stride]
    rows = []  # (contact, "force"/"torque", axis) per column of w
    for c, kind in enumerate(types):
        rows += [(c, "force", a) for a in "xyz"]
        if CONTACT_SIZE[kind] == 6:
            rows += [(c, "torque", a) for a in "xyz"]
    groups = [("force", "N")] + ([("torque", "N m")] if any(r[1] == "torque" for r in rows)
                                 else [])
    fig, axs = plt.subplots(len(groups), 1, figsize=(9, 2.9 * len(groups) + 0.8),
                            sharex=True, squeeze=False)
    for ax, (g, unit) in zip(axs[:, 0], groups):
        cols = [i for i, r in enumerate(rows) if r[1] == g]
        a = np.abs(w[:, cols]) if len(w) else np.zeros((0, len(cols)))
        y = a.max(axis=1) if len(a) else np.zeros(0)
        end = ""
        if len(a):
            c, _, axis = rows[cols[int(np.argmax(a[-1]))]]
            end = f" (at the end: {types[c]} {c + 1}, {axis})"
        ax.plot(ts, y, color="tab:blue" if g == "force" else "tab:purple")
        # what is plotted, as the panel's title (a legend would cover the trace)
        ax.set_title(f"largest |{g} component| ({unit}) over contacts and axes{end}",
                     fontsize=LEGEND_FONT)
        ax.set_ylabel(f"internal {g} ({unit})")
    axs[-1, 0].set_xlabel("time (s)")
    mx = s.get("internal_force_other_max_N")
    none_left = num_constraints(types) - 6 - len(contact_pairs(len(types))) <= 0
    fig.suptitle(
        "Internal wrench left unregulated by eq. (15): the contact wrenches on the internal\n"
        "directions other than the squeeze, per contact and axis (frame N)"
        + ("" if mx is None else f"; max {mx:.3g} (N or N m)")
        + ("\n(this grasp has no internal direction beside the squeezes: round-off only)"
           if none_left else ""), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


INTERNAL_LABELS = ["shear y (N)", "shear z (N)", "twist (N m)", "bending y (N m)",
                   "bending z (N m)"]


def fig_internal_comparison(without, with_option, path):
    """Every internal wrench component over time, with and without the internal PI."""
    fig, axs = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for ax, run, title in [(axs[0], without, "paper's PI, eq. (15): squeeze only"),
                           (axs[1], with_option, "internal-wrench PI: all components")]:
        log = run.log
        t = log["t"]
        target = run.summary["interaction_force_target_N"][0]
        ax.plot(t, log["interaction_force_measured"][:, 0] - target, "k", lw=1.2,
                label="f12 - f12* (N)")
        other = log.get("internal_wrench_other")
        if other is not None:
            for k in range(other.shape[1]):
                label = INTERNAL_LABELS[k] if k < len(INTERNAL_LABELS) else f"other {k}"
                ax.plot(t, other[:, k], lw=1, label=label)
        ax.axhline(1.0, color="gray", ls=":", lw=0.8)
        ax.axhline(-1.0, color="gray", ls=":", lw=0.8)
        ax.set_ylabel("coordinate on the unit\ninternal direction (N or N m)")
        mx = run.summary["internal_force_other_max_N"]
        ax.set_title(f"{title}: max other "
                     + ("n/a" if mx is None else f"{mx:.2f}") + " (N or N m)", fontsize=9)
        ax.legend(fontsize=7, ncol=3)
    axs[1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _mm(v):
    return "n/a" if v is None else f"{1e3 * v:.2f} mm"


def fig_response(run, path):
    """The selected DOFs' response to a push (a step, or a pulse for a push of finite
    length) or a reference step against eqs. (1) and (23), from summary.json's "response"
    entries (which hold the closed form's gains). False when the run has none."""
    log, s = run.log, run.summary
    entries = s.get("response") or []
    if not entries:
        return False
    t = log["t"]
    fig, axs = plt.subplots(len(entries), 1, figsize=(9, 4.4 * len(entries)), squeeze=False)
    for ax, e in zip(axs[:, 0], entries):
        k = e.get("axis_index", "xyz".index(e["axis"]))
        t0 = e.get("start_time_s")
        dur = e.get("duration_s")
        i0 = min(int(np.searchsorted(t, t0 if t0 is not None else 0.0)), len(t) - 1)
        est = log["object_pose_estimated"][:, k] - log["object_pose_estimated"][i0, k]
        true = log["object_state_true"][:, 4 + k] - log["object_state_true"][i0, 4 + k]
        ax.plot(t, 1e3 * est, lw=2, label="estimated object point (controller's view)")
        ax.plot(t, 1e3 * true, lw=1, label="true object origin")
        push = e.get("excitation", "push") == "push"
        if "M_o_kg" in e and t0 is not None:
            M, B, K, m = e["M_o_kg"], e["B_o_N_s_per_m"], e["K_o_N_per_m"], \
                e["eq23_added_mass_kg"]
            d = math.inf if dur is None else dur
            amp = e["amplitude_m"]
            ax.plot(t, 1e3 * second_order_response(t, M, B, K, amp, t0, d), "k--",
                    label=f"eq. (1): M_o = {M:g} kg, B_o = {B:g} N s/m, K_o = {K:g} N/m")
            ax.plot(t, 1e3 * second_order_response(t, M + m, B, K, amp, t0, d), "k:", lw=2,
                    label=f"eq. (23): M_o + m = {M + m:g} kg (the quasi-static estimate "
                          f"adds\nthe object's m = {m:g} kg), same B_o, K_o")
            what = (f"push of {amp * K:g} N along {e['axis']}" if push
                    else f"reference step of {1e3 * amp:g} mm along {e['axis']}")
            when = (f" at {t0:g} s" if dur is None else f" from {t0:g} s for {dur:g} s")
            ax.set_title(f"{what}{when}: RMS vs eq. (1) {_mm(e['rms_vs_eq1_m'])}, "
                         f"vs eq. (23) {_mm(e['rms_vs_eq23_m'])}", fontsize=9)
            if dur is not None:
                ax.axvspan(t0, t0 + dur, color="0.9", zorder=0, label="push applied")
        ax.set_ylabel(f"displacement along {e['axis']} (mm)")
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=LEGEND_FONT - 1, loc="upper center", bbox_to_anchor=(0.5, -0.14),
                  ncol=2, frameon=False)
    fig.suptitle(f"Object impedance response on the selected DOFs, {_title_name(s)}",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI, bbox_inches="tight")  # the legends are below the axes
    plt.close(fig)
    return True


def fig_contact(run, path):
    """With an environment: the contact force on the object along the normal and across it,
    true (Drake's ContactResults, ground truth) and estimated (eq. 18), with the closed-form
    target F* + K_o e; the object's height; for a reference moving at constant speed, the
    lag p* - p along the motion against eq. (1)'s closed form K e = friction + B v."""
    log, s = run.log, run.summary
    if "object_contact_wrench_true" not in log or "contact_normal" not in s:
        return False
    t = log["t"]
    n = np.asarray(s["contact_normal"], float)
    true, est = log["object_contact_wrench_true"][:, :3], \
        log["object_external_wrench_estimated"][:, :3]
    slide = s.get("slide")
    rows = 4 if slide else 3
    fig, axs = plt.subplots(rows, 1, figsize=(9, 2.6 * rows), sharex=True)
    target_n = s["contact_normal_force_target_N"]
    ax = axs[0]
    ax.plot(t, true @ n, lw=2, label="true (Drake ContactResults)")
    ax.plot(t, est @ n, "k--", lw=1, label="estimated, eq. (18)")
    ax.axhline(target_n, color="k", ls=":", label=f"target F* + K_o e = {target_n:.2f} N")
    # The touchdown's impact (one or two steps of a few hundred N on a stiff table) would
    # flatten the press itself: the axis is cut at three times the target and the peak named.
    peak = float(np.max(true @ n))
    top = 3.0 * max(abs(target_n), 1.0)
    if peak > top:
        ax.set_ylim(min(-0.1 * top, float(np.min(true @ n))), top)
        k = int(np.argmax(true @ n))
        ax.annotate(f"impact {peak:.0f} N at {t[k]:.3f} s (off scale)", (t[k], top),
                    xytext=(8, -14), textcoords="offset points", fontsize=LEGEND_FONT)
    settle = s.get("contact_normal_force_settling_s")
    ax.set_title(f"contact force on the object, {_title_name(s)}; normal force 2% settling "
                 f"{'n/a' if settle is None or not np.isfinite(settle) else f'{settle:.3f} s'}",
                 fontsize=10)
    ax.set_ylabel("normal force (N)")
    ax.legend(fontsize=LEGEND_FONT, loc="lower right")
    ax = axs[1]
    ax.plot(t, np.linalg.norm(true - np.outer(true @ n, n), axis=1), lw=2, label="true")
    ax.plot(t, np.linalg.norm(est - np.outer(est @ n, n), axis=1), "k--", lw=1,
            label="estimated, eq. (18)")
    if slide and slide.get("friction_coefficient") is not None:
        ax.axhline(slide["friction_force_N"], color="0.5", ls=":",
                   label=f"mean while sliding: {slide['friction_force_N']:.2f} N = "
                         f"{slide['friction_coefficient']:.3f} x normal")
    ax.set_ylabel("tangential force (N)")
    ax.legend(fontsize=LEGEND_FONT, loc="upper left")
    ax = axs[2]
    ax.plot(t, 1e3 * (log["object_state_true"][:, 4:7] @ n), lw=2)
    ax.set_ylabel("object height\nalong the normal (mm)")
    if slide:
        ax = axs[3]
        u = np.asarray(slide["direction"], float)
        lag = (log["object_pose_desired"][:, :3] - log["object_pose_estimated"][:, :3]) @ u
        p_des = log["object_pose_desired"][:, :3] @ u
        v = np.gradient(p_des, t)
        closed = (-(true @ u) + slide["B_N_s_per_m"] * v) / slide["K_N_per_m"]
        ax.plot(t, 1e3 * lag, lw=2, label="lag p* - p (estimated pose)")
        ax.plot(t, 1e3 * closed, "k:", lw=2,
                label="closed form (friction + B v) / K (true friction)")
        a, b = slide["window_s"]
        ax.axvspan(a, b, color="0.9", zorder=0,
                   label=f"constant speed: lag {1e3 * slide['lag_m']:.2f} mm, closed form "
                         f"{1e3 * slide['lag_closed_form_m']:.2f} mm")
        ax.set_ylabel("tracking lag\nalong the motion (mm)")
        ax.legend(fontsize=LEGEND_FONT, loc="upper left")
    axs[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return True


FIGURES = ["fig3_object_pose.png", "fig4_joint_angles.png", "fig5_interaction_force.png",
           "fig_internal_forces.png", "fig_response.png", "fig_contact.png"]


def make_all(run, out_dir: pathlib.Path, comparison=None) -> list:
    """Every figure of a run (a RunResult or a RunData) into out_dir, each written
    atomically; returns the paths written (none for a run of fewer than two samples).
    `comparison`: a run whose commanded joints Fig. 4 overlays."""
    out_dir = pathlib.Path(out_dir)
    if len(run.log["t"]) < 2:
        return []
    written = []
    for name, draw in zip(FIGURES, [fig_object_pose,
                                    lambda r, p: fig_joint_angles(r, p, comparison),
                                    fig_interaction_force, fig_internal_forces,
                                    fig_response, fig_contact]):
        if name == "fig_response.png" and not run.summary.get("response"):
            continue  # no push or reference step: no response figure
        if name == "fig_contact.png" and "contact_normal" not in run.summary:
            continue  # no environment: no contact figure
        with atomic_path(out_dir / name) as tmp:
            draw(run, tmp)
        written.append(out_dir / name)
    return written
