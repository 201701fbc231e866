"""systems/math/so3.py (the one implementation of the SO(3) maps) against Drake's own
conversions."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix

from systems.math.so3 import (
    half_rotation3,
    midpoint_rotation,
    project_to_rotation,
    quaternion_to_matrix,
    rotation_matrix,
    rotation_to_quaternion,
    rotation_vector,
)


def _random_axis(rng):
    a = rng.normal(size=3)
    return a / np.linalg.norm(a)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-7, 1e-3, 0.5, 2.0, 3.0, np.pi - 1e-3,
                                   np.pi - 1e-5, np.pi - 1e-8])
def test_log_and_exp_match_drake(angle):
    rng = np.random.default_rng(int(angle * 1e6) % 1000)
    for _ in range(5):
        axis = _random_axis(rng)
        R = RotationMatrix(AngleAxis(angle, axis)).matrix()
        np.testing.assert_allclose(rotation_matrix(angle * axis), R, atol=1e-12)
        v = rotation_vector(R)
        np.testing.assert_allclose(np.linalg.norm(v), angle, atol=1e-9)
        if angle > 1e-6:
            # at exactly pi the axis sign is arbitrary; below it, it must be the axis
            np.testing.assert_allclose(v, angle * axis, atol=1e-7)
        np.testing.assert_allclose(rotation_matrix(v), R, atol=1e-9)


def test_quaternion_and_midpoint(rng):
    for _ in range(10):
        q = rng.normal(size=4)
        R = RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix()
        np.testing.assert_allclose(quaternion_to_matrix(3.0 * q), R, atol=1e-12)
        Ra = RotationMatrix(RollPitchYaw(rng.uniform(-3, 3, 3))).matrix()
        Rb = Ra @ rotation_matrix(rng.uniform(-0.5, 0.5, 3))
        Rm = midpoint_rotation(Ra, Rb)
        # equal geodesic distance to both ends, and the chordal mean (SVD of Ra + Rb)
        da = np.linalg.norm(rotation_vector(Ra.T @ Rm))
        db = np.linalg.norm(rotation_vector(Rm.T @ Rb))
        assert da == pytest.approx(db, abs=1e-12)
        U, _, Vt = np.linalg.svd(Ra + Rb)
        np.testing.assert_allclose(Rm, U @ Vt, atol=1e-12)


def test_quaternion_of_a_matrix_matches_drake(rng):
    """Every branch of the largest-component conversion (trace and each diagonal), w >= 0."""
    angles = [0.1, np.pi - 1e-3, np.pi]
    for angle in angles:
        for axis in list(np.eye(3)) + [_random_axis(rng) for _ in range(3)]:
            R = RotationMatrix(AngleAxis(angle, axis)).matrix()
            q = rotation_to_quaternion(R)
            ref = RotationMatrix(R).ToQuaternion().wxyz()
            ref = ref if ref[0] >= 0 else -ref
            if abs(ref[0]) < 1e-12:  # w = 0: q and -q are the same rotation
                ref = ref * np.sign(ref @ q)
            np.testing.assert_allclose(q, ref, atol=1e-12)


def test_projection_and_half_rotation(rng):
    R = RotationMatrix(RollPitchYaw(rng.uniform(-3, 3, 3))).matrix()
    np.testing.assert_allclose(project_to_rotation(2.0 * R + 1e-9), R, atol=1e-8)
    half = np.array(half_rotation3(tuple(R.ravel()))).reshape(3, 3)
    np.testing.assert_allclose(half @ half, R, atol=1e-12)
