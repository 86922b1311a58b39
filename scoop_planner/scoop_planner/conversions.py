"""Message <-> numpy/core conversions of scoop_planner's nodes (the package's one conversion module).

Imports message classes but no rclpy. Sections are owned by the nodes that use them; edit
with small insertions.
"""

from __future__ import annotations

import array
import math
from typing import Any

import cv2
import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import ColorRGBA, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from scoop_msgs.msg import ScoopAction, ScoopOutcome, ScoopTrajectory, StageTimes
from scoop_node.images import image_message
from scoop_perception.conversions import (
    camera_info_from_intrinsics,
    depth_to_image,
    depth_to_image_mm,
    pose_msg_from_matrix,
    seconds_to_stamp,
)
from scoop_perception.observation import Observation
from scoop_perception.patches import packed_from_flat, unpack_patches
from scoop_planner.errors import PlannerError
from scoop_planner.mission import TIMING_KEYS, Action, Attempt, Decision, OutcomeCode
from scoop_planner.views import colour_map, posterior_maps, ramp, scoop_arrow, top_candidates

# == mission node =================================================================================


def action_to_msg(action: Action) -> ScoopAction:
    """A core Action as a ScoopAction message (tray frame)."""
    msg = ScoopAction()
    msg.x, msg.y, msg.yaw, msg.depth = (
        float(action.x),
        float(action.y),
        float(action.yaw),
        float(action.depth),
    )
    msg.stiffness = int(action.stiffness)
    return msg


def action_from_msg(msg: ScoopAction) -> Action:
    """A ScoopAction message as a core Action."""
    return Action(float(msg.x), float(msg.y), float(msg.yaw), float(msg.depth), int(msg.stiffness))


# Attempt / ScoopOutcome fields of how the belief moved (NaN where a policy has no model).
BELIEF_FIELDS = (
    "runner_up_mean",
    "runner_up_std",
    "previous_mean",
    "previous_std",
    "previous_runner_up_mean",
    "previous_runner_up_std",
)


def stage_times_to_msg(timings: dict[str, float]) -> StageTimes:
    """An attempt's stage times (s, keys of TIMING_KEYS) as StageTimes; NaN for a key not in ``timings``."""
    return StageTimes(**{key: float(timings.get(key, math.nan)) for key in TIMING_KEYS})


def stage_times_from_msg(msg: StageTimes) -> dict[str, float]:
    """The stage times (s) of a StageTimes message; stages that are NaN are left out."""
    times = {key: float(getattr(msg, key)) for key in TIMING_KEYS}
    return {k: v for k, v in times.items() if not math.isnan(v)}


def attempt_to_outcome(attempt: Attempt, mission_id: str) -> ScoopOutcome:
    """The ScoopOutcome message of one attempt (header frame ``tray``, stamp = measurement time)."""
    msg = ScoopOutcome()
    msg.header.frame_id = "tray"
    msg.header.stamp.sec = int(attempt.stamp_ns // 1_000_000_000)
    msg.header.stamp.nanosec = int(attempt.stamp_ns % 1_000_000_000)
    msg.mission_id = mission_id
    msg.attempt = int(attempt.attempt)
    msg.observation_id = attempt.observation_id
    msg.action = action_to_msg(attempt.action)
    msg.surface_z = float(attempt.surface_z)
    msg.policy = attempt.policy
    msg.predicted_mean = float(attempt.predicted_mean)
    msg.predicted_std = float(attempt.predicted_std)
    msg.acquisition = float(attempt.acquisition)
    msg.rank = int(attempt.rank)
    msg.volume = float(attempt.volume)
    msg.threshold_volume = float(attempt.threshold_volume)
    msg.reached_threshold = bool(attempt.reached_threshold)
    msg.error_code = int(attempt.error_code)
    msg.error_msg = attempt.error_msg
    if attempt.runner_up is not None:
        msg.runner_up = action_to_msg(attempt.runner_up)
    for name in BELIEF_FIELDS:
        setattr(msg, name, float(getattr(attempt, name)))
    msg.stage_times = stage_times_to_msg(attempt.timings)
    return msg


def attempt_from_outcome(msg: ScoopOutcome) -> Attempt:
    """The core Attempt of a recorded ScoopOutcome, with the stage times it carries."""
    return Attempt(
        attempt=int(msg.attempt),
        observation_id=msg.observation_id,
        action=action_from_msg(msg.action),
        surface_z=float(msg.surface_z),
        policy=msg.policy,
        predicted_mean=float(msg.predicted_mean),
        predicted_std=float(msg.predicted_std),
        acquisition=float(msg.acquisition),
        rank=int(msg.rank),
        volume=float(msg.volume),
        threshold_volume=float(msg.threshold_volume),
        reached_threshold=bool(msg.reached_threshold),
        error_code=OutcomeCode(int(msg.error_code)),
        error_msg=msg.error_msg,
        stamp_ns=int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec),
        runner_up=action_from_msg(msg.runner_up) if msg.runner_up_std > 0 else None,  # std 0: not recorded
        **{name: float(getattr(msg, name)) for name in BELIEF_FIELDS},
        timings=stage_times_from_msg(msg.stage_times),
    )


def float32_array(values: np.ndarray) -> array.array:
    """A numpy array, flattened, as the array.array('f') of a float32[] field (one copy)."""
    return array.array("f", np.ascontiguousarray(values, dtype=np.float32).ravel().tobytes())


def float64_array(values: np.ndarray) -> array.array:
    """A numpy array, flattened, as the array.array('d') of a float64[] field."""
    return array.array("d", np.ascontiguousarray(values, dtype=np.float64).ravel().tobytes())


def patches_from_response(count: int, channels: int, height: int, width: int, data) -> np.ndarray:
    """The (N, C, H, W) float32 patches of an ExtractPatches response."""
    flat = np.frombuffer(memoryview(data), dtype=np.float32) if len(data) else np.zeros(0, np.float32)
    expected = int(count) * int(channels) * int(height) * int(width)
    if flat.size != expected:
        raise PlannerError(
            f"the patch extractor sent {flat.size} values for {count} x {channels} x {height} x {width} patches"
        )
    return flat.reshape(int(count), int(channels), int(height), int(width))


def packed_patches_from_response(res) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """(N, 4, H, W) float32 patches and the packed pair (uint8 (N, 3, H, W), float32 (N, 1, H, W))
    of an ExtractPatches response to a ``packed`` request."""
    n, h, w = int(res.count), int(res.height), int(res.width)
    if int(res.channels) != 4:
        raise PlannerError(f"the patch extractor sent packed patches of {res.channels} channels, not 4")
    rgb, depth = packed_from_flat(res.patch_rgb, res.patch_depth, h, w)  # InvalidInputError: sizes
    if len(rgb) != n:
        raise PlannerError(f"the patch extractor sent {len(rgb)} packed patches for count {n}")
    return unpack_patches(rgb, depth), (rgb, depth)


# == trajectory node ==============================================================================


def trajectory_to_msg(traj, frame_id: str = "base_link", tool_frame: str = "scoop_tip") -> ScoopTrajectory:
    """A planned trajectory (scoop_planner.trajectory.PlannedTrajectory) as a ScoopTrajectory message.

    Flat row-major arrays: tool_poses (T x 7: x, y, z, qx, qy, qz, qw), joint_positions (T x 6).
    The header stamp is left for the node to set.
    """
    msg = ScoopTrajectory()
    msg.header.frame_id = frame_id
    msg.tool_frame = tool_frame
    msg.joint_names = list(traj.joint_names)
    msg.time_from_start = float64_array(traj.time_from_start)
    msg.tool_poses = float64_array(traj.tool_poses)
    msg.joint_positions = float64_array(traj.joint_positions)
    msg.phase = np.ascontiguousarray(traj.phase, dtype=np.uint8).tobytes()
    return msg


def joints_from_joint_state(
    names: list[str], positions: list[float], wanted: tuple[str, ...]
) -> np.ndarray | None:
    """The positions (6,) of the ``wanted`` joints, in that order, from a JointState's names and
    positions (any order, extra joints ignored); None when one is missing."""
    index = {n: i for i, n in enumerate(names)}
    if any(n not in index for n in wanted) or len(positions) < len(names):
        return None
    return np.array([positions[index[n]] for n in wanted], dtype=float)


# == mission node: what the planner believes (scoop_planner.views -> standard messages) ============


def stamp_from_ns(ns: int) -> Time:
    """A builtin_interfaces/Time of ``ns`` nanoseconds."""
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def duration_from_s(seconds: float) -> Duration:
    """A builtin_interfaces/Duration of ``seconds`` (>= 0)."""
    ns = round(float(seconds) * 1e9)
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def rgb8_image(rgb: np.ndarray, frame_id: str, stamp: Time) -> Image:
    """A (H, W, 3) uint8 array as a sensor_msgs/Image, encoding rgb8."""
    return _image(rgb, "rgb8", frame_id, stamp)


def float_image(values: np.ndarray, frame_id: str, stamp: Time) -> Image:
    """A (H, W) map as a sensor_msgs/Image, encoding 32FC1 (little endian; NaN kept)."""
    return _image(values, "32FC1", frame_id, stamp)


def _image(pixels: np.ndarray, encoding: str, frame_id: str, stamp: Time) -> Image:
    try:
        return image_message(pixels, encoding, Header(stamp=stamp, frame_id=frame_id))
    except ValueError as err:
        raise PlannerError(str(err)) from err


def float_image_values(msg: Image) -> np.ndarray:
    """The (H, W) float32 values of a 32FC1 Image made by :func:`float_image`."""
    if msg.encoding != "32FC1":
        raise PlannerError(f"image encoding {msg.encoding}: expected 32FC1")
    return np.frombuffer(bytes(msg.data), dtype="<f4").reshape(msg.height, msg.width)


def _point(v) -> Point:
    return Point(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _colour(rgb, alpha: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=rgb[0] / 255.0, g=rgb[1] / 255.0, b=rgb[2] / 255.0, a=float(alpha))


CHOSEN_RGB = (255, 64, 32)  # the chosen action's arrow
CANDIDATE_RGB = (255, 255, 255)  # the other top-k candidates (fading with rank)


def _arrow(ns: str, marker_id: int, start, end, rgb, alpha: float, width: float, header: Header) -> Marker:
    m = Marker(header=header, ns=ns, id=marker_id, type=Marker.ARROW, action=Marker.ADD)
    m.points = [_point(start), _point(end)]
    m.scale.x, m.scale.y, m.scale.z = width, 2.0 * width, 2.0 * width  # shaft, head diameter, head length
    m.color = _colour(rgb, alpha)
    m.pose.orientation.w = 1.0
    return m


def _label(ns: str, marker_id: int, at, text: str, header: Header) -> Marker:
    m = Marker(header=header, ns=ns, id=marker_id, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD)
    m.pose.position = _point(np.asarray(at) + np.array([0.0, 0.0, 0.02]))
    m.pose.orientation.w = 1.0
    m.scale.z = 0.015  # m, text height
    m.color = _colour((255, 255, 255))
    m.text = text
    return m


def decision_markers(
    chosen: tuple[float, float, float, float, float] | None,
    candidates: list[tuple[float, float, float, float, float]],
    earlier: list[Attempt],
    threshold_volume: float,
    frame_id: str,
    stamp: Time,
) -> MarkerArray:
    """One decision as markers in ``frame_id`` (the tray): a DELETEALL first, then

    - ns ``chosen``: the chosen action's arrow (start -> end of the drag at the surface), orange;
    - ns ``candidates``: the other top-k candidates, white, fading with rank (id = rank);
    - ns ``attempts``: every earlier attempt's arrow coloured by its measured volume on the
      colour ramp from 0 to max(B, largest volume) (thick = hard), with ns ``attempt_labels``:
      its number and volume in cm^3.

    Actions are (x, y, yaw, depth, surface_z) in m, rad.
    """
    header = Header(stamp=stamp, frame_id=frame_id)
    out = MarkerArray()
    out.markers.append(Marker(header=header, action=Marker.DELETEALL))
    if chosen is not None:
        out.markers.append(_arrow("chosen", 0, *scoop_arrow(*chosen), CHOSEN_RGB, 1.0, 0.008, header))
    for rank, action in enumerate(candidates):
        alpha = max(0.25, 0.9 - 0.6 * rank / max(1, len(candidates)))
        out.markers.append(
            _arrow("candidates", rank, *scoop_arrow(*action), CANDIDATE_RGB, alpha, 0.004, header)
        )
    used = [a for a in earlier if a.uses_budget]
    top = max([threshold_volume, *(a.volume for a in used)]) if used else threshold_volume
    colours = ramp(np.array([a.volume for a in used]) / top if top > 0 else np.zeros(len(used)))
    for a, rgb in zip(used, colours, strict=True):
        act = a.action
        start, end = scoop_arrow(act.x, act.y, act.yaw, act.depth, a.surface_z)
        width = 0.006 if act.stiffness else 0.004
        out.markers.append(_arrow("attempts", a.attempt, start, end, tuple(rgb), 0.9, width, header))
        out.markers.append(
            _label("attempt_labels", a.attempt, start, f"{a.attempt}: {a.volume * 1e6:.1f} cm3", header)
        )
    return out


def joint_trajectory_from_plan(plan: ScoopTrajectory) -> JointTrajectory:
    """A planned ScoopTrajectory's joint path as trajectory_msgs/JointTrajectory: same header
    (frame ``base_link``, stamp = the plan's), joint names, one point per sample (positions,
    rad; time_from_start, s). The planner gives no velocities: the points carry none."""
    names = list(plan.joint_names)
    q = np.asarray(plan.joint_positions, dtype=np.float64).reshape(-1, len(names))
    t = np.asarray(plan.time_from_start, dtype=np.float64)
    if q.shape[0] != t.shape[0]:
        raise PlannerError(f"the plan has {q.shape[0]} joint samples and {t.shape[0]} times")
    out = JointTrajectory(header=Header(stamp=plan.header.stamp, frame_id=plan.header.frame_id))
    out.joint_names = names
    out.points = [
        JointTrajectoryPoint(positions=row.tolist(), time_from_start=duration_from_s(ti))
        for row, ti in zip(q, t, strict=True)
    ]
    return out


def tool_path_from_plan(plan: ScoopTrajectory) -> Path:
    """A planned ScoopTrajectory's tool poses as nav_msgs/Path in the plan's frame (base_link):
    one PoseStamped per sample, stamped plan stamp + time_from_start."""
    poses = np.asarray(plan.tool_poses, dtype=np.float64).reshape(-1, 7)
    t = np.asarray(plan.time_from_start, dtype=np.float64)
    if poses.shape[0] != t.shape[0]:
        raise PlannerError(f"the plan has {poses.shape[0]} tool poses and {t.shape[0]} times")
    start_ns = int(plan.header.stamp.sec) * 1_000_000_000 + int(plan.header.stamp.nanosec)
    out = Path(header=Header(stamp=plan.header.stamp, frame_id=plan.header.frame_id))
    for pose, ti in zip(poses, t, strict=True):
        ps = PoseStamped(
            header=Header(
                stamp=stamp_from_ns(start_ns + round(float(ti) * 1e9)), frame_id=plan.header.frame_id
            )
        )
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = (float(v) for v in pose[:3])
        o = ps.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in pose[3:])
        out.poses.append(ps)
    return out


# == mission node: one decision's and one observation's messages (published and recorded) =========
POSTERIOR_LAYERS = ("ucb", "mean", "std")
IMAGE_FORMATS = ("png", "jpeg")  # sensor_msgs/CompressedImage formats of the recorded RGB
DEPTH_ENCODINGS = ("32FC1", "16UC1")  # recorded depth: metres as float32, or millimetres as uint16


def decision_messages(
    d: Decision,
    threshold_volume: float,
    stamp: Time,
    top_k: int = 10,
    cell_px: int = 16,
    posterior: bool = True,
    markers: bool = True,
    trajectory: bool = True,
    tray_frame: str = "tray",
) -> dict[str, Any]:
    """What the planner believed at one decision, as messages keyed by their topic under the
    mission node (``posterior/<ucb|mean|std>`` rgb8 and ``posterior/<layer>/raw`` 32FC1, m^3, in
    ``tray_frame``; ``decision_markers``; ``planned_trajectory`` and ``planned_path`` in the plan's
    frame when a plan exists). ``top_k``: candidates drawn besides the chosen action;
    ``cell_px``: pixels per grid cell of the rgb8 images; the flags leave groups out."""
    out: dict[str, Any] = {}
    if posterior:
        maps = posterior_maps(d.grid, d.ranking)
        for layer, values in zip(POSTERIOR_LAYERS, (maps.acquisition, maps.mean, maps.std), strict=True):
            out[f"posterior/{layer}"] = rgb8_image(colour_map(values, cell_px), tray_frame, stamp)
            out[f"posterior/{layer}/raw"] = float_image(values, tray_frame, stamp)
    if markers:

        def action(index: int) -> tuple[float, float, float, float, float]:
            x, y, yaw, depth, _stiffness = d.grid.action(index)
            return x, y, yaw, depth, float(d.surface[d.grid.patch_index[index]])

        others = [i for i in top_candidates(d.grid, d.ranking, top_k + 1) if i != d.index][:top_k]
        chosen = action(d.index) if d.plan is not None else None
        out["decision_markers"] = decision_markers(
            chosen, [action(i) for i in others], d.earlier, threshold_volume, tray_frame, stamp
        )
    if trajectory and d.plan is not None:
        out["planned_trajectory"] = joint_trajectory_from_plan(d.plan)
        out["planned_path"] = tool_path_from_plan(d.plan)
    return out


def compressed_image(
    rgb: np.ndarray, image_format: str, frame_id: str, stamp: Time, jpeg_quality: int = 90
) -> CompressedImage:
    """A (H, W, 3) uint8 RGB image as sensor_msgs/CompressedImage, format ``png`` (lossless) or
    ``jpeg`` (``jpeg_quality`` 1-100), encoded with opencv."""
    if image_format not in IMAGE_FORMATS:
        raise PlannerError(f"image format {image_format!r}: use one of {', '.join(IMAGE_FORMATS)}")
    arr = np.ascontiguousarray(rgb, dtype=np.uint8)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise PlannerError(f"rgb image of shape {arr.shape}: expected (H, W, 3)")
    options = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if image_format == "jpeg" else []
    ok, data = cv2.imencode(".png" if image_format == "png" else ".jpg", arr[..., ::-1], options)
    if not ok:
        raise PlannerError(f"opencv could not encode a {arr.shape[1]}x{arr.shape[0]} image as {image_format}")
    return CompressedImage(
        header=Header(stamp=stamp, frame_id=frame_id), format=image_format, data=data.tobytes()
    )


def rgb_from_compressed(data: bytes) -> np.ndarray:
    """The (H, W, 3) uint8 RGB image of a CompressedImage's bytes (png or jpeg)."""
    image = cv2.imdecode(np.frombuffer(bytes(data), dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise PlannerError(f"{len(data)} bytes are not a png or jpeg image")
    return np.ascontiguousarray(image[..., ::-1])


def observation_messages(
    observation: Observation, image_format: str = "png", depth_encoding: str = "32FC1", jpeg_quality: int = 90
) -> dict[str, Any]:
    """An observation as standard messages, stamped with its colour image's stamp: ``rgb``
    (CompressedImage), ``depth`` (Image, 32FC1 m or 16UC1 mm; no data = NaN or 0) and
    ``camera_info`` (CameraInfo, K) in the camera's optical frame, and ``camera_pose``
    (PoseStamped: that frame's pose in the tray frame)."""
    if depth_encoding not in DEPTH_ENCODINGS:
        raise PlannerError(f"depth encoding {depth_encoding!r}: use one of {', '.join(DEPTH_ENCODINGS)}")
    stamp = seconds_to_stamp(observation.stamp)
    header = Header(stamp=stamp, frame_id=observation.frame_id)
    h, w = observation.depth.shape
    depth = depth_to_image if depth_encoding == "32FC1" else depth_to_image_mm
    return {
        "rgb": compressed_image(observation.rgb, image_format, observation.frame_id, stamp, jpeg_quality),
        "depth": depth(observation.depth, header),
        "camera_info": camera_info_from_intrinsics(observation.K, w, h, header),
        "camera_pose": PoseStamped(
            header=Header(stamp=stamp, frame_id="tray"), pose=pose_msg_from_matrix(observation.T_tray_camera)
        ),
    }
