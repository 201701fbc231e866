"""SO(3): the log and exp maps, quaternions, the projection onto SO(3), the midpoint of two
rotations. The maps are written once, on tuples (row-major 9-tuples for matrices), which
numba keeps on the stack; the array functions below are their entry points for array code.
tests/test_rotations.py checks them against Drake's AngleAxis, RotationMatrix and
Quaternion.
"""

import numba
import numpy as np

from systems.math.small_linalg import det3, mm, mtm3

# Below this angle the log map uses its series; within this distance of pi, the axis comes
# from the symmetric part of R (the antisymmetric part vanishes there).
SMALL_ANGLE = 1e-6
NEAR_PI = 1e-4


@numba.njit(cache=True)
def log3(R):
    """theta * axis of the rotation R (row-major 9-tuple), theta in [0, pi]."""
    vx, vy, vz = R[7] - R[5], R[2] - R[6], R[3] - R[1]
    c = max(-1.0, min(1.0, 0.5 * (R[0] + R[4] + R[8] - 1.0)))
    s = 0.5 * np.sqrt(vx * vx + vy * vy + vz * vz)
    theta = np.arctan2(s, c)
    if theta < SMALL_ANGLE:
        k = 0.5 + theta * theta / 12.0  # theta / (2 sin theta) = 1/2 + theta^2 / 12 + ...
        return (k * vx, k * vy, k * vz)
    if np.pi - theta > NEAR_PI:
        k = theta / (2.0 * s)
        return (k * vx, k * vy, k * vz)
    # B = (R + R^T) / 2 + I = 2 axis axis^T at theta = pi: its dominant column is the axis.
    b00, b11, b22 = R[0] + 1.0, R[4] + 1.0, R[8] + 1.0
    b01, b02, b12 = 0.5 * (R[1] + R[3]), 0.5 * (R[2] + R[6]), 0.5 * (R[5] + R[7])
    if b00 >= b11 and b00 >= b22:
        ax, ay, az, d = b00, b01, b02, b00
    elif b11 >= b22:
        ax, ay, az, d = b01, b11, b12, b11
    else:
        ax, ay, az, d = b02, b12, b22, b22
    if not d > 0.0:
        ax, ay, az = 1.0, 0.0, 0.0
    norm = np.sqrt(ax * ax + ay * ay + az * az)
    ax, ay, az = ax / norm, ay / norm, az / norm
    if ax * vx + ay * vy + az * vz < 0.0:
        ax, ay, az = -ax, -ay, -az
    return (theta * ax, theta * ay, theta * az)


@numba.njit(cache=True)
def exp3(v):
    """The rotation (row-major 9-tuple) of the angle-axis vector v (Rodrigues' formula)."""
    x, y, z = v[0], v[1], v[2]
    theta2 = x * x + y * y + z * z
    if theta2 < 1e-16:
        a, b = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
    else:
        theta = np.sqrt(theta2)
        a, b = np.sin(theta) / theta, (1.0 - np.cos(theta)) / theta2
    return (1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y,
            b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x,
            b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y))


@numba.njit(cache=True)
def angle3(R):
    """The rotation angle of R (row-major 9-tuple), in [0, pi]."""
    vx, vy, vz = R[7] - R[5], R[2] - R[6], R[3] - R[1]
    c = max(-1.0, min(1.0, 0.5 * (R[0] + R[4] + R[8] - 1.0)))
    return np.arctan2(0.5 * np.sqrt(vx * vx + vy * vy + vz * vz), c)


@numba.njit(cache=True)
def half_rotation3(R):
    """exp(log(R) / 2): the rotation halfway from I to R (row-major 9-tuples)."""
    x, y, z = log3(R)
    return exp3((0.5 * x, 0.5 * y, 0.5 * z))


@numba.njit(cache=True, inline="always")
def _tuple(R):
    return (R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2])


@numba.njit(cache=True, inline="always")
def _matrix(t):
    R = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = t[3 * i + j]
    return R


@numba.njit(cache=True)
def rotation_vector(R):
    """The angle-axis vector theta * axis of a 3 x 3 rotation matrix (log map)."""
    x, y, z = log3(_tuple(R))
    return np.array([x, y, z])


@numba.njit(cache=True)
def rotation_matrix(v):
    """exp of the angle-axis vector v, a 3 x 3 matrix."""
    return _matrix(exp3((v[0], v[1], v[2])))


@numba.njit(cache=True)
def quaternion_to_matrix(q):
    """The rotation matrix of a quaternion [w, x, y, z] (normalized here)."""
    n = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w, x, y, z = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    R = np.empty((3, 3))
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)
    return R


@numba.njit(cache=True)
def rotation_to_quaternion_into(R, q):
    """q (wxyz, w >= 0) of the rotation matrix R, from its largest component (stable for
    every rotation), written into q."""
    t = R[0, 0] + R[1, 1] + R[2, 2]
    if t >= R[0, 0] and t >= R[1, 1] and t >= R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + t)
        q[0] = 0.25 * s
        q[1] = (R[2, 1] - R[1, 2]) / s
        q[2] = (R[0, 2] - R[2, 0]) / s
        q[3] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q[0] = (R[2, 1] - R[1, 2]) / s
        q[1] = 0.25 * s
        q[2] = (R[0, 1] + R[1, 0]) / s
        q[3] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] >= R[2, 2]:
        s = 2.0 * np.sqrt(1.0 - R[0, 0] + R[1, 1] - R[2, 2])
        q[0] = (R[0, 2] - R[2, 0]) / s
        q[1] = (R[0, 1] + R[1, 0]) / s
        q[2] = 0.25 * s
        q[3] = (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 - R[0, 0] - R[1, 1] + R[2, 2])
        q[0] = (R[1, 0] - R[0, 1]) / s
        q[1] = (R[0, 2] + R[2, 0]) / s
        q[2] = (R[1, 2] + R[2, 1]) / s
        q[3] = 0.25 * s
    norm = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = 1.0 if q[0] >= 0.0 else -1.0
    for i in range(4):
        q[i] *= sign / norm


@numba.njit(cache=True)
def rotation_to_quaternion(R):
    """[w, x, y, z], w >= 0, of the rotation matrix R."""
    q = np.empty(4)
    rotation_to_quaternion_into(R, q)
    return q


@numba.njit(cache=True)
def project_to_rotation(A):
    """The rotation matrix nearest to A in the Frobenius norm (SVD, det fixed to +1)."""
    U, _, Vt = np.linalg.svd(np.ascontiguousarray(A))
    R = mm(U, Vt)
    if det3(R) < 0.0:  # the nearest rotation, not a reflection: flip the last axis
        for i in range(3):
            U[i, 2] = -U[i, 2]
        R = mm(U, Vt)
    return R


@numba.njit(cache=True)
def midpoint_rotation(Ra, Rb):
    """The geodesic midpoint Ra exp(log(Ra^T Rb) / 2) of two rotation matrices; for two
    rotations it equals their chordal mean (the rotation nearest to Ra + Rb)."""
    return mm(Ra, _matrix(half_rotation3(mtm3(_tuple(Ra), _tuple(Rb)))))
