"""Figures of a run, from its logs (never from inside a system), after the paper's Figs. 3-5."""

from __future__ import annotations

import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from pydrake.math import RollPitchYaw  # noqa: E402

from diagrams.response import response_axes, second_order_step  # noqa: E402
from diagrams.metrics import internal_other  # noqa: E402
from systems.math.so3 import quaternion_to_matrix  # noqa: E402


def _euler_deg(quats):
    """xyz Euler angles (Drake's roll-pitch-yaw), unwrapped, in degrees."""
    rpy = np.array([RollPitchYaw(quaternion_to_matrix(q)).vector() for q in quats])
    return np.rad2deg(np.unwrap(rpy, axis=0))


def fig_object_pose(result, path):
    """Fig. 3: the object's position and xyz Euler angles, true and estimated."""
    log = result.log
    t = log["t"]
    true = log["object_state_true"]
    est = log["object_pose_estimated"]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    colors = ["tab:red", "tab:green", "tab:blue"]
    stride = max(1, len(t) // 3000)
    e_true, e_est = _euler_deg(true[::stride, :4]), _euler_deg(est[::stride, 3:])
    for k, (c, a) in enumerate(zip(colors, "xyz")):
        ax1.plot(t, true[:, 4 + k], color=c, label=f"{a} (true)")
        ax1.plot(t, est[:, k], color=c, ls="--", lw=1, label=f"{a} (estimated)")
        ax2.plot(t[::stride], e_true[:, k], color=c, label=f"{a} angle (true)")
        ax2.plot(t[::stride], e_est[:, k], color=c, ls="--", lw=1, label=f"{a} angle (est.)")
    ax1.set_ylabel("object position (m)")
    ax2.set_ylabel("object orientation,\nxyz Euler angles (deg)")
    ax2.set_xlabel("time (s)")
    ax1.legend(fontsize=7, ncol=3)
    ax2.legend(fontsize=7, ncol=3)
    s = result.summary
    ax1.set_title(f"Fig. 3: object pose, {s['task']} ({s['scenario']})\n"
                  f"max position drift {1e3 * s['object_position_drift_max_m']:.2f} mm, "
                  f"final rotation {s['object_rotation_final_deg']:.1f} deg", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_joint_angles(result, path, comparison=None):
    """Fig. 4: every joint angle, the commanded ones bold with their references dotted;
    a comparison run's commanded joints overlaid (dash-dot)."""
    log = result.log
    t = log["t"]
    names = result.experiment.joint_names
    nq = len(names)
    q = np.rad2deg(log["arm_state"][:, :nq])
    q_ref = np.rad2deg(log["joint_position_desired"])
    stiff = set(result.summary["joint_targets_deg"])
    fig, ax = plt.subplots(figsize=(8, 5))
    cmap = plt.get_cmap("tab20")
    for i, n in enumerate(names):
        bold = n in stiff
        ax.plot(t, q[:, i], color=cmap(i), lw=2.6 if bold else 0.9,
                label=n + (" (commanded)" if bold else ""))
        if bold:
            ax.plot(t, q_ref[:, i], color=cmap(i), ls=":", lw=1.8)
    if comparison is not None:
        tc = comparison.log["t"]
        qc = np.rad2deg(comparison.log["arm_state"][:, :nq])
        for i, n in enumerate(names):
            if n in stiff:
                ax.plot(tc, qc[:, i], color="k", ls="-.", lw=1.4,
                        label=f"{n}, {comparison.summary['task']} (comparison)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("joint angle (deg)")
    ax.set_title(f"Fig. 4: joint angles, {result.summary['task']}: commanded joints bold, "
                 "references dotted", fontsize=9)
    ax.legend(fontsize=6, ncol=3, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_interaction_force(result, path):
    """Fig. 5: each interaction force f_ij and its target."""
    log = result.log
    t = log["t"]
    f = log["interaction_force_measured"]
    targets = result.summary["interaction_force_target_N"]
    pairs = result.experiment.systems["interaction_force_pi"].pairs
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, (i, j) in enumerate(pairs):
        ax.plot(t, f[:, k], label=f"f{i + 1}{j + 1} (measured)")
        ax.axhline(targets[k], color="k", ls=":", lw=1)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("interaction force (N)")
    settle = result.summary["interaction_force_settling_s"]
    ax.set_title("Fig. 5: interaction force, target dotted; 2% settling "
                 + ", ".join("n/a" if s is None else f"{s:.3f} s" for s in settle), fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_internal_forces(result, path):
    """The largest internal wrench component other than the squeeze, over the run."""
    log = result.log
    t = log["t"]
    stride = max(1, len(t) // 2000)
    other = internal_other(result.experiment, log, stride)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(t[::stride], other, label="largest internal component other than the squeeze")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("N or N m")
    ax.set_title("Internal wrench left unregulated by (15)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


INTERNAL_LABELS = ["shear y (N)", "shear z (N)", "twist (N m)", "bending y (N m)",
                   "bending z (N m)"]


def fig_internal_comparison(without, with_option, path):
    """Every internal wrench component over time, with and without the internal PI."""
    fig, axs = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for ax, result, title in [(axs[0], without, "paper's PI (15): squeeze only"),
                              (axs[1], with_option, "internal-wrench PI: all components")]:
        log = result.log
        t = log["t"]
        ax.plot(t, log["interaction_force_measured"][:, 0] - 20.0, "k", lw=1.2,
                label="f12 - f12* (N)")
        other = log.get("internal_wrench_other")
        if other is not None:
            for k in range(other.shape[1]):
                label = INTERNAL_LABELS[k] if k < len(INTERNAL_LABELS) else f"other {k}"
                ax.plot(t, other[:, k], lw=1, label=label)
        ax.axhline(1.0, color="gray", ls=":", lw=0.8)
        ax.axhline(-1.0, color="gray", ls=":", lw=0.8)
        ax.set_ylabel("coordinate on the unit\ninternal direction (N or N m)")
        ax.set_title(f"{title}: max other {result.summary['internal_force_other_max_N']:.2f}"
                     " (N or N m)", fontsize=9)
        ax.legend(fontsize=7, ncol=3)
    axs[1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_response(result, path):
    """The selected DOFs' response to a push or a reference step against eq. (1)."""
    axes = response_axes(result.experiment)
    if not axes:
        return False
    sc = result.experiment.scenario
    log = result.log
    t = log["t"]
    M = np.diag(np.asarray(sc.gains.M_o, float))
    B = np.diag(np.asarray(sc.gains.B_o, float))
    K = np.diag(np.asarray(sc.gains.K_o, float))
    m_obj = result.experiment.systems["wrench_estimator"]._mass
    fig, axs = plt.subplots(len(axes), 1, figsize=(7, 3.6 * len(axes)), squeeze=False)
    for ax, (k, amp, t0) in zip(axs[:, 0], axes):
        i0 = min(int(np.searchsorted(t, t0)), len(t) - 1)
        est = log["object_pose_estimated"][:, k] - log["object_pose_estimated"][i0, k]
        true = log["object_state_true"][:, 4 + k] - log["object_state_true"][i0, 4 + k]
        tt = np.clip(t - t0, 0.0, None)
        ax.plot(t, 1e3 * est, label="estimated object point (controller's view)")
        ax.plot(t, 1e3 * true, lw=1, label="true object origin")
        ax.plot(t, 1e3 * second_order_step(tt, M[k], B[k], K[k], amp) * (t >= t0), "k--",
                label=f"eq. (1): M_o={M[k]:g}, B_o={B[k]:g}, K_o={K[k]:g}")
        ax.plot(t, 1e3 * second_order_step(tt, M[k] + m_obj, B[k], K[k], amp) * (t >= t0),
                "k:", label=f"eq. (23): M_o + m = {M[k] + m_obj:g} (quasi-static estimate)")
        ax.set_ylabel(f"displacement along {'xyz'[k]} (mm)")
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=7)
    axs[0, 0].set_title("Object impedance response on the selected DOFs", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def make_all(result, out_dir: pathlib.Path, comparison=None):
    """Every figure of a run into out_dir (nothing for a run of fewer than two samples)."""
    out_dir = pathlib.Path(out_dir)
    if len(result.log["t"]) < 2:
        return
    fig_object_pose(result, out_dir / "fig3_object_pose.png")
    fig_joint_angles(result, out_dir / "fig4_joint_angles.png", comparison)
    fig_interaction_force(result, out_dir / "fig5_interaction_force.png")
    fig_internal_forces(result, out_dir / "fig_internal_forces.png")
    fig_response(result, out_dir / "fig_response.png")
