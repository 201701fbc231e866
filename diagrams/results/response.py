"""The closed-form impedance response of eq. (1) (and (23)) to a push or a reference step,
and how far a run's selected DOFs are from it.

A push of finite length (`external_wrench.duration_s`) is a pulse: the difference of a step
at its start and the same step at its end. Peaks keep their sign (the displacement of
largest magnitude, negative for a push in the negative direction).
"""

import math

import numpy as np


def second_order_step(t, M, B, K, amplitude):
    """x(t) of M x'' + B x' + K x = K * amplitude * step(t), x(0) = x'(0) = 0 (x = 0 for
    t < 0)."""
    t = np.asarray(t, float)
    A = np.array([[0.0, 1.0], [-K / M, -B / M]])
    lam, V = np.linalg.eig(A)
    c = np.linalg.solve(V, np.array([-amplitude, 0.0]))
    tc = np.clip(t, 0.0, None)
    e = (V[0][None, :] * c[None, :] * np.exp(np.outer(tc, lam))).sum(axis=1)
    return np.where(t >= 0.0, amplitude + e.real, 0.0)


def second_order_response(t, M, B, K, amplitude, start_s=0.0, duration_s=math.inf):
    """x(t) of M x'' + B x' + K x = K * amplitude * u(t), x = x' = 0 before start_s, where
    u is 1 on [start_s, start_s + duration_s) and 0 elsewhere: a step for an infinite
    duration, else a pulse, the difference of two steps."""
    t = np.asarray(t, float)
    x = second_order_step(t - start_s, M, B, K, amplitude)
    if duration_s is not None and math.isfinite(duration_s):
        x = x - second_order_step(t - start_s - duration_s, M, B, K, amplitude)
    return x


def signed_peak(y):
    """(value, index) of the sample of largest magnitude, with its sign; (None, None) for
    no samples."""
    y = np.asarray(y, float)
    if len(y) == 0:
        return None, None
    i = int(np.argmax(np.abs(y)))
    return float(y[i]), i


def response_axes(exp):
    """(axis index, amplitude, start time, duration, "push" or "reference_step") of the
    selected DOFs that a push or a reference step excites, in the closed form's terms
    (amplitude = force / K_o for a push; duration inf: a step)."""
    sc = exp.scenario
    S = exp.controller_config.task.S
    selected = np.abs(S).sum(axis=0) > 0
    K = np.diag(np.asarray(sc.gains.K_o, float))
    out = []
    if sc.external_wrench is not None and sc.external_wrench.frame == "world":
        w = np.asarray(sc.external_wrench.wrench, float)
        # forces only: the orientation is logged as a quaternion, not compared here
        for k in range(3):
            if w[k] != 0 and selected[k] and K[k] > 0:
                out.append((k, w[k] / K[k], sc.external_wrench.start_time_s,
                            float(sc.external_wrench.duration_s), "push"))
    if sc.object_reference_step is not None:
        d = np.asarray(sc.object_reference_step.position_offset_m, float)
        for k in range(3):
            if d[k] != 0 and selected[k]:
                out.append((k, d[k], sc.object_reference_step.time_s, math.inf,
                            "reference_step"))
    return out


def response_entry(t, y_est, k, amp, t0, duration, M, B, K, m_added, kind="push") -> dict:
    """One entry of summary.json's "response": the run's displacement y_est (estimated
    object point along axis k, from its value at t0) against eq. (1) (mass M) and eq. (23)
    (mass M + m_added); t the log's times. Holds the closed form's parameters too, so that
    the figure can be redrawn from summary.json alone."""
    t = np.asarray(t, float)
    i0 = min(int(np.searchsorted(t, t0)), max(len(t) - 1, 0))
    y = np.asarray(y_est, float)[i0:] - (y_est[i0] if len(y_est) else 0.0)
    tt = t[i0:]
    eq1 = second_order_response(tt, M, B, K, amp, t0, duration)
    eq23 = second_order_response(tt, M + m_added, B, K, amp, t0, duration)
    peak, ip = signed_peak(y)
    eq1_peak, i1 = signed_peak(eq1)
    eq23_peak, i23 = signed_peak(eq23)
    n = len(y)
    return {
        "axis": "xyz"[k], "amplitude_m": float(amp),
        "peak_m": peak,
        "final_m": float(y[-1]) if n else None,
        "eq1_peak_m": eq1_peak,
        "eq23_peak_m": eq23_peak,
        "rms_vs_eq1_m": float(np.sqrt(np.mean((y - eq1) ** 2))) if n else None,
        "rms_vs_eq23_m": float(np.sqrt(np.mean((y - eq23) ** 2))) if n else None,
        # added: the closed form's parameters and the peaks' times
        "axis_index": int(k),
        "excitation": kind,
        "start_time_s": float(t0),
        "duration_s": float(duration) if math.isfinite(duration) else None,
        "peak_time_s": float(tt[ip]) if n else None,
        "eq1_peak_time_s": float(tt[i1]) if n else None,
        "eq23_peak_time_s": float(tt[i23]) if n else None,
        "eq1_final_m": float(eq1[-1]) if n else None,
        "eq23_final_m": float(eq23[-1]) if n else None,
        "M_o_kg": float(M), "B_o_N_s_per_m": float(B), "K_o_N_per_m": float(K),
        "eq23_added_mass_kg": float(m_added),
    }


def response_metrics(exp, log) -> list:
    """Per excited DOF: the run's peak (signed) and final displacement (estimated object
    point, m) against eq. (1) with M_o and eq. (23) with M_o + m (the quasi-static estimate
    (18) feeds the object's own inertia back as a disturbance), and the RMS difference; a
    push of finite length against the pulse response (two steps). Nothing for a run whose
    object touches an environment or follows a ramp (the closed forms assume a free object
    and a step: diagrams/results/contact_metrics.py analyses those): []."""
    sc = exp.scenario
    step = sc.object_reference_step
    if sc.environment.bodies or (step is not None and step.ramp_duration_s > 0):
        return []
    M = np.diag(np.asarray(sc.gains.M_o, float))
    B = np.diag(np.asarray(sc.gains.B_o, float))
    K = np.diag(np.asarray(sc.gains.K_o, float))
    m_obj = exp.controller_config.object_mass_kg
    t = log["t"]
    return [response_entry(t, log["object_pose_estimated"][:, k], k, amp, t0, dur,
                           M[k], B[k], K[k], m_obj, kind)
            for k, amp, t0, dur, kind in response_axes(exp)]


def settling_time(t, y, target, band=0.02) -> float:
    """First time after which |y - target| stays within band * |target| (nan if never)."""
    tol = band * abs(target) if target != 0 else band
    outside = np.nonzero(np.abs(y - target) > tol)[0]
    if len(outside) == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return float("nan")
    return float(t[outside[-1] + 1])
