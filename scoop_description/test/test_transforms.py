"""scoop_description.transforms: the workspace's one set of pose conversions."""

from __future__ import annotations

import numpy as np
import pytest

from scoop_description.transforms import (
    TransformError,
    interpolate_transform,
    invert_transform,
    matrix_from_pose,
    matrix_from_pose7,
    pose7_from_matrix,
    pose_from_matrix,
    quaternion_from_rotation,
    rotation_angle,
    rotation_exp,
    rotation_from_quaternion,
    rotation_log,
)


def test_poses_quaternions_and_inverses_round_trip() -> None:
    T = matrix_from_pose((0.1, 0.2, 0.3, 0.4, -0.5, 2.5))
    assert np.allclose(pose_from_matrix(T), (0.1, 0.2, 0.3, 0.4, -0.5, 2.5))
    q = quaternion_from_rotation(T[:3, :3])
    assert q[3] >= 0.0 and np.allclose(rotation_from_quaternion(q), T[:3, :3])
    assert np.allclose(rotation_from_quaternion(-q), T[:3, :3])  # q and -q: one rotation
    assert np.allclose(invert_transform(T) @ T, np.eye(4))
    assert np.allclose(matrix_from_pose7(pose7_from_matrix(T)), T)
    assert np.allclose(rotation_exp(rotation_log(T[:3, :3])), T[:3, :3])


def test_batches_keep_their_leading_shape() -> None:
    rng = np.random.default_rng(0)
    T = np.stack([matrix_from_pose(np.r_[rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)]) for _ in range(6)])
    p7 = pose7_from_matrix(T.reshape(2, 3, 4, 4))
    assert p7.shape == (2, 3, 7) and np.allclose(matrix_from_pose7(p7).reshape(6, 4, 4), T)


def test_bad_inputs_name_what_a_pose_is() -> None:
    with pytest.raises(TransformError, match="6 finite numbers"):
        matrix_from_pose((0.0, 1.0))
    with pytest.raises(TransformError, match="6 finite numbers"):
        matrix_from_pose((0.0, 0.0, np.nan, 0.0, 0.0, 0.0))
    with pytest.raises(TransformError, match="non-zero norm"):
        rotation_from_quaternion((0.0, 0.0, 0.0, 0.0))
    with pytest.raises(TransformError, match="4 numbers"):
        rotation_from_quaternion((0.0, 0.0, 1.0))
    with pytest.raises(TransformError, match="3x3"):
        quaternion_from_rotation(np.eye(4))
    assert issubclass(TransformError, ValueError)


def test_interpolation_follows_the_geodesic() -> None:
    T_a = matrix_from_pose((0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    T_b = matrix_from_pose((1.0, 0.0, 0.0, 0.0, 0.0, 1.2))
    path = interpolate_transform(T_a, T_b, np.linspace(0.0, 1.0, 5))
    assert np.allclose(path[0], T_a) and np.allclose(path[-1], T_b)
    assert np.allclose([rotation_angle(T_a[:3, :3], P[:3, :3]) for P in path], np.linspace(0.0, 1.2, 5))
    assert np.allclose(path[2][:3, 3], (0.5, 0.0, 0.0))
