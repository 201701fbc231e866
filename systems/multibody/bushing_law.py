"""The grasp bushings' wrenches on the object, compiled, from the simulated plant's state
vector: what HandWrenchSensor(backend="compiled") measures, without a scratch plant context
and Drake's per-bushing calls (about 25 us a tick through pydrake; a few us here). The
other implementation is Drake's own CalcBushingSpatialForceOnFrameA
(systems/multibody/drake_reference.py); tests/test_multibody.py compares the two.

Drake's LinearBushingRollPitchYaw, as its documentation and its own unit test define it:
frame A on the hand, frame C on the object, B the frame "halfway" between them
(R_AB = the half-angle rotation of R_AC), [x, y, z] = p_AoCo expressed in B with rates
DtB(p_AoCo) = v_ACo - (w_AC / 2) x p_AoCo, roll-pitch-yaw q of R_AC with rates
qdot = N(q) w_AC. Then

    f_C = -(k_xyz [x y z] + d_xyz [xdot ydot zdot])           (in B; on C; f_A = -f_C)
    tau = -(k_012 q + d_012 qdot),  t = N^T tau                (the torque on C, in A)
    F_A_A = [-t + R_AB ((p_AoCo_B / 2) x f_A_B);  R_AB f_A_B]  (on A about Ao, in A)

and the object feels minus F_A_A about the same point, rotated to the world (the sensor's
convention). The hand frames' poses and twists come from tree_kinematics on the robot's own
model (a robot-only plant built from the same files as the world's robot), the object's
from its floating joint's state.

The constants k, d are the plant's DEFAULT bushing parameters, read once by
`CompiledBushingLaw.from_world` (HandWrenchSensor.check_plant_parameters compares them with
a simulation context's). A sample outside the law's range (a relative rotation near pi,
where the half-angle frame is undefined, or pitch near +-90 deg, where the roll-pitch-yaw
rates are) returns status.BUSHING_OUT_OF_RANGE; `CompiledBushingLaw.wrenches` then raises
BushingOutOfRange naming the bushing.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numba
import numpy as np

from systems.math import status
from systems.math.grasp import contact_rows
from systems.math.layout import KIN_J, KIN_P, KIN_R, field
from systems.math.small_linalg import (
    add3,
    cross3,
    m33,
    mm3,
    mtm3,
    mtv3,
    mv3,
    scale3,
    sub3,
    v3,
)
from systems.math.so3 import angle3, half_rotation3, quaternion_to_matrix
from systems.multibody import UnsupportedPlant
from systems.multibody.tree_kinematics import (
    CompiledTreeKinematics,
    kinematics_offsets,
    tree_kinematics_packed,
)

# The columns of the constants array (n, 12), three per axis each.
CONSTANTS = ("torque_stiffness", "torque_damping", "force_stiffness", "force_damping")
# Distances to the law's singularities below which a sample is refused.
NEAR_PI_RAD = 1e-3
NEAR_GIMBAL_LOCK = 1e-3  # |cos(pitch)|


class BushingOutOfRange(RuntimeError):
    """A sample the compiled bushing law cannot take (status.BUSHING_OUT_OF_RANGE)."""

    def __init__(self, bushing: str, code: int, time: float | None = None):
        when = "" if time is None else f" at t = {time:.4f} s"
        super().__init__(f"{bushing}{when}: {status.MESSAGES.get(code, f'status {code}')} "
                         "(Drake's own law, backend 'drake', takes rotations near pi; at "
                         "pitch +-90 deg it fails as well)")
        self.bushing, self.code, self.time = bushing, code, time


@numba.njit(cache=True)
def bushing_force_on_A(R_AC, p_AC, w_AC, v_AC, k012, d012, kxyz, dxyz):
    """(torque about Ao, force, status): F_A_A in A (module docstring); R_AC a row-major
    9-tuple, the vectors 3-tuples; status BUSHING_OUT_OF_RANGE where the half-angle frame
    or the roll-pitch-yaw rates are undefined, status.OK otherwise."""
    zero = (0.0, 0.0, 0.0)
    if np.pi - angle3(R_AC) < NEAR_PI_RAD:
        return zero, zero, status.BUSHING_OUT_OF_RANGE
    R_AB = half_rotation3(R_AC)
    xyz = mtv3(R_AB, p_AC)
    xyz_dot = mtv3(R_AB, sub3(v_AC, cross3(scale3(0.5, w_AC), p_AC)))
    f_A_B = (kxyz[0] * xyz[0] + dxyz[0] * xyz_dot[0], kxyz[1] * xyz[1] + dxyz[1] * xyz_dot[1],
             kxyz[2] * xyz[2] + dxyz[2] * xyz_dot[2])  # = -f_C
    roll = np.arctan2(R_AC[7], R_AC[8])
    pitch = np.arctan2(-R_AC[6], np.sqrt(R_AC[7] * R_AC[7] + R_AC[8] * R_AC[8]))
    yaw = np.arctan2(R_AC[3], R_AC[0])
    c1, s1, c2, s2 = np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    if abs(c1) < NEAR_GIMBAL_LOCK:
        return zero, zero, status.BUSHING_OUT_OF_RANGE
    N = (c2 / c1, s2 / c1, 0.0, -s2, c2, 0.0, c2 * s1 / c1, s2 * s1 / c1, 1.0)
    q_dot = mv3(N, w_AC)
    tau = (-(k012[0] * roll + d012[0] * q_dot[0]), -(k012[1] * pitch + d012[1] * q_dot[1]),
           -(k012[2] * yaw + d012[2] * q_dot[2]))
    t = mtv3(N, tau)
    torque = sub3(mv3(R_AB, cross3(scale3(0.5, xyz), f_A_B)), t)
    return torque, mv3(R_AB, f_A_B), status.OK


@numba.njit(cache=True, inline="always")
def _constants3(constants, i, k):
    """The k-th triple (CONSTANTS[k]) of bushing i."""
    return (constants[i, 3 * k], constants[i, 3 * k + 1], constants[i, 3 * k + 2])


@numba.njit(cache=True)
def object_motion(x, obj_q, obj_v):
    """(R_WO as a 9-tuple, p_WO, w_WO, v_WO) of the free object from the plant state x,
    its [qw qx qy qz px py pz] starting at obj_q and its [w; v] at obj_v."""
    R = quaternion_to_matrix(x[obj_q:obj_q + 4])
    R_WO = (R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2])
    return (R_WO, (x[obj_q + 4], x[obj_q + 5], x[obj_q + 6]),
            (x[obj_v], x[obj_v + 1], x[obj_v + 2]), (x[obj_v + 3], x[obj_v + 4], x[obj_v + 5]))


@numba.njit(cache=True)
def frame_twist(J, i, v):
    """(v_WA, w_WA) of hand frame i: rows 6 i .. 6 i + 5 of J (paper ordering) times v."""
    V = np.zeros(6)
    for k in range(6):
        for j in range(v.shape[0]):
            V[k] += J[6 * i + k, j] * v[j]
    return (V[0], V[1], V[2]), (V[3], V[4], V[5])


@numba.njit(cache=True)
def bushing_wrenches_kernel(x, robot_idx, mi, mf, obj_q, obj_v, p_OC, R_OC, constants,
                            hand, kin, f):
    """f (paper ordering) = the wrench each bushing applies on the object, [force; moment
    about the hand frame origin], in the world frame, from the plant state x = [q; v].
    robot_idx: the robot's [q; v] entries of x in the robot model's order; obj_q, obj_v:
    where the object's [qw qx qy qz px py pz] and [w; v] start in x; constants (n, 12):
    CONSTANTS per bushing; mi, mf: the robot's tree (CompiledTreeKinematics, 6 rows per
    frame A); kin: a buffer of its kinematics_layout. Returns status.OK, or the first
    bushing's refusal (BUSHING_OUT_OF_RANGE), with f NaN from that bushing's rows on, or
    NOT_FINITE when f holds a NaN or an infinity (from x)."""
    nr = robot_idx.shape[0]
    xr = np.empty(nr)
    for i in range(nr):
        xr[i] = x[robot_idx[i]]
    # dynamics off, as a runtime bool: a literal False would make numba compile a second
    # specialization of the tree kinematics (a few seconds on the first run)
    tree_kinematics_packed(xr, mi, mf, kin, nr < 0)
    nv, n = nr // 2, p_OC.shape[0]
    ko = kinematics_offsets(mi)
    p_WA = field(kin, ko, KIN_P).reshape((n, 3))
    R_WA = field(kin, ko, KIN_R).reshape((n, 3, 3))
    J = field(kin, ko, KIN_J).reshape((6 * n, nv))
    R_WO, p_WO, w_WO, v_WO = object_motion(x, obj_q, obj_v)
    row = 0
    for i in range(n):
        v_WA, w_WA = frame_twist(J, i, xr[nv:])
        r_OC = mv3(R_WO, v3(p_OC, i))
        R_WC = mm3(R_WO, m33(R_OC, i))
        v_WC = add3(v_WO, cross3(w_WO, r_OC))
        RA = m33(R_WA, i)
        d = sub3(add3(p_WO, r_OC), v3(p_WA, i))
        torque, force, code = bushing_force_on_A(
            mtm3(RA, R_WC), mtv3(RA, d), mtv3(RA, sub3(w_WO, w_WA)),
            mtv3(RA, sub3(sub3(v_WC, v_WA), cross3(w_WA, d))),
            _constants3(constants, i, 0), _constants3(constants, i, 1),
            _constants3(constants, i, 2), _constants3(constants, i, 3))
        if code != status.OK:
            f[row:] = np.nan
            return code
        f[row], f[row + 1], f[row + 2] = scale3(-1.0, mv3(RA, force))
        if hand[i]:
            f[row + 3], f[row + 4], f[row + 5] = scale3(-1.0, mv3(RA, torque))
        row += 6 if hand[i] else 3
    for i in range(f.shape[0]):
        if not np.isfinite(f[i]):
            return status.NOT_FINITE
    return status.OK


@dataclass(frozen=True, eq=False)
class CompiledBushingLaw:
    """Everything bushing_wrenches_kernel needs about one world (module docstring).

    `packed` is its arguments before (kin, f); `tree` the hand frames' tree kinematics
    (its kinematics_layout sizes `kin`); m the rows of f; bushing_names name each bushing
    in errors. The constants are the plant's defaults when built."""

    robot_idx: np.ndarray
    obj_q: int
    obj_v: int
    p_OC: np.ndarray
    R_OC: np.ndarray
    constants: np.ndarray
    hand: np.ndarray
    tree: CompiledTreeKinematics
    m: int
    bushing_names: tuple

    @cached_property
    def packed(self) -> tuple:
        """(robot_idx, mi, mf, obj_q, obj_v, p_OC, R_OC, constants, hand)."""
        return (self.robot_idx, self.tree.mi, self.tree.mf, self.obj_q, self.obj_v,
                self.p_OC, self.R_OC, self.constants, self.hand)

    @property
    def kin_size(self) -> int:
        """The size of bushing_wrenches_kernel's `kin` buffer."""
        return self.tree.kinematics_layout.size

    @staticmethod
    def from_world(plant, bushings, robot_plant, hand_flags) -> "CompiledBushingLaw":
        """From the simulated plant and its bushings (frame A on the robot, frame C on one
        free object) and a robot-only plant built from the same files; raises
        UnsupportedPlant with the reason if the world is not the robot plus one free
        object or the robot plant is not the world's robot."""
        return _read_world(plant, list(bushings), robot_plant, [bool(h) for h in hand_flags])

    def wrenches(self, x) -> np.ndarray:
        """f (m,) at the plant state x; BushingOutOfRange where the law is undefined."""
        f = np.empty(self.m)
        self.wrenches_into(x, f, self.tree.new_buffer())
        return f

    def wrenches_into(self, x, f, kin) -> bool:
        """wrenches(x) written into f (m,), with `kin` (kin_size) as scratch: a caller's
        preallocated buffers, for a sensor that runs every step. Whether f is finite (the
        kernel checks it, so that the caller need not, every step)."""
        code = bushing_wrenches_kernel(np.ascontiguousarray(x, dtype=float), *self.packed,
                                       kin, f)
        if code == status.NOT_FINITE:
            return False
        if code != status.OK:
            raise BushingOutOfRange(self.bushing_names[self.failed_bushing(f)], code)
        return True

    def failed_bushing(self, f) -> int:
        """The bushing a refused kernel call stopped at (its rows of f are NaN)."""
        row = 0
        for i, h in enumerate(self.hand):
            if np.isnan(f[row]):
                return i
            row += 6 if h else 3
        return len(self.hand) - 1


def bushing_name(i, bushing) -> str:
    """How errors name bushing i: its frames and bodies."""
    return (f"bushing {i} ({bushing.frameA().name()!r} on "
            f"{bushing.frameA().body().name()!r} to {bushing.frameC().name()!r} on "
            f"{bushing.frameC().body().name()!r})")


def default_constants(bushing) -> np.ndarray:
    """The bushing's default [k012, d012, kxyz, dxyz] (CONSTANTS' order)."""
    return np.concatenate([bushing.torque_stiffness_constants(),
                           bushing.torque_damping_constants(),
                           bushing.force_stiffness_constants(),
                           bushing.force_damping_constants()])


# CONSTANTS' names -> the LinearBushingRollPitchYaw getters of a context's values.
_GETTERS = {"torque_stiffness": "GetTorqueStiffnessConstants",
            "torque_damping": "GetTorqueDampingConstants",
            "force_stiffness": "GetForceStiffnessConstants",
            "force_damping": "GetForceDampingConstants"}


def check_bushing_constants(bushings, constants, plant_context, user: str):
    """Raises ValueError naming the bushing and the constant where a bushing's value in
    plant_context differs from `constants` (n, 12; CONSTANTS' order), the values `user`
    (a system's name, for the message) read from the plant's defaults when it was built."""
    for i, bushing in enumerate(bushings):
        for k, name in enumerate(CONSTANTS):
            value = np.asarray(getattr(bushing, _GETTERS[name])(plant_context))
            used = constants[i, 3 * k:3 * k + 3]
            if not np.array_equal(value, used):
                raise ValueError(
                    f"{user}: {bushing_name(i, bushing)}: {name} is {value.tolist()} in the "
                    f"plant context but {user} uses {used.tolist()} (the plant's default "
                    "when it was built); set the default on the plant before building it")


def _refuse(reason):
    return UnsupportedPlant("compiled bushing law", reason, "bushing_model")


def _same_pose(X, Y, tol=1e-12) -> bool:
    return bool(np.abs(X.GetAsMatrix34() - Y.GetAsMatrix34()).max() <= tol)


def _robot_twins(plant, robot_plant):
    """The world's twin of each robot_plant joint with dofs (in robot q order), after
    checking every joint's type and frames against its twin (a robot plant from other
    files would give wrong frames A without a word)."""
    twins = []
    for j in robot_plant.GetJointIndices():
        joint = robot_plant.get_joint(j)
        model = robot_plant.GetModelInstanceName(joint.model_instance())
        if (not plant.HasModelInstanceNamed(model)
                or not plant.HasJointNamed(joint.name(), plant.GetModelInstanceByName(model))):
            raise _refuse(f"robot_plant's joint {model}::{joint.name()} is not in the plant")
        twin = plant.GetJointByName(joint.name(), plant.GetModelInstanceByName(model))
        if (twin.type_name() != joint.type_name()
                or not _same_pose(twin.frame_on_parent().GetFixedPoseInBodyFrame(),
                                  joint.frame_on_parent().GetFixedPoseInBodyFrame())
                or not _same_pose(twin.frame_on_child().GetFixedPoseInBodyFrame(),
                                  joint.frame_on_child().GetFixedPoseInBodyFrame())):
            raise _refuse(f"robot_plant's joint {joint.name()!r} differs from the plant's "
                          "(not built from the same files)")
        if joint.num_positions() > 0:
            twins.append((joint.position_start(), twin))
    return [twin for _, twin in sorted(twins, key=lambda t: t[0])]


def _hand_frames(bushings, robot_plant):
    frames = []
    for b in bushings:
        A = b.frameA()
        model = b.frameA().GetParentPlant().GetModelInstanceName(A.model_instance())
        if (not robot_plant.HasModelInstanceNamed(model) or not robot_plant.HasFrameNamed(
                A.name(), robot_plant.GetModelInstanceByName(model))):
            raise _refuse(f"frame {model}::{A.name()} (a bushing's frame A) is not in "
                          "robot_plant")
        frame = robot_plant.GetFrameByName(A.name(), robot_plant.GetModelInstanceByName(model))
        if not _same_pose(frame.GetFixedPoseInBodyFrame(), A.GetFixedPoseInBodyFrame()):
            raise _refuse(f"frame {A.name()!r} differs between robot_plant and the plant")
        frames.append(frame)
    return frames


def _read_world(plant, bushings, robot_plant, hand_flags) -> CompiledBushingLaw:
    if robot_plant is None:
        raise _refuse("no robot_plant given (the robot-only plant the hand frames' "
                      "kinematics come from)")
    if len(bushings) == 0 or len({b.frameC().body().index() for b in bushings}) != 1:
        raise _refuse("the bushings' frames C are not all on one body")
    body = bushings[0].frameC().body()
    frames_A = _hand_frames(bushings, robot_plant)
    try:
        tree = CompiledTreeKinematics.from_plant(robot_plant, frames_A, [True] * len(bushings))
    except UnsupportedPlant as e:
        raise _refuse(f"robot_plant: {e.reason}") from None
    twins = _robot_twins(plant, robot_plant)
    nq_all = plant.num_positions()
    if not body.is_floating_base_body() or nq_all != len(twins) + 7:
        raise _refuse("the world is not the robot plus one free object")
    robot_idx = np.array([t.position_start() for t in twins]
                         + [nq_all + t.velocity_start() for t in twins], dtype=np.int64)
    X_OC = [b.frameC().GetFixedPoseInBodyFrame() for b in bushings]
    return CompiledBushingLaw(
        robot_idx=robot_idx, obj_q=int(body.floating_positions_start()),
        obj_v=int(nq_all + body.floating_velocities_start_in_v()),
        p_OC=np.array([X.translation() for X in X_OC]),
        R_OC=np.array([X.rotation().matrix() for X in X_OC]),
        constants=np.array([default_constants(b) for b in bushings]),
        hand=np.array(hand_flags), tree=tree, m=int(contact_rows(np.array(hand_flags, dtype=np.bool_))[1]),
        bushing_names=tuple(bushing_name(i, b) for i, b in enumerate(bushings)))
