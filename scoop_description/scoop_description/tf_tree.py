"""The cell's frame tree, as /tf_static and /tf carry it: pure transforms, no ROS graph.

The tree (parent -> child, each a matrix ``T_parent_child`` mapping child coordinates to the
parent's; m, rad):

- ``base_link -> tray``: the inverse of cell.yaml's ``cell.T_tray_base`` (static);
- ``tray -> <camera optical frame>``: ``cell.T_tray_camera``, the hand-eye calibration (static);
- ``base_link -> base``: UR's DH base frame, ``Rz(pi)`` (static, as ur_description has it);
- ``base_link -> tool0``: the flange by forward kinematics of the joint angles (dynamic);
- ``tool0 -> scoop_tip``: the tool frame, ``cell.T_flange_tip`` (static);
- ``tool0 -> tool0_controller``: the UR controller's TCP, identity (the pendant's TCP at zero
  offset; published only where no UR driver does).

``base_link`` is the root: the compliance controller's ``robot_base_link``, so the targets and
``current_pose`` the graph exchanges are in the root frame. On the real cell the UR driver's
robot_state_publisher owns ``base_link -> ... -> tool0`` (and ``base``) and, with the cell's URDF,
``tool0 -> scoop_tip``: then leave out the arm and the tool (``arm=False, tool=False``).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from scoop_description.kinematics import T_BASELINK_BASE, fk_base_flange
from scoop_description.loader import UR5E, CellDescription, DescriptionError
from scoop_description.transforms import invert_transform, matrix_from_pose

__all__ = [
    "BASE_LINK",
    "CAMERA_FRAME",
    "SCOOP_TIP",
    "TOOL0",
    "TOOL0_CONTROLLER",
    "TRAY",
    "UR_BASE",
    "FrameError",
    "FrameTransform",
    "arm_transforms",
    "joint_vector",
    "lookup",
    "static_transforms",
]

BASE_LINK = "base_link"
TRAY = "tray"
CAMERA_FRAME = "camera_color_optical_frame"  # realsense-ros's colour optical frame (the simulator's too)
UR_BASE = "base"
TOOL0 = "tool0"
SCOOP_TIP = "scoop_tip"
TOOL0_CONTROLLER = "tool0_controller"


class FrameError(DescriptionError, ValueError):
    """A frame tree that is not one (a cycle, two parents), a frame it lacks, or bad joints."""


@dataclass(frozen=True)
class FrameTransform:
    """One edge of the tree: ``matrix`` (4, 4) is ``T_parent_child`` (m)."""

    parent: str
    child: str
    matrix: np.ndarray


def static_transforms(
    cell: CellDescription,
    *,
    camera_frame: str = CAMERA_FRAME,
    T_tray_camera: Sequence[float] | None = None,
    camera: bool = True,
    arm: bool = True,
    tool: bool = True,
    tool0_controller: bool = False,
) -> list[FrameTransform]:
    """The static edges of the cell (what /tf_static carries), from cell.yaml's poses.

    Args:
        cell: the cell's description (its ``T_tray_base``, ``T_tray_camera``, ``T_flange_tip``).
        camera_frame: the camera optical frame's name.
        T_tray_camera: a calibrated camera pose in the tray frame [x, y, z, roll, pitch, yaw]
            (m, rad) instead of the cell's.
        camera: include ``tray -> camera_frame`` (False: a calibration tool publishes it).
        arm: include ``base_link -> base`` (False: the UR driver's robot_state_publisher does).
        tool: include ``tool0 -> scoop_tip`` (False: a URDF's fixed joint gives it).
        tool0_controller: include ``tool0 -> tool0_controller`` (the simulator's wrench frame).
    """
    out = [FrameTransform(BASE_LINK, TRAY, invert_transform(matrix_from_pose(cell.T_tray_base)))]
    if camera:
        pose = cell.T_tray_camera if T_tray_camera is None else T_tray_camera
        out.append(FrameTransform(TRAY, camera_frame, matrix_from_pose(pose)))
    if arm:
        out.append(FrameTransform(BASE_LINK, UR_BASE, T_BASELINK_BASE.copy()))
    if tool:
        out.append(FrameTransform(TOOL0, SCOOP_TIP, matrix_from_pose(cell.T_flange_tip)))
    if tool0_controller:
        out.append(FrameTransform(TOOL0, TOOL0_CONTROLLER, np.eye(4)))
    return out


def arm_transforms(q: np.ndarray) -> list[FrameTransform]:
    """The dynamic edges for joints ``q`` (6,) rad: ``base_link -> tool0`` by forward kinematics."""
    return [FrameTransform(BASE_LINK, TOOL0, fk_base_flange(q))]


def joint_vector(
    names: Sequence[str], positions: Sequence[float], order: Sequence[str] = UR5E.joint_names
) -> np.ndarray:
    """The six joint angles (6,) rad in ``order`` from a JointState's names and positions.

    Raises:
        FrameError: a joint of ``order`` missing, names and positions of different lengths, or
            an angle that is not finite.
    """
    if len(names) != len(positions):
        raise FrameError(f"{len(names)} joint names but {len(positions)} positions")
    by_name = dict(zip(names, positions, strict=True))
    missing = [n for n in order if n not in by_name]
    if missing:
        raise FrameError(f"joint_states lacks {', '.join(missing)}")
    q = np.array([float(by_name[n]) for n in order])
    if not np.all(np.isfinite(q)):
        raise FrameError(f"joint angles must be finite, got {q.tolist()}")
    return q


def _parents(edges: Iterable[FrameTransform]) -> Mapping[str, FrameTransform]:
    parents: dict[str, FrameTransform] = {}
    for e in edges:
        if e.child in parents and parents[e.child].parent != e.parent:
            raise FrameError(
                f"frame {e.child!r} has two parents: {parents[e.child].parent!r} and {e.parent!r}"
            )
        parents[e.child] = e  # the same edge again: the later one wins, as in a tf buffer
    return parents


def _to_root(parents: Mapping[str, FrameTransform], frame: str) -> list[tuple[str, np.ndarray]]:
    """``(ancestor, T_ancestor_frame)`` for ``frame`` itself and each ancestor up to the root."""
    chain = [(frame, np.eye(4))]
    while chain[-1][0] in parents:
        e = parents[chain[-1][0]]
        if any(name == e.parent for name, _ in chain):
            raise FrameError(f"the frame tree has a cycle through {e.parent!r}")
        chain.append((e.parent, e.matrix @ chain[-1][1]))
    return chain


def lookup(edges: Iterable[FrameTransform], target: str, source: str) -> np.ndarray:
    """``T_target_source`` (4, 4) through the tree: maps source coordinates to the target frame.

    Raises:
        FrameError: a frame not in the tree, the two in separate trees, a cycle or two parents.
    """
    parents = _parents(edges)
    known = set(parents) | {e.parent for e in parents.values()}
    for frame in (target, source):
        if frame not in known:
            raise FrameError(f"frame {frame!r} is not in the tree ({', '.join(sorted(known))})")
    up_source = _to_root(parents, source)
    up_target = dict(_to_root(parents, target))
    for ancestor, T_ancestor_source in up_source:
        if ancestor in up_target:
            return invert_transform(up_target[ancestor]) @ T_ancestor_source
    raise FrameError(f"frames {target!r} and {source!r} are not connected")
