"""The one place where the simulator's numpy values become ROS messages and back."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from geometry_msgs.msg import Pose, PoseStamped, WrenchStamped
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header

from controller_manager_msgs.msg import ControllerState
from controller_manager_msgs.srv import SwitchController
from scoop_description.transforms import quaternion_from_rotation, rotation_from_quaternion, transform
from scoop_msgs.msg import ScoopGroundTruth
from scoop_node.images import depth_mm, image_message
from scoop_sim.controller_manager import ControllerView
from scoop_sim.materials import MATERIAL_NAMES


def rgb_to_image(rgb: np.ndarray, header: Header) -> Image:
    """(H, W, 3) uint8 -> sensor_msgs/Image rgb8."""
    return image_message(rgb, "rgb8", header)


def depth_to_image_mm(depth_m: np.ndarray, header: Header) -> Image:
    """(H, W) float metres -> sensor_msgs/Image 16UC1 millimetres (0 = no return), as a RealSense."""
    return image_message(depth_mm(depth_m), "16UC1", header)


def camera_info(K: np.ndarray, width: int, height: int, header: Header) -> CameraInfo:
    """Pinhole CameraInfo (no distortion) from a 3x3 K."""
    msg = CameraInfo(header=header, width=width, height=height, distortion_model="plumb_bob")
    msg.d = [0.0] * 5
    msg.k = [float(v) for v in K.ravel()]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    P = np.zeros((3, 4))
    P[:, :3] = K
    msg.p = [float(v) for v in P.ravel()]
    return msg


def pose_msg_from_matrix(T: np.ndarray) -> Pose:
    """4x4 -> geometry_msgs/Pose (quaternion with w >= 0)."""
    x, y, z, w = quaternion_from_rotation(T[:3, :3])
    p = Pose()
    p.position.x, p.position.y, p.position.z = (float(v) for v in T[:3, 3])
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (
        float(x),
        float(y),
        float(z),
        float(w),
    )
    return p


def matrix_from_pose_msg(pose: Pose) -> np.ndarray:
    """geometry_msgs/Pose -> 4x4; raises ValueError on NaN or a quaternion far from unit norm."""
    p, o = pose.position, pose.orientation
    vals = np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w], dtype=float)
    if not np.all(np.isfinite(vals)):
        raise ValueError(f"the pose has non-finite values {vals.tolist()}")
    n = float(np.linalg.norm(vals[3:]))
    if n < 0.5 or n > 1.5:
        raise ValueError(f"the orientation quaternion has norm {n:.3g}; it must be a unit quaternion")
    return transform(rotation_from_quaternion(vals[3:] / n), vals[:3])


def pose_stamped(T: np.ndarray, header: Header) -> PoseStamped:
    return PoseStamped(header=header, pose=pose_msg_from_matrix(T))


def wrench_stamped(force: np.ndarray, torque: np.ndarray, header: Header) -> WrenchStamped:
    msg = WrenchStamped(header=header)
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = (float(v) for v in force)
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = (float(v) for v in torque)
    return msg


def joint_state(names, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, header: Header) -> JointState:
    return JointState(
        header=header,
        name=list(names),
        position=[float(v) for v in q],
        velocity=[float(v) for v in qd],
        effort=[float(v) for v in tau],
    )


def ground_truth(
    terrain_id: str, content: np.ndarray, reached_depth: float, peak_force: float, header: Header
) -> ScoopGroundTruth:
    """ScoopGroundTruth from the per-material volumes (len(MATERIAL_NAMES),) m^3 held in the scoop."""
    ids = np.nonzero(content > 1e-9)[0]
    return ScoopGroundTruth(
        header=header,
        terrain_id=terrain_id,
        volume=float(content.sum()),
        reached_depth=float(reached_depth),
        peak_force=float(peak_force),
        materials=[MATERIAL_NAMES[i] for i in ids],
        material_volumes=[float(content[i]) for i in ids],
    )


def switch_arguments(req: SwitchController.Request) -> dict:
    """A SwitchController request as the keyword arguments of ``ControllerManager.switch``
    (the timeout as float seconds; sec may be negative, nanosec adds to it)."""
    return {
        "activate": list(req.activate_controllers),
        "deactivate": list(req.deactivate_controllers),
        "strictness": int(req.strictness),
        "activate_asap": bool(req.activate_asap),
        "timeout_s": float(req.timeout.sec) + 1e-9 * float(req.timeout.nanosec),
    }


def controller_states(views: Iterable[ControllerView]) -> list[ControllerState]:
    """The manager's controllers as list_controllers' ControllerState entries (none chainable)."""
    return [
        ControllerState(
            name=v.name,
            state=v.state,
            type=v.type,
            is_async=False,
            update_rate=v.update_rate,
            claimed_interfaces=list(v.claimed_interfaces),
            required_command_interfaces=list(v.required_command_interfaces),
            required_state_interfaces=list(v.required_state_interfaces),
        )
        for v in views
    ]
