"""Message <-> numpy/core conversions of scoop_planner's nodes (the package's one conversion module).

Imports message classes but no rclpy. Sections are owned by the nodes that use them; edit
with small insertions.
"""

from __future__ import annotations

import array

import numpy as np

from scoop_msgs.msg import ScoopAction, ScoopOutcome, ScoopTrajectory
from scoop_planner.errors import PlannerError
from scoop_planner.mission import Action, Attempt, OutcomeCode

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
    return msg


def attempt_from_outcome(msg: ScoopOutcome) -> Attempt:
    """The core Attempt of a recorded ScoopOutcome (timings are not recorded)."""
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
