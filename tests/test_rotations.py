"""The SO(3) helpers of the hot path against Drake's own conversions."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix

from systems.rotations import (
    midpoint_rotation,
    quaternion_to_matrix,
    rotation_matrix,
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
