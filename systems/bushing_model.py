"""The grasp bushings' wrenches on the object, compiled, from the simulated plant's state
vector: what HandWrenchSensor measures, without a scratch plant context and Drake's
per-bushing calls (about 25 us a tick through pydrake; a few us here).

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
model (the same files as the plant's robot), the object's from its floating joint's state.
`BushingWrenchModel.from_world` checks the result against Drake's
CalcBushingSpatialForceOnFrameA at random states before it is used, and refuses (raising
UnsupportedTree) a world it cannot reproduce; the sensor then uses Drake's calls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from systems.tree_kinematics import (
    TreeKinematics,
    UnsupportedTree,
    output_size,
    tree_kinematics_packed,
)


# 3-vectors and 3 x 3 matrices (row-major) as tuples: numba keeps tuples on the stack,
# where every small array would be a heap allocation (the cost that dominated here).
@numba.njit(cache=True, inline="always")
def _v(a, i):
    return (a[i, 0], a[i, 1], a[i, 2])


@numba.njit(cache=True, inline="always")
def _m(A, i):
    return (A[i, 0, 0], A[i, 0, 1], A[i, 0, 2], A[i, 1, 0], A[i, 1, 1], A[i, 1, 2],
            A[i, 2, 0], A[i, 2, 1], A[i, 2, 2])


@numba.njit(cache=True, inline="always")
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@numba.njit(cache=True, inline="always")
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@numba.njit(cache=True, inline="always")
def _scale(k, a):
    return (k * a[0], k * a[1], k * a[2])


@numba.njit(cache=True, inline="always")
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@numba.njit(cache=True, inline="always")
def _mv(A, x):
    return (A[0] * x[0] + A[1] * x[1] + A[2] * x[2], A[3] * x[0] + A[4] * x[1] + A[5] * x[2],
            A[6] * x[0] + A[7] * x[1] + A[8] * x[2])


@numba.njit(cache=True, inline="always")
def _mtv(A, x):
    return (A[0] * x[0] + A[3] * x[1] + A[6] * x[2], A[1] * x[0] + A[4] * x[1] + A[7] * x[2],
            A[2] * x[0] + A[5] * x[1] + A[8] * x[2])


@numba.njit(cache=True, inline="always")
def _mm(A, B):
    return (A[0] * B[0] + A[1] * B[3] + A[2] * B[6], A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
            A[0] * B[2] + A[1] * B[5] + A[2] * B[8], A[3] * B[0] + A[4] * B[3] + A[5] * B[6],
            A[3] * B[1] + A[4] * B[4] + A[5] * B[7], A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
            A[6] * B[0] + A[7] * B[3] + A[8] * B[6], A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
            A[6] * B[2] + A[7] * B[5] + A[8] * B[8])


@numba.njit(cache=True, inline="always")
def _mtm(A, B):
    return (A[0] * B[0] + A[3] * B[3] + A[6] * B[6], A[0] * B[1] + A[3] * B[4] + A[6] * B[7],
            A[0] * B[2] + A[3] * B[5] + A[6] * B[8], A[1] * B[0] + A[4] * B[3] + A[7] * B[6],
            A[1] * B[1] + A[4] * B[4] + A[7] * B[7], A[1] * B[2] + A[4] * B[5] + A[7] * B[8],
            A[2] * B[0] + A[5] * B[3] + A[8] * B[6], A[2] * B[1] + A[5] * B[4] + A[8] * B[7],
            A[2] * B[2] + A[5] * B[5] + A[8] * B[8])


@numba.njit(cache=True)
def _half_rotation(R):
    """The half-angle rotation of R (angle-axis halved), and R's angle."""
    vx, vy, vz = R[7] - R[5], R[2] - R[6], R[3] - R[1]
    c = max(-1.0, min(1.0, 0.5 * (R[0] + R[4] + R[8] - 1.0)))
    s = 0.5 * np.sqrt(vx * vx + vy * vy + vz * vz)
    theta = np.arctan2(s, c)
    k = 0.5 + theta * theta / 12.0 if theta < 1e-6 else theta / (2.0 * s)
    x, y, z = 0.5 * k * vx, 0.5 * k * vy, 0.5 * k * vz
    t2 = x * x + y * y + z * z
    if t2 < 1e-16:
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        t = np.sqrt(t2)
        a, b = np.sin(t) / t, (1.0 - np.cos(t)) / t2
    return (1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y,
            b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x,
            b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)), theta


@numba.njit(cache=True)
def bushing_force_on_A(R_AC, p_AC, w_AC, v_AC, k012, d012, kxyz, dxyz):
    """(torque about Ao, force, ok): F_A_A in A (module docstring); R_AC a row-major
    9-tuple, the vectors 3-tuples. ok False where the half-angle frame or the roll-pitch-yaw
    rates are undefined (a relative rotation near pi, pitch near +-90 deg): the caller
    then asks Drake."""
    zero = (0.0, 0.0, 0.0)
    R_AB, theta = _half_rotation(R_AC)
    if np.pi - theta < 1e-3:
        return zero, zero, False
    xyz = _mtv(R_AB, p_AC)
    xyz_dot = _mtv(R_AB, _sub(v_AC, _cross(_scale(0.5, w_AC), p_AC)))
    f_A_B = (kxyz[0] * xyz[0] + dxyz[0] * xyz_dot[0], kxyz[1] * xyz[1] + dxyz[1] * xyz_dot[1],
             kxyz[2] * xyz[2] + dxyz[2] * xyz_dot[2])  # = -f_C
    roll = np.arctan2(R_AC[7], R_AC[8])
    pitch = np.arctan2(-R_AC[6], np.sqrt(R_AC[7] * R_AC[7] + R_AC[8] * R_AC[8]))
    yaw = np.arctan2(R_AC[3], R_AC[0])
    c1, s1, c2, s2 = np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    if abs(c1) < 1e-3:
        return zero, zero, False
    N = (c2 / c1, s2 / c1, 0.0, -s2, c2, 0.0, c2 * s1 / c1, s2 * s1 / c1, 1.0)
    q_dot = _mv(N, w_AC)
    tau = (-(k012[0] * roll + d012[0] * q_dot[0]), -(k012[1] * pitch + d012[1] * q_dot[1]),
           -(k012[2] * yaw + d012[2] * q_dot[2]))
    t = _mtv(N, tau)
    torque = _sub(_mv(R_AB, _cross(_scale(0.5, xyz), f_A_B)), t)
    return torque, _mv(R_AB, f_A_B), True


@numba.njit(cache=True)
def bushing_wrenches_kernel(x, robot_idx, mi, mf, obj_q, obj_v, p_OC, R_OC, constants,
                            hand, kin, f):
    """f (paper ordering) = the wrench each bushing applies on the object, [force; moment
    about the hand frame origin], in the world frame, from the plant state x = [q; v].
    robot_idx: the robot's [q; v] entries of x in the robot model's order; obj_q, obj_v:
    where the object's [qw qx qy qz px py pz] and [w; v] start in x; constants (n, 12):
    [k012, d012, kxyz, dxyz] per bushing; kin: a tree_kinematics output buffer for the
    robot with 6 rows per frame. Returns False where bushing_force_on_A declines."""
    nr = robot_idx.shape[0]
    xr = np.empty(nr)
    for i in range(nr):
        xr[i] = x[robot_idx[i]]
    tree_kinematics_packed(xr, mi, mf, kin, False)
    nv = nr // 2
    n = p_OC.shape[0]
    p_A = kin[0:3 * n].reshape((n, 3))
    R_WA = kin[3 * n:12 * n].reshape((n, 3, 3))
    J = kin[12 * n:12 * n + 6 * n * nv].reshape((6 * n, nv))
    # The object: R_WO from its quaternion, p_WO, w_WO and v_WO (world).
    qw, qx, qy, qz = x[obj_q], x[obj_q + 1], x[obj_q + 2], x[obj_q + 3]
    s = 1.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    R_WO = (1 - 2 * s * (qy * qy + qz * qz), 2 * s * (qx * qy - qw * qz),
            2 * s * (qx * qz + qw * qy), 2 * s * (qx * qy + qw * qz),
            1 - 2 * s * (qx * qx + qz * qz), 2 * s * (qy * qz - qw * qx),
            2 * s * (qx * qz - qw * qy), 2 * s * (qy * qz + qw * qx),
            1 - 2 * s * (qx * qx + qy * qy))
    p_WO = (x[obj_q + 4], x[obj_q + 5], x[obj_q + 6])
    w_WO = (x[obj_v], x[obj_v + 1], x[obj_v + 2])
    v_WO = (x[obj_v + 3], x[obj_v + 4], x[obj_v + 5])
    row = 0
    for i in range(n):
        V = [0.0] * 6
        for k in range(6):  # [v_WA; w_WA] = J_i v
            acc = 0.0
            for j in range(nv):
                acc += J[6 * i + k, j] * xr[nv + j]
            V[k] = acc
        v_WA, w_WA = (V[0], V[1], V[2]), (V[3], V[4], V[5])
        r_OC = _mv(R_WO, _v(p_OC, i))
        p_WC = _add(p_WO, r_OC)
        R_WC = _mm(R_WO, _m(R_OC, i))
        v_WC = _add(v_WO, _cross(w_WO, r_OC))
        RA = _m(R_WA, i)
        d = _sub(p_WC, _v(p_A, i))
        torque, force, ok = bushing_force_on_A(
            _mtm(RA, R_WC), _mtv(RA, d), _mtv(RA, _sub(w_WO, w_WA)),
            _mtv(RA, _sub(_sub(v_WC, v_WA), _cross(w_WA, d))),
            (constants[i, 0], constants[i, 1], constants[i, 2]),
            (constants[i, 3], constants[i, 4], constants[i, 5]),
            (constants[i, 6], constants[i, 7], constants[i, 8]),
            (constants[i, 9], constants[i, 10], constants[i, 11]))
        if not ok:
            return False
        fw = _mv(RA, force)
        f[row], f[row + 1], f[row + 2] = -fw[0], -fw[1], -fw[2]
        if hand[i]:
            tw = _mv(RA, torque)
            f[row + 3], f[row + 4], f[row + 5] = -tw[0], -tw[1], -tw[2]
            row += 6
        else:
            row += 3
    return True


@dataclass
class BushingWrenchModel:
    """Everything bushing_wrenches_kernel needs about one world (module docstring)."""

    args: tuple
    m: int
    kin_size: int

    @staticmethod
    def from_world(plant, bushings, robot_plant, hand_flags, check_states=4, rtol=1e-9):
        """From the simulated plant and its bushings (frame A on the robot, frame C on one
        free object) and a robot-only plant built from the same files; raises
        UnsupportedTree if the result differs from Drake's bushing forces at random
        states, or the world is not the robot plus one free object."""
        bodies = {b.frameC().body().index() for b in bushings}
        if len(bodies) != 1:
            raise UnsupportedTree("the bushings' frames C are not all on one body")
        body = bushings[0].frameC().body()
        frames_A = [robot_plant.GetFrameByName(b.frameA().name()) for b in bushings]
        tree = TreeKinematics.from_plant(robot_plant, frames_A, [True] * len(frames_A),
                                         check_states=1)
        nq_all = plant.num_positions()
        joints = [robot_plant.get_joint(j) for j in robot_plant.GetJointIndices()
                  if robot_plant.get_joint(j).num_positions() > 0]
        joints.sort(key=lambda joint: joint.position_start())
        twins = [plant.GetJointByName(joint.name()) for joint in joints]
        robot_idx = np.array([t.position_start() for t in twins]
                             + [nq_all + t.velocity_start() for t in twins], dtype=np.int64)
        if not body.is_floating_base_body() or nq_all != len(joints) + 7:
            raise UnsupportedTree("the world is not the robot plus one free object")
        obj_q = int(body.floating_positions_start())
        obj_v = int(nq_all + body.floating_velocities_start_in_v())
        X_OC = [b.frameC().GetFixedPoseInBodyFrame() for b in bushings]
        p_OC = np.array([X.translation() for X in X_OC])
        R_OC = np.array([X.rotation().matrix() for X in X_OC])
        context = plant.CreateDefaultContext()
        constants = np.array([np.concatenate([
            b.GetTorqueStiffnessConstants(context), b.GetTorqueDampingConstants(context),
            b.GetForceStiffnessConstants(context), b.GetForceDampingConstants(context)])
            for b in bushings])
        hand = np.array([bool(h) for h in hand_flags])
        n = len(frames_A)
        model = BushingWrenchModel(
            (robot_idx, tree.mi, tree.mf, obj_q, obj_v, p_OC, R_OC, constants, hand),
            int(sum(6 if h else 3 for h in hand)), output_size(n, 6 * n, tree.nq))
        if check_states:
            model._check(plant, bushings, body, check_states, rtol)
        return model

    def wrenches(self, x):
        """f at the plant state x, or None where the kernel declines the sample."""
        f = np.empty(self.m)
        kin = np.empty(self.kin_size)
        ok = bushing_wrenches_kernel(np.ascontiguousarray(x, dtype=float), *self.args,
                                     kin, f)
        return f if ok else None

    def _check(self, plant, bushings, body, states, rtol):
        """Against Drake's CalcBushingSpatialForceOnFrameA: the object placed so that the
        first bushing is stretched and twisted a little (the others are wherever the
        random posture puts them), random velocities."""
        from pydrake.math import RigidTransform, RollPitchYaw

        from systems.hand_wrench_sensor import bushing_wrench_on_object

        context = plant.CreateDefaultContext()
        rng = np.random.default_rng(2024)
        hand = self.args[-1]
        compared = 0
        for _ in range(states):
            plant.SetPositions(context, rng.uniform(-0.5, 0.5, plant.num_positions()))
            X_WA = bushings[0].frameA().CalcPoseInWorld(context)
            X_AC = RigidTransform(RollPitchYaw(rng.uniform(-0.2, 0.2, 3)),
                                  rng.uniform(-0.01, 0.01, 3))
            X_OC = bushings[0].frameC().GetFixedPoseInBodyFrame()
            plant.SetFreeBodyPose(context, body, X_WA @ X_AC @ X_OC.inverse())
            plant.SetVelocities(context, rng.uniform(-1, 1, plant.num_velocities()))
            ours = self.wrenches(plant.GetPositionsAndVelocities(context))
            if ours is None:
                continue
            rows = []
            for b, h in zip(bushings, hand):
                force, moment = bushing_wrench_on_object(b, context)
                rows += [force, moment] if h else [force]
            drake = np.concatenate(rows)
            err = float(np.abs(ours - drake).max())
            scale = max(1.0, float(np.abs(drake).max()))
            if not err <= rtol * scale:
                raise UnsupportedTree(f"bushing wrenches differ from Drake's by {err:.3g} "
                                      f"(scale {scale:.3g})")
            compared += 1
        if compared * 2 < states:
            raise UnsupportedTree("bushing model declined most check states")
