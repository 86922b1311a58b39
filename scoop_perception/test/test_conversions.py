"""numpy <-> sensor_msgs/geometry_msgs/RGBDObservation conversions."""

from __future__ import annotations

import numpy as np
import pytest
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from scoop_description.transforms import matrix_from_pose
from scoop_perception import cell
from scoop_perception.conversions import (
    camera_info_from_intrinsics,
    depth_from_image,
    depth_to_image,
    depth_to_image_mm,
    intrinsics_from_camera_info,
    matrix_from_pose_msg,
    observation_from_msg,
    observation_to_msg,
    pose_msg_from_matrix,
    rgb_from_image,
    rgb_to_image,
)
from scoop_perception.errors import InvalidImageError
from scoop_perception.observation import Observation, new_observation_id


def test_images_round_trip_and_bgr_is_swapped() -> None:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (6, 5, 3), dtype=np.uint8)
    assert np.array_equal(rgb_from_image(rgb_to_image(rgb, Header())), rgb)
    bgr = rgb_to_image(rgb[..., ::-1], Header())
    bgr.encoding = "bgr8"
    assert np.array_equal(rgb_from_image(bgr), rgb)
    depth = rng.uniform(0.3, 1.0, (6, 5)).astype(np.float32)
    assert np.array_equal(depth_from_image(depth_to_image(depth, Header())), depth)
    assert np.allclose(depth_from_image(depth_to_image_mm(depth, Header())), depth, atol=5e-4)


def test_padded_rows_and_big_endian_are_read() -> None:
    depth_mm = np.array([[1000, 2000], [3000, 65535]], dtype=">u2")
    raw = np.zeros((2, 6), np.uint8)
    raw[:, :4] = depth_mm.view(np.uint8).reshape(2, 4)
    msg = Image(height=2, width=2, encoding="16UC1", is_bigendian=1, step=6, data=raw.tobytes())
    assert np.allclose(depth_from_image(msg), [[1.0, 2.0], [3.0, 65.535]])


def test_bad_images_give_sentences() -> None:
    msg = rgb_to_image(np.zeros((4, 4, 3), np.uint8), Header())
    msg.encoding = "yuv422"
    with pytest.raises(InvalidImageError, match="valid: rgb8, bgr8"):
        rgb_from_image(msg)
    with pytest.raises(InvalidImageError, match="valid: 16UC1, 32FC1"):
        depth_from_image(msg)
    short = rgb_to_image(np.zeros((4, 4, 3), np.uint8), Header())
    short.data = bytes(10)
    with pytest.raises(InvalidImageError, match="10 data bytes"):
        rgb_from_image(short)
    info = camera_info_from_intrinsics(np.zeros((3, 3)), 640, 480, Header())
    with pytest.raises(InvalidImageError, match="not calibrated"):
        intrinsics_from_camera_info(info)


def test_pose_and_observation_round_trip() -> None:
    T = matrix_from_pose((0.1, -0.2, 0.9, np.pi, 0.05, 0.3))
    assert np.allclose(matrix_from_pose_msg(pose_msg_from_matrix(T)), T)
    rng = np.random.default_rng(1)
    observation = Observation(
        observation_id=new_observation_id(),
        stamp=1234.5,
        frame_id="camera_color_optical_frame",
        rgb=rng.integers(0, 256, (48, 64, 3), dtype=np.uint8),
        depth=rng.uniform(0.5, 0.9, (48, 64)).astype(np.float32),
        K=cell.K_cell(),
        T_tray_camera=cell.T_tray_camera_cell(),
    ).validate()
    back = observation_from_msg(observation_to_msg(observation))
    assert back.observation_id == observation.observation_id and back.stamp == pytest.approx(1234.5)
    assert np.array_equal(back.rgb, observation.rgb) and np.array_equal(back.depth, observation.depth)
    assert np.allclose(back.K, observation.K) and np.allclose(back.T_tray_camera, observation.T_tray_camera)
    msg = observation_to_msg(observation)
    msg.camera_info.width = 32
    with pytest.raises(InvalidImageError, match="camera_info is 32x48"):
        observation_from_msg(msg)
    assert new_observation_id() != new_observation_id()
