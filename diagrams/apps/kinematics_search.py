"""Arm kinematics for the paper's missing Fig. 2: candidates, screening, runs.

The text fixes the geometry of the initial state (Section VII, Table I): shoulders at
x = +/-0.2 m, upper arm 0.4 m, lower arm 0.4 m plus hand 0.1 m, hand tips at
(+/-0.2, 0.5, -0.4) m with q4 = q11 = 90 deg and every other joint 0. With the lower arm
horizontal and the hand continuing it, the elbow must sit 0.4 m straight below the
shoulder (0.4 + 0.1 = 0.5 m is the full reach), so the upper arms hang straight down in the
posture the text describes; what it leaves open is the joint axes. A `Candidate` is one
choice of them for the right arm (the shoulder's three axes with q1 about the lateral x
axis, + forward; the elbow; the wrist's three axes), the left arm being its mirror image in
the plane x = 0 (axis a -> -P a, P = diag(-1, 1, 1)) or a copy.

Flipping a joint axis is the reparametrisation q -> -q of that joint: with K_j non-zero
on q1 and q9 only, B_j = 20 on every joint and M_j = M, it changes nothing but the meaning
of q9's target. So the candidates fall into classes (`Candidate.class_key`): shoulder axis
order, elbow axis, wrist axis order, and the direction of q9's axis in the world (which
decides whether q9 = -10 deg moves the left elbow out, as the text says it does); the
search screens every sign variant and checks that a class's variants agree.

Screening (`screen`), per candidate, with the real controller's plant (the arm-only
MultibodyPlant of the candidate's SDF):
- (a) `initial_contact_gaps` (diagrams/world/validation.py) of the paper's initial state;
- (b) the first-order response of the left elbow to a q1-only step under position only:
  the damping-dominated null-space velocity -P K_j dq / B_j at t = 0 mapped to the left
  elbow's x velocity (+: toward the torso, the text's observation);
- (c) the full-pose steady state of q1 and q9 by a quasi-static analysis. With the object's
  pose held, each arm keeps one self-motion DOF s (the elbow's swivel about the
  shoulder-wrist line), traced here by predictor-corrector continuation of the null space
  of the arm's contact-frame Jacobian. Along it the null-space dynamics of eq. (21)-(22)
  are m s'' + b s' = F(s) with, for the inertia-weighted projector, F = -n^T K_j dq
  (n^T tau_f = 0: the joint impedance's potential is minimised along s) and, for the
  paper's plain projector N = I - J^+ J, F = n^T M^-1 (tau_f - K_j dq), tau_f = -J^T f
  with the static contact wrenches (half the object's weight each, the 20 N squeeze), so
  the contact forces leak into the null space and shift the equilibrium. The steady state
  is the first stable zero of F reached from the start; a start at F = 0 with F pointing
  away on both sides is an unstable balance (a plateau whose length the model cannot say:
  it grows from perturbations at the rate `lambda` of the linearisation, reported).

The runs with the real controller (`simulate_job`, `trajectory_summary`) are in
diagrams/apps/kinematics_runs.py.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import pathlib
import re

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]

AXIS = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]),
        "z": np.array([0.0, 0.0, 1.0])}
MIRROR = np.diag([-1.0, 1.0, 1.0])
TARGETS_DEG = {"q1": 30.0, "q9": -10.0}
PAPER_FULL_POSE_DEG = (1.0, -6.0)
K_J = 600.0
B_J = 20.0
SQUEEZE_N = 20.0
GRAVITY = 9.81
TRAJECTORY_TIMES_S = (1.0, 2.0, 4.0, 6.0, 10.0)
REACH_TOL_DEG = 0.5


def _parse_axes(text: str) -> list[tuple[float, str]]:
    """'+x-y+z' -> [(+1, 'x'), (-1, 'y'), (+1, 'z')]."""
    parts = re.findall(r"([+-])([xyz])", text)
    if "".join(s + a for s, a in parts) != text:
        raise ValueError(f"axes {text!r}: expected signed axes like '+x-y+z'")
    return [(1.0 if s == "+" else -1.0, a) for s, a in parts]


def _vec(sign_axis) -> np.ndarray:
    sign, axis = sign_axis
    return sign * AXIS[axis]


def _sdf_axis(v) -> str:
    return " ".join(f"{0.0 + float(c):g}" for c in v)


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One arm description (module docstring): the right arm's joint axes in the child
    frames (= world at q = 0, arms hanging), the left arm its mirror or a copy."""

    shoulder: str = "+x+y+z"
    elbow: str = "+x"
    wrist: str = "+z+x+y"
    left: str = "mirror"

    def right_axes(self) -> list[np.ndarray]:
        return [_vec(a) for a in _parse_axes(self.shoulder) + _parse_axes(self.elbow)
                + _parse_axes(self.wrist)]

    def left_axes(self) -> list[np.ndarray]:
        return [-MIRROR @ a if self.left == "mirror" else a.copy()
                for a in self.right_axes()]

    @property
    def name(self) -> str:
        return (f"sh{self.shoulder}_el{self.elbow}_wr{self.wrist}_{self.left}"
                .replace("+", "p").replace("-", "m"))

    @property
    def q9_axis(self) -> str:
        a = self.left_axes()[1]
        k = int(np.argmax(np.abs(a)))
        return ("+" if a[k] > 0 else "-") + "xyz"[k]

    @property
    def class_key(self) -> str:
        """Axis orders, elbow axis and q9's world axis: variants with the same key differ
        only by reparametrisations q -> -q of joints without stiffness."""
        order = lambda s: "-".join(a for _, a in _parse_axes(s))
        return (f"shoulder {order(self.shoulder)}, elbow {self.elbow}, "
                f"wrist {order(self.wrist)}, q9 about {self.q9_axis}")

    def describe(self) -> dict:
        return {"shoulder": self.shoulder, "elbow": self.elbow, "wrist": self.wrist,
                "left": self.left, "q9_axis": self.q9_axis, "class": self.class_key,
                "name": self.name}


SHIPPED = Candidate()


def candidates(quick: bool = False) -> list[Candidate]:
    """Every candidate the text allows: q1 about +x (so + swings forward); the other two
    shoulder axes y and z in either order and sign; the elbow about +/-x or +/-y (the
    upper arm's own axis z is a roll, not an elbow); the wrist's three axes in any order
    (signs +: a wrist sign is a reparametrisation, see module docstring); left arm mirror
    or copy. quick: the shipped arm and its x-z-y sibling only."""
    if quick:
        return [SHIPPED, Candidate(shoulder="+x+z+y"),
                Candidate(elbow="+y")]
    out = []
    for order in (("y", "z"), ("z", "y")):
        for s2, s3 in itertools.product("+-", repeat=2):
            shoulder = f"+x{s2}{order[0]}{s3}{order[1]}"
            for elbow in ("+x", "-x", "+y", "-y"):
                for w in itertools.permutations("xyz"):
                    wrist = "".join("+" + a for a in w)
                    for left in ("mirror", "copy"):
                        out.append(Candidate(shoulder, elbow, wrist, left))
    return out


def humanoid_sdf(candidate: Candidate) -> str:
    """The shipped humanoid's SDF (models/generate_models.py) with the candidate's joint
    axes: the shipped candidate gives the shipped text byte for byte."""
    from models import generate_models as gm

    text = gm.humanoid_sdf()
    axes = {f"q{k + 1}": a for k, a in enumerate(candidate.right_axes())}
    axes.update({f"q{k + 8}": a for k, a in enumerate(candidate.left_axes())})
    for name, a in axes.items():
        pattern = re.compile(rf'(<joint name="{name}" type="revolute">.*?<xyz>)([^<]*)(</xyz>)',
                             re.S)
        text, n = pattern.subn(lambda m: m.group(1) + _sdf_axis(a) + m.group(3), text, 1)
        assert n == 1, name
    return text


def description(sdf_path) -> "RobotDescription":
    """The two-hand RobotDescription of a humanoid SDF file (absolute path)."""
    from diagrams.world.robot import ContactPoint, ModelFile, ObjectModel, RobotDescription

    return RobotDescription(
        name="kinematics_candidate",
        models=[ModelFile(file=str(pathlib.Path(sdf_path).resolve()))],
        contacts=[ContactPoint(frame="right_contact", type="hand", object_frame="contact_1"),
                  ContactPoint(frame="left_contact", type="hand", object_frame="contact_2")],
        object=ObjectModel(file="object_bar.sdf"))


# ---------------------------------------------------------------------------------------
# Quasi-static screening


class ArmModel:
    """The controller's arm-only plant of a candidate and the few quantities the screening
    needs (positions in the plant's order; joint names q1..q14)."""

    def __init__(self, robot_description):
        from diagrams.world.plant import make_controller_plant

        plant = make_controller_plant(robot_description)
        self.plant, self.context = plant, plant.CreateDefaultContext()
        self.index = {f"q{k}": plant.GetJointByName(f"q{k}").position_start()
                      for k in range(1, 15)}
        self.arm = {"right": [self.index[f"q{k}"] for k in range(1, 8)],
                    "left": [self.index[f"q{k}"] for k in range(8, 15)]}
        # The candidates' contacts sit on the named frames with no offset (description()).
        self.contact = {side: plant.GetFrameByName(c.frame) for side, c in
                        zip(("right", "left"), robot_description.contacts)}
        self.elbow = {s: plant.GetBodyByName(f"{s}_lower_arm") for s in ("right", "left")}
        self.q0 = np.zeros(plant.num_positions())
        self.q0[self.index["q4"]] = self.q0[self.index["q11"]] = math.pi / 2

    def set(self, q):
        self.plant.SetPositions(self.context, q)

    def jacobian(self, side) -> np.ndarray:
        from pydrake.multibody.tree import JacobianWrtVariable

        w = self.plant.world_frame()
        return self.plant.CalcJacobianSpatialVelocity(
            self.context, JacobianWrtVariable.kV, self.contact[side], np.zeros(3), w, w)

    def pose(self, side):
        return self.contact[side].CalcPoseInWorld(self.context)

    def elbow_position(self, side) -> np.ndarray:
        return self.elbow[side].EvalPoseInWorld(self.context).translation().copy()

    def elbow_jacobian(self, side) -> np.ndarray:
        from pydrake.multibody.tree import JacobianWrtVariable

        w = self.plant.world_frame()
        return self.plant.CalcJacobianTranslationalVelocity(
            self.context, JacobianWrtVariable.kV, self.elbow[side].body_frame(),
            np.zeros(3), w, w)

    def mass_matrix(self) -> np.ndarray:
        return self.plant.CalcMassMatrix(self.context)


def _pose_error(X, X0) -> np.ndarray:
    """[rotation (angle-axis, world); translation] of X relative to X0."""
    R = X.rotation().multiply(X0.rotation().inverse())
    aa = R.ToAngleAxis()
    return np.concatenate([aa.angle() * aa.axis(), X.translation() - X0.translation()])


def _static_hand_wrenches(mass_kg: float) -> dict:
    """Spatial forces [moment; force] (world, at the contact point) that the object applies
    ON each hand in the static grasp: half its weight each plus the squeeze (the hands push
    the bar's ends toward each other with SQUEEZE_N / 2... f12 = (f1 - f2).u12 = 20 N)."""
    half = 0.5 * mass_kg * GRAVITY
    squeeze = 0.5 * SQUEEZE_N
    # The hand ON the object: right (contact 1, +x end) pushes -x and holds +z.
    on_object = {"right": np.array([-squeeze, 0.0, half]),
                 "left": np.array([squeeze, 0.0, half])}
    return {s: np.concatenate([np.zeros(3), -f]) for s, f in on_object.items()}


def _null_vector(J, previous=None) -> tuple[np.ndarray, float]:
    _, sv, Vt = np.linalg.svd(J)
    n = Vt[-1]
    if previous is not None and n @ previous < 0:
        n = -n
    return n, float(sv[-1])


class SelfMotion:
    """One arm's self-motion with its contact frame held at its initial pose, and the
    null-space force F(s) of each projector along it (module docstring)."""

    def __init__(self, model: ArmModel, side: str, joint: str, mass_kg: float = 2.0):
        self.m, self.side, self.joint = model, side, joint
        self.cols = model.arm[side]
        self.k = model.index[joint]
        self.target = math.radians(TARGETS_DEG[joint])
        model.set(model.q0)
        self.X0 = model.pose(side)
        self.wrench = _static_hand_wrenches(mass_kg)[side]

    def _correct(self, q):
        for _ in range(8):
            self.m.set(q)
            e = _pose_error(self.m.pose(self.side), self.X0)
            if np.linalg.norm(e) < 1e-11:
                break
            J = self.m.jacobian(self.side)[:, self.cols]
            q = q.copy()
            q[self.cols] -= np.linalg.lstsq(J, e, rcond=None)[0]
        return q

    def forces(self, q, n_prev=None) -> dict:
        """At q (on the manifold): the unit null vector n (14, oriented like n_prev), the
        smallest singular value, and per projector the null-space force F and the
        reduced inertia m and damping b of m s'' + b s' = F."""
        self.m.set(q)
        J = self.m.jacobian(self.side)[:, self.cols]
        n7, sigma = _null_vector(J, None if n_prev is None else n_prev[self.cols])
        n = np.zeros(len(q))
        n[self.cols] = n7
        g = np.zeros(len(q))
        g[self.k] = K_J * (q[self.k] - self.target)
        M = self.m.mass_matrix()
        Minv_n = np.linalg.solve(M, n)
        tau_f = np.zeros(len(q))
        tau_f[self.cols] = J.T @ self.wrench
        return {"n": n, "sigma": sigma,
                "inertia_weighted": (float(-n @ g), float(n @ M @ n), B_J),
                "plain": (float(Minv_n @ (tau_f - g)), 1.0, B_J * float(n @ Minv_n))}

    def march(self, direction: float, projector: str, step: float = math.radians(0.5),
              max_arc: float = 4 * math.pi):
        """From q0 along +/-n until F (of `projector`) turns against the motion: the
        stable equilibrium reached, as the commanded joint's value (deg), the arc length
        (rad) and why the march ended."""
        q = self.m.q0.copy()
        f = self.forces(q)
        n = direction * f["n"]
        s, F_prev, val_prev = 0.0, direction * f[projector][0], q[self.k]
        path = [(0.0, math.degrees(q[self.k]), direction * f[projector][0])]
        while s < max_arc:
            q_new = self._correct(q + step * n)
            f = self.forces(q_new, n)
            if f["sigma"] < 1e-6:
                return {"value_deg": math.degrees(q_new[self.k]), "arc": s,
                        "end": "singular", "path": path}
            F = f[projector][0] * (1.0 if f["n"] @ n > 0 else -1.0)
            n = f["n"] if f["n"] @ n > 0 else -f["n"]
            s += step
            path.append((s, math.degrees(q_new[self.k]), F))
            if F <= 0.0 and s > 1.5 * step:
                # linear interpolation of the zero between the last two points
                w = F_prev / (F_prev - F) if F_prev > 0.0 else 0.0
                value = val_prev + w * (q_new[self.k] - val_prev)
                return {"value_deg": math.degrees(value), "arc": s - step + w * step,
                        "end": "equilibrium", "path": path, "q": q_new}
            q, F_prev, val_prev = q_new, F, q_new[self.k]
        return {"value_deg": math.degrees(q[self.k]), "arc": s, "end": "max_arc",
                "path": path, "q": q}

    def steady_state(self, projector: str, balance_tol: float = 1e-6) -> dict:
        """The quasi-static steady state of the commanded joint (deg) under `projector`,
        how the start is balanced, and the linearised escape rate at an unstable start."""
        q0 = self.m.q0.copy()
        f0 = self.forces(q0)
        F0, mass, damp = f0[projector]
        scale = K_J * abs(self.target) * max(np.linalg.norm(f0["n"]), 1e-12)
        if projector == "plain":
            scale *= np.linalg.norm(np.linalg.solve(self.m.mass_matrix(), f0["n"]))
        ratio = F0 / scale
        out = {"start_force_ratio": ratio, "sigma0": f0["sigma"]}
        if abs(ratio) > balance_tol:
            r = self.march(math.copysign(1.0, F0), projector)
            out.update(start="driven", value_deg=r["value_deg"], arc=r["arc"], end=r["end"])
            return out
        # Balanced start: the curvature of F decides stable stall vs unstable balance.
        h = math.radians(0.5)
        Fp = self.forces(self._correct(q0 + h * f0["n"]), f0["n"])[projector][0]
        Fm = self.forces(self._correct(q0 - h * f0["n"]), f0["n"])[projector][0]
        slope = (Fp - Fm) / (2 * h)
        if slope <= 0:
            out.update(start="stable balance", value_deg=math.degrees(q0[self.k]), arc=0.0,
                       end="stall at the start", slope=slope)
            return out
        lam = (-damp + math.sqrt(damp * damp + 4 * mass * slope)) / (2 * mass)
        plus, minus = self.march(+1.0, projector), self.march(-1.0, projector)
        best = min((plus, minus), key=lambda r: abs(r["value_deg"]
                                                    - TARGETS_DEG[self.joint]))
        out.update(start="unstable balance", value_deg=best["value_deg"], arc=best["arc"],
                   end=best["end"], slope=slope, escape_rate_per_s=lam,
                   sides_deg=[plus["value_deg"], minus["value_deg"]])
        return out


def position_only_basis(model: ArmModel, q) -> np.ndarray:
    """An orthonormal basis (14 x 5) of the joint motions that keep the object's position
    with both hands rigid on it and its orientation free (the null space of J^ of the
    two-hand position-only task)."""
    model.set(q)
    J = np.vstack([model.jacobian("right"), model.jacobian("left")])  # [w; v] per hand
    p = {s: model.pose(s).translation() for s in ("right", "left")}
    c = 0.5 * (p["right"] + p["left"])
    # Object motion: w free, v_O = 0: hand i moves with [w; w x r_i].
    from systems.closed_chain import skew

    GS = np.vstack([np.eye(3), -skew(p["right"] - c), np.eye(3), -skew(p["left"] - c)])
    A = np.hstack([J, -GS])
    _, sv, Vt = np.linalg.svd(A)
    null = Vt[np.sum(sv > 1e-9):].T[:J.shape[1]]
    Q, _ = np.linalg.qr(null)
    return Q


def elbow_response(model: ArmModel) -> dict:
    """(b) screen: the left elbow's x velocity (m/s; + toward the torso) at the start of a
    q1-only step under position only, in the damping-dominated (overdamped) limit of
    eq. (22): B_j qdot = -P grad V, P the orthogonal projector onto the position-only null
    space (B_j = 20 on every joint; with M_j = M the light wrist joints make the damping
    dominate within milliseconds, so the initial acceleration is no guide)."""
    q = model.q0.copy()
    Z = position_only_basis(model, q)
    model.set(q)
    g = np.zeros(len(q))
    g[model.index["q1"]] = K_J * (q[model.index["q1"]] - math.radians(30.0))
    qd = -Z @ (Z.T @ g) / B_J
    v = model.elbow_jacobian("left") @ qd
    return {"left_elbow_xdot_m_per_s": float(v[0]), "toward_torso": bool(v[0] > 0)}


def screen(candidate: Candidate, sdf_path) -> dict:
    """(a), (b) screen and (c) for one candidate (its SDF written at sdf_path)."""
    from diagrams.world.plant import InitialState
    from diagrams.world.validation import CONTACT_GAP_DEG, CONTACT_GAP_M, initial_contact_gaps

    desc = description(sdf_path)
    gaps = initial_contact_gaps(desc, InitialState())
    ok = all(d <= CONTACT_GAP_M and a <= CONTACT_GAP_DEG for d, a in gaps)
    row = {**candidate.describe(),
           "a_gap_mm": max(1e3 * d for d, _ in gaps), "a_gap_deg": max(a for _, a in gaps),
           "a_hands_on_object": bool(ok)}
    if not ok:
        return row
    model = ArmModel(desc)
    # q9 = -10 deg "keeps the left elbow out": the left elbow's x velocity per unit -q9,
    # in the open chain at the initial posture (+ out: away from the torso, toward -x).
    model.set(model.q0)
    # x velocity per unit q9 is Jx; -q9 moves it by -Jx, "out" is -x: out = +Jx.
    row["q9_minus_moves_elbow_out_m_per_rad"] = float(
        model.elbow_jacobian("left")[0, model.index["q9"]])
    row["b_screen"] = elbow_response(model)
    row["c_screen"] = {}
    for projector in ("inertia_weighted", "plain"):
        res = {}
        for side, joint in (("right", "q1"), ("left", "q9")):
            res[joint] = SelfMotion(model, side, joint).steady_state(projector)
        res["q1_deg"], res["q9_deg"] = res["q1"]["value_deg"], res["q9"]["value_deg"]
        res["distance_to_paper_deg"] = math.hypot(res["q1_deg"] - PAPER_FULL_POSE_DEG[0],
                                                  res["q9_deg"] - PAPER_FULL_POSE_DEG[1])
        row["c_screen"][projector] = res
    return row
