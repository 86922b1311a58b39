"""The mission loop against fake ports: a mock posterior and a scripted world."""

import math

import numpy as np
import pytest

from scoop_perception.observation import Observation
from scoop_planner.action_grid import GridSpec, build_grid
from scoop_planner.errors import PlannerError
from scoop_planner.mission import (
    STAGES,
    ExecutionReport,
    Mission,
    MissionCode,
    OutcomeCode,
    Patches,
    PlanResult,
    Posterior,
    StageError,
    format_stage_times,
    overhead,
    overlap,
    validate_goal,
)
from scoop_planner.vol_max import HeightMap

GRID = build_grid(GridSpec(x_count=3, y_count=2, yaw_count=4, depths=(0.03, 0.08)))  # 48 actions, 24 starts
B = 1e-4


def _observation(observation_id: str) -> Observation:
    """A tiny blank observation (the fake ports read only its id)."""
    return Observation(
        observation_id,
        0.0,
        "camera",
        np.zeros((4, 4, 3), np.uint8),
        np.zeros((4, 4), np.float32),
        np.eye(3),
        np.eye(4),
    )


class FakeWorld:
    """Volumes are hidden: only the actions in ``good`` give ``B``; the mock prior favours ``lure``."""

    def __init__(self, good=(), lure=0, std_bonus=None, events=None):
        self.good = set(good)
        self.lure = lure
        self.std_bonus = std_bonus
        self.events = events if events is not None else []
        self.support_sizes = []
        self.plan_fail = set()
        self.exec_report = None
        self.measure_error = None
        self.last_action = None
        self.observations = 0

    def clear_view(self):  # the arm would be moved out of the camera's view (timed as "move")
        self.cleared = getattr(self, "cleared", 0) + 1

    def observe(self):
        self.events.append("observe")
        self.observations += 1
        return _observation(f"obs-{self.observations}")

    def extract_patches(self, observation, grid):
        p = np.zeros((grid.n_starts, 4, 2, 2), np.float32)
        p[:, 0, 0, 0] = np.arange(grid.n_starts)  # patch identifies its start
        return Patches(p, np.full(grid.n_starts, 0.1))

    def score(self, observation, patches, grid, support):
        self.events.append(f"score:{len(support)}")
        self.support_sizes.append(len(support))
        n = len(grid)
        mean = np.full(n, 2e-5)
        mean[self.lure] = 5e-5
        std = np.full(n, 1e-5)
        if self.std_bonus is not None:
            std[self.std_bonus] = 4e-5
        # The mock posterior adapts: a scooped start's mean becomes what it gave.
        for k in range(len(support)):
            start = int(support.patches[k, 0, 0, 0])
            sel = grid.patch_index == start
            mean[sel] = support.volume[k]
            std[sel] = 0.0
        return Posterior(mean, std)

    def height_map(self, observation):
        xs = np.linspace(-0.45, 0.45, 91)
        ys = np.linspace(-0.3, 0.3, 61)
        heights = 0.1 + 0.2 * np.clip(xs, 0, None)[None, :] + 0 * ys[:, None]
        return HeightMap(heights, -0.45, -0.3, 0.01)

    def plan(self, action, surface_z):
        self.events.append("plan")
        key = (
            round(action.x, 4),
            round(action.y, 4),
            round(action.yaw, 4),
            round(action.depth, 4),
            action.stiffness,
        )
        if key in self.plan_fail or "all" in self.plan_fail:
            return PlanResult(False, code="UNREACHABLE", message="no IK")
        return PlanResult(True, plan=("plan", action))

    def execute(self, plan, action):
        self.events.append("execute")
        self.last_action = action
        return self.exec_report or ExecutionReport(True, True)

    def measure(self):
        self.events.append("measure")
        if self.measure_error:
            raise StageError(MissionCode.MEASUREMENT_FAILED, self.measure_error)
        a = self.last_action
        index = next(
            i
            for i in range(len(GRID))
            if np.allclose(GRID.action(i)[:4], (a.x, a.y, a.yaw, a.depth))
            and GRID.action(i)[4] == a.stiffness
        )
        return B if index in self.good else 1e-5


def run(world, policy="codega-ucb", budget=5, previous=None, patches=None, **kw):
    recorded = []

    def record(outcome, patch):
        world.events.append(f"record:{outcome.attempt}")
        recorded.append((outcome, patch))

    goal = validate_goal(B, budget, policy, -1.0, "m")
    mission = Mission(goal, GRID, world, record, previous=previous, previous_patches=patches, **kw)
    return mission.run(), recorded


def test_ucb_explores_after_a_failed_lure_and_stops_at_threshold():
    world = FakeWorld(good={7}, lure=0, std_bonus=7)
    result, recorded = run(world)
    # Attempt 1: UCB(lure) = 5e-5 + 2e-5 = 7e-5 < UCB(7) = 2e-5 + 8e-5 = 1e-4, so it tries 7 first.
    assert result.code == MissionCode.SUCCESS and result.executed == 1
    assert recorded[0][0].volume == B and recorded[0][0].reached_threshold


def test_greedy_repeats_the_lure_without_support_and_exhausts_the_budget():
    world = FakeWorld(good={7}, lure=0, std_bonus=7)
    result, recorded = run(world, policy="greedy", budget=3)
    assert result.code == MissionCode.BUDGET_EXHAUSTED and result.executed == 3
    assert world.support_sizes == [0, 0, 0]  # non-adaptive: the model never sees the scoops
    assert {r[0].action.x for r in recorded} == {GRID.action(0)[0]}


def test_ucb_adapts_with_the_support_set_and_records_before_each_decision():
    world = FakeWorld(good=set(), lure=0)
    result, recorded = run(world, budget=3)
    # Attempt 1 takes the lure (start 0, gives 1e-5 < B); the mock posterior then knows start 0,
    # so attempt 2 goes elsewhere: the support set reached the model.
    assert world.support_sizes == [0, 1, 2]
    assert result.code == MissionCode.BUDGET_EXHAUSTED
    starts = [(r[0].action.x, r[0].action.y, r[0].action.yaw) for r in recorded]
    assert starts[0] == GRID.action(0)[:3] and starts[1] != starts[0]
    assert [r[0].attempt for r in recorded] == list(range(1, result.executed + 1))
    # Every outcome is recorded before the next observation (and so before the next decision).
    ev = world.events
    for k in range(1, result.executed):
        assert ev.index(f"record:{k}") < [i for i, e in enumerate(ev) if e == "observe"][k]
    # Support patches are the executed action's patch.
    _outcome, patch = recorded[0]
    assert patch.shape == (4, 2, 2) and int(patch[0, 0, 0]) == GRID.patch_index[0]


def test_each_outcome_reports_its_runner_up_and_how_the_last_decisions_belief_moved():
    world = FakeWorld(good=set(), lure=0, std_bonus=9)
    _result, recorded = run(world, budget=2)
    first, second = (r[0] for r in recorded)
    # Attempt 1 takes action 9 (UCB 2e-5 + 2 x 4e-5 = 1e-4, the lure's 7e-5 next): its runner-up
    # is the best action at another start, the lure at start 0, with its mean / std then.
    assert GRID.patch_index[9] != GRID.patch_index[0]
    assert first.runner_up is not None and first.runner_up.x == GRID.action(0)[0]
    assert (first.runner_up_mean, first.runner_up_std) == (5e-5, 1e-5)
    assert math.isnan(first.previous_mean) and math.isnan(first.previous_runner_up_mean)
    # Attempt 2's decision saw attempt 1's 1e-5: the mock posterior pins start 9's actions there.
    assert (second.previous_mean, second.previous_std) == (1e-5, 0.0)
    assert (second.previous_runner_up_mean, second.previous_runner_up_std) == (5e-5, 1e-5)


def test_policies_without_a_model_report_no_belief():
    world = FakeWorld(good=set())
    _result, recorded = run(world, policy="vol-max", budget=2)
    assert all(r[0].runner_up is None and math.isnan(r[0].previous_mean) for r in recorded)


def test_next_best_is_taken_when_planning_fails():
    world = FakeWorld(good=set(), lure=5)
    a = GRID.action(5)
    world.plan_fail = {(round(a[0], 4), round(a[1], 4), round(a[2], 4), round(a[3], 4), a[4])}
    result, recorded = run(world, budget=1)
    assert recorded[0][0].rank == 1 and recorded[0][0].error_code == OutcomeCode.SUCCESS
    assert result.code == MissionCode.BUDGET_EXHAUSTED


def test_no_plannable_action_ends_the_mission_without_using_the_budget():
    world = FakeWorld()
    world.plan_fail = {"all"}
    result, recorded = run(world, max_plan_tries=7)
    assert result.code == MissionCode.PLANNING_FAILED and result.executed == 0
    assert world.events.count("plan") == 7
    assert recorded[0][0].error_code == OutcomeCode.PLANNING_FAILED and recorded[0][1] is None
    assert "UNREACHABLE" in result.message


class Batched(FakeWorld):
    """A planner port taking the ranked list in one request: the first ``screened_out`` distinct
    paths fail its quick screen (no full plan), then full plans as FakeWorld.plan answers them."""

    def __init__(self, screened_out: int = 3, **kw):
        super().__init__(**kw)
        self.screened_out = screened_out
        self.requests: list[list[tuple]] = []

    def plan_first(self, actions, surface_z, max_plans):
        from scoop_planner.mission import FirstPlan

        self.events.append("plan_first")
        self.requests.append([(a.x, a.y, a.yaw, a.depth) for a in actions])
        assert len(surface_z) == len(actions)
        failures, planned = [], 0
        for i, action in enumerate(actions):
            if planned >= max_plans:
                break
            if i < self.screened_out:
                failures.append("DISCONTINUOUS")
                continue
            planned += 1
            answer = self.plan(action, surface_z[i])
            if answer.ok:
                return FirstPlan(i, answer.plan, failures)
            failures.append(answer.code)
        return FirstPlan(-1, None, failures)


def test_one_planning_request_holds_the_ranked_distinct_paths_and_stiffness_twins_share_one():
    world = Batched(good=set(), lure=5)
    world.plan_fail = {"all"}
    result, _ = run(world, budget=1, max_plan_tries=4)
    assert result.code == MissionCode.PLANNING_FAILED
    assert world.events.count("plan_first") == 1 and world.events.count("plan") == 4  # 4 full plans
    paths = world.requests[0]
    assert len(set(paths)) == len(paths) == len(GRID) // 2  # each path once: soft and hard share it
    assert "DISCONTINUOUS" in result.message and "UNREACHABLE" in result.message
    assert "none of the 7 best-ranked" in result.message  # 3 screened out + 4 planned


def test_the_batched_planner_s_choice_is_the_action_executed():
    world = Batched(screened_out=2, good=set(), lure=5)
    _result, recorded = run(world, budget=1)
    assert world.events.count("plan_first") == 1
    first = recorded[0][0]
    chosen = world.requests[0][2]  # the first path past the two screened out
    assert (first.action.x, first.action.y, first.action.yaw, first.action.depth) == chosen
    assert world.last_action is not None and (world.last_action.x, world.last_action.y) == chosen[:2]
    # without batching the same world is asked path by path
    world = Batched(screened_out=2, good=set(), lure=5)
    run(world, budget=1, batch_planning=False)
    assert world.events.count("plan_first") == 0 and world.events.count("plan") == 1


def test_aborted_scoop_is_a_support_sample_and_the_mission_goes_on():
    world = FakeWorld()
    world.exec_report = ExecutionReport(False, True, "force limit 80 N exceeded")
    result, recorded = run(world, budget=2)
    assert result.code == MissionCode.BUDGET_EXHAUSTED and result.executed == 2
    assert recorded[0][0].error_code == OutcomeCode.EXECUTION_FAILED and recorded[0][1] is not None
    assert world.support_sizes == [0, 1]


def test_abort_on_the_approach_is_measured_but_not_a_support_sample():
    world = FakeWorld()
    world.exec_report = ExecutionReport(False, True, "tracking error in approach", in_soil=False)
    result, recorded = run(world, budget=2)
    assert result.code == MissionCode.BUDGET_EXHAUSTED and result.executed == 2
    assert all(r[0].error_code == OutcomeCode.EXECUTION_FAILED and r[1] is None for r in recorded)
    assert "not a support sample" in recorded[0][0].error_msg
    assert world.support_sizes == [0, 0] and world.events.count("measure") == 2


def test_scoop_not_brought_to_the_measuring_pose_is_not_measured_and_ends_the_mission():
    world = FakeWorld()
    world.exec_report = ExecutionReport(False, True, "tracking error; then no move", at_measure=False)
    result, recorded = run(world)
    assert result.code == MissionCode.EXECUTION_FAILED and "measuring pose" in result.message
    assert len(recorded) == 1 and recorded[0][1] is None and "measure" not in world.events


def test_driver_failure_without_scooping_ends_the_mission():
    world = FakeWorld()
    world.exec_report = ExecutionReport(False, False, "controller unavailable")
    result, recorded = run(world)
    assert result.code == MissionCode.EXECUTION_FAILED and "controller unavailable" in result.message
    assert recorded[0][1] is None and "measure" not in world.events


def test_measurement_failure_ends_the_mission():
    world = FakeWorld()
    world.measure_error = "not calibrated"
    result, recorded = run(world)
    assert result.code == MissionCode.MEASUREMENT_FAILED
    assert recorded[0][0].error_code == OutcomeCode.MEASUREMENT_FAILED


def test_cancel_between_stages():
    world = FakeWorld()
    calls = {"n": 0}

    def cancel():
        calls["n"] += 1
        return world.events.count("measure") >= 2

    result, recorded = run(world, budget=10, should_cancel=cancel)
    assert result.code == MissionCode.CANCELED and result.executed == 2 and len(recorded) == 2


def test_stage_errors_map_to_result_codes():
    class Broken(FakeWorld):
        def score(self, *a):
            raise StageError(MissionCode.SCORING_FAILED, "scorer timed out after 10 s")

    result, recorded = run(Broken())
    assert result.code == MissionCode.SCORING_FAILED and "timed out" in result.message and not recorded


def test_record_failure_ends_the_mission():
    world = FakeWorld()

    def bad_record(outcome, patch):
        raise OSError("disk full")

    goal = validate_goal(B, 5, "codega-ucb", -1, "m")
    result = Mission(goal, GRID, world, bad_record).run()
    assert result.code == MissionCode.RECORD_FAILED and "disk full" in result.message
    assert world.events.count("execute") == 1  # no next decision after a lost record


def test_resume_rebuilds_the_support_set_and_numbers_on():
    world = FakeWorld(lure=0)
    first, recorded = run(world, budget=2)
    assert first.code == MissionCode.BUDGET_EXHAUSTED
    previous = [r[0] for r in recorded]
    patches = {r[0].attempt: r[1] for r in recorded if r[1] is not None}
    world2 = FakeWorld(lure=0)
    result, recorded2 = run(world2, budget=4, previous=previous, patches=patches)
    assert world2.support_sizes[0] == 2  # the resumed mission starts with both samples
    assert [r[0].attempt for r in recorded2] == [3, 4]
    assert [a.attempt for a in result.attempts] == [1, 2, 3, 4]


def test_resume_of_a_finished_mission_returns_at_once():
    world = FakeWorld(good={0}, lure=0)
    first, recorded = run(world)
    assert first.success
    world2 = FakeWorld()
    again, rec2 = run(world2, previous=[r[0] for r in recorded])
    assert again.success and not rec2 and world2.observations == 0


def test_vol_max_uses_the_height_map_not_the_model():
    world = FakeWorld()
    _result, recorded = run(world, policy="vol-max", budget=1)
    assert world.support_sizes == [] and recorded[0][1] is None
    o = recorded[0][0]
    assert o.predicted_mean == 0 and o.acquisition > 0 and o.action.depth == pytest.approx(0.08)
    # Down the +x slope: up it a deep cut rises above the scoop body (vol_max.py); hard only.
    assert o.action.yaw == pytest.approx(math.pi) and o.action.stiffness == 1


def test_calibration_runs_before_the_first_scoop_only_for_a_new_mission():
    class Calibrating(FakeWorld):
        def calibrate(self):
            self.events.append("calibrate")

    world = Calibrating()
    _first, recorded = run(world, budget=1, calibrate=True)
    assert world.events[0] == "calibrate" and world.events.count("calibrate") == 1
    world2 = Calibrating()
    run(world2, budget=2, previous=[r[0] for r in recorded], calibrate=True)
    assert "calibrate" not in world2.events  # resumed: the reference was taken before

    class Broken(FakeWorld):
        def calibrate(self):
            raise StageError(MissionCode.MEASUREMENT_FAILED, "scoop not in view")

    result, recorded = run(Broken(), calibrate=True)
    assert result.code == MissionCode.MEASUREMENT_FAILED and "not in view" in result.message and not recorded


def test_a_resumed_mission_first_brings_the_scoop_to_the_measuring_pose():
    class Recovering(FakeWorld):
        def calibrate(self):
            self.events.append("calibrate")

        def recover(self):
            self.events.append("recover")

    world = Recovering()
    _first, recorded = run(world, budget=1, calibrate=True)
    assert "recover" not in world.events and world.events[0] == "calibrate"  # new: calibrated there
    world2 = Recovering()
    run(world2, budget=2, previous=[r[0] for r in recorded], calibrate=True)
    assert world2.events[0] == "recover" and world2.events.count("recover") == 1
    assert "calibrate" not in world2.events
    world3 = Recovering()  # calibrate_on_start off: the arm is left where it is
    run(world3, budget=2, previous=[r[0] for r in recorded])
    assert "recover" not in world3.events

    class Stuck(FakeWorld):
        def recover(self):
            raise StageError(MissionCode.EXECUTION_FAILED, "scoop jammed")

    result, again = run(Stuck(), budget=2, previous=[r[0] for r in recorded], calibrate=True)
    assert result.code == MissionCode.EXECUTION_FAILED and "jammed" in result.message and not again


def test_goal_validation():
    g = validate_goal(1e-4, 0, "", -1.0, "m")
    assert (g.max_attempts, g.policy, g.gamma) == (20, "codega-ucb", 2.0)
    for bad in [
        (0.0, 5, "", 2.0),
        (float("nan"), 5, "", 2.0),
        (1e-4, 5, "bogus", 2.0),
        (1e-4, 5, "", float("inf")),
        (1e308, 5, "", 2.0),  # more than any tray holds
        (1e-4, 5, "", 1e308),  # a UCB weight above the node's range
    ]:
        with pytest.raises(PlannerError):
            validate_goal(*bad, "m")


def test_random_policy_is_seeded_uses_no_model_and_draws_anew_each_attempt():
    orders = []
    for _ in range(2):
        world = FakeWorld(good=set(), lure=0)
        _result, recorded = run(world, policy="random", budget=4, rng=np.random.default_rng(5))
        assert world.support_sizes == [] and all(r[1] is None for r in recorded)
        orders.append([r[0].action for r in recorded])
    assert orders[0] == orders[1]  # same generator seed, same actions
    assert len({(a.x, a.y, a.yaw, a.depth, a.stiffness) for a in orders[0]}) > 1
    other = FakeWorld(good=set(), lure=0)
    _result, recorded = run(other, policy="random", budget=4, rng=np.random.default_rng(6))
    assert [r[0].action for r in recorded] != orders[0]


def test_every_attempt_times_each_stage_and_the_record_time_follows_the_record():
    world = FakeWorld(lure=0)
    after_record = []

    def recorded(attempt):
        after_record.append((attempt.attempt, dict(attempt.timings)))

    result, _ = run(world, budget=2, recorded=recorded)
    assert [a.attempt for a in result.attempts] == [1, 2]
    for attempt in result.attempts:
        assert set(attempt.timings) == set(STAGES)
        assert all(v >= 0.0 for v in attempt.timings.values())
    # the record callback sees the outcome before its record time exists; the hook after it does
    assert [n for n, _ in after_record] == [1, 2]
    assert all("record" in times for _, times in after_record)
    line = format_stage_times(result.attempts[0].timings)
    assert line.startswith("move ") and "record " in line and "overhead outside arm motion" in line


def test_vol_max_times_its_height_map_as_patches_and_a_planning_failure_stops_before_execute():
    world = FakeWorld()
    result, _ = run(world, policy="vol-max", budget=1)
    assert set(result.attempts[0].timings) == set(STAGES)
    world = FakeWorld()
    world.plan_fail.add("all")
    result, _ = run(world, budget=1, batch_planning=False)
    assert set(result.attempts[0].timings) == {
        "move",
        "observe",
        "patches",
        "score",
        "rank",
        "plan",
        "record",
    }


def test_format_stage_times_counts_the_overhead_outside_arm_motion():
    line = format_stage_times({"move": 6.0, "observe": 0.5, "execute": 8.0, "measure": 0.25})
    assert line == (
        "move 6.00 s, observe 0.50 s, execute 8.00 s, measure 0.25 s, total 14.75 s "
        "(overhead outside arm motion 0.75 s)"
    )


class FakeMove:
    """The move to the observing pose under way (RosPorts.begin_clear_view's ViewMove): it takes
    ``duration`` s on the fake clock, fails at its end if ``error`` is set."""

    def __init__(self, world, duration=6.0, error=None):
        self.world, self.duration, self.error = world, duration, error
        self.end_joints = np.array([0.1, -1.0, 1.2, -1.5, -1.6, 0.0])
        self.joined = False

    def wait_clear(self):
        self.world.events.append("view clear")

    def finish(self):
        self.world.events.append("move ended")
        if self.error is not None:
            raise self.error
        return self.duration

    def join(self):
        self.joined = True


class EarlyCapture(Batched):
    """Ports that capture while the arm still moves to the observing pose."""

    def __init__(self, move_error=None, **kw):
        super().__init__(screened_out=0, **kw)
        self.move_error = move_error
        self.moves: list[FakeMove] = []
        self.start_joints = []

    def begin_clear_view(self):
        self.events.append("move started")
        self.moves.append(FakeMove(self, error=self.move_error))
        return self.moves[-1]

    def plan_first(self, actions, surface_z, max_plans, start_joints=None):
        self.start_joints.append(start_joints)
        return super().plan_first(actions, surface_z, max_plans)


def test_early_capture_observes_scores_and_plans_during_the_move_and_scoops_after_its_end():
    world = EarlyCapture(good=set(), lure=5)
    result, _ = run(world, budget=2)
    assert result.executed == 2
    first = world.events[: world.events.index("execute")]
    assert first[:3] == ["move started", "view clear", "observe"]
    assert first.index("plan_first") < first.index("move ended")  # planned during the move ...
    assert first[-1] == "move ended"  # ... and the scoop waits for its end
    # the plan starts where the move ends, not where the arm was when planning
    assert all(np.array_equal(q, world.moves[0].end_joints) for q in world.start_joints)
    assert all(m.joined for m in world.moves)
    for attempt in result.attempts:
        t = attempt.timings
        assert t["move"] == 6.0
        during = sum(t[s] for s in ("observe", "patches", "score", "rank", "plan"))
        assert t["overlap"] == pytest.approx(during)  # all of it ran inside the 6 s move
        assert overhead(t) == pytest.approx(t["measure"] + t["record"])


def test_a_failed_move_to_the_observing_pose_ends_the_mission_before_any_scoop():
    error = StageError(MissionCode.EXECUTION_FAILED, "move to the observing pose: the driver aborted")
    world = EarlyCapture(move_error=error, good=set(), lure=5)
    result, recorded = run(world, budget=2)
    assert result.code == MissionCode.EXECUTION_FAILED and "driver aborted" in result.message
    assert "execute" not in world.events and recorded == [] and world.moves[0].joined


def test_the_overlap_is_what_of_observe_to_plan_ran_before_the_move_ended():
    assert overlap(move=6.0, observe_offset=2.5, during=1.2) == pytest.approx(1.2)
    assert overlap(move=3.0, observe_offset=2.5, during=1.2) == pytest.approx(0.5)
    assert overlap(move=2.0, observe_offset=2.5, during=1.2) == 0.0
    times = {"move": 6.0, "observe": 0.5, "plan": 0.5, "overlap": 1.0, "execute": 8.0, "measure": 0.25}
    assert overhead(times) == pytest.approx(0.25)
    assert format_stage_times(times) == (
        "move 6.00 s, observe 0.50 s, plan 0.50 s, execute 8.00 s, measure 0.25 s, "
        "1.00 s of observe to plan during the move, total 14.25 s (overhead outside arm motion 0.25 s)"
    )
