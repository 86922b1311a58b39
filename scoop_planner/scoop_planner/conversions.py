"""Message <-> numpy/core conversions of scoop_planner's nodes (the package's one conversion module).

Imports message classes but no rclpy. Sections are owned by the nodes that use them; edit
with small insertions.
"""

from __future__ import annotations

import array
import math

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
from sensor_msgs.msg import Image
from std_msgs.msg import ColorRGBA, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from scoop_msgs.msg import ScoopAction, ScoopOutcome, ScoopTrajectory, StageTimes
from scoop_perception.patches import unpack_patches
from scoop_planner.errors import PlannerError
from scoop_planner.mission import STAGES, Action, Attempt, OutcomeCode
from scoop_planner.views import ramp, scoop_arrow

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
    """An attempt's stage times (s, keys of STAGES) as StageTimes; NaN for a stage not in ``timings``."""
    return StageTimes(**{stage: float(timings.get(stage, math.nan)) for stage in STAGES})


def stage_times_from_msg(msg: StageTimes) -> dict[str, float]:
    """The stage times (s) of a StageTimes message; stages that are NaN are left out."""
    times = {stage: float(getattr(msg, stage)) for stage in STAGES}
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
    rgb = (
        np.frombuffer(memoryview(res.patch_rgb), dtype=np.uint8)
        if len(res.patch_rgb)
        else np.zeros(0, np.uint8)
    )
    depth = patches_from_response(n, 1, h, w, res.patch_depth)
    if int(res.channels) != 4 or rgb.size != n * 3 * h * w:
        raise PlannerError(
            f"the patch extractor sent {rgb.size} colour levels for {n} x {res.channels} x {h} x {w} packed patches"
        )
    rgb = rgb.reshape(n, 3, h, w)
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
    arr = np.ascontiguousarray(rgb, dtype=np.uint8)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise PlannerError(f"rgb image of shape {arr.shape}: expected (H, W, 3)")
    h, w, _ = arr.shape
    return Image(
        header=Header(stamp=stamp, frame_id=frame_id),
        height=h,
        width=w,
        encoding="rgb8",
        is_bigendian=0,
        step=3 * w,
        data=arr.tobytes(),
    )


def float_image(values: np.ndarray, frame_id: str, stamp: Time) -> Image:
    """A (H, W) map as a sensor_msgs/Image, encoding 32FC1 (little endian; NaN kept)."""
    arr = np.ascontiguousarray(values, dtype="<f4")
    if arr.ndim != 2:
        raise PlannerError(f"map of shape {arr.shape}: expected (H, W)")
    h, w = arr.shape
    return Image(
        header=Header(stamp=stamp, frame_id=frame_id),
        height=h,
        width=w,
        encoding="32FC1",
        is_bigendian=0,
        step=4 * w,
        data=arr.tobytes(),
    )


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
