"""What a run with an environment says about contact (docs/contact.md "Contact with the
environment"): summary.json's contact keys, from log.npz's signals after the run.

The true contact wrench (`object_contact_wrench_true`, from Drake's ContactResults) is ground
truth, for checking only; the controller's own view is eq. (18)'s estimate F
(`object_external_wrench_estimated`). The target is the object impedance's closed form at
rest (eq. 1 with ydd = ydot = 0): F = F* + K_o e, evaluated at the final estimated pose
error e (the controller's): F*_z when K_o,z = 0 (force control), K_o,z e_z when F* = 0.
"Normal" is `environment.normal` (world frame; the table's up, by default).

For a reference that moves at constant speed v (`object_reference_step.ramp_duration_s`),
eq. (1) at constant velocity gives the lag along the motion: K e = friction + B v, with
the friction the true contact force along the motion; it is compared with the measured lag
p* - p over the second half of the ramp, once the transient has passed.
"""

from __future__ import annotations

import numpy as np

from diagrams.results.response import settling_time
from systems.math.impedance import pose_error
from systems.math.so3 import quaternion_to_matrix

# The slide's lag is averaged over this final fraction of the ramp (the transient of the
# impedance, about 1 s at Table II's gains, is over by then).
STEADY_FRACTION = 0.5


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def contact_metrics(exp, log: dict) -> dict:
    """The contact keys of summary.json ({} without environment bodies)."""
    sc = exp.scenario
    if not sc.environment.bodies or "object_contact_wrench_true" not in log:
        return {}
    t = log["t"]
    n = _unit(sc.environment.normal)
    true = log["object_contact_wrench_true"][:, :3]
    est = log["object_external_wrench_estimated"][:, :3]
    F_star = np.asarray(sc.gains.F_star, float)
    K_o = np.asarray(sc.gains.K_o, float)
    # dy of eq. (22a) at the final sample, as the controller computes it.
    est_final, des_final = log["object_pose_estimated"][-1], log["object_pose_desired"][-1]
    e = pose_error(np.ascontiguousarray(est_final[:3]),
                   np.ascontiguousarray(quaternion_to_matrix(est_final[3:7])),
                   np.ascontiguousarray(des_final))
    target = F_star[:3] + K_o[:3] @ e
    normal_true, normal_est = true @ n, est @ n
    tangential = true - np.outer(normal_true, n)
    p = log["object_state_true"][:, 4:7]
    lateral = (p - p[0]) - np.outer((p - p[0]) @ n, n)
    robot = log.get("robot_contact_force_true")
    settle = settling_time(t, normal_true, float(target @ n))
    after = t >= settle if np.isfinite(settle) else np.zeros(len(t), bool)
    out = {
        "contact_force_final_N": [float(v) for v in true[-1]],
        "contact_force_estimated_final_N": [float(v) for v in est[-1]],
        "contact_force_target_N": [float(v) for v in target],
        "contact_normal": [float(v) for v in n],
        "contact_normal_force_final_N": float(normal_true[-1]),
        "contact_normal_force_estimated_final_N": float(normal_est[-1]),
        "contact_normal_force_target_N": float(target @ n),
        "contact_normal_force_peak_N": float(np.max(normal_true)),
        "contact_normal_force_settling_s": settle,
        # [min, max] of the true normal force once settled (null: it never settles).
        "contact_normal_force_range_after_settling_N": (
            [float(normal_true[after].min()), float(normal_true[after].max())]
            if np.any(after) else None),
        "contact_tangential_force_final_N": float(np.linalg.norm(tangential[-1])),
        "object_height_final_m": float(p[-1] @ n),
        "object_lateral_drift_max_m": float(np.max(np.linalg.norm(lateral, axis=1))),
        "robot_contact_force_max_N": float(np.max(robot)) if robot is not None else None,
    }
    slide = slide_metrics(exp, log, true, normal_true)
    if slide:
        out["slide"] = slide
    return out


def slide_metrics(exp, log, true, normal_true) -> dict:
    """The lag of a reference moving at constant speed, against eq. (1)'s closed form."""
    step = exp.scenario.object_reference_step
    if step is None or step.ramp_duration_s <= 0:
        return {}
    offset = np.asarray(step.position_offset_m, float)
    if np.linalg.norm(offset) == 0:
        return {}
    u = _unit(offset)
    v = float(np.linalg.norm(offset) / step.ramp_duration_s)
    t = log["t"]
    t1 = step.time_s + step.ramp_duration_s
    window = (t >= t1 - STEADY_FRACTION * step.ramp_duration_s) & (t <= t1)
    if not np.any(window):
        return {}
    K = float(u @ np.asarray(exp.scenario.gains.K_o, float)[:3, :3] @ u)
    B = float(u @ np.asarray(exp.scenario.gains.B_o, float)[:3, :3] @ u)
    lag = (log["object_pose_desired"][:, :3] - log["object_pose_estimated"][:, :3]) @ u
    friction = -(true @ u)  # the table resists the motion: a force against u
    normal = float(np.mean(normal_true[window]))
    friction_mean = float(np.mean(friction[window]))
    return {
        "direction": [float(x) for x in u], "speed_m_per_s": v,
        "window_s": [float(t1 - STEADY_FRACTION * step.ramp_duration_s), float(t1)],
        "K_N_per_m": K, "B_N_s_per_m": B,
        "lag_m": float(np.mean(lag[window])),
        "lag_closed_form_m": (friction_mean + B * v) / K if K > 0 else None,
        "friction_force_N": friction_mean, "normal_force_N": normal,
        "normal_force_min_N": float(np.min(normal_true[window])),
        "normal_force_max_N": float(np.max(normal_true[window])),
        "friction_coefficient": friction_mean / normal if normal > 0 else None,
    }
