"""The closed-form impedance response of eq. (1) (and (23)) to a push or a reference step,
and how far a run's selected DOFs are from it."""

import numpy as np


def second_order_step(t, M, B, K, amplitude):
    """x(t) of M x'' + B x' + K x = K * amplitude * step(t), x(0) = x'(0) = 0."""
    A = np.array([[0.0, 1.0], [-K / M, -B / M]])
    lam, V = np.linalg.eig(A)
    c = np.linalg.solve(V, np.array([-amplitude, 0.0]))
    e = (V[0][None, :] * c[None, :] * np.exp(np.outer(t, lam))).sum(axis=1)
    return amplitude + e.real


def response_axes(exp):
    """(axis index, amplitude, start time) of the selected DOFs that a push or a reference
    step excites, in the closed form's terms."""
    sc = exp.scenario
    S = exp.systems["controller"].task.S
    selected = np.abs(S).sum(axis=0) > 0
    K = np.diag(np.asarray(sc.gains.K_o, float))
    out = []
    if sc.external_wrench is not None and sc.external_wrench.frame == "world":
        w = np.asarray(sc.external_wrench.wrench, float)
        for k in range(6):
            if w[k] != 0 and selected[k] and K[k] > 0:
                out.append((k, w[k] / K[k], sc.external_wrench.start_time_s))
    if sc.object_reference_step is not None:
        d = np.asarray(sc.object_reference_step.position_offset_m, float)
        for k in range(3):
            if d[k] != 0 and selected[k]:
                out.append((k, d[k], sc.object_reference_step.time_s))
    return out




def response_metrics(exp, log) -> list:
    """Per excited DOF: the run's peak and final displacement (estimated object point, m)
    against eq. (1) with M_o and eq. (23) with M_o + m (the quasi-static estimate (18)
    feeds the object's own inertia back as a disturbance), and the RMS difference."""
    sc = exp.scenario
    M = np.diag(np.asarray(sc.gains.M_o, float))
    B = np.diag(np.asarray(sc.gains.B_o, float))
    K = np.diag(np.asarray(sc.gains.K_o, float))
    m_obj = exp.systems["wrench_estimator"]._mass
    t = log["t"]
    out = []
    for k, amp, t0 in response_axes(exp):
        i0 = min(int(np.searchsorted(t, t0)), len(t) - 1)
        y = log["object_pose_estimated"][i0:, k] - log["object_pose_estimated"][i0, k]
        tt = t[i0:] - t0
        eq1 = second_order_step(tt, M[k], B[k], K[k], amp)
        eq23 = second_order_step(tt, M[k] + m_obj, B[k], K[k], amp)
        out.append({
            "axis": "xyz"[k], "amplitude_m": float(amp),
            "peak_m": float(np.max(np.abs(y))) if len(y) else None,
            "final_m": float(y[-1]) if len(y) else None,
            "eq1_peak_m": float(np.max(np.abs(eq1))) if len(y) else None,
            "eq23_peak_m": float(np.max(np.abs(eq23))) if len(y) else None,
            "rms_vs_eq1_m": float(np.sqrt(np.mean((y - eq1) ** 2))) if len(y) else None,
            "rms_vs_eq23_m": float(np.sqrt(np.mean((y - eq23) ** 2))) if len(y) else None,
        })
    return out
