"""What the planner believes as standard messages, converted without a ROS graph: the posterior
maps over the grid, their images, the decision markers, the planned JointTrajectory and tool
path, and the stage times of an outcome."""

from __future__ import annotations

import math

import numpy as np
import pytest
from visualization_msgs.msg import Marker

from scoop_msgs.msg import ScoopTrajectory
from scoop_planner.action_grid import GridSpec, build_grid
from scoop_planner.conversions import (
    attempt_from_outcome,
    attempt_to_outcome,
    decision_markers,
    float_image,
    float_image_values,
    joint_trajectory_from_plan,
    rgb8_image,
    stage_times_from_msg,
    stage_times_to_msg,
    tool_path_from_plan,
)
from scoop_planner.decision import rank_actions
from scoop_planner.mission import STAGES, Action, Attempt, OutcomeCode
from scoop_planner.views import (
    NO_DATA_RGB,
    cell_indices,
    colour_map,
    posterior_maps,
    ramp,
    top_candidates,
)

SPEC = GridSpec(x_count=3, x_step=0.03, y_count=2, y_step=0.02, yaw_count=4, depths=(0.03, 0.08))
GRID = build_grid(SPEC)  # 48 actions over 3 x 2 cells


def _ranking(seed: int = 0, eligible=None):
    rng = np.random.default_rng(seed)
    mean = rng.uniform(1e-5, 5e-5, len(GRID))
    std = rng.uniform(1e-6, 1e-5, len(GRID))
    return rank_actions("codega-ucb", mean=mean, std=std, gamma=2.0, eligible=eligible)


def test_cells_are_laid_out_as_seen_from_above_x_right_y_up():
    col, row = cell_indices(GRID)
    assert set(zip(col.tolist(), row.tolist(), strict=True)) == {(c, r) for c in range(3) for r in range(2)}
    # the most +y actions are in row 0, the most -x in column 0
    assert np.all(row[GRID.y == GRID.y.max()] == 0) and np.all(col[GRID.x == GRID.x.min()] == 0)


def test_each_cell_holds_its_best_action_s_ucb_with_that_action_s_mean_and_std():
    ranking = _ranking()
    maps = posterior_maps(GRID, ranking)
    assert maps.acquisition.shape == maps.mean.shape == maps.std.shape == (2, 3)
    col, row = cell_indices(GRID)
    for r in range(2):
        for c in range(3):
            members = np.flatnonzero((row == r) & (col == c))
            best = members[np.argmax(ranking.acquisition[members])]
            assert maps.acquisition[r, c] == pytest.approx(ranking.acquisition[best], rel=1e-6)
            assert maps.mean[r, c] == pytest.approx(ranking.mean[best], rel=1e-6)
            assert maps.std[r, c] == pytest.approx(ranking.std[best], rel=1e-6)
    np.testing.assert_allclose(maps.x, [-0.03, 0.0, 0.03])
    np.testing.assert_allclose(maps.y, [0.01, -0.01])


def test_cells_without_an_eligible_action_are_nan_and_dark_grey():
    col, row = cell_indices(GRID)
    eligible = ~((row == 1) & (col == 2))
    maps = posterior_maps(GRID, _ranking(eligible=eligible))
    assert math.isnan(maps.acquisition[1, 2]) and np.isfinite(maps.acquisition[0]).all()
    rgb = colour_map(maps.acquisition, cell_px=4)
    assert rgb.shape == (8, 12, 3) and rgb.dtype == np.uint8
    assert tuple(rgb[5, 9]) == NO_DATA_RGB and tuple(rgb[0, 0]) != NO_DATA_RGB


def test_the_ramp_runs_from_dark_to_bright_and_a_constant_map_is_its_middle():
    rgb = ramp(np.linspace(0, 1, 5))
    assert rgb[0].sum() < rgb[2].sum() < rgb[4].sum()
    flat = colour_map(np.full((2, 2), 3.0))
    assert (flat == ramp(np.array(0.5))).all()


def test_images_carry_the_tray_frame_and_raw_values_round_trip():
    maps = posterior_maps(GRID, _ranking())
    stamp = attempt_to_outcome(_attempt(1, 1e-5), "m").header.stamp
    raw = float_image(maps.mean, "tray", stamp)
    assert (raw.header.frame_id, raw.encoding, raw.width, raw.height, raw.step) == ("tray", "32FC1", 3, 2, 12)
    np.testing.assert_array_equal(float_image_values(raw), maps.mean)
    img = rgb8_image(colour_map(maps.mean, 16), "tray", stamp)
    assert (img.encoding, img.width, img.height, img.step, len(img.data)) == (
        "rgb8",
        48,
        32,
        144,
        48 * 32 * 3,
    )


def test_top_candidates_are_best_first_with_distinct_paths():
    ranking = _ranking()
    top = top_candidates(GRID, ranking, 5)
    assert top[0] == ranking.best(0) and len(top) == 5
    paths = {GRID.action(i)[:4] for i in top}
    assert len(paths) == 5  # stiffness twins share a path and are drawn once


def _attempt(n: int, volume: float, stiffness: int = 1) -> Attempt:
    return Attempt(
        attempt=n,
        observation_id=f"obs-{n}",
        action=Action(0.1 * n, -0.05, math.pi / 2, 0.05, stiffness),
        surface_z=0.1,
        policy="codega-ucb",
        predicted_mean=2e-5,
        predicted_std=1e-5,
        acquisition=4e-5,
        rank=0,
        volume=volume,
        threshold_volume=5e-5,
        reached_threshold=volume >= 5e-5,
        error_code=OutcomeCode.SUCCESS,
        stamp_ns=1_500_000_000,
        timings={"observe": 0.5, "patches": 0.1, "execute": 8.0},
    )


def test_decision_markers_show_the_choice_the_candidates_and_each_attempt_by_volume():
    earlier = [_attempt(1, 1e-5), _attempt(2, 4e-5, stiffness=0)]
    chosen = (0.0, 0.0, 0.0, 0.03, 0.1)
    candidates = [(0.03, 0.01, math.pi, 0.08, 0.12), (-0.03, 0.0, 0.0, 0.03, 0.1)]
    stamp = attempt_to_outcome(earlier[0], "m").header.stamp
    out = decision_markers(chosen, candidates, earlier, 5e-5, "tray", stamp)
    assert out.markers[0].action == Marker.DELETEALL
    assert all(m.header.frame_id == "tray" for m in out.markers)
    by_ns = {}
    for m in out.markers[1:]:
        by_ns.setdefault(m.ns, []).append(m)
    assert [len(by_ns[k]) for k in ("chosen", "candidates", "attempts", "attempt_labels")] == [1, 2, 2, 2]
    arrow = by_ns["chosen"][0]
    start, end = (np.array([p.x, p.y, p.z]) for p in arrow.points)
    np.testing.assert_allclose(start, [0.0, 0.0, 0.1])
    np.testing.assert_allclose(end, [0.03 + 0.06, 0.0, 0.1], atol=1e-12)  # penetration run + drag
    small, large = by_ns["attempts"]
    assert sum((small.color.r, small.color.g, small.color.b)) < sum(
        (large.color.r, large.color.g, large.color.b)
    )
    assert small.scale.x > large.scale.x  # hard scoops are drawn thicker
    assert by_ns["attempt_labels"][1].text == "2: 40.0 cm3"
    none_planned = decision_markers(None, [], [], 5e-5, "tray", stamp)
    assert [m.action for m in none_planned.markers] == [Marker.DELETEALL]


def _plan() -> ScoopTrajectory:
    t = np.array([0.0, 0.5, 1.25])
    q = np.arange(18, dtype=float).reshape(3, 6) / 10
    poses = np.tile([0.4, 0.1, 0.2, 0.0, 1.0, 0.0, 0.0], (3, 1))
    poses[:, 0] += t
    msg = ScoopTrajectory()
    msg.header.frame_id = "base_link"
    msg.header.stamp.sec, msg.header.stamp.nanosec = 10, 900_000_000
    msg.joint_names = [f"j{i}" for i in range(6)]
    msg.time_from_start = t.tolist()
    msg.joint_positions = q.ravel().tolist()
    msg.tool_poses = poses.ravel().tolist()
    msg.phase = bytes([0, 1, 2])
    return msg


def test_the_joint_trajectory_is_the_plan_s_joint_path_point_by_point():
    plan = _plan()
    jt = joint_trajectory_from_plan(plan)
    assert jt.header.frame_id == "base_link" and jt.header.stamp == plan.header.stamp
    assert jt.joint_names == list(plan.joint_names)
    q = np.asarray(plan.joint_positions).reshape(3, 6)
    for point, row, t in zip(jt.points, q, plan.time_from_start, strict=True):
        assert list(point.positions) == row.tolist()
        assert point.time_from_start.sec + point.time_from_start.nanosec * 1e-9 == pytest.approx(t)
    plan.time_from_start = [0.0, 1.0]
    with pytest.raises(Exception, match="3 joint samples and 2 times"):
        joint_trajectory_from_plan(plan)


def test_the_tool_path_stamps_each_pose_at_its_time():
    path = tool_path_from_plan(_plan())
    assert path.header.frame_id == "base_link" and len(path.poses) == 3
    last = path.poses[-1]
    assert (last.header.stamp.sec, last.header.stamp.nanosec) == (12, 150_000_000)
    assert last.pose.position.x == pytest.approx(1.65) and last.pose.orientation.y == 1.0


def test_stage_times_travel_in_the_outcome_with_nan_for_stages_not_run():
    msg = stage_times_to_msg({"observe": 0.5, "execute": 8.0})
    assert msg.observe == 0.5 and math.isnan(msg.record)
    assert stage_times_from_msg(msg) == {"observe": 0.5, "execute": 8.0}
    attempt = _attempt(1, 2e-5)
    back = attempt_from_outcome(attempt_to_outcome(attempt, "m"))
    assert back.timings == attempt.timings and set(back.timings) <= set(STAGES)
