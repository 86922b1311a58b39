"""The paper's scoop motion as key poses of the tool frame ``scoop_tip`` in the ``tray`` frame.

Pure numpy (no ROS); the simulator's data collection and the deployed planner both build
their scoops here, so the two execute the same motion.

Frames
------
``tray``: origin at the centre of the tray floor, z up. ``scoop_tip`` (cell.yaml): origin at
the centre of the scoop's cutting edge, x along the blade pointing away from the flange, z the
normal of the scoop's opening (up when the scoop holds material), y = z x x (the scoop's
lateral axis). The flange, and so the scoop's bowl, lies behind the edge along -x.

Geometry (Zhu et al., RSS 2023, Sec. III; all poses have roll 0 and stay in one vertical plane)
----------------------------------------------------------------------------------------------
Let ``u = (cos yaw, sin yaw, 0)`` be the drag direction and ``e_z`` the tray's up axis. The
scoop stays in the vertical plane spanned by ``u`` and ``e_z``; its lateral axis (tool y) is
``e_z x u`` throughout, i.e. horizontal and perpendicular to the drag.

*Blade angle* ``theta``: the angle between the terrain surface *behind* the scoop (direction
``-u``) and the blade (tool x), swept downward through the vertical. So the blade direction is
``b(theta) = -cos(theta) u - sin(theta) e_z``: theta = 90 deg is straight down, 180 deg is
level and pointing along the drag, above 180 deg the blade tips up. The orientation is
``R_tray_tip = Rz(yaw) Ry(pi - theta)``.

- *Attack angle* alpha = 135 deg: during penetration and drag the blade points forward along
  ``u`` and 45 deg below the surface, the opening facing forward-up into the material the drag
  pushes in; 135 deg is the angle between the blade and the surface behind it (45 deg to the
  drag direction).
- *Closing angle* beta = 190 deg: at the end of the drag the scoop curls about its lateral
  axis through a pivot ``closing_pivot`` behind the cutting edge on the blade line (default
  0.16 m: the flange, where the wrist holds the scoop, as cell.T_flange_tip places it), from
  alpha to beta. The pivot stays fixed and the edge sweeps up and forward on a circle through
  the material, ending 10 deg above level with the opening facing up, so the collected
  material is trapped in the bowl. (A pivot at the edge itself, ``closing_pivot=0``, would swing
  the flange below the edge and into the terrain.)
- *Lift height* h = 0.02 m: the closed scoop then rises vertically by h, keeping beta.

Key poses (phase of the segment that ends at each pose; ``phase[0]`` is approach)
--------------------------------------------------------------------------------
0. approach: ``approach_height`` straight above the start, already at the attack angle.
1. surface: the cutting edge on the surface at ``(x, y, surface_z)`` (end of approach).
2. penetrate: straight along the blade into the terrain until the edge -- the lowest point of
   the scoop at the attack angle -- is ``depth`` below the surface; at 135 deg this advances
   ``depth`` horizontally along ``u``.
3. drag: level, along ``u``, for ``drag_length`` at depth ``depth``.
4. close: rotation about the lateral axis through the pivot, alpha -> beta; the edge rises by
   ``closing_pivot (sin alpha - sin beta)`` (0.141 m with the defaults).
5. lift: vertical, up by ``lift_height``.

Segments are straight lines with constant orientation, except the closing, a rotation at
constant rate about the fixed pivot axis; :func:`interpolate_segment` reproduces both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scoop_description import CELL
from scoop_description.transforms import interpolate_transform, rot_y, rot_z, rotation_angle, transform
from scoop_planner.errors import PlannerError

__all__ = [
    "ATTACK_ANGLE",
    "CLOSING_ANGLE",
    "DRAG_LENGTH",
    "LIFT_HEIGHT",
    "PHASE_APPROACH",
    "PHASE_CLOSE",
    "PHASE_DRAG",
    "PHASE_LIFT",
    "PHASE_NAMES",
    "PHASE_PENETRATE",
    "PHASE_TO_MEASURE",
    "DenseScoopPath",
    "ScoopPath",
    "ScoopPathError",
    "blade_direction",
    "interpolate_segment",
    "scoop_orientation",
    "scoop_waypoints",
]

# Phase labels: the values of scoop_msgs/msg/ScoopTrajectory PHASE_* (checked by the tests).
PHASE_APPROACH = 0
PHASE_PENETRATE = 1
PHASE_DRAG = 2
PHASE_CLOSE = 3
PHASE_LIFT = 4
PHASE_TO_MEASURE = 5
PHASE_NAMES = {
    PHASE_APPROACH: "approach",
    PHASE_PENETRATE: "penetrate",
    PHASE_DRAG: "drag",
    PHASE_CLOSE: "close",
    PHASE_LIFT: "lift",
    PHASE_TO_MEASURE: "to_measure",
}

# The paper's fixed scoop parameters.
ATTACK_ANGLE = math.radians(135.0)
CLOSING_ANGLE = math.radians(190.0)
DRAG_LENGTH = 0.06
LIFT_HEIGHT = 0.02
APPROACH_HEIGHT = 0.05
CLOSING_PIVOT = CELL.T_flange_tip[2]  # m behind the cutting edge: the flange (cell.T_flange_tip)


class ScoopPathError(PlannerError):
    """Scoop parameters outside their valid ranges (the message gives the range)."""


def blade_direction(yaw: float, theta: float) -> np.ndarray:
    """Unit blade direction (3,) (tool x) in the tray frame for drag ``yaw`` and blade angle ``theta``."""
    u = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    return -math.cos(theta) * u - math.sin(theta) * np.array([0.0, 0.0, 1.0])


def interpolate_segment(T_a: np.ndarray, T_b: np.ndarray, t: np.ndarray, pivot: float = 0.0) -> np.ndarray:
    """Poses (N, 4, 4) from ``T_a`` to ``T_b`` (4, 4) at fractions ``t`` (N,), rotating about a point
    ``pivot`` m behind the cutting edge along the blade (tool -x); pivot 0 = about the edge.

    The pivot point moves on a straight line (it is fixed for the closing) while the
    orientation follows the rotation geodesic at a constant rate.
    """
    offset = np.eye(4)
    offset[0, 3] = -pivot
    back = np.eye(4)
    back[0, 3] = pivot
    return interpolate_transform(T_a @ offset, T_b @ offset, t) @ back


def scoop_orientation(yaw: float, theta: float) -> np.ndarray:
    """``R_tray_tip`` (3, 3) for drag ``yaw`` and blade angle ``theta`` (rad): Rz(yaw) Ry(pi - theta)."""
    return rot_z(yaw) @ rot_y(math.pi - theta)


@dataclass(frozen=True)
class DenseScoopPath:
    """A densely sampled scoop path.

    Attributes:
        T_tray_tip: (N, 4, 4) tool poses in the tray frame.
        phase: (N,) uint8 phase of the segment each sample belongs to (sample 0: approach).
        key_index: (K,) index into the N samples of each key pose.
        s: (N,) cumulative path length of the cutting edge, m.
    """

    T_tray_tip: np.ndarray
    phase: np.ndarray
    key_index: np.ndarray
    s: np.ndarray


@dataclass(frozen=True)
class ScoopPath:
    """Key poses of one scoop.

    Attributes:
        T_tray_tip: (K, 4, 4) key poses of ``scoop_tip`` in the tray frame (K = 6, see module doc).
        phase: (K,) uint8 phase of the segment that ends at each key pose.
        blade_angle: (K,) blade angle theta (rad) at each key pose (module doc).
        pivot: (K,) for the segment that ends at each key pose, the distance (m) behind the
            cutting edge of the point it rotates about (0 where the segment does not rotate).
    """

    T_tray_tip: np.ndarray
    phase: np.ndarray
    blade_angle: np.ndarray
    pivot: np.ndarray

    def sample(self, ds: float = 0.005, dtheta: float = math.radians(2.0)) -> DenseScoopPath:
        """Dense poses along the path, at most ``ds`` (m) and ``dtheta`` (rad) apart.

        Each segment between key poses is interpolated by :func:`interpolate_segment` (for the
        closing, a rotation about the fixed pivot axis, so ``ds`` bounds the edge's chord). Key
        poses are included exactly, each once.
        """
        if not (ds > 0.0 and dtheta > 0.0):
            raise ScoopPathError(f"sample spacing must be positive, got ds={ds} m, dtheta={dtheta} rad")
        poses = [self.T_tray_tip[0][None]]
        phases = [np.array([self.phase[0]], dtype=np.uint8)]
        key_index = [0]
        count = 1
        for k in range(1, len(self.T_tray_tip)):
            T_a, T_b = self.T_tray_tip[k - 1], self.T_tray_tip[k]
            ang = rotation_angle(T_a[:3, :3], T_b[:3, :3])
            # The edge's path length: a chord for translations, an arc about the pivot for the closing.
            dist = max(float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3])), float(self.pivot[k]) * ang)
            n = max(1, math.ceil(dist / ds - 1e-9), math.ceil(ang / dtheta - 1e-9))
            seg = interpolate_segment(T_a, T_b, np.arange(1, n + 1) / n, float(self.pivot[k]))
            seg[-1] = T_b
            poses.append(seg)
            phases.append(np.full(n, self.phase[k], dtype=np.uint8))
            count += n
            key_index.append(count - 1)
        T = np.concatenate(poses)
        steps = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(steps)])
        return DenseScoopPath(T, np.concatenate(phases), np.asarray(key_index), s)


def scoop_waypoints(
    x: float,
    y: float,
    yaw: float,
    depth: float,
    surface_z: float,
    *,
    attack_angle: float = ATTACK_ANGLE,
    drag_length: float = DRAG_LENGTH,
    closing_angle: float = CLOSING_ANGLE,
    lift_height: float = LIFT_HEIGHT,
    approach_height: float = APPROACH_HEIGHT,
    closing_pivot: float = CLOSING_PIVOT,
) -> ScoopPath:
    """Key poses of the paper's scoop for one action (tray frame; see the module doc).

    Args:
        x, y: scoop start on the terrain (m, tray frame): where the cutting edge meets the surface.
        yaw: drag direction about the tray z axis (rad, 0 = +x).
        depth: penetration depth of the cutting edge below ``surface_z`` (m, > 0).
        surface_z: terrain height at (x, y) in the tray frame (m).
        attack_angle: blade angle during penetration and drag (rad, in (90, 180) deg).
        drag_length: level drag at depth (m, >= 0).
        closing_angle: blade angle after closing (rad, in [attack_angle, 270) deg).
        lift_height: vertical lift after the closing (m, >= 0).
        approach_height: height above the start of the approach pose (m, > 0).
        closing_pivot: distance behind the edge of the closing's rotation axis (m, >= 0).

    Returns:
        ScoopPath with 6 key poses: approach, surface, penetrate, drag, close, lift.

    Raises:
        ScoopPathError: a non-finite argument or one outside its range.
    """
    args = {
        "x": x,
        "y": y,
        "yaw": yaw,
        "depth": depth,
        "surface_z": surface_z,
        "attack_angle": attack_angle,
        "drag_length": drag_length,
        "closing_angle": closing_angle,
        "lift_height": lift_height,
        "approach_height": approach_height,
        "closing_pivot": closing_pivot,
    }
    bad = [k for k, v in args.items() if not math.isfinite(float(v))]
    if bad:
        raise ScoopPathError(f"scoop parameters must be finite numbers; not finite: {', '.join(bad)}")
    if depth <= 0.0:
        raise ScoopPathError(f"depth must be > 0 m, got {depth}")
    if not math.radians(90.0) < attack_angle < math.pi:
        raise ScoopPathError(
            f"attack_angle must be in (90, 180) deg so that the blade points into the terrain, "
            f"got {math.degrees(attack_angle):.3f} deg"
        )
    if not attack_angle <= closing_angle < math.radians(270.0):
        raise ScoopPathError(
            f"closing_angle must be in [attack_angle, 270) deg = [{math.degrees(attack_angle):.3f}, 270), "
            f"got {math.degrees(closing_angle):.3f} deg"
        )
    if drag_length < 0.0 or lift_height < 0.0 or closing_pivot < 0.0 or approach_height <= 0.0:
        raise ScoopPathError(
            f"drag_length, lift_height and closing_pivot must be >= 0 m and approach_height > 0 m; got "
            f"{drag_length}, {lift_height}, {closing_pivot}, {approach_height}"
        )
    u = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    ez = np.array([0.0, 0.0, 1.0])
    p_surface = np.array([x, y, surface_z], dtype=float)
    b_attack = blade_direction(yaw, attack_angle)
    p_deep = p_surface + (depth / math.sin(attack_angle)) * b_attack
    p_drag = p_deep + drag_length * u
    p_pivot = p_drag - closing_pivot * b_attack
    p_closed = p_pivot + closing_pivot * blade_direction(yaw, closing_angle)
    p_lift = p_closed + lift_height * ez
    R_attack = scoop_orientation(yaw, attack_angle)
    R_closed = scoop_orientation(yaw, closing_angle)
    T = np.stack(
        [
            transform(R_attack, p_surface + approach_height * ez),
            transform(R_attack, p_surface),
            transform(R_attack, p_deep),
            transform(R_attack, p_drag),
            transform(R_closed, p_closed),
            transform(R_closed, p_lift),
        ]
    )
    phase = np.array(
        [PHASE_APPROACH, PHASE_APPROACH, PHASE_PENETRATE, PHASE_DRAG, PHASE_CLOSE, PHASE_LIFT], dtype=np.uint8
    )
    theta = np.array([attack_angle] * 4 + [closing_angle] * 2)
    pivot = np.array([0.0, 0.0, 0.0, 0.0, closing_pivot, 0.0])
    return ScoopPath(T, phase, theta, pivot)
