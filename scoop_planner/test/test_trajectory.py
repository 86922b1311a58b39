"""Scoop trajectory planning: limits hold on the sampled trajectory, the path has the scoop's geometry,
and failures carry the right codes."""

from __future__ import annotations

import dataclasses
import math
import threading

import numpy as np
import pytest

from scoop_description.transforms import matrix_from_pose, pose7_from_matrix
from scoop_planner import trajectory as tj
from scoop_planner.cell_geometry import CellGeometry
from scoop_planner.path_timing import JointLimits, JointMove

PLANNER = tj.ScoopTrajectoryPlanner()
HOME = PLANNER.measure_pose_joints()  # the preferred branch: shoulder at -1.15 rad, elbow q3 < 0
# The measuring pose on the other branch, where the simulator's arm starts (shoulder at +1.2 rad, q3 > 0).
HOME_B = PLANNER.measure_pose_joints(np.array([math.pi / 2, -1.2, 1.6, -1.97, -math.pi / 2, 0.0]))
ACTIONS = [  # x, y, yaw, depth, surface_z
    (0.0, 0.0, 0.0, 0.05, 0.10),
    (0.15, 0.08, math.pi / 2, 0.08, 0.12),
    (-0.12, -0.06, -3 * math.pi / 4, 0.03, 0.08),
]
STARTS = {ACTIONS[0]: HOME, ACTIONS[1]: HOME_B, ACTIONS[2]: HOME}  # each action on a branch that scoops it


@pytest.fixture(scope="module", params=ACTIONS, ids=["center", "yaw90-deep", "yaw-135-shallow"])
def planned(request: pytest.FixtureRequest) -> tuple[tuple, tj.PlannedTrajectory]:
    return request.param, PLANNER.plan(*request.param, STARTS[request.param])


def _branch(q: np.ndarray) -> tuple:
    """The IK branch of joints q: shoulder facing (q1 within pi/2 of HOME's), elbow sign, wrist sign."""
    d1 = abs((q[0] - HOME[0] + math.pi) % (2 * math.pi) - math.pi)
    return (bool(d1 < math.pi / 2), bool(q[2] > 0), bool(math.sin(q[4]) > 0))


def test_plans_stay_on_the_start_branch_low_and_clear_of_singularities(planned: tuple) -> None:
    """The driver streams tool poses to a Cartesian controller, which cannot change IK branch."""
    action, tr = planned
    q = tr.joint_positions
    assert {_branch(qi) for qi in q} == {_branch(STARTS[action])}
    m = PLANNER.config.singularity_margin
    assert np.min(np.abs(np.sin(q[:, 2]))) >= m - 1e-9 and np.min(np.abs(np.sin(q[:, 4]))) >= m - 1e-9
    z = (PLANNER.config.cell.T_tray_base @ tr.T_base_tip)[:, 2, 3]
    assert z.max() <= PLANNER.config.max_transfer_height


def test_an_action_only_the_other_branch_scoops_fails_instead_of_flipping_the_arm() -> None:
    # yaw 90 deg at (0.15, 0.08) collides on HOME's branch; the other branches need a flip.
    code, _ = _code(PLANNER, *ACTIONS[1], HOME)
    assert code in (tj.COLLISION, tj.DISCONTINUOUS)
    # The straight joint move between the two branches' measuring-pose joints passes the elbow
    # singularity and swings the scoop up high: refused, with a sentence.
    problem = PLANNER.free_move_problem(JointMove(HOME, HOME_B, PLANNER.config.joint_limits))
    assert problem is not None and problem[0] == tj.DISCONTINUOUS and "singularity" in problem[1]
    assert PLANNER.free_move_problem(JointMove(HOME, HOME + 0.05, PLANNER.config.joint_limits)) is None


def test_the_quick_screen_never_rejects_a_plannable_action() -> None:
    rng = np.random.default_rng(3)
    rejected = 0
    for start in (HOME, HOME_B):
        for _ in range(12):
            x, y = rng.uniform(-0.2, 0.2), rng.uniform(-0.11, 0.11)
            action = (x, y, rng.integers(8) * math.pi / 4, rng.choice([0.03, 0.05, 0.08]), 0.1)
            verdict = PLANNER.screen(*action, start)
            try:
                PLANNER.plan(*action, start)
            except tj.TrajectoryError:
                rejected += verdict is not None
                continue
            assert verdict is None, (action, verdict)
    assert rejected > 0  # it does reject
    verdict = PLANNER.screen(*ACTIONS[1], HOME)  # scoopable only on the other branch
    assert verdict is not None and verdict.code in (tj.COLLISION, tj.DISCONTINUOUS)


def test_plan_first_skips_what_cannot_be_scooped_and_plans_the_first_that_can() -> None:
    far = (0.44, 0.29, 0.0, 0.05, 0.10)  # the tray's corner, out of the arm's reach
    ranked = [far, ACTIONS[1], ACTIONS[0], ACTIONS[2]]  # ACTIONS[1] fails on HOME's branch
    found = PLANNER.plan_first(ranked, HOME)
    assert found.index == 2 and found.trajectory is not None
    assert len(found.failures) == 2 and all(c != tj.SUCCESS for c in found.failures)
    direct = PLANNER.plan(*ACTIONS[0], HOME)
    assert np.allclose(found.trajectory.joint_positions, direct.joint_positions)  # the same plan as ~/plan
    # max_plans bounds the full plans, not the quick screens
    limited = PLANNER.plan_first([ACTIONS[1], ACTIONS[1], ACTIONS[0]], HOME, max_plans=1)
    assert limited.planned <= 1
    assert PLANNER.plan_first([], HOME).index == -1


class _SetAfter(threading.Event):
    """A stop event that reads as set from its ``n``-th check on (a shutdown mid-search)."""

    def __init__(self, n: int) -> None:
        super().__init__()
        self.n = n

    def is_set(self) -> bool:
        self.n -= 1
        return self.n < 0 or super().is_set()


def test_plan_first_stops_before_the_next_action_once_its_stop_event_is_set() -> None:
    far = (0.44, 0.29, 0.0, 0.05, 0.10)
    ranked = [far, ACTIONS[1], ACTIONS[0]]  # ACTIONS[0] would plan
    found = PLANNER.plan_first(ranked, HOME, stop=_SetAfter(2))
    assert found.stopped and found.index == -1 and found.trajectory is None
    assert len(found.failures) == 2 and found.planned <= 1  # the two before it, not ACTIONS[0]
    already = threading.Event()
    already.set()
    assert PLANNER.plan_first(ranked, HOME, stop=already) == tj.FirstFeasible(-1, None, [], 0, stopped=True)
    assert not PLANNER.plan_first(ranked, HOME, stop=threading.Event()).stopped


def test_error_codes_match_the_service() -> None:
    srv = pytest.importorskip("scoop_msgs.srv")
    r = srv.PlanScoopTrajectory.Response
    assert (r.SUCCESS, r.UNREACHABLE, r.JOINT_LIMIT, r.COLLISION, r.INVALID_REQUEST, r.DISCONTINUOUS) == (
        tj.SUCCESS,
        tj.UNREACHABLE,
        tj.JOINT_LIMIT,
        tj.COLLISION,
        tj.INVALID_REQUEST,
        tj.DISCONTINUOUS,
    )


def _code(planner: tj.ScoopTrajectoryPlanner, *args: object) -> tuple[int, str]:
    with pytest.raises(tj.TrajectoryError) as info:
        planner.plan(*args)
    return info.value.code, str(info.value)


def test_unreachable_when_the_arm_is_too_far() -> None:
    far = CellGeometry(T_tray_base=matrix_from_pose([0.0, -1.4, 0.3, 0.0, 0.0, 0.0]))
    planner = tj.ScoopTrajectoryPlanner(tj.PlannerConfig(cell=far))
    code, msg = _code(planner, 0.0, 0.2, 0.0, 0.05, 0.1, HOME)
    assert code == tj.UNREACHABLE and "no inverse-kinematics solution" in msg


def test_joint_limit_when_limits_exclude_every_solution() -> None:
    narrow = tj.PlannerConfig(joint_lower=HOME - 0.05, joint_upper=HOME + 0.05)
    code, msg = _code(tj.ScoopTrajectoryPlanner(narrow), 0.0, 0.0, 0.0, 0.05, 0.1, HOME)
    assert code == tj.JOINT_LIMIT and "joint limits" in msg


def test_collision_when_the_scoop_would_hit_the_floor_or_a_wall() -> None:
    code, msg = _code(PLANNER, 0.0, 0.0, 0.0, 0.08, 0.04, HOME)  # 8 cm deep in 4 cm of terrain
    assert code == tj.COLLISION and "floor" in msg
    code, msg = _code(PLANNER, 0.43, 0.0, 0.0, 0.05, 0.1, HOME)  # dragging into the +x wall
    assert code == tj.COLLISION and "wall" in msg


def test_discontinuous_when_joint_steps_are_capped_below_the_path_resolution() -> None:
    strict = tj.ScoopTrajectoryPlanner(tj.PlannerConfig(max_joint_step=1e-4))
    code, msg = _code(strict, 0.0, 0.0, 0.0, 0.05, 0.1, HOME)
    assert code == tj.DISCONTINUOUS and "jumps" in msg


@pytest.mark.parametrize(
    ("args", "phrase"),
    [
        ((0.0, 0.0, 0.0, 0.2, 0.1, HOME), "depth must be in"),
        ((0.0, 0.0, float("nan"), 0.05, 0.1, HOME), "finite"),
        ((0.6, 0.0, 0.0, 0.05, 0.1, HOME), "in the tray"),
        ((0.0, 0.0, 0.0, 0.05, 0.1, HOME[:5]), "6 finite joint angles"),
        ((0.0, 0.0, 0.0, 0.05, 0.5, HOME), "surface_z"),
        ((0.0, 0.0, 0.0, 0.05, 0.1, HOME + np.array([0, 0, 9, 0, 0, 0])), "outside the joint limits"),
    ],
)
def test_invalid_requests(args: tuple, phrase: str) -> None:
    code, msg = _code(PLANNER, *args)
    assert code == tj.INVALID_REQUEST and phrase in msg


def test_slower_limits_give_a_slower_trajectory() -> None:
    slow = tj.ScoopTrajectoryPlanner(
        dataclasses.replace(
            PLANNER.config, joint_limits=JointLimits(np.full(6, 0.5), np.full(6, 1.0), np.full(6, 5.0))
        )
    )
    fast_tr = PLANNER.plan(*ACTIONS[0], HOME)
    slow_tr = slow.plan(*ACTIONS[0], HOME)
    assert slow_tr.duration > fast_tr.duration
    assert np.max(np.abs(slow_tr.joint_velocities)) <= 0.5 * (1 + 1e-6)
    assert pose7_from_matrix(slow_tr.T_base_tip[-1]) == pytest.approx(
        pose7_from_matrix(fast_tr.T_base_tip[-1])
    )


def test_timing_rejects_non_finite_joints_with_a_timing_error():
    """ruckig's own input error surfaces as the planner's TimingError, which plan() maps to a code."""
    import numpy as np
    import pytest

    from scoop_planner.path_timing import JointLimits, JointMove, TimingError

    with pytest.raises(TimingError, match="ruckig"):
        JointMove(np.zeros(6), np.array([np.nan, 0, 0, 0, 0, 0]), JointLimits())
