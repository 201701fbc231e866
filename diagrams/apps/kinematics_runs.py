"""The kinematics search's runs with the real controller (diagrams/apps/kinematics_search.py has
the candidates and the screening): `simulate_job` runs one candidate's arm description
through `diagrams.apps.run.simulate` (fused stack), for (b), (d) and (c)'s check;
`trajectory_summary` extracts q1 and q9 at fixed times and the plateau."""

from __future__ import annotations

import numpy as np

from diagrams.apps.kinematics_search import (
    REACH_TOL_DEG,
    TARGETS_DEG,
    TRAJECTORY_TIMES_S,
    ArmModel,
    description,
)

JOBS = {
    # kind: (task, projector, targets)
    "b_q1_only": ("position_only", "inertia_weighted", {"q1": 30.0}),
    "d_weighted": ("position_only", "inertia_weighted", TARGETS_DEG),
    "d_plain": ("position_only", "plain", TARGETS_DEG),
    "c_weighted": ("full_pose", "inertia_weighted", TARGETS_DEG),
    "c_plain": ("full_pose", "plain", TARGETS_DEG),
}


def scenario_for(sdf_path, kind: str, duration_s: float):
    """The paper's experiment on the candidate's arms: task, projector and targets of
    JOBS[kind], fused controller stack, no figures or replay."""
    from diagrams.world.validation import load_runs

    task, projector, targets = JOBS[kind]
    sc = load_runs(None, ["paper_position_only"])[0][1]
    sc.robot = description(sdf_path)
    sc.task, sc.projector = task, projector
    sc.joint_targets_deg = dict(targets)
    sc.controller_stack = "fused"
    sc.duration_s = float(duration_s)
    sc.output.figures = sc.output.replay = False
    return sc


def simulate_job(sdf_path, kind: str, duration_s: float) -> dict:
    """One real-controller run: q1, q9 (deg) every 10 ms, the left elbow's x (m) every
    50 ms, and the summary's key numbers."""
    from diagrams.apps.run import simulate

    sc = scenario_for(sdf_path, kind, duration_s)
    r = simulate(sc, name=kind, progress=False)
    s, log = r.summary, r.log
    names = s["joint_names"]
    t = log["t"]
    q = log["arm_state"][:, :len(names)]
    every = max(1, int(round(0.01 / (t[1] - t[0])))) if len(t) > 1 else 1
    idx = np.arange(0, len(t), every)
    out = {"kind": kind, "duration_s": duration_s, "diverged": bool(s["diverged"]),
           "diverged_reason": s.get("diverged_reason", ""),
           "t": t[idx].tolist(),
           "q1_deg": np.degrees(q[idx, names.index("q1")]).tolist(),
           "q9_deg": np.degrees(q[idx, names.index("q9")]).tolist(),
           "object_position_drift_max_m": s.get("object_position_drift_max_m"),
           "object_rotation_final_deg": s.get("object_rotation_final_deg"),
           "interaction_force_final_N": s.get("interaction_force_final_N"),
           "wall_time_s": s.get("wall_time_s")}
    if kind == "b_q1_only" and len(t):
        model = ArmModel(description(sdf_path))
        eidx = np.arange(0, len(t), max(1, int(round(0.05 / max(t[1] - t[0], 1e-9)))))
        xs = []
        for i in eidx:
            qq = np.zeros(model.plant.num_positions())
            for j, n in enumerate(names):
                qq[model.index[n]] = q[i, j]
            model.set(qq)
            xs.append(float(model.elbow_position("left")[0]))
        out["left_elbow_x_m"] = xs
        out["left_elbow_t"] = t[eidx].tolist()
    return out


def value_at(run: dict, key: str, time_s: float):
    t = np.asarray(run["t"])
    if len(t) == 0 or time_s > t[-1] + 1e-9:
        return None
    return float(np.interp(time_s, t, np.asarray(run[key])))


def plateau(run: dict, joint: str = "q1", band_deg: float = 1.0,
            away_deg: float = 5.0) -> dict | None:
    """The longest stretch during which `joint` stays within band_deg of where it entered it
    while still at least away_deg from its target; None when there is none longer than
    0.2 s. `ends`: 'escapes' (the joint then leaves the band, the time it does and where
    it is at the end of the run) or 'lasts to the end of the run'."""
    t, v = np.asarray(run["t"]), np.asarray(run[f"{joint}_deg"])
    target = TARGETS_DEG[joint]
    best = None
    i = 0
    while i < len(t):
        if abs(v[i] - target) < away_deg:
            i += 1
            continue
        j = i
        while j + 1 < len(t) and abs(v[j + 1] - v[i]) <= band_deg and \
                abs(v[j + 1] - target) >= away_deg:
            j += 1
        if best is None or t[j] - t[i] > best[1] - best[0]:
            best = (float(t[i]), float(t[j]), float(v[i]), j)
        i = j + 1
    if best is None or best[1] - best[0] < 0.2:
        return None
    t0, t1, level, j = best
    lasts = j >= len(t) - 1
    out = {"start_s": t0, "end_s": t1, "length_s": t1 - t0, "level_deg": level,
           "ends": "lasts to the end of the run" if lasts else "escapes"}
    if not lasts:
        # growth of the departure: e-folding time of |v - level| between 0.05 and 1 deg
        d = np.abs(v - level)
        sel = (t >= t0) & (t <= t1) & (d > 0.05) & (d < band_deg)
        if np.count_nonzero(sel) > 5:
            rate = np.polyfit(t[sel], np.log(d[sel]), 1)[0]
            out["departure_growth_rate_per_s"] = float(rate)
    return out


def trajectory_summary(run: dict) -> dict:
    out = {"diverged": run["diverged"]}
    for j in ("q1", "q9"):
        out[j] = {f"{ts:g}s": value_at(run, f"{j}_deg", ts) for ts in TRAJECTORY_TIMES_S
                  if ts <= run["duration_s"] + 1e-9}
        out[f"{j}_final_deg"] = run[f"{j}_deg"][-1] if run[f"{j}_deg"] else None
        t = np.asarray(run["t"])
        v = np.asarray(run[f"{j}_deg"])
        last = t >= t[-1] - 1.0 if len(t) else []
        out[f"{j}_last_second_span_deg"] = (float(np.ptp(v[last])) if len(t) else None)
    out["plateau_q1"] = plateau(run, "q1")
    out["plateau_q9"] = plateau(run, "q9")
    return out


def reaches(run: dict, tol: float = REACH_TOL_DEG) -> bool:
    return (not run["diverged"] and bool(run["q1_deg"])
            and abs(run["q1_deg"][-1] - TARGETS_DEG["q1"]) <= tol
            and abs(run["q9_deg"][-1] - TARGETS_DEG["q9"]) <= tol)
