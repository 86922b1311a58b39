"""The one place where ROS messages become numpy and back (no cv_bridge on PyPI).

Image encodings read: colour ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``; depth ``16UC1``
(millimetres, RealSense) and ``32FC1`` (metres). Written: ``rgb8`` and ``32FC1``.
Every reader checks the encoding, the row step, the data length and the byte order and
raises :class:`InvalidImageError` with a sentence that names the valid options.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from scoop_description.tf_tree import FrameTransform
from scoop_description.transforms import (
    TransformError,
    matrix_from_pose7,
    quaternion_from_rotation,
    rotation_from_quaternion,
)
from scoop_msgs.msg import RGBDObservation
from scoop_node.images import depth_mm, image_message
from scoop_perception.errors import InvalidImageError, InvalidInputError
from scoop_perception.observation import Observation
from tf2_msgs.msg import TFMessage

COLOR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8")
DEPTH_ENCODINGS = ("16UC1", "32FC1")
_CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}


def stamp_to_seconds(stamp: Time) -> float:
    """builtin_interfaces/Time as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def seconds_to_stamp(seconds: float) -> Time:
    """Float seconds as builtin_interfaces/Time."""
    sec = int(np.floor(seconds))
    nanosec = min(round((seconds - sec) * 1e9), 999_999_999)
    return Time(sec=sec, nanosec=nanosec)


def _pixels(msg: Image, dtype: np.dtype, channels: int, what: str) -> np.ndarray:
    itemsize = np.dtype(dtype).itemsize
    row_bytes = msg.width * channels * itemsize
    if msg.width == 0 or msg.height == 0:
        raise InvalidImageError(f"{what} image is empty ({msg.width}x{msg.height})")
    if msg.step < row_bytes:
        raise InvalidImageError(
            f"{what} image step {msg.step} is shorter than a row of {msg.width} x {channels} x {itemsize} bytes"
        )
    if len(msg.data) != msg.step * msg.height:
        raise InvalidImageError(
            f"{what} image has {len(msg.data)} data bytes; step {msg.step} x height {msg.height} "
            f"= {msg.step * msg.height} expected"
        )
    raw = np.frombuffer(msg.data, dtype=np.uint8).reshape(msg.height, msg.step)[:, :row_bytes]
    order = ">" if msg.is_bigendian and itemsize > 1 else "<"
    pixels = np.ascontiguousarray(raw).view(np.dtype(dtype).newbyteorder(order))
    return pixels.reshape(msg.height, msg.width, channels).astype(dtype, copy=False)


def rgb_from_image(msg: Image) -> np.ndarray:
    """(H, W, 3) uint8 RGB from a colour sensor_msgs/Image."""
    if msg.encoding not in _CHANNELS:
        raise InvalidImageError(
            f"colour encoding {msg.encoding!r} is not supported; valid: {', '.join(COLOR_ENCODINGS)}"
        )
    pixels = _pixels(msg, np.uint8, _CHANNELS[msg.encoding], "colour")[..., :3]
    if msg.encoding.startswith("bgr"):
        pixels = pixels[..., ::-1]
    return np.ascontiguousarray(pixels)


def depth_from_image(msg: Image) -> np.ndarray:
    """(H, W) float32 metres from a 16UC1 (mm) or 32FC1 (m) depth image; 0/NaN = no data."""
    if msg.encoding == "16UC1":
        return _pixels(msg, np.uint16, 1, "depth")[..., 0].astype(np.float32) * np.float32(1e-3)
    if msg.encoding == "32FC1":
        return np.array(_pixels(msg, np.float32, 1, "depth")[..., 0], dtype=np.float32)
    raise InvalidImageError(
        f"depth encoding {msg.encoding!r} is not supported; valid: {', '.join(DEPTH_ENCODINGS)}"
    )


def rgb_to_image(rgb: np.ndarray, header: Header) -> Image:
    """rgb8 sensor_msgs/Image from (H, W, 3) uint8."""
    return image_message(rgb, "rgb8", header)


def depth_to_image(depth_m: np.ndarray, header: Header) -> Image:
    """32FC1 (metres, little-endian) sensor_msgs/Image from (H, W) float."""
    return image_message(depth_m, "32FC1", header)


def depth_to_image_mm(depth_m: np.ndarray, header: Header) -> Image:
    """16UC1 (millimetres) sensor_msgs/Image, as the RealSense driver publishes; NaN -> 0."""
    return image_message(depth_mm(depth_m), "16UC1", header)


def intrinsics_from_camera_info(msg: CameraInfo) -> np.ndarray:
    """(3, 3) K of a sensor_msgs/CameraInfo (checked: fx, fy > 0, size set)."""
    K = np.asarray(msg.k, dtype=np.float64).reshape(3, 3)
    if msg.width == 0 or msg.height == 0 or K[0, 0] <= 0 or K[1, 1] <= 0 or K[2, 2] != 1.0:
        raise InvalidImageError(
            f"camera_info is not calibrated: size {msg.width}x{msg.height}, "
            f"fx {K[0, 0]}, fy {K[1, 1]}, k[8] {K[2, 2]} (need size > 0, fx, fy > 0, k[8] = 1)"
        )
    return K


def camera_info_from_intrinsics(K: np.ndarray, width: int, height: int, header: Header) -> CameraInfo:
    """A distortion-free sensor_msgs/CameraInfo with K and the matching P."""
    K = np.asarray(K, dtype=np.float64)
    P = np.zeros((3, 4))
    P[:, :3] = K
    return CameraInfo(
        header=header,
        width=int(width),
        height=int(height),
        distortion_model="plumb_bob",
        d=[0.0] * 5,
        k=K.reshape(-1).tolist(),
        r=np.eye(3).reshape(-1).tolist(),
        p=P.reshape(-1).tolist(),
    )


def matrix_from_pose_msg(pose: Pose) -> np.ndarray:
    """(4, 4) transform of a geometry_msgs/Pose; InvalidInputError for a zero or non-finite quaternion."""
    T = np.eye(4)
    q = pose.orientation
    try:
        T[:3, :3] = rotation_from_quaternion((q.x, q.y, q.z, q.w))
    except TransformError as err:
        raise InvalidInputError(str(err)) from None
    T[:3, 3] = (pose.position.x, pose.position.y, pose.position.z)
    return T


def pose_msg_from_matrix(T: np.ndarray) -> Pose:
    """geometry_msgs/Pose of a (4, 4) rigid transform."""
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in T[:3, 3])
    qx, qy, qz, qw = quaternion_from_rotation(T[:3, :3])
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (
        float(qx),
        float(qy),
        float(qz),
        float(qw),
    )
    return pose


def observation_to_msg(observation: Observation) -> RGBDObservation:
    """scoop_msgs/RGBDObservation of an Observation (rgb8, 32FC1 metres)."""
    header = Header(stamp=seconds_to_stamp(observation.stamp), frame_id=observation.frame_id)
    height, width = observation.depth.shape
    return RGBDObservation(
        header=header,
        id=observation.observation_id,
        rgb=rgb_to_image(observation.rgb, header),
        depth=depth_to_image(observation.depth, header),
        camera_info=camera_info_from_intrinsics(observation.K, width, height, header),
        t_tray_camera=pose_msg_from_matrix(observation.T_tray_camera),
    )


def observation_from_msg(msg: RGBDObservation) -> Observation:
    """Observation of a scoop_msgs/RGBDObservation, validated.

    Raises:
        InvalidImageError: bad encodings, sizes or intrinsics (the message says which).
        InvalidInputError: a t_tray_camera that is not a rigid transform.
    """
    rgb = rgb_from_image(msg.rgb)
    depth = depth_from_image(msg.depth)
    K = intrinsics_from_camera_info(msg.camera_info)
    if (msg.camera_info.width, msg.camera_info.height) != (rgb.shape[1], rgb.shape[0]):
        raise InvalidImageError(
            f"camera_info is {msg.camera_info.width}x{msg.camera_info.height} but the images are "
            f"{rgb.shape[1]}x{rgb.shape[0]}"
        )
    return Observation(
        observation_id=msg.id,
        stamp=stamp_to_seconds(msg.header.stamp),
        frame_id=msg.header.frame_id,
        rgb=rgb,
        depth=depth,
        K=K,
        T_tray_camera=matrix_from_pose_msg(msg.t_tray_camera),
    ).validate()


def frame_transforms_from_tf_msg(msg: TFMessage) -> list[FrameTransform]:
    """The edges of a /tf or /tf_static message: ``T_parent_child`` (4, 4) each, leading '/' dropped."""
    out = []
    for t in msg.transforms:
        tr, q = t.transform.translation, t.transform.rotation
        T = matrix_from_pose7(np.array([tr.x, tr.y, tr.z, q.x, q.y, q.z, q.w]))
        out.append(FrameTransform(t.header.frame_id.lstrip("/"), t.child_frame_id.lstrip("/"), T))
    return out
