"""Plan one scoop on the UR5e: approach, the paper's scoop motion, then the measuring pose.

Pure numpy (no ROS); the node ``trajectory_node`` wraps :class:`ScoopTrajectoryPlanner`.

The plan, in the order the arm executes it (phases are ScoopTrajectory's PHASE_* values):

1. APPROACH, free move: a straight joint-space line from the start joints to the pre-approach
   pose, ``clearance`` above the tray walls straight over the scoop start (skipped when the
   approach pose itself is that high), timed by ruckig (6-DoF, phase-synchronised). It must
   stay on the start joints' IK branch (clear of the elbow and wrist singularities), below
   ``max_transfer_height`` and clear of the tray (:meth:`ScoopTrajectoryPlanner.free_move_problem`):
   the driver streams tool poses to a Cartesian compliance controller, which cannot follow a
   change of branch (in the simulator such moves lagged 0.3-0.6 m behind and rose to z 1.5 m).
2. APPROACH, Cartesian: straight down through the approach pose onto the surface contact
   (``approach_speed``), ending at rest there.
3. PENETRATE, DRAG, CLOSE, LIFT: the key poses of :func:`scoop_path.scoop_waypoints`, each
   segment a straight line at ``scoop_speed`` (or, for the closing, a rotation about the pivot
   behind the edge at ``scoop_angular_speed`` and ``closing_edge_speed``).
4. TO_MEASURE, Cartesian: straight up to ``clearance`` above the walls, then a straight line
   (rotation along the geodesic, so the opening stays nearly up and keeps the sample) to the
   measuring pose ``cell.T_tray_measure``.

Every Cartesian segment is sampled densely (``path_ds``, ``path_dtheta``), solved by the
analytic IK with the solution nearest the previous sample (continuity), checked for joint
jumps (``max_joint_step``) and for collisions with the tray (:mod:`tray_collision`), then timed
by :class:`path_timing.PathMove` within the joint limits and a Cartesian speed cap. Each
segment starts and ends at rest. The IK branch of the whole Cartesian part is chosen by
trying each solution of the pre-approach pose, the one nearest ``branch_reference`` (elbow up,
wrist down, facing the tray) first; in practice only the start joints' own branch passes the
free-move check, so an action the arm cannot scoop on its current branch fails to plan (the
mission then takes the next best).

The result is sampled every ``sample_period`` s: times, joint positions (and their
derivatives) and the scoop_tip poses in base_link obtained from the joints by FK, so poses
and joints agree exactly.
"""

from __future__ import annotations

import itertools
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from scoop_description.transforms import pose7_from_matrix, rotation_angle
from scoop_planner import scoop_path as sp
from scoop_planner.cell_geometry import CellGeometry
from scoop_planner.codes import PlanCode
from scoop_planner.errors import PlannerError
from scoop_planner.path_timing import JointLimits, JointMove, PathMove, TimingError
from scoop_planner.tray_collision import TrayCollisionModel
from scoop_planner.ur5e_kinematics import DEFAULT_LOWER, DEFAULT_UPPER, JOINT_NAMES, UR5eKinematics

__all__ = [
    "COLLISION",
    "DISCONTINUOUS",
    "HOME_REFERENCE",
    "INVALID_REQUEST",
    "JOINT_LIMIT",
    "SUCCESS",
    "UNREACHABLE",
    "FirstFeasible",
    "PlannedTrajectory",
    "PlannerConfig",
    "ScoopTrajectoryPlanner",
    "TrajectoryError",
]

# PlanScoopTrajectory.srv error codes (scoop_planner.codes reads them from the service).
SUCCESS = PlanCode.SUCCESS
UNREACHABLE = PlanCode.UNREACHABLE
JOINT_LIMIT = PlanCode.JOINT_LIMIT
COLLISION = PlanCode.COLLISION
INVALID_REQUEST = PlanCode.INVALID_REQUEST
DISCONTINUOUS = PlanCode.DISCONTINUOUS
CODE_NAMES = {int(code): code.name for code in PlanCode}


# The arm's rest configuration at the measuring pose (elbow up, wrist turned toward the tray):
# every plan prefers the IK branch of this configuration (:meth:`branch_mismatch`), so scoops
# start, run and end on one branch and their free moves stay short, and
# :meth:`ScoopTrajectoryPlanner.measure_pose_joints` picks the measuring-pose joints on it.
# (Measured with bench_trajectory on 60 grid actions: this branch plans 56 of them with a median
# duration of 8.9 s; the "shoulder facing the tray, wrist down" branch (pi/2, -1.3, 1.7, -1.9,
# -pi/2, 0) only 53, median 9.6 s, its closing turns pass the wrist singularity for some yaws.)
BRANCH_REFERENCE = (-1.15, -1.96, -2.32, -2.0, 0.42, -1.57)
HOME_REFERENCE = BRANCH_REFERENCE


class TrajectoryError(PlannerError):
    """Planning failed; ``code`` is one of the PlanScoopTrajectory error codes."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class PlannerConfig:
    """Everything the planner needs. Speeds in m/s and rad/s, lengths in m, angles in rad."""

    cell: CellGeometry = field(default_factory=CellGeometry)
    joint_limits: JointLimits = field(default_factory=JointLimits)
    branch_reference: tuple[float, ...] = BRANCH_REFERENCE  # rad (6,), the preferred IK branch
    joint_lower: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_LOWER))
    joint_upper: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_UPPER))
    scoop_speed: float = 0.1  # cutting edge in the terrain (penetrate, drag, lift)
    scoop_angular_speed: float = 1.0  # the closing turn
    closing_edge_speed: float = 0.15  # cutting edge on the closing turn (about the flange)
    approach_speed: float = 0.25  # the straight descent onto the surface
    transfer_speed: float = 0.5  # Cartesian moves above the terrain
    transfer_angular_speed: float = 1.5
    clearance: float = 0.05  # above the tray walls for transfers
    max_transfer_tilt: float = math.radians(
        35.0
    )  # of the opening from vertical, on the joint move to measure
    path_ds: float = 0.005
    path_dtheta: float = math.radians(2.0)
    max_joint_step: float = 0.15  # largest joint change between dense path samples
    singularity_margin: float = 0.1  # least |sin q5| (wrist) and |sin q3| (elbow) on Cartesian paths
    # Free joint moves: scoop_tip stays below this height (tray frame, m; or below the move's own
    # start/end if higher) and the move keeps the wrist and elbow clear of their singularities, so
    # it never changes IK branch: a Cartesian compliance controller, which only sees the tool
    # poses, cannot follow a change of branch (it would pass a singularity with the arm stretched).
    max_transfer_height: float = 1.0
    joint_move_check_step: float = 0.02  # collision-check spacing along free joint moves
    sample_period: float = 0.01
    depth_range: tuple[float, float] = (0.03, 0.08)
    attack_angle: float = sp.ATTACK_ANGLE
    drag_length: float = sp.DRAG_LENGTH
    closing_angle: float = sp.CLOSING_ANGLE
    lift_height: float = sp.LIFT_HEIGHT
    approach_height: float = sp.APPROACH_HEIGHT
    wall_thickness: float = 0.02
    collision_margin: float = 0.005

    def __post_init__(self) -> None:
        positive = {
            "scoop_speed": self.scoop_speed,
            "scoop_angular_speed": self.scoop_angular_speed,
            "closing_edge_speed": self.closing_edge_speed,
            "approach_speed": self.approach_speed,
            "transfer_speed": self.transfer_speed,
            "transfer_angular_speed": self.transfer_angular_speed,
            "path_ds": self.path_ds,
            "path_dtheta": self.path_dtheta,
            "max_joint_step": self.max_joint_step,
            "joint_move_check_step": self.joint_move_check_step,
            "sample_period": self.sample_period,
            "max_transfer_height": self.max_transfer_height,
        }
        bad = [k for k, v in positive.items() if not (math.isfinite(v) and v > 0.0)]
        if bad:
            raise PlannerError(f"planner settings must be positive and finite: {', '.join(bad)}")
        lo, hi = self.depth_range
        if not 0.0 < lo <= hi:
            raise PlannerError(f"depth_range must satisfy 0 < min <= max, got {self.depth_range}")


@dataclass(frozen=True)
class PlannedTrajectory:
    """A timed scoop, T samples.

    Attributes:
        time_from_start: (T,) s, non-decreasing, starting at 0.
        joint_positions, joint_velocities, joint_accelerations: (T, 6) rad, rad/s, rad/s^2.
        T_base_tip: (T, 4, 4) scoop_tip in base_link (FK of the joint positions).
        phase: (T,) uint8 ScoopTrajectory PHASE_* of each sample.
        joint_names: the 6 UR5e joint names, in the column order.
    """

    time_from_start: np.ndarray
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    joint_accelerations: np.ndarray
    T_base_tip: np.ndarray
    phase: np.ndarray
    joint_names: tuple[str, ...] = JOINT_NAMES

    @property
    def tool_poses(self) -> np.ndarray:
        """(T, 7) rows ``[x, y, z, qx, qy, qz, qw]`` of scoop_tip in base_link."""
        return pose7_from_matrix(self.T_base_tip)

    @property
    def duration(self) -> float:
        return float(self.time_from_start[-1])


@dataclass(frozen=True)
class FirstFeasible:
    """What :meth:`ScoopTrajectoryPlanner.plan_first` found.

    Attributes:
        index: of the planned action in the ranked list; -1 = none planned.
        trajectory: its plan (None when none planned).
        failures: codes (SUCCESS..DISCONTINUOUS) of the actions tried before it, in order.
        planned: full plans made (the last one succeeded when ``index >= 0``).
        stopped: the ``stop`` event ended the search before an action planned.
    """

    index: int
    trajectory: PlannedTrajectory | None
    failures: list[int]
    planned: int
    stopped: bool = False


@dataclass
class _Segment:
    """One Cartesian segment from ``T_a`` to ``T_b`` (base_link), rotating about ``pivot`` m behind the edge."""

    T_a: np.ndarray
    T_b: np.ndarray
    pivot: float
    phase: int
    max_u_velocity: float
    n: int

    def poses(self, u: np.ndarray) -> np.ndarray:
        return sp.interpolate_segment(self.T_a, self.T_b, np.atleast_1d(u), self.pivot)


class ScoopTrajectoryPlanner:
    """Plans scoops for one cell; reuse one instance (it holds the kinematics and collision model)."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        c = self.config
        self.kinematics = UR5eKinematics(
            T_flange_tool=c.cell.T_flange_tip, lower=c.joint_lower, upper=c.joint_upper
        )
        self.collision = TrayCollisionModel(
            tray_size=c.cell.tray_size,
            wall_thickness=c.wall_thickness,
            scoop_box_min=np.array([-0.12, -c.cell.scoop_width / 2.0, 0.0]),
            scoop_box_max=np.array([0.0, c.cell.scoop_width / 2.0, 0.04]),
            flange_in_tip=np.linalg.inv(c.cell.T_flange_tip)[:3, 3],
            margin=c.collision_margin,
        )
        self._T_base_tray = c.cell.T_base_tray

    # ------------------------------------------------------------------ validation
    def _validate(
        self, x: float, y: float, yaw: float, depth: float, surface_z: float, q0: np.ndarray
    ) -> None:
        c = self.config
        vals = {"x": x, "y": y, "yaw": yaw, "depth": depth, "surface_z": surface_z}
        bad = [k for k, v in vals.items() if not math.isfinite(v)]
        if bad:
            raise TrajectoryError(
                INVALID_REQUEST, f"action values must be finite; not finite: {', '.join(bad)}"
            )
        lo, hi = c.depth_range
        if not lo - 1e-9 <= depth <= hi + 1e-9:
            raise TrajectoryError(INVALID_REQUEST, f"depth must be in [{lo}, {hi}] m, got {depth}")
        hx, hy, h = (float(v) for v in c.cell.tray_size)
        if abs(x) > hx / 2.0 or abs(y) > hy / 2.0:
            raise TrajectoryError(
                INVALID_REQUEST,
                f"scoop start must lie in the tray: |x| <= {hx / 2.0} m and |y| <= {hy / 2.0} m, got ({x}, {y})",
            )
        if not 0.0 <= surface_z <= h:
            raise TrajectoryError(
                INVALID_REQUEST, f"surface_z must be in [0, {h}] m (tray floor to rim), got {surface_z}"
            )
        if q0.shape != (6,) or not np.all(np.isfinite(q0)):
            raise TrajectoryError(
                INVALID_REQUEST,
                f"start_joints must be 6 finite joint angles (rad) in the order {list(JOINT_NAMES)}",
            )
        if not self.kinematics.within_limits(q0):
            raise TrajectoryError(
                INVALID_REQUEST,
                f"start_joints {np.round(q0, 4).tolist()} are outside the joint limits "
                f"[{self.kinematics.lower.tolist()}, {self.kinematics.upper.tolist()}]",
            )

    # ------------------------------------------------------------------ geometry
    def cartesian_segments(
        self, x: float, y: float, yaw: float, depth: float, surface_z: float
    ) -> list[_Segment]:
        """Dense Cartesian segments (base_link) of the plan after the free approach move."""
        c = self.config
        scoop = sp.scoop_waypoints(
            x,
            y,
            yaw,
            depth,
            surface_z,
            attack_angle=c.attack_angle,
            drag_length=c.drag_length,
            closing_angle=c.closing_angle,
            lift_height=c.lift_height,
            approach_height=c.approach_height,
        )
        K = scoop.T_tray_tip
        z_clear = float(c.cell.tray_size[2]) + c.clearance
        fast = (c.transfer_speed, c.transfer_angular_speed)
        slow = (c.scoop_speed, c.scoop_angular_speed)
        # (pose, phase of the segment ending there, speeds, rotation pivot of that segment)
        chain: list[tuple[np.ndarray, int, tuple[float, float], float]] = []
        if K[0, 2, 3] < z_clear:
            pre = K[0].copy()
            pre[2, 3] = z_clear
            chain.append((pre, sp.PHASE_APPROACH, fast, 0.0))
        else:
            chain.append((K[0], sp.PHASE_APPROACH, fast, 0.0))
        # one straight descent through the approach pose onto the surface, ending at rest there
        chain.append((K[1], sp.PHASE_APPROACH, (c.approach_speed, c.transfer_angular_speed), 0.0))
        for k in range(2, 6):
            pivot = float(scoop.pivot[k])
            speeds = slow
            if pivot > 0.0:  # the closing turn: the edge moves pivot * omega
                speeds = (c.closing_edge_speed, c.scoop_angular_speed)
            chain.append((K[k], int(scoop.phase[k]), speeds, pivot))
        z_rise = max(z_clear, float(c.cell.T_tray_measure[2, 3]))
        if K[5, 2, 3] < z_rise:
            rise = K[5].copy()
            rise[2, 3] = z_rise
            chain.append((rise, sp.PHASE_TO_MEASURE, fast, 0.0))
        chain.append((c.cell.T_tray_measure, sp.PHASE_TO_MEASURE, fast, 0.0))
        segments = []
        for (T_a, _, _, _), (T_b, phase, (v, w), pivot) in itertools.pairwise(chain):
            ang = rotation_angle(T_a[:3, :3], T_b[:3, :3])
            dist = max(float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3])), pivot * ang)
            if dist < 1e-9 and ang < 1e-9:
                continue
            n = max(4, math.ceil(dist / c.path_ds), math.ceil(ang / c.path_dtheta))
            cap = min(v / dist if dist > 1e-9 else math.inf, w / ang if ang > 1e-9 else math.inf)
            B = self._T_base_tray
            segments.append(_Segment(B @ T_a, B @ T_b, pivot, phase, cap, n))
        return segments

    # ------------------------------------------------------------------ checks
    def _collision(self, q: np.ndarray) -> str | None:
        frames = self.config.cell.T_tray_base @ self.kinematics.joint_frames(q)
        return self.collision.first_collision(frames[6] @ self.config.cell.T_flange_tip, frames)

    def _near_singularity(self, q: np.ndarray) -> str | None:
        m = self.config.singularity_margin
        if abs(math.sin(q[4])) < m:
            return (
                f"the path comes within |sin q5| = {abs(math.sin(q[4])):.3f} < {m} of the wrist singularity"
            )
        if abs(math.sin(q[2])) < m:
            return (
                f"the path comes within |sin q3| = {abs(math.sin(q[2])):.3f} < {m} of the elbow singularity"
            )
        return None

    def _fail(self, code: int, message: str, progress: int) -> TrajectoryError:
        err = TrajectoryError(code, message)
        err.progress = progress  # type: ignore[attr-defined]
        return err

    def _where(self, seg: _Segment, T_base_tip: np.ndarray) -> str:
        p = (self.config.cell.T_tray_base @ T_base_tip)[:3, 3]
        return f"{sp.PHASE_NAMES[seg.phase]} pose at {np.round(p, 4).tolist()} (tray frame)"

    def _solve_segments(
        self, segments: list[_Segment], q_first: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """IK with continuity and collision checks along every segment, from ``q_first``.

        Intervals whose joint step exceeds ``max_joint_step`` are bisected (up to 4 times)
        before the path is declared discontinuous.

        Returns:
            For each segment, its knots: path parameters u (m,) and joint positions (m, 6).

        Raises:
            TrajectoryError: with the number of poses solved before the failure as ``progress``.
        """
        k = self.kinematics
        max_step = self.config.max_joint_step
        out: list[tuple[np.ndarray, np.ndarray]] = []
        solved = 0

        def advance(
            seg: _Segment, u_a: float, q_a: np.ndarray, u_b: float, depth: int, us: list, qs: list
        ) -> np.ndarray:
            nonlocal solved
            T = seg.poses(u_b)[0]
            q, n_sol = k.ik_nearest(T, q_a)
            if q is None:
                where = self._where(seg, T)
                if n_sol == 0:
                    raise self._fail(UNREACHABLE, f"no inverse-kinematics solution for the {where}", solved)
                raise self._fail(
                    JOINT_LIMIT,
                    f"all {n_sol} inverse-kinematics solutions of the {where} leave the joint limits",
                    solved,
                )
            step = float(np.max(np.abs(q - q_a)))
            if step > max_step:
                if depth >= 4:
                    raise self._fail(
                        DISCONTINUOUS,
                        f"the joint path jumps {step:.3f} rad (> max_joint_step {max_step}) at the "
                        f"{self._where(seg, T)}: a singularity or a change of IK branch",
                        solved,
                    )
                u_m = 0.5 * (u_a + u_b)
                q_m = advance(seg, u_a, q_a, u_m, depth + 1, us, qs)
                return advance(seg, u_m, q_m, u_b, depth + 1, us, qs)
            near = self._near_singularity(q)
            if near is not None:
                raise self._fail(DISCONTINUOUS, f"{near} at the {self._where(seg, T)}", solved)
            hit = self._collision(q)
            if hit is not None:
                raise self._fail(COLLISION, f"{hit} at the {self._where(seg, T)}", solved)
            us.append(u_b)
            qs.append(q)
            solved += 1
            return q

        q_prev = q_first
        for seg in segments:
            us, qs = [0.0], [q_prev]
            grid = np.linspace(0.0, 1.0, seg.n + 1)
            for u_a, u_b in itertools.pairwise(grid):
                q_prev = advance(seg, float(u_a), q_prev, float(u_b), 0, us, qs)
            out.append((np.array(us), np.array(qs)))
        return out

    def free_move_problem(self, move: JointMove) -> tuple[int, str] | None:
        """Why the straight joint move cannot be streamed to the compliance controller, or None.

        Checked along the line every ``joint_move_check_step``: collisions with the tray
        (COLLISION), scoop_tip above ``max_transfer_height`` or above the move's own ends when
        they are higher (UNREACHABLE), and |sin q3| (elbow) or |sin q5| (wrist) dropping below
        ``singularity_margin`` or below the ends' own values (DISCONTINUOUS): such a move changes
        IK branch or passes a singularity, which a controller that tracks only the tool pose
        cannot reproduce.

        Returns:
            (PlanScoopTrajectory error code, sentence) or None when the move is usable.
        """
        c = self.config
        pts = move.path_points(c.joint_move_check_step)
        for j, name in ((2, "elbow (q3)"), (4, "wrist (q5)")):
            s = np.abs(np.sin(pts[:, j]))
            floor = min(c.singularity_margin, float(s[0]), float(s[-1])) - 1e-9
            if float(s.min()) < floor:
                return DISCONTINUOUS, (
                    f"the joint move passes the {name} singularity (|sin| {float(s.min()):.3f}): "
                    "it changes IK branch, which the Cartesian controller cannot follow"
                )
        frames = [c.cell.T_tray_base @ self.kinematics.joint_frames(q) for q in pts]
        tips = [f[6] @ c.cell.T_flange_tip for f in frames]
        z = np.array([t[2, 3] for t in tips])
        z_max = max(c.max_transfer_height, float(z[0]), float(z[-1])) + 1e-6
        if float(z.max()) > z_max:
            return UNREACHABLE, (
                f"the joint move lifts scoop_tip to {float(z.max()):.2f} m (tray frame), "
                f"above max_transfer_height {c.max_transfer_height:.2f} m"
            )
        for tip, f in zip(tips[1:], frames[1:], strict=True):
            hit = self.collision.first_collision(tip, f)
            if hit is not None:
                return COLLISION, f"{hit} on the joint move"
        return None

    def _check_joint_move(self, move: JointMove) -> None:
        problem = self.free_move_problem(move)
        if problem is not None:
            code, why = problem
            raise self._fail(code, f"{why} from the start joints to the pre-approach pose", -2)

    def _final_transfer(self, seg: _Segment, q_rise: np.ndarray) -> tuple[object, list | None]:
        """The move from the risen scoop to the measuring pose.

        A straight joint-space move when it is collision-free and keeps the opening within
        ``max_transfer_tilt`` of vertical (the sample stays in); otherwise the Cartesian line
        (which can pass near wrist singularities and is then slow or discontinuous).

        Returns:
            (JointMove, None) or (None, knots of the Cartesian segment).
        """
        c = self.config
        q_goal, _ = self.kinematics.ik_nearest(seg.T_b, q_rise)
        if q_goal is not None:
            move = JointMove(q_rise, q_goal, c.joint_limits)
            pts = move.path_points(c.joint_move_check_step)
            z_tip = (c.cell.T_tray_base[:3, :3] @ self.kinematics.fk_many(pts)[:, :3, 2].T)[2]
            if np.all(z_tip >= math.cos(c.max_transfer_tilt)) and self.free_move_problem(move) is None:
                return move, None
        return None, self._solve_segments([seg], q_rise)

    def branch_mismatch(self, q: np.ndarray) -> float:
        """How far joints ``q`` (6,) are from the IK branch of ``branch_reference``.

        The branch is the shoulder's facing (q1, within pi/2 of the reference's), the elbow
        (sign of q3) and the wrist (sign of sin q5); q2, q4 and q6 follow from the pose. Returns
        the number of these that differ (0 to 3) plus the shoulder's wrapped angle to the
        reference's / 10 rad (a tie-break within a branch).
        """
        ref = np.asarray(self.config.branch_reference, dtype=float)
        d1 = abs(float((q[0] - ref[0] + math.pi) % (2.0 * math.pi) - math.pi))
        return (
            float(d1 > math.pi / 2.0)
            + float(np.sign(q[2]) != np.sign(ref[2]))
            + float(np.sign(math.sin(q[4])) != np.sign(math.sin(ref[4])))
            + d1 / 10.0
        )

    def measure_pose_joints(self, q_ref: np.ndarray | None = None) -> np.ndarray:
        """Joints (6,) that put scoop_tip at the measuring pose: the start of every scoop after the first.

        Collision-free and away from singularities; nearest ``q_ref`` when given (e.g. the current
        joints), else on the preferred IK branch (:meth:`branch_mismatch`) nearest HOME_REFERENCE."""
        ref = np.asarray(HOME_REFERENCE if q_ref is None else q_ref, dtype=float)
        T = self._T_base_tray @ self.config.cell.T_tray_measure
        best, best_cost = None, math.inf
        for s in self.kinematics.ik_all(T, q6_free=float(ref[5])):
            q = self.kinematics.lift_to_limits(s, ref)
            if q is None or self._collision(q) is not None or self._near_singularity(q) is not None:
                continue
            branch = round(self.branch_mismatch(q)) * 100.0 if q_ref is None else 0.0
            cost = branch + float(np.max(np.abs(q - ref)))
            if cost < best_cost:
                best, best_cost = q, cost
        if best is None:
            raise TrajectoryError(
                UNREACHABLE, "the measuring pose cell.T_tray_measure has no usable IK solution"
            )
        return best

    # ------------------------------------------------------------------ quick screen
    def screen(
        self, x: float, y: float, yaw: float, depth: float, surface_z: float, start_joints: np.ndarray
    ) -> TrajectoryError | None:
        """A quick necessary check of :meth:`plan` (a few ms instead of ~0.1 s); None = may plan.

        Every accepted plan stays on the start joints' elbow and wrist branch (signs of sin q3 and
        sin q5: free moves and Cartesian paths keep clear of both singularities), so each key
        pose of the scoop (pre-approach, contact, penetration, drag end, closing, lift, rise,
        measuring pose) needs an IK solution on that branch within the joint limits, clear of
        the tray and of the singularities. An action failing that cannot be planned; the
        returned error says which pose failed. Passing it does not guarantee a plan.
        """
        q0 = np.asarray(start_joints, dtype=float).reshape(-1)
        try:
            self._validate(float(x), float(y), float(yaw), float(depth), float(surface_z), q0)
            segments = self.cartesian_segments(x, y, yaw, depth, surface_z)
        except TrajectoryError as exc:
            return exc
        except PlannerError as exc:
            return TrajectoryError(INVALID_REQUEST, str(exc))
        branch = (math.sin(q0[2]) > 0.0, math.sin(q0[4]) > 0.0)
        k = self.kinematics
        poses = [segments[0].T_a, *(seg.T_b for seg in segments)]
        owners = [segments[0], *segments]
        for T, seg in zip(poses, owners, strict=True):
            sols = [
                q for s in k.ik_all(T, q6_free=float(q0[5])) if (q := k.lift_to_limits(s, q0)) is not None
            ]
            if not sols:
                return TrajectoryError(
                    UNREACHABLE, f"no IK solution within the joint limits for the {self._where(seg, T)}"
                )
            same = [q for q in sols if (math.sin(q[2]) > 0.0, math.sin(q[4]) > 0.0) == branch]
            if not same:
                return TrajectoryError(
                    DISCONTINUOUS, f"the {self._where(seg, T)} needs another IK branch than the arm's"
                )
            why = None
            for q in same:
                why = self._near_singularity(q) or self._collision(q)
                if why is None:
                    break
            if why is not None:
                code = DISCONTINUOUS if "singularity" in why else COLLISION
                return TrajectoryError(code, f"{why} at the {self._where(seg, T)} on the arm's IK branch")
        return None

    # ------------------------------------------------------------------ plan
    def plan(
        self, x: float, y: float, yaw: float, depth: float, surface_z: float, start_joints: np.ndarray
    ) -> PlannedTrajectory:
        """Plan the full scoop for an action (tray frame) from ``start_joints`` (6,) rad.

        Raises:
            TrajectoryError: with ``code`` UNREACHABLE, JOINT_LIMIT, COLLISION, DISCONTINUOUS or
                INVALID_REQUEST and a sentence saying where and why.
        """
        q0 = np.asarray(start_joints, dtype=float).reshape(-1)
        self._validate(float(x), float(y), float(yaw), float(depth), float(surface_z), q0)
        try:
            segments = self.cartesian_segments(x, y, yaw, depth, surface_z)
        except PlannerError as exc:
            raise TrajectoryError(INVALID_REQUEST, str(exc)) from exc
        first = segments[0].T_a
        candidates = []
        for s in self.kinematics.ik_all(first, q6_free=float(q0[5])):
            lifted = self.kinematics.lift_to_limits(s, q0)
            if lifted is not None:
                candidates.append(lifted)
        if not candidates:
            n = len(self.kinematics.ik_all(first))
            where = (
                f"pre-approach pose at {np.round((self.config.cell.T_tray_base @ first)[:3, 3], 4).tolist()}"
            )
            if n == 0:
                raise TrajectoryError(
                    UNREACHABLE, f"no inverse-kinematics solution for the {where} (tray frame)"
                )
            raise TrajectoryError(
                JOINT_LIMIT, f"all {n} inverse-kinematics solutions of the {where} leave the joint limits"
            )
        # The preferred branch first, then nearest the start.
        candidates.sort(key=lambda q: (self.branch_mismatch(q), float(np.max(np.abs(q - q0)))))
        best_err: TrajectoryError | None = None
        best_progress = -3
        scoop_segments, final = segments[:-1], segments[-1]
        for q_first in candidates:
            try:
                hit = self._collision(q_first)
                if hit is not None:
                    raise self._fail(COLLISION, f"{hit} at the first pose of the plan", -1)
                move = JointMove(q0, q_first, self.config.joint_limits)
                self._check_joint_move(move)  # first: it rules out the other IK branches cheaply
                knots = self._solve_segments(scoop_segments, q_first)
                final_move, final_knots = self._final_transfer(final, knots[-1][1][-1])
            except TimingError as exc:
                err = TrajectoryError(DISCONTINUOUS, f"time parameterisation failed: {exc}")
                if best_progress < 0:
                    best_err, best_progress = err, 0
                continue
            except TrajectoryError as err:
                progress = getattr(err, "progress", 10**9)
                if progress > best_progress:
                    best_err, best_progress = err, progress
                continue
            pieces: list[tuple[object, int]] = []
            if np.max(np.abs(move.q_goal - move.q_start)) > 1e-9:
                pieces.append((move, sp.PHASE_APPROACH))
            try:
                for seg, (u, q) in zip(
                    scoop_segments + ([final] if final_knots else []),
                    knots + (final_knots or []),
                    strict=True,
                ):
                    pieces.append((PathMove(u, q, self.config.joint_limits, seg.max_u_velocity), seg.phase))
            except TimingError as exc:
                raise TrajectoryError(DISCONTINUOUS, f"time parameterisation failed: {exc}") from exc
            if final_move is not None:
                pieces.append((final_move, sp.PHASE_TO_MEASURE))
            return self._sample(pieces)
        assert best_err is not None
        raise best_err

    def plan_first(
        self,
        actions: Sequence[tuple[float, float, float, float, float]],
        start_joints: np.ndarray,
        max_plans: int = 0,
        stop: threading.Event | None = None,
    ) -> FirstFeasible:
        """Plan the first feasible of ranked actions ``(x, y, yaw, depth, surface_z)`` from ``start_joints``.

        Each action is screened (:meth:`screen`, a few ms) and, if it passes, planned in full
        (:meth:`plan`, ~0.1 s), best first, until one plans or ``max_plans`` (> 0) full plans
        have failed. One call does what a client would otherwise ask action by action. A set
        ``stop`` event ends the search before the next action (``stopped``: a node shutting down
        answers within one plan instead of after the whole list).
        """
        failures: list[int] = []
        planned = 0
        for i, (x, y, yaw, depth, surface_z) in enumerate(actions):
            if max_plans > 0 and planned >= max_plans:
                break
            if stop is not None and stop.is_set():
                return FirstFeasible(-1, None, failures, planned, stopped=True)
            quick = self.screen(x, y, yaw, depth, surface_z, start_joints)
            if quick is not None:
                failures.append(int(quick.code))
                continue
            planned += 1
            try:
                return FirstFeasible(
                    i, self.plan(x, y, yaw, depth, surface_z, start_joints), failures, planned
                )
            except TrajectoryError as exc:
                failures.append(int(exc.code))
        return FirstFeasible(-1, None, failures, planned)

    def _sample(self, pieces: list[tuple[object, int]]) -> PlannedTrajectory:
        """Concatenate the timed pieces and sample them every ``sample_period``."""
        c = self.config
        starts = np.cumsum([0.0] + [p.duration for p, _ in pieces])  # type: ignore[attr-defined]
        total = float(starts[-1])
        t = np.arange(0.0, total, c.sample_period)
        t = np.append(t, total) if total - t[-1] > 1e-9 else t
        idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(pieces) - 1)
        q = np.empty((t.size, 6))
        qd = np.empty((t.size, 6))
        qdd = np.empty((t.size, 6))
        phase = np.empty(t.size, dtype=np.uint8)
        for i, (piece, ph) in enumerate(pieces):
            m = idx == i
            if not m.any():
                continue
            q[m], qd[m], qdd[m] = piece.sample(t[m] - starts[i])  # type: ignore[attr-defined]
            phase[m] = ph
        T = self.kinematics.fk_many(q)
        return PlannedTrajectory(t, q, qd, qdd, T, phase)
