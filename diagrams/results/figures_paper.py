"""Figures of a run after the paper's Figs. 3-5 (object pose, joint angles, interaction
force), and what every figure reads: a run's `log` (log.npz's arrays) and `summary`
(summary.json's dict), from a `RunResult` of `diagrams.apps.run` right after a run or a `RunData`
loaded from a results folder by `load_run` (diagrams/results/figures.py draws them all)."""

from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.patches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from pydrake.math import RollPitchYaw  # noqa: E402

from systems.closed_chain import (  # noqa: E402
    CONTACT_SIZE,
    contact_pairs,
    contact_types_of,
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
    `diagrams.apps.run.RunResult` has the same two attributes and works as well)."""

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


def title_name(s) -> str:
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
    ax1.set_title(f"Fig. 3: object pose, {title_name(s)}\n"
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
    ax.set_title(f"Fig. 4: joint angles, {title_name(s)}:\n{what}", fontsize=10)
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
