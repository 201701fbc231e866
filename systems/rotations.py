"""Rotation helpers for the hot path: the log and exp maps of SO(3), in plain Python floats
(numpy's per-call overhead dominates for 3 x 3 work), tested against Drake's AngleAxis."""

import math

import numpy as np


def rotation_vector(R) -> np.ndarray:
    """The angle-axis vector theta * axis of a rotation matrix (the log map), theta in [0, pi]."""
    r00, r01, r02 = float(R[0, 0]), float(R[0, 1]), float(R[0, 2])
    r10, r11, r12 = float(R[1, 0]), float(R[1, 1]), float(R[1, 2])
    r20, r21, r22 = float(R[2, 0]), float(R[2, 1]), float(R[2, 2])
    vx, vy, vz = r21 - r12, r02 - r20, r10 - r01
    c = max(-1.0, min(1.0, 0.5 * (r00 + r11 + r22 - 1.0)))
    s = 0.5 * math.sqrt(vx * vx + vy * vy + vz * vz)
    theta = math.atan2(s, c)
    if theta < 1e-6:
        # theta / (2 sin theta) = 1/2 + theta^2 / 12 + ...
        k = 0.5 + theta * theta / 12.0
        return np.array([k * vx, k * vy, k * vz])
    if math.pi - theta > 1e-4:
        k = theta / (2.0 * s)
        return np.array([k * vx, k * vy, k * vz])
    # Near pi the antisymmetric part vanishes: the axis is the dominant column of R + I.
    R = np.array([[r00, r01, r02], [r10, r11, r12], [r20, r21, r22]])
    B = 0.5 * (R + R.T) + np.eye(3)  # = 2 axis axis^T at theta = pi
    j = int(np.argmax(np.diag(B)))
    axis = B[:, j] / math.sqrt(B[j, j] * 2.0) if B[j, j] > 0 else np.array([1.0, 0, 0])
    axis /= np.linalg.norm(axis)
    if axis @ np.array([vx, vy, vz]) < 0:
        axis = -axis
    return theta * axis


def rotation_matrix(v) -> np.ndarray:
    """exp of the angle-axis vector v (Rodrigues' formula)."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    theta2 = x * x + y * y + z * z
    if theta2 < 1e-16:
        a, b = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
    else:
        theta = math.sqrt(theta2)
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / theta2
    return np.array([
        [1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
        [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
        [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)],
    ])


def quaternion_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a quaternion [w, x, y, z] (normalized here)."""
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def midpoint_rotation(Ra, Rb) -> np.ndarray:
    """The geodesic midpoint of two rotations, Ra exp(log(Ra^T Rb) / 2); for two rotations
    this equals the chordal mean (the rotation nearest to Ra + Rb)."""
    return Ra @ rotation_matrix(0.5 * rotation_vector(Ra.T @ Rb))
