"""The sampling mission's loop: observe, score the grid, pick, plan, execute, measure, record.

Pure logic (no rclpy): every interaction with the world is an injected port, so the same
loop runs inside the ROS mission node (ports = service and action clients) and in the
closed-loop benchmark (ports = the simulator and the model in-process).

One attempt:
1. ``observe`` an RGB-D observation of the tray (re-captured every attempt: scoops change the terrain);
2. codega-ucb / greedy: ``extract_patches`` at the grid's distinct starts, ``score`` the grid
   (codega-ucb sends the support set of this terrain's earlier scoops, greedy none);
   vol-max: ``height_map`` of the observation and the swept-volume intersection; random: the
   height map for which actions lie on known terrain, in a random order from the mission's generator;
3. rank the grid; ``plan`` the best action, then the next best while planning fails (each distinct
   path once; an optional ``plan_first`` port takes the whole ranked list in one request);
4. ``execute`` the plan; ``measure`` the scooped volume;
5. ``record`` the outcome (durably, and publish it) before the next decision.

Stops when a scoop reaches the threshold, the budget is spent, the mission is cancelled or a
stage fails. Outcome rules:
- executed and measured: SUCCESS, and a support sample (its patch, depth, stiffness, volume);
- the driver aborted in the terrain (force/tracking limit, arm retracted) and the volume was
  measured: EXECUTION_FAILED with the measured volume, also a support sample (a jammed scoop
  is what the model must learn from); the mission goes on;
- the driver aborted on the approach, before the blade reached the terrain: EXECUTION_FAILED
  with the measured volume but no support sample (the terrain did not answer); the mission goes on;
- the driver failed without scooping (controller down, bad trajectory), or the scoop could not
  be brought to the measuring pose after an abort: EXECUTION_FAILED, the mission ends; a failed
  measurement: MEASUREMENT_FAILED, the mission ends;
- no ranked action could be planned: PLANNING_FAILED, the mission ends.
Every outcome except PLANNING_FAILED uses one attempt of the budget; support samples are
exactly the outcomes recorded with a patch, so a resumed mission rebuilds the same set.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from scoop_perception.observation import Observation
from scoop_planner.action_grid import ActionGrid
from scoop_planner.codes import MissionCode, OutcomeCode
from scoop_planner.decision import Ranking, policy_spec, rank_actions, resolve_gamma
from scoop_planner.errors import PlannerError
from scoop_planner.vol_max import HeightMap, SweptVolumeModel, swept_intersection

DEFAULT_MAX_ATTEMPTS = 20
MAX_THRESHOLD_VOLUME = 1.0  # m^3: above what any tray holds (the cell's is 0.9 x 0.6 x 0.2 m)
MAX_GAMMA = 100.0  # the largest UCB weight a goal may ask for (as the node's default_gamma)
# The stages of an attempt, in order (Attempt.timings keys; scoop_msgs/StageTimes fields).
STAGES = ("move", "observe", "patches", "score", "rank", "plan", "execute", "measure", "record")
# The stages that are arm motion; the rest is the attempt's overhead (issue: under 1 s).
MOTION_STAGES = ("move", "execute")
# Attempt.timings key beside the stages (StageTimes field): s of observe, patches, score, rank and
# plan that ran while the arm still moved to the observing pose (the ports' early capture).
OVERLAP = "overlap"
TIMING_KEYS = (*STAGES, OVERLAP)
# The stages that may run during the move to the observing pose.
DURING_MOVE = ("observe", "patches", "score", "rank", "plan")


class StageError(PlannerError):
    """A port could not do its job (service down, timeout, error code); ends the mission."""

    def __init__(self, code: MissionCode, message: str) -> None:
        super().__init__(message)
        self.code = MissionCode(code)


# -- data exchanged with the ports ------------------------------------------------------------------
@dataclass(frozen=True)
class Action:
    """One scoop action in the tray frame (m, rad; stiffness 0 soft, 1 hard)."""

    x: float
    y: float
    yaw: float
    depth: float
    stiffness: int


@dataclass(frozen=True)
class Patches:
    """Patches at the grid's P distinct starts: (P, C, H, W) float32 and (P,) surface z (m);
    ``packed``, when the port received them so, the same patches as the patch node sent them
    (uint8 (P, 3, H, W) colour levels, float32 (P, 1, H, W) depth), to pass on unchanged."""

    patches: np.ndarray
    surface_z: np.ndarray
    packed: tuple[np.ndarray, np.ndarray] | None = None


@dataclass(frozen=True)
class Posterior:
    """Model posterior of the scooped volume for every grid action: (N,) mean and std, m^3."""

    mean: np.ndarray
    std: np.ndarray


@dataclass(frozen=True)
class SupportSet:
    """Earlier scoops on this terrain: (S, C, H, W) patches, (S,) depth (m), stiffness, volume (m^3)."""

    patches: np.ndarray
    depth: np.ndarray
    stiffness: np.ndarray
    volume: np.ndarray

    @staticmethod
    def empty(patch_shape: tuple[int, ...] = (0, 0, 0)) -> SupportSet:
        return SupportSet(
            np.zeros((0, *patch_shape), np.float32), np.zeros(0), np.zeros(0, np.uint8), np.zeros(0)
        )

    def __len__(self) -> int:
        return int(self.depth.shape[0])

    def add(self, patch: np.ndarray, depth: float, stiffness: int, volume: float) -> SupportSet:
        """A new set with one more sample."""
        patch = np.asarray(patch, dtype=np.float32)
        base = self.patches if len(self) else np.zeros((0, *patch.shape), np.float32)
        return SupportSet(
            np.concatenate([base, patch[None]]),
            np.append(self.depth, depth),
            np.append(self.stiffness, np.uint8(stiffness)).astype(np.uint8),
            np.append(self.volume, volume),
        )


@dataclass(frozen=True)
class PlanResult:
    """Answer of the planner for one action: a plan, or a failure code name and sentence."""

    ok: bool
    plan: Any = None
    code: str = ""
    message: str = ""


@dataclass(frozen=True)
class FirstPlan:
    """Answer of the planner for a ranked list of actions: the first that planned, if any.

    Attributes:
        index: of the planned action in the list; -1 = none planned.
        plan: its plan (None when none planned).
        failures: failure code names of the actions tried before it, in order.
    """

    index: int
    plan: Any
    failures: list[str]


@dataclass(frozen=True)
class ExecutionReport:
    """What the arm did.

    ``ok``: the scoop ran to the end. ``scooped``: the arm moved and ended retracted (even if
    aborted), so the attempt is measured. ``in_soil``: the blade met the terrain (an abort on the
    approach for any reason but the force limit leaves it as it was: measured, but no support
    sample; see ``mission_ports.met_the_terrain``). ``at_measure``:
    the scoop is at the measuring pose (False: it could not be brought there; not measured).
    """

    ok: bool
    scooped: bool
    message: str = ""
    in_soil: bool = True
    at_measure: bool = True


@dataclass
class Attempt:
    """One attempt's outcome: the fields of ScoopOutcome, with ``timings`` its stage times in s
    (keys :data:`STAGES`; a stage the attempt did not reach is missing)."""

    attempt: int
    observation_id: str
    action: Action
    surface_z: float
    policy: str
    predicted_mean: float
    predicted_std: float
    acquisition: float
    rank: int
    volume: float
    threshold_volume: float
    reached_threshold: bool
    error_code: OutcomeCode
    error_msg: str = ""
    stamp_ns: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    # How the belief moves (model policies; NaN / None otherwise). runner_up: the next action
    # ranked below this one at another start, with its mean / std at this decision; previous_*:
    # at this decision (after the previous attempt's outcome), the mean / std at the previous
    # attempt's action and at its runner-up, which the previous outcome holds from before.
    runner_up: Action | None = None
    runner_up_mean: float = math.nan
    runner_up_std: float = math.nan
    previous_mean: float = math.nan
    previous_std: float = math.nan
    previous_runner_up_mean: float = math.nan
    previous_runner_up_std: float = math.nan

    @property
    def uses_budget(self) -> bool:
        """Every outcome but a planning failure used an attempt of the budget."""
        return self.error_code != OutcomeCode.PLANNING_FAILED


@dataclass(frozen=True)
class Decision:
    """One attempt's decision, as the mission's ``decided`` hook sees it (before the scoop runs).

    Attributes:
        attempt: the attempt number.
        grid: the action grid; ``ranking``: its ranking (acquisition, mean, std per action).
        index, rank: the chosen action's grid index and rank (the best-ranked if none planned).
        surface: (P,) terrain height at the grid's starts, m (tray frame).
        plan: the plan of the chosen action (the ports' object), None if none planned.
        earlier: every outcome of the mission before this attempt.
        observation: the observation the decision was made on.
    """

    attempt: int
    grid: ActionGrid
    ranking: Ranking
    index: int
    rank: int
    surface: np.ndarray
    plan: Any
    earlier: list[Attempt]
    observation: Observation | None = None


def format_stage_times(timings: dict[str, float]) -> str:
    """One attempt's stage times as a line, in stage order: ``move 5.90 s, observe 0.41 s, ...,
    total 19.80 s (overhead outside arm motion 1.22 s)``; stages not in ``timings`` are left out;
    time spent during the move is said (``1.31 s of it during the move``) and counted once."""
    parts = [f"{stage} {timings[stage]:.2f} s" for stage in STAGES if stage in timings]
    during = timings.get(OVERLAP, 0.0)
    if during > 0:
        parts.append(f"{during:.2f} s of observe to plan during the move")
    total = sum(timings.get(stage, 0.0) for stage in STAGES) - during
    return ", ".join([*parts, f"total {total:.2f} s (overhead outside arm motion {overhead(timings):.2f} s)"])


def overhead(timings: dict[str, float]) -> float:
    """An attempt's time outside arm motion (s): every stage but MOTION_STAGES, less what of
    them ran during the move (``timings[OVERLAP]``)."""
    busy = sum(v for stage, v in timings.items() if stage in STAGES and stage not in MOTION_STAGES)
    return float(busy - timings.get(OVERLAP, 0.0))


def overlap(move: float, observe_offset: float, during: float) -> float:
    """The seconds of observe..plan (``during`` s in all, started ``observe_offset`` s after the
    move's start) that ran before the move of ``move`` s ended."""
    return float(min(max(move - observe_offset, 0.0), during))


class MissionPorts(Protocol):
    """The world as the mission sees it. Ports raise StageError on system failures."""

    def observe(self) -> Observation: ...

    def extract_patches(self, observation: Observation, grid: ActionGrid) -> Patches: ...

    def score(
        self, observation: Observation, patches: Patches, grid: ActionGrid, support: SupportSet
    ) -> Posterior: ...

    def height_map(self, observation: Observation) -> HeightMap: ...

    def plan(self, action: Action, surface_z: float) -> PlanResult: ...

    def execute(self, plan: Any, action: Action) -> ExecutionReport: ...

    def measure(self) -> float: ...

    # Optional: ``plan_first(actions, surface_z, max_plans) -> FirstPlan`` plans the first
    # feasible of the ranked distinct actions in one request (the graph's trajectory node screens
    # and plans them; without it, ``plan`` is asked action by action);
    # ``calibrate()`` brings the empty scoop to the measuring pose and records the
    # volume measurement's empty reference (called before the first scoop of a new mission);
    # ``recover()`` brings the scoop from wherever it is to the measuring pose (called before
    # the first scoop of a resumed mission).


# -- goal ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MissionGoal:
    """A validated goal: threshold B (m^3), budget, policy name, gamma, mission id."""

    threshold_volume: float
    max_attempts: int
    policy: str
    gamma: float
    mission_id: str


def validate_goal(
    threshold_volume: float, max_attempts: int, policy: str, gamma: float, mission_id: str
) -> MissionGoal:
    """Defaults applied (budget 0 -> 20, policy '' -> codega-ucb, gamma < 0 -> 2); PlannerError if invalid."""
    if not (math.isfinite(threshold_volume) and 0 < threshold_volume <= MAX_THRESHOLD_VOLUME):
        raise PlannerError(
            f"threshold_volume {threshold_volume}: give the required volume B in m^3, in (0, {MAX_THRESHOLD_VOLUME:g}]"
        )
    if gamma > MAX_GAMMA:
        raise PlannerError(
            f"gamma {gamma}: give a UCB weight in [0, {MAX_GAMMA:g}], or a negative one for the default"
        )
    budget = int(max_attempts) or DEFAULT_MAX_ATTEMPTS
    if budget < 1:
        raise PlannerError(
            f"max_attempts {max_attempts}: give a positive budget, or 0 for {DEFAULT_MAX_ATTEMPTS}"
        )
    spec = policy_spec(policy)
    return MissionGoal(float(threshold_volume), budget, spec.name, resolve_gamma(float(gamma)), mission_id)


@dataclass
class MissionResult:
    """How the mission ended and every attempt, in order."""

    code: MissionCode
    message: str
    attempts: list[Attempt]

    @property
    def success(self) -> bool:
        return self.code == MissionCode.SUCCESS

    @property
    def executed(self) -> int:
        """Scoops that used the budget."""
        return sum(a.uses_budget for a in self.attempts)

    @property
    def best_volume(self) -> float:
        vols = [a.volume for a in self.attempts if a.uses_budget]
        return max(vols) if vols else 0.0


# -- the loop --------------------------------------------------------------------------------------


def _id_seed(mission_id: str) -> int:
    """A stable 64-bit seed from a mission id (the same in every process, unlike ``hash``)."""
    return int.from_bytes(hashlib.sha256(mission_id.encode()).digest()[:8], "little")


FeedbackFn = Callable[[int, str, "Attempt | None", float], None]
RecordFn = Callable[[Attempt, "np.ndarray | None"], None]


class Mission:
    """One mission: run() executes attempts until success, budget, cancel or failure.

    Args:
        goal: the validated goal.
        grid: candidate actions (N) with their P distinct starts.
        ports: the world.
        record: called with each outcome and its support patch ((C, H, W) or None) before the
            next decision; it must make the outcome durable (and may publish it). If it raises,
            the mission ends with RECORD_FAILED.
        previous: outcomes of this mission recorded before (resume), with ``previous_patches``
            (attempt -> patch) of those that are support samples.
        feedback: called with (attempt, stage, last outcome, best volume) at each stage.
        should_cancel: polled between stages.
        max_plan_tries: how many full plans one attempt may make, down the ranked list
            (actions that differ only in stiffness share one path and one plan).
        max_screen_tries: with a ``plan_first`` port, how many distinct paths one request may
            hold (the planner screens each quickly and skips the infeasible ones without a full plan).
        batch_planning: use the ports' ``plan_first`` where they have it (else ``plan`` per path).
        swept_model: geometry of Vol-Max.
        calibrate: call ``ports.calibrate()`` before the first scoop of a new mission, and
            ``ports.recover()`` (where the ports have it) before the first scoop of a resumed one.
        rng: the random policy's generator; default: seeded from the mission id (so a mission's
            random order depends on nothing but its id).
        recorded: called with each outcome once it is recorded, its ``timings["record"]`` set
            (the record time is known only then; the node notes it in the record).
        decided: called with each attempt's :class:`Decision` once planning ended, before the
            scoop runs (the node publishes what the planner believed); not timed in any stage.
    """

    def __init__(
        self,
        goal: MissionGoal,
        grid: ActionGrid,
        ports: MissionPorts,
        record: RecordFn,
        previous: list[Attempt] | None = None,
        previous_patches: dict[int, np.ndarray] | None = None,
        feedback: FeedbackFn | None = None,
        should_cancel: Callable[[], bool] | None = None,
        max_plan_tries: int = 100,
        max_screen_tries: int = 1000,
        batch_planning: bool = True,
        swept_model: SweptVolumeModel | None = None,
        clock: Callable[[], int] = time.time_ns,
        calibrate: bool = False,
        rng: np.random.Generator | None = None,
        recorded: Callable[[Attempt], None] | None = None,
        decided: Callable[[Decision], None] | None = None,
    ) -> None:
        if len(grid) == 0:
            raise PlannerError("the action grid is empty: check the grid parameters and the tray margin")
        if max_plan_tries < 1:
            raise PlannerError(f"max_plan_tries {max_plan_tries}: must be >= 1")
        self.goal = goal
        self.spec = policy_spec(goal.policy)
        self.grid = grid
        self.ports = ports
        self.record = record
        self.attempts: list[Attempt] = list(previous or [])
        self.support = SupportSet.empty()
        for a in self.attempts:
            patch = (previous_patches or {}).get(a.attempt)
            if patch is not None and a.uses_budget:
                self.support = self.support.add(patch, a.action.depth, a.action.stiffness, a.volume)
        self.feedback = feedback or (lambda *_: None)
        self.should_cancel = should_cancel or (lambda: False)
        self.max_plan_tries = int(max_plan_tries)
        self.max_screen_tries = int(max_screen_tries)
        self.batch_planning = bool(batch_planning)
        self.swept_model = swept_model or SweptVolumeModel()
        self.clock = clock
        self.calibrate = calibrate
        self.rng = rng if rng is not None else np.random.default_rng(_id_seed(goal.mission_id))
        # grid indices (chosen, runner-up) of the last decision, to report how its belief moved
        self._last_decision: tuple[int, int] | None = None
        self.recorded = recorded
        self.decided = decided

    # ------------------------------------------------------------------------------------------
    @property
    def executed(self) -> int:
        return sum(a.uses_budget for a in self.attempts)

    def _best(self) -> float:
        vols = [a.volume for a in self.attempts if a.uses_budget]
        return max(vols) if vols else 0.0

    def _result(self, code: MissionCode, message: str) -> MissionResult:
        return MissionResult(code, message, list(self.attempts))

    def _stage(self, stage: str) -> None:
        last = self.attempts[-1] if self.attempts else None
        self.feedback(self.executed + 1, stage, last, self._best())

    def run(self) -> MissionResult:
        """Run attempts until the mission ends; never raises for failures of the world."""
        reached = [a for a in self.attempts if a.uses_budget and a.volume >= self.goal.threshold_volume]
        if reached:
            return self._result(
                MissionCode.SUCCESS,
                f"attempt {reached[0].attempt} already reached {self.goal.threshold_volume:.3e} m^3 (from the record)",
            )
        if self.calibrate and self.executed == 0:
            self._stage("calibrating")
            try:
                self.ports.calibrate()  # type: ignore[attr-defined]
            except StageError as err:
                return self._result(err.code, f"empty-scoop calibration failed: {err}")
        elif self.calibrate and self.executed > 0 and hasattr(self.ports, "recover"):
            # A resumed mission: its node may have died mid-scoop, the scoop still in the tray
            # (every plan from there collides); it starts again from the measuring pose.
            self._stage("recovering")
            try:
                self.ports.recover()  # type: ignore[attr-defined]
            except StageError as err:
                return self._result(
                    err.code, f"bringing the scoop to the measuring pose to resume failed: {err}"
                )
        while self.executed < self.goal.max_attempts:
            if self.should_cancel():
                return self._result(MissionCode.CANCELED, f"cancelled after {self.executed} attempts")
            try:
                ended = self._attempt()
            except StageError as err:
                return self._result(err.code, str(err))
            if ended is not None:
                return ended
        return self._result(
            MissionCode.BUDGET_EXHAUSTED,
            f"{self.executed} attempts without reaching {self.goal.threshold_volume:.3e} m^3 "
            f"(best {self._best():.3e} m^3)",
        )

    def _rank(
        self, observation: Observation, timings: dict[str, float]
    ) -> tuple[Ranking, np.ndarray, np.ndarray | None]:
        """Ranking, (P,) surface z at the starts, and (P, C, H, W) patches (None for vol-max);
        the patches, score and rank stages' times (s) go into ``timings``."""
        t = time.perf_counter()
        if self.spec.uses_model:
            patches = self.ports.extract_patches(observation, self.grid)
            timings["patches"] = time.perf_counter() - t
            if self.should_cancel():
                raise StageError(MissionCode.CANCELED, f"cancelled after {self.executed} attempts")
            self._stage("scoring")
            support = self.support if self.spec.adaptive else SupportSet.empty()
            t = time.perf_counter()
            post = self.ports.score(observation, patches, self.grid, support)
            timings["score"] = time.perf_counter() - t
            t = time.perf_counter()
            n = len(self.grid)
            if np.shape(post.mean) != (n,) or np.shape(post.std) != (n,):
                raise StageError(
                    MissionCode.SCORING_FAILED,
                    f"the scorer returned {np.shape(post.mean)} means and {np.shape(post.std)} stds for {n} actions",
                )
            surface = np.asarray(patches.surface_z, dtype=np.float64)
            eligible = np.isfinite(surface)[self.grid.patch_index]
            try:
                ranking = rank_actions(
                    self.spec.name, mean=post.mean, std=post.std, gamma=self.goal.gamma, eligible=eligible
                )
            except PlannerError as err:
                raise StageError(MissionCode.SCORING_FAILED, str(err)) from err
            timings["rank"] = time.perf_counter() - t
            return ranking, surface, np.asarray(patches.patches)
        height_map = self.ports.height_map(observation)
        surface = height_map.sample(self.grid.start_x, self.grid.start_y)
        timings["patches"] = time.perf_counter() - t
        self._stage("scoring")
        t = time.perf_counter()
        if self.spec.acquisition == "random":
            eligible = np.isfinite(surface)[self.grid.patch_index]
            timings["score"] = 0.0
            ranking = rank_actions(self.spec.name, eligible=eligible, rng=self.rng)
            timings["rank"] = time.perf_counter() - t
            return ranking, surface, None
        swept = swept_intersection(self.grid, height_map, self.swept_model)
        timings["score"] = time.perf_counter() - t
        t = time.perf_counter()
        ranking = rank_actions(self.spec.name, swept_volume=swept)
        timings["rank"] = time.perf_counter() - t
        return ranking, surface, None

    def _attempt(self) -> MissionResult | None:
        n = self.executed + 1
        timings: dict[str, float] = {}
        self._stage("observing")
        # Ports whose arm may block the camera move it away first. With begin_clear_view the
        # move goes on while the mission observes, scores and plans (from where it ends); it
        # must end before the scoop runs, and before the attempt is left in any other way.
        begin = getattr(self.ports, "begin_clear_view", None)
        clear_view = getattr(self.ports, "clear_view", None)
        t_move = time.perf_counter()
        moving = None
        if begin is not None:
            moving = begin()
            if moving is None:
                timings["move"] = time.perf_counter() - t_move
            else:
                moving.wait_clear()
        elif clear_view is not None:
            clear_view()
            timings["move"] = time.perf_counter() - t_move
        try:
            return self._observe_and_scoop(n, timings, moving, t_move)
        finally:
            if moving is not None:
                moving.join()  # returns at once when the move ended

    def _end_move(self, moving: Any, timings: dict[str, float], t_move: float, t_observe: float) -> None:
        """Wait for the move to the observing pose to end: its time and the overlap into ``timings``."""
        move = moving.finish()
        timings["move"] = move
        during = sum(timings.get(stage, 0.0) for stage in DURING_MOVE)
        timings[OVERLAP] = overlap(move, t_observe - t_move, during)

    def _observe_and_scoop(
        self, n: int, timings: dict[str, float], moving: Any, t_move: float
    ) -> MissionResult | None:
        t0 = time.perf_counter()
        t_observe = t0
        observation = self.ports.observe()
        timings["observe"] = time.perf_counter() - t0
        if self.should_cancel():
            return self._result(MissionCode.CANCELED, f"cancelled after {self.executed} attempts")
        ranking, surface, patches = self._rank(observation, timings)
        if ranking.order.size == 0:
            raise StageError(MissionCode.PLANNING_FAILED, "no action of the grid lies on known terrain")
        if self.should_cancel():
            return self._result(MissionCode.CANCELED, f"cancelled after {self.executed} attempts")

        self._stage("planning")
        t = time.perf_counter()
        plan, index, rank, failures = None, ranking.best(0), 0, []
        tries = min(self.max_plan_tries, ranking.order.size)
        candidates: list[tuple[int, int, Action, float]] = []  # (grid index, rank, action, surface z)
        seen: set[tuple[float, float, float, float]] = set()
        plan_first = getattr(self.ports, "plan_first", None) if self.batch_planning else None
        if moving is not None and plan_first is None:  # one plan at a time: from where the arm is
            self._end_move(moving, timings, t_move, t_observe)
            moving = None
        for rank in range(ranking.order.size):
            if len(candidates) >= (max(self.max_screen_tries, tries) if plan_first is not None else tries):
                break
            index = ranking.best(rank)
            action = Action(*self.grid.action(index))
            key = (action.x, action.y, action.yaw, action.depth)  # the path does not depend on stiffness
            if key not in seen:
                seen.add(key)
                candidates.append((index, rank, action, float(surface[self.grid.patch_index[index]])))
        if plan_first is not None:  # one request: the planner screens and plans down the list
            start = {} if moving is None else {"start_joints": moving.end_joints}
            found = plan_first([c[2] for c in candidates], [c[3] for c in candidates], tries, **start)
            failures = list(found.failures)
            if found.index >= 0:
                plan = found.plan
                index, rank, action, _z = candidates[found.index]
        else:
            for i, r, a, z in candidates:
                answer = self.ports.plan(a, z)
                if answer.ok:
                    plan, index, rank, action = answer.plan, i, r, a
                    break
                failures.append(answer.code or "failed")
        timings["plan"] = time.perf_counter() - t
        if moving is not None:
            self._end_move(moving, timings, t_move, t_observe)
        if plan is None:  # report the best-ranked action
            index, rank = ranking.best(0), 0
        if self.decided is not None:
            self.decided(
                Decision(n, self.grid, ranking, index, rank, surface, plan, list(self.attempts), observation)
            )
        outcome = self._outcome(n, observation, ranking, index, rank, surface, timings)
        if self.spec.uses_model:
            self._belief(outcome, ranking, index, rank)
        if plan is None:
            counts = {c: failures.count(c) for c in sorted(set(failures))}
            outcome.error_code = OutcomeCode.PLANNING_FAILED
            outcome.error_msg = (
                f"none of the {len(failures)} best-ranked distinct scoop paths could be planned ({counts})"
            )
            return self._finish(outcome, None) or self._result(MissionCode.PLANNING_FAILED, outcome.error_msg)
        if self.should_cancel():
            return self._result(MissionCode.CANCELED, f"cancelled after {self.executed} attempts")

        self._stage("executing")
        t = time.perf_counter()
        report = self.ports.execute(plan, action)
        timings["execute"] = time.perf_counter() - t
        if not report.ok and not report.scooped:
            outcome.error_code = OutcomeCode.EXECUTION_FAILED
            outcome.error_msg = f"the arm driver failed: {report.message}"
            return self._finish(outcome, None) or self._result(
                MissionCode.EXECUTION_FAILED, outcome.error_msg
            )

        if not report.at_measure:
            outcome.error_code = OutcomeCode.EXECUTION_FAILED
            outcome.error_msg = f"the scoop could not be brought to the measuring pose: {report.message}"
            return self._finish(outcome, None) or self._result(
                MissionCode.EXECUTION_FAILED, outcome.error_msg
            )

        self._stage("measuring")
        t = time.perf_counter()
        try:
            volume = float(self.ports.measure())
            if not math.isfinite(volume):
                raise StageError(MissionCode.MEASUREMENT_FAILED, f"the measured volume is {volume}")
        except StageError as err:
            outcome.error_code = OutcomeCode.MEASUREMENT_FAILED
            outcome.error_msg = f"the volume could not be measured: {err}"
            return self._finish(outcome, None) or self._result(
                MissionCode.MEASUREMENT_FAILED, outcome.error_msg
            )
        timings["measure"] = time.perf_counter() - t
        outcome.volume = volume
        outcome.reached_threshold = volume >= self.goal.threshold_volume
        if not report.ok:
            outcome.error_code = OutcomeCode.EXECUTION_FAILED
            outcome.error_msg = f"the arm driver aborted and retracted: {report.message}"
        if not report.in_soil:
            outcome.error_msg += " (before the blade reached the terrain: not a support sample)"
        keep = patches is not None and report.in_soil
        patch = patches[self.grid.patch_index[index]] if keep else None
        ended = self._finish(outcome, patch)
        if ended is not None:
            return ended
        if patch is not None:
            self.support = self.support.add(patch, action.depth, action.stiffness, volume)
        if outcome.reached_threshold:
            return self._result(
                MissionCode.SUCCESS,
                f"attempt {n} scooped {volume:.3e} m^3 >= {self.goal.threshold_volume:.3e} m^3",
            )
        return None

    def _outcome(
        self,
        n: int,
        observation: Observation,
        ranking: Ranking,
        index: int,
        rank: int,
        surface: np.ndarray,
        timings: dict[str, float],
    ) -> Attempt:
        return Attempt(
            attempt=n,
            observation_id=observation.observation_id,
            action=Action(*self.grid.action(index)),
            surface_z=float(surface[self.grid.patch_index[index]]),
            policy=self.spec.name,
            predicted_mean=float(ranking.mean[index]),
            predicted_std=float(ranking.std[index]),
            acquisition=float(ranking.acquisition[index]),
            rank=int(rank),
            volume=0.0,
            threshold_volume=self.goal.threshold_volume,
            reached_threshold=False,
            error_code=OutcomeCode.SUCCESS,
            timings=timings,
        )

    def _belief(self, outcome: Attempt, ranking: Ranking, index: int, rank: int, scan: int = 2000) -> None:
        """Fill the outcome's runner-up and how the last decision's belief moved since.

        The runner-up is the first action ranked below the executed one (``rank``; those above
        it could not be planned) at another start: what the planner would have taken next."""
        start = self.grid.patch_index[index]
        after = ranking.order[rank + 1 : rank + 1 + scan]
        runner = next((int(i) for i in after if self.grid.patch_index[int(i)] != start), -1)
        if runner >= 0:
            outcome.runner_up = Action(*self.grid.action(runner))
            outcome.runner_up_mean = float(ranking.mean[runner])
            outcome.runner_up_std = float(ranking.std[runner])
        if self._last_decision is not None:
            chosen, previous_runner = self._last_decision
            outcome.previous_mean = float(ranking.mean[chosen])
            outcome.previous_std = float(ranking.std[chosen])
            if previous_runner >= 0:
                outcome.previous_runner_up_mean = float(ranking.mean[previous_runner])
                outcome.previous_runner_up_std = float(ranking.std[previous_runner])
        self._last_decision = (int(index), runner)

    def _finish(self, outcome: Attempt, patch: np.ndarray | None) -> MissionResult | None:
        """Record the outcome; a RECORD_FAILED result if that fails, else None."""
        outcome.stamp_ns = self.clock()
        self.attempts.append(outcome)
        t = time.perf_counter()
        try:
            self.record(outcome, patch)
        except Exception as err:
            return self._result(
                MissionCode.RECORD_FAILED, f"attempt {outcome.attempt} could not be recorded: {err}"
            )
        outcome.timings["record"] = time.perf_counter() - t
        if self.recorded is not None:
            self.recorded(outcome)
        return None
