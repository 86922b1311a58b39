"""Message <-> numpy conversions of scoop_arm_driver (the package's one conversion module). No rclpy."""

from __future__ import annotations

import hashlib

import numpy as np
from geometry_msgs.msg import Pose, PoseStamped, WrenchStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue

from scoop_arm_driver.trajectory_stream import StreamSchedule
from scoop_msgs.msg import ScoopTrajectory

__all__ = [
    "double_parameters",
    "force_from_wrench",
    "pose7_from_msg",
    "pose_msg",
    "pose_stamped",
    "schedule_from_trajectory",
    "trajectory_digest",
]


def trajectory_digest(joint_positions) -> str:
    """The first 16 hex digits of the sha256 of a joint path's positions (rad) as float64 little
    endian, row after row: names the trajectory a driver executes, e.g. on /diagnostics, so it
    can be matched with a planned trajectory_msgs/JointTrajectory."""
    flat = np.ascontiguousarray(np.asarray(joint_positions, dtype="<f8").ravel())
    return hashlib.sha256(flat.tobytes()).hexdigest()[:16]


def schedule_from_trajectory(msg: ScoopTrajectory, base_frame: str) -> StreamSchedule:
    """Validate a ScoopTrajectory and build its StreamSchedule (raises InvalidTrajectoryError)."""
    return StreamSchedule.from_arrays(
        np.asarray(msg.time_from_start, dtype=float),
        np.asarray(msg.tool_poses, dtype=float),
        np.frombuffer(bytes(msg.phase), dtype=np.uint8) if len(msg.phase) else np.zeros(0, np.uint8),
        frame_id=msg.header.frame_id,
        expected_frame=base_frame,
        joint_positions_flat=np.asarray(msg.joint_positions, dtype=float),
    )


def pose_msg(pose7: np.ndarray) -> Pose:
    """A geometry_msgs/Pose from ``[x, y, z, qx, qy, qz, qw]``."""
    msg = Pose()
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in pose7[:3])
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = (
        float(v) for v in pose7[3:7]
    )
    return msg


def pose_stamped(pose7: np.ndarray, frame_id: str, stamp) -> PoseStamped:
    """A PoseStamped in ``frame_id`` at ``stamp`` (builtin_interfaces/Time)."""
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.pose = pose_msg(pose7)
    return msg


def pose7_from_msg(msg: PoseStamped | Pose) -> np.ndarray:
    """``[x, y, z, qx, qy, qz, qw]`` (7,) of a Pose or PoseStamped."""
    p = msg.pose if isinstance(msg, PoseStamped) else msg
    return np.array(
        [
            p.position.x,
            p.position.y,
            p.position.z,
            p.orientation.x,
            p.orientation.y,
            p.orientation.z,
            p.orientation.w,
        ]
    )


def force_from_wrench(msg: WrenchStamped) -> np.ndarray:
    """The force (3,) N of a WrenchStamped."""
    f = msg.wrench.force
    return np.array([f.x, f.y, f.z])


def double_parameters(values: dict[str, float]) -> list[Parameter]:
    """rcl_interfaces Parameters (type double) for a name -> value mapping."""
    return [
        Parameter(name=n, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(v)))
        for n, v in values.items()
    ]
