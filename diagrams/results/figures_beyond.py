"""Figures beyond the paper's: the internal wrench the squeeze leaves unregulated, the
response to a push or a reference step against eqs. (1) and (23), and the contact with the
environment; from a run's log and summary alone (as diagrams/results/figures_paper.py)."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.patches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from diagrams.results.metrics import internal_other_wrench  # noqa: E402
from diagrams.results.response import second_order_response  # noqa: E402
from systems.closed_chain import (  # noqa: E402
    CONTACT_SIZE,
    contact_pairs,
    num_constraints,
)
from diagrams.results.figures_paper import (  # noqa: E402
    DPI,
    LEGEND_FONT,
    contact_types,
    title_name,
)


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
    fig.suptitle(f"Object impedance response on the selected DOFs, {title_name(s)}",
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
    ax.set_title(f"contact force on the object, {title_name(s)}; normal force 2% settling "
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
