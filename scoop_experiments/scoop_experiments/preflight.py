"""The cell's preflight: what must hold before a mission scoops, as a checklist (pure: no rclpy).

``scoop_check_cell`` (check_cell.py) samples the running cell for a few seconds into a
:class:`CellSnapshot`; :func:`evaluate` turns it, with the :class:`CellExpectation` read from
the graph file, into one :class:`Check` per line of the checklist:

- every topic the graph reads from the vendor stacks (or the simulator): published, its type,
  its rate, its ``frame_id``, and QoS compatible with every subscriber of ours on it;
- the camera: aligned depth present (realsense-ros: only with ``align_depth.enable``) at the
  colour image's size, camera_info at the size the graph expects and with a distortion model
  capture can undo;
- the F/T sensor: a live wrench stream, zeroed (free space reads near 0 N), its zeroing service;
- the controllers: the controller manager answers, the compliance controller is active and no
  joint trajectory controller holds the same joints, the controller subscribes to our targets;
- the arm: every UR joint in /joint_states, on the planner's IK branch, within its limits;
- the arm driver: its lifecycle state is active.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from scoop_description import CELL
from scoop_perception.undistort import MODELS

IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
DEPTH_ENCODINGS = ("16UC1", "32FC1")
COLOR_ENCODINGS = ("rgb8", "bgr8")
# ros2_control's joint trajectory controllers, which claim the joints the compliance controller
# commands (the UR driver's default is the scaled one).
TRAJECTORY_CONTROLLERS = (
    "scaled_joint_trajectory_controller",
    "joint_trajectory_controller",
    "forward_position_controller",
)


@dataclass(frozen=True)
class TopicRequirement:
    """One topic the graph reads: ``name`` of ``type`` at >= ``min_rate_hz``, stamped in ``frame_id``.

    ``frame_id`` None: not checked. ``hint`` is printed when the topic is missing or silent.
    """

    name: str
    type: str
    min_rate_hz: float
    frame_id: str | None
    label: str
    hint: str = ""


@dataclass(frozen=True)
class CellExpectation:
    """What the graph expects of the cell (from the graph file's parameters; check_cell.py)."""

    color_topic: str
    depth_topic: str
    info_topic: str
    joint_states_topic: str
    current_pose_topic: str
    target_topic: str
    wrench_topic: str
    zero_ft_service: str
    camera_frame: str
    base_frame: str
    width: int  # px, the camera image the graph's patches assume (cell.yaml camera.width)
    height: int
    joint_names: tuple[str, ...]
    controller: str  # the compliance controller's name in the controller manager
    controller_manager: str  # e.g. /controller_manager
    driver_node: str  # the arm driver's node name (lifecycle state), "" = not checked
    camera_min_rate_hz: float = 1.0
    # The driver aborts a scoop whose current_pose or wrench is older than its state_timeout
    # (cell.yaml, 0.5 s), so 5 Hz leaves it two or three states in that time. The UR driver publishes at
    # 500 Hz: a rate this low is a misconfigured broadcaster or feedback switch. (10 Hz failed CI:
    # a simulator starved by a loaded machine steps in bursts and published 8.9 Hz of /clock.)
    state_min_rate_hz: float = 5.0
    max_free_force_n: float = 5.0  # N, a zeroed sensor in free space reads below this
    wrench_frames: tuple[str, ...] = ("tool0_controller",)

    def topics(self) -> list[TopicRequirement]:
        """The topics to sample, with their rates, frames and hints."""
        cam, state = self.camera_min_rate_hz, self.state_min_rate_hz
        return [
            TopicRequirement(self.color_topic, IMAGE, cam, self.camera_frame, "colour image"),
            TopicRequirement(
                self.depth_topic,
                IMAGE,
                cam,
                self.camera_frame,
                "aligned depth",
                "realsense-ros publishes aligned_depth_to_color only with align_depth.enable:=true "
                "(config/vendor/realsense.yaml)",
            ),
            TopicRequirement(self.info_topic, CAMERA_INFO, cam, self.camera_frame, "camera_info"),
            TopicRequirement(
                self.joint_states_topic,
                JOINT_STATE,
                state,
                None,
                "joint states",
                "the UR driver's joint_state_broadcaster",
            ),
            TopicRequirement(
                self.current_pose_topic,
                POSE_STAMPED,
                state,
                self.base_frame,
                "controller state",
                "FZI's controller publishes current_pose only while active and with "
                "solver.publish_state_feedback: true (config/vendor/ur_compliance_controller.yaml)",
            ),
            TopicRequirement(
                self.wrench_topic,
                WRENCH_STAMPED,
                state,
                None,
                "F/T wrench",
                "the UR driver's force_torque_sensor_broadcaster",
            ),
        ]


@dataclass
class TopicStats:
    """What sampling one topic gave."""

    types: list[str] = field(default_factory=list)  # advertised by its publishers
    publishers: int = 0
    received: int = 0
    rate_hz: float | None = None  # from the arrival times; None below 2 messages
    frame_ids: set[str] = field(default_factory=set)
    age_s: float | None = None  # since the last message, at the end of sampling
    qos_problems: list[str] = field(default_factory=list)  # publisher-subscriber pairs that cannot match
    subscribers: int = 0  # other than the preflight's own
    subscriber_nodes: tuple[str, ...] = ()  # their node names


@dataclass(frozen=True)
class ImageSummary:
    width: int
    height: int
    encoding: str


@dataclass(frozen=True)
class CameraInfoSummary:
    width: int
    height: int
    distortion_model: str
    d: tuple[float, ...]


@dataclass
class CellSnapshot:
    """The running cell, sampled once (check_cell.py fills it)."""

    topics: dict[str, TopicStats] = field(default_factory=dict)  # rates in the graph's time
    clock_rate: float = 1.0  # graph seconds per wall second (a simulator's /clock; 1 on wall time)
    color: ImageSummary | None = None
    depth: ImageSummary | None = None
    camera_info: CameraInfoSummary | None = None
    forces_n: list[float] = field(default_factory=list)  # norm of each wrench's force
    zero_ft: str = ""  # "" = service present (or zeroed), else what went wrong
    zeroed: bool = False  # the preflight zeroed the sensor before sampling
    controllers: dict[str, str] | None = None  # name -> state; None = the manager did not answer
    controller_error: str = ""
    joints: dict[str, float] | None = None  # the last /joint_states, name -> position (rad)
    driver_state: str | None = None  # lifecycle state label; None = no answer
    driver_error: str = ""


@dataclass(frozen=True)
class Check:
    """One line of the checklist."""

    name: str
    passed: bool
    detail: str


def rate_from_arrivals(times: Sequence[float]) -> float | None:
    """Messages per second from arrival times (s, increasing); None below two messages."""
    if len(times) < 2 or times[-1] <= times[0]:
        return None
    return (len(times) - 1) / (times[-1] - times[0])


def _topic_check(req: TopicRequirement, stats: TopicStats | None, clock_rate: float = 1.0) -> Check:
    name = f"{req.label}: {req.name}"
    hint = f" ({req.hint})" if req.hint else ""
    if stats is None or stats.publishers == 0:
        return Check(name, False, f"no publisher{hint}")
    if req.type not in stats.types:
        return Check(name, False, f"type {', '.join(stats.types) or '?'}, expected {req.type}")
    if stats.received == 0:
        return Check(name, False, f"{stats.publishers} publisher(s) but no message received{hint}")
    rate = stats.rate_hz
    clock = "" if clock_rate == 1.0 else f" of /clock (running {clock_rate:.2f}x wall time)"
    if rate is None or rate < req.min_rate_hz:
        got = "one message" if rate is None else f"{rate:.1f} Hz{clock}"
        return Check(name, False, f"{got}, expected >= {req.min_rate_hz:g} Hz{hint}")
    if req.frame_id is not None and stats.frame_ids != {req.frame_id}:
        return Check(name, False, f"frame_id {sorted(stats.frame_ids)}, expected {req.frame_id!r}")
    frame = f", frame {req.frame_id}" if req.frame_id else ""
    return Check(name, True, f"{req.type}, {rate:.1f} Hz{clock}{frame}")


def _qos_check(topics: Sequence[TopicRequirement], snap: CellSnapshot) -> Check:
    problems = [f"{r.name}: {p}" for r in topics for p in snap.topics.get(r.name, TopicStats()).qos_problems]
    if problems:
        return Check("QoS: publishers vs our subscribers", False, "; ".join(problems))
    unread = [r.name for r in topics if snap.topics.get(r.name, TopicStats()).subscribers == 0]
    detail = "every publisher-subscriber pair compatible"
    if unread:
        detail += f" (no subscriber of ours yet on {', '.join(unread)}: start the graph to check them)"
    return Check("QoS: publishers vs our subscribers", True, detail)


def _depth_check(expect: CellExpectation, snap: CellSnapshot) -> Check:
    name = "aligned depth"
    d, c = snap.depth, snap.color
    if d is None:
        return Check(name, False, f"no depth image on {expect.depth_topic}")
    if d.encoding not in DEPTH_ENCODINGS:
        return Check(name, False, f"encoding {d.encoding!r}, expected one of {', '.join(DEPTH_ENCODINGS)}")
    if c is None:
        return Check(name, False, f"no colour image on {expect.color_topic} to compare with")
    if c.encoding not in COLOR_ENCODINGS:
        return Check(
            name, False, f"colour encoding {c.encoding!r}, expected one of {', '.join(COLOR_ENCODINGS)}"
        )
    if (d.width, d.height) != (c.width, c.height):
        return Check(
            name, False, f"depth {d.width}x{d.height} vs colour {c.width}x{c.height}: not aligned to colour"
        )
    return Check(name, True, f"{d.encoding} {d.width}x{d.height}, the colour image's size")


def _camera_info_check(expect: CellExpectation, snap: CellSnapshot) -> Check:
    name = "camera_info"
    info = snap.camera_info
    if info is None:
        return Check(name, False, f"no camera_info on {expect.info_topic}")
    size = f"{info.width}x{info.height}"
    if (info.width, info.height) != (expect.width, expect.height):
        return Check(
            name,
            False,
            f"{size}, the graph expects {expect.width}x{expect.height} (cell.yaml camera.width/height)",
        )
    zero = not any(abs(x) > 0.0 for x in info.d)
    if not zero and info.distortion_model not in MODELS:
        return Check(
            name,
            False,
            f"distortion {info.distortion_model!r} with non-zero D: capture undoes only {', '.join(MODELS)}",
        )
    if not zero and len(info.d) < MODELS[info.distortion_model]:
        return Check(
            name, False, f"{info.distortion_model} needs {MODELS[info.distortion_model]} D coefficients"
        )
    model = "no distortion" if zero else f"{info.distortion_model} (undistorted by capture)"
    return Check(name, True, f"{size}, {model}")


def _ft_checks(expect: CellExpectation, snap: CellSnapshot) -> list[Check]:
    stats = snap.topics.get(expect.wrench_topic, TopicStats())
    frames = sorted(stats.frame_ids)
    out = []
    if not snap.forces_n:
        out.append(Check("F/T live", False, f"no wrench on {expect.wrench_topic}"))
    elif stats.age_s is None or stats.age_s > CELL.state_timeout:
        age = math.inf if stats.age_s is None else stats.age_s
        out.append(
            Check(
                "F/T live", False, f"last wrench {age:.2f} s old (limit {CELL.state_timeout:g} s, cell.yaml)"
            )
        )
    elif not set(frames) <= set(expect.wrench_frames):
        out.append(
            Check("F/T live", False, f"frame_id {frames}, expected one of {', '.join(expect.wrench_frames)}")
        )
    else:
        out.append(Check("F/T live", True, f"{len(snap.forces_n)} wrenches, frame {', '.join(frames)}"))
    if snap.zero_ft:
        out.append(Check("F/T zeroing service", False, f"{expect.zero_ft_service}: {snap.zero_ft}"))
    else:
        out.append(
            Check(
                "F/T zeroing service",
                True,
                f"{expect.zero_ft_service} {'zeroed it' if snap.zeroed else 'answers'}",
            )
        )
    if snap.forces_n:
        f = float(np.median(snap.forces_n))
        ok = f <= expect.max_free_force_n
        what = "zeroed" if ok else "not zeroed, or the scoop touches something"
        how = "" if ok else " (zero it in free space: scoop_check_cell --zero-ft)"
        out.append(
            Check(
                "F/T zeroed", ok, f"median |F| {f:.2f} N, {what} (limit {expect.max_free_force_n:g} N){how}"
            )
        )
    return out


def _controller_checks(expect: CellExpectation, snap: CellSnapshot) -> list[Check]:
    cm = expect.controller_manager
    if snap.controllers is None:
        return [
            Check(
                "controller manager", False, f"{cm}/list_controllers: {snap.controller_error or 'no answer'}"
            )
        ]
    out = [Check("controller manager", True, f"{cm}: {len(snap.controllers)} controllers")]
    state = snap.controllers.get(expect.controller)
    if state != "active":
        how = (
            f"not loaded (spawner {expect.controller} --inactive, README step 3)"
            if state is None
            else f"{state}: switch it on (ros2 control switch_controllers --activate {expect.controller})"
        )
        out.append(Check(f"{expect.controller} active", False, how))
    else:
        out.append(Check(f"{expect.controller} active", True, "active"))
    holding = [n for n in TRAJECTORY_CONTROLLERS if snap.controllers.get(n) == "active"]
    if holding:
        out.append(
            Check(
                "joints free for it",
                False,
                f"{', '.join(holding)} active: deactivate it (it claims the same joints)",
            )
        )
    else:
        out.append(Check("joints free for it", True, "no joint trajectory controller active"))
    subs = snap.topics.get(expect.target_topic, TopicStats()).subscribers
    out.append(
        Check(
            "controller takes targets",
            subs > 0,
            f"{subs} subscriber(s) on {expect.target_topic}"
            + ("" if subs else ": the controller is not running"),
        )
    )
    # FZI's force term reads the sensor's wrench from ~/ft_sensor_wrench: without it the arm
    # follows its targets stiffly, whatever the stiffness presets say
    takes = expect.controller in snap.topics.get(expect.wrench_topic, TopicStats()).subscriber_nodes
    out.append(
        Check(
            "controller takes the wrench",
            takes,
            f"{expect.controller} subscribes {expect.wrench_topic}"
            if takes
            else f"{expect.controller} does not subscribe {expect.wrench_topic}: it is not compliant "
            f"(spawn it with -r /{expect.controller}/ft_sensor_wrench:={expect.wrench_topic}, README step 3)",
        )
    )
    return out


def _arm_check(expect: CellExpectation, snap: CellSnapshot, on_branch: Callable[[np.ndarray], str]) -> Check:
    name = "arm on the planner's IK branch"
    if snap.joints is None:
        return Check(name, False, f"no joint state on {expect.joint_states_topic}")
    missing = [j for j in expect.joint_names if j not in snap.joints]
    if missing:
        return Check(name, False, f"joints missing from {expect.joint_states_topic}: {', '.join(missing)}")
    q = np.array([snap.joints[j] for j in expect.joint_names], dtype=float)
    why = on_branch(q)
    joints = ", ".join(f"{v:.2f}" for v in q)
    return Check(name, not why, f"q = [{joints}] rad" + (f": {why}" if why else ""))


def _driver_check(expect: CellExpectation, snap: CellSnapshot) -> Check:
    name = f"arm driver {expect.driver_node} active"
    if snap.driver_state is None:
        return Check(
            name, False, snap.driver_error or "no answer from its get_state service: start the graph"
        )
    if snap.driver_state != "active":
        return Check(name, False, f"{snap.driver_state}: configure and activate it (scoop_lifecycle, README)")
    return Check(name, True, "active")


def evaluate(
    expect: CellExpectation, snap: CellSnapshot, on_branch: Callable[[np.ndarray], str]
) -> list[Check]:
    """The checklist of ``snap`` against ``expect``.

    ``on_branch(q)`` takes the UR joints (6,) in ``expect.joint_names`` order (rad) and returns
    "" when the arm may start there (the planner's IK branch, within the joint limits), else why
    not.
    """
    topics = expect.topics()
    checks = [_topic_check(r, snap.topics.get(r.name), snap.clock_rate) for r in topics]
    checks.append(_qos_check(topics, snap))
    checks.append(_depth_check(expect, snap))
    checks.append(_camera_info_check(expect, snap))
    checks += _ft_checks(expect, snap)
    checks += _controller_checks(expect, snap)
    checks.append(_arm_check(expect, snap, on_branch))
    if expect.driver_node:
        checks.append(_driver_check(expect, snap))
    return checks


def checklist(checks: Sequence[Check]) -> str:
    """The checklist as text: one ``[PASS]`` / ``[FAIL]`` line per check, then a verdict."""
    width = max((len(c.name) for c in checks), default=0)
    lines = [f"[{'PASS' if c.passed else 'FAIL'}] {c.name.ljust(width)}  {c.detail}" for c in checks]
    failed = sum(not c.passed for c in checks)
    lines.append(
        f"preflight: {len(checks) - failed} of {len(checks)} checks pass"
        + (f", {failed} fail" if failed else "")
    )
    return "\n".join(lines)
