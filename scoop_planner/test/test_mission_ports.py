"""The mission's ports: a busy server is asked again with backoff, within the call's timeout."""

from __future__ import annotations

import itertools
import threading
import time

import pytest

from scoop_msgs.action import ExecuteScoop
from scoop_msgs.msg import ScoopTrajectory
from scoop_planner.mission import MissionCode, StageError
from scoop_planner.mission_ports import met_the_terrain, retry_while_busy


def gave_up(answer):
    return StageError(MissionCode.SCORING_FAILED, f"still busy: {answer}")


def test_busy_answers_are_retried_with_growing_waits():
    asked: list[float] = []
    answers = iter(["busy", "busy", "busy", "scored"])

    def attempt(left: float) -> str:
        asked.append(time.monotonic())
        return next(answers)

    out = retry_while_busy(attempt, lambda a: a == "busy", 10.0, threading.Event(), gave_up, (0.05, 0.1))
    assert out == "scored" and len(asked) == 4
    waits = [b - a for a, b in itertools.pairwise(asked)]
    assert waits[0] >= 0.05 and waits[1] >= 0.1 and waits[2] >= 0.1  # doubled, then capped


def test_a_server_busy_past_the_timeout_fails_the_stage():
    t0 = time.monotonic()
    with pytest.raises(StageError) as err:
        retry_while_busy(
            lambda left: "busy", lambda a: a == "busy", 0.5, threading.Event(), gave_up, (0.05, 0.2)
        )
    assert err.value.code == MissionCode.SCORING_FAILED and "still busy" in str(err.value)
    assert time.monotonic() - t0 < 1.0


def test_a_shutdown_ends_the_wait_at_once():
    stop = threading.Event()
    threading.Timer(0.1, stop.set).start()
    t0 = time.monotonic()
    with pytest.raises(StageError) as err:
        retry_while_busy(lambda left: "busy", lambda a: a == "busy", 30.0, stop, gave_up, (5.0, 5.0))
    assert err.value.code == MissionCode.CANCELED and time.monotonic() - t0 < 1.0


class _GoalFuture:
    def __init__(self, handle=None) -> None:
        self.handle = handle

    def result(self):
        return self.handle


class _GoalServer:
    """An action client whose server takes a goal id once; ``lose`` = answers dropped in order."""

    def __init__(self, lose: list[bool], busy: bool = False) -> None:
        self.lose, self.busy, self.ids, self.accepted_ids = list(lose), busy, [], set()

    def send_goal_async(self, goal, feedback_callback=None, goal_uuid=None):
        from types import SimpleNamespace

        key = bytes(goal_uuid.uuid)
        self.ids.append(key)
        accepted = not self.busy and key not in self.accepted_ids
        if accepted:
            self.accepted_ids.add(key)
        lost = self.lose.pop(0) if self.lose else False
        return _GoalFuture(None if lost else SimpleNamespace(accepted=accepted, goal_id=goal_uuid))


def _wait(future, timeout) -> bool:
    if future.handle is None:
        time.sleep(timeout)  # an unanswered request: the caller waits its whole timeout
    return future.handle is not None


def test_a_goal_whose_answer_is_lost_is_sent_again_with_its_id_and_runs_once():
    from scoop_msgs.action import ExecuteScoop
    from scoop_node.goals import send_goal_once

    # Answered at once: one copy.
    server = _GoalServer([])
    assert send_goal_once(server, ExecuteScoop, object(), None, _wait).accepted and len(server.ids) == 1
    # Accepted, answer lost; the copy (same id) is refused as a known id: the goal is followed by its id.
    server = _GoalServer([True])
    handle = send_goal_once(server, ExecuteScoop, object(), None, _wait, resend_s=0.01)
    assert len(server.ids) == 2 and len(set(server.ids)) == 1 and len(server.accepted_ids) == 1
    assert handle.accepted and bytes(handle.goal_id.uuid) == server.ids[0]
    # Refused at the first answer (a busy server): refused, not sent again.
    server = _GoalServer([], busy=True)
    assert not send_goal_once(server, ExecuteScoop, object(), None, _wait).accepted and len(server.ids) == 1
    # Never answered: None once the time is spent.
    server = _GoalServer([True] * 100)
    assert send_goal_once(server, ExecuteScoop, object(), None, _wait, resend_s=0.01, total_s=0.05) is None


class _RespawningServer:
    """A service client whose server process is killed with the first request and respawned at once:
    the old process's reply endpoint lingers in the graph a moment, beside the new one (discovery
    never shows the service unavailable)."""

    def __init__(self) -> None:
        self.srv_name = "/scoop_scorer/score_actions"
        self.requests: list[object] = []
        self.removed = 0
        self.endpoints = {b"old"}
        self.shut_down = False  # the node's context (rclpy's SIGINT handler shuts it down)

    def wait_for_service(self, timeout_sec=None) -> bool:
        return True

    def service_is_ready(self) -> bool:
        return bool(self.endpoints)

    def call_async(self, request):
        from rclpy.task import Future

        self.requests.append(request)
        future = Future()
        if len(self.requests) == 1:  # the process dies with the request; its successor starts
            self.endpoints = {b"old", b"new"}
            threading.Timer(0.2, lambda: setattr(self, "endpoints", {b"new"})).start()
        else:
            future.set_result("answer")
        return future

    def remove_pending_request(self, future) -> None:
        self.removed += 1


def _ports(server: _RespawningServer):
    from types import SimpleNamespace

    from scoop_planner.mission_ports import PortConfig, RosPorts

    ports = object.__new__(RosPorts)  # no graph: the node answers graph queries from the fake server
    ports.config = PortConfig(wait_for_server=5.0)
    ports.stop = threading.Event()
    ports.node = SimpleNamespace(
        get_publishers_info_by_topic=lambda topic, no_mangle=False: (
            [SimpleNamespace(endpoint_gid=list(g)) for g in sorted(server.endpoints)]
            if topic == f"rr{server.srv_name}Reply" and no_mangle
            else []
        ),
        get_logger=lambda: SimpleNamespace(warn=lambda msg: None),
        context=SimpleNamespace(ok=lambda: not server.shut_down),
    )
    return ports


def test_a_request_lost_with_a_respawned_server_is_noticed_and_a_stateless_one_asked_again():
    # Stateless (scoring, planning): asked again of the new process, answered within the timeout.
    server = _RespawningServer()
    t0 = time.monotonic()
    answer = _ports(server)._call(server, "req", 60.0, MissionCode.SCORING_FAILED, "scoring", stateless=True)
    assert answer == "answer" and server.requests == ["req", "req"] and server.removed == 1
    assert time.monotonic() - t0 < 5.0  # not the 60 s timeout
    # Otherwise the stage fails at once, naming the service whose process died.
    server = _RespawningServer()
    t0 = time.monotonic()
    with pytest.raises(StageError) as err:
        _ports(server)._call(server, "req", 60.0, MissionCode.MEASUREMENT_FAILED, "measurement")
    assert err.value.code == MissionCode.MEASUREMENT_FAILED and server.srv_name in str(err.value)
    assert "gone" in str(err.value) and len(server.requests) == 1 and time.monotonic() - t0 < 5.0


def test_a_force_limit_on_the_approach_met_the_terrain_other_approach_aborts_did_not():
    """Found on the Fig. 7 terrain: the blade pressed on the Cardboard Sheet before its planned
    entry (86 N on the approach); counted as no support sample, the mission chose the same
    action four times."""
    R, P = ExecuteScoop.Result, ScoopTrajectory
    assert met_the_terrain(R.FORCE_LIMIT, P.PHASE_APPROACH)
    assert not met_the_terrain(R.TRACKING_ERROR, P.PHASE_APPROACH)
    assert met_the_terrain(R.TRACKING_ERROR, P.PHASE_PENETRATE)
    assert met_the_terrain(R.FORCE_LIMIT, P.PHASE_DRAG)


def test_a_driver_not_active_yet_is_asked_again_then_named():
    """The arm driver (a lifecycle node) answers NOT_ACTIVE until scoop_lifecycle activates it (a
    respawned driver serves before it is active): the goal is sent again; a driver that stays
    inactive for wait_for_server s fails the stage with its sentence."""
    from scoop_planner.mission import ExecutionReport

    R = ExecuteScoop.Result
    inactive = (
        ExecutionReport(False, False, "code 7 in before any feedback: the arm driver is inactive"),
        R.NOT_ACTIVE,
    )
    answers = iter([inactive, inactive, (ExecutionReport(True, True, ""), R.SUCCESS)])
    ports = _ports(_RespawningServer())
    ports._run_trajectory_once = lambda plan, stiffness, max_force: next(answers)
    assert ports._run_trajectory("plan", 1).ok
    ports.config = type(ports.config)(wait_for_server=0.5)
    ports._run_trajectory_once = lambda plan, stiffness, max_force: inactive
    with pytest.raises(StageError) as err:
        ports._run_trajectory("plan", 1)
    assert err.value.code == MissionCode.EXECUTION_FAILED
    assert "stayed not active for 0.5 s" in str(err.value) and "the arm driver is inactive" in str(err.value)


def test_a_driver_still_running_a_dead_clients_scoop_is_asked_again_until_it_is_free():
    """A respawned mission node's first goal meets a driver still executing the scoop its killed
    process sent (the driver rejects goals while busy): the goal is sent again until the driver
    takes it; one that keeps rejecting for execute_timeout s fails the stage, named."""
    from scoop_planner.mission import ExecutionReport
    from scoop_planner.mission_ports import REJECTED_BUSY

    R = ExecuteScoop.Result
    busy = (ExecutionReport(False, False, "rejected the scoop goal (it is executing another)"), REJECTED_BUSY)
    answers = iter([busy, busy, (ExecutionReport(True, True, ""), R.SUCCESS)])
    ports = _ports(_RespawningServer())
    ports._run_trajectory_once = lambda plan, stiffness, max_force: next(answers)
    assert ports._run_trajectory("plan", 1).ok
    ports.config = type(ports.config)(execute_timeout=0.5)
    ports._run_trajectory_once = lambda plan, stiffness, max_force: busy
    with pytest.raises(StageError) as err:
        ports._run_trajectory("plan", 1)
    assert err.value.code == MissionCode.EXECUTION_FAILED
    assert "kept rejecting the goal for 0.5 s" in str(err.value)


def test_a_free_move_is_planned_again_from_where_the_busy_driver_left_the_arm():
    """The respawned node's recovery move was planned while the dead process's move still ran
    (CI: "the trajectory starts 0.300 m from the arm's current pose"): after each rejection the
    move is planned anew before it is sent, and once more after INVALID_TRAJECTORY; a scoop
    (no replan) is sent as it was."""
    from scoop_planner.mission import ExecutionReport
    from scoop_planner.mission_ports import REJECTED_BUSY

    R = ExecuteScoop.Result
    busy = (ExecutionReport(False, False, "rejected the scoop goal (it is executing another)"), REJECTED_BUSY)
    done = (ExecutionReport(True, True, ""), R.SUCCESS)
    moved = (ExecutionReport(False, False, "code 5: the trajectory starts 0.300 m from the arm's pose"), 5)
    ports = _ports(_RespawningServer())
    plans = iter(["plan from here", "plan from there", "plan from the end"])
    sent: list[str] = []

    def run(answers):
        answers = iter(answers)

        def once(plan, stiffness, max_force):
            sent.append(plan)
            return next(answers)

        return once

    ports._run_trajectory_once = run([busy, busy, done])
    assert ports._run_trajectory(next(plans), 1, replan=lambda: next(plans)).ok
    assert sent == ["plan from here", "plan from there", "plan from the end"]
    sent.clear()
    ports._run_trajectory_once = run([moved, done])
    assert ports._run_trajectory("stale", 1, replan=lambda: "fresh").ok
    assert sent == ["stale", "fresh"]
    sent.clear()
    ports._run_trajectory_once = run([busy, done])
    assert ports._run_trajectory("scoop", 1).ok and sent == ["scoop", "scoop"]


def test_an_rcl_call_failing_after_a_signal_shut_the_context_down_cancels_the_stage():
    """CI of 786c238: Ctrl-C during the move to the observing pose. rclpy's SIGINT handler shut
    the mission node's context down before on_stop set ``stop``; the move thread's next graph
    query raised RCLError "context is invalid", and the record ended EXECUTION_FAILED instead of
    CANCELED. A wait, and the move thread, now end CANCELED whenever the context is down."""
    from rclpy.task import Future

    from scoop_planner.mission_ports import ViewMove

    server = _RespawningServer()
    ports = _ports(server)

    def query_after_shutdown(topic, no_mangle=False):
        server.shut_down = True
        raise RuntimeError("Failed to get information by topic: the node's context is invalid")

    ports.node.get_publishers_info_by_topic = query_after_shutdown
    with pytest.raises(StageError) as err:
        ports._wait(Future(), 5.0, lambda: ports._reply_endpoints(server.srv_name) and "")
    assert err.value.code == MissionCode.CANCELED and "shutting down" in str(err.value)
    # The same error with the context up is no shutdown: it is raised as it is.
    server.shut_down = False
    ports.node.get_publishers_info_by_topic = lambda topic, no_mangle=False: 1 / 0
    with pytest.raises(ZeroDivisionError):
        ports._wait(Future(), 5.0, lambda: ports._reply_endpoints(server.srv_name) and "")

    def move_thread(shut_down: bool) -> StageError | None:
        def run_trajectory(*args, **kwargs):
            server.shut_down = shut_down
            raise RuntimeError("Failed to get information by topic: the node's context is invalid")

        move = object.__new__(ViewMove)
        move._ports, move._what, move._done, move.ended = (
            ports,
            "move to the observing pose",
            threading.Event(),
            None,
        )
        move.error = None
        ports._run_trajectory = run_trajectory
        move._run("trajectory")
        return move.error

    assert move_thread(shut_down=True).code == MissionCode.CANCELED
    assert move_thread(shut_down=False).code == MissionCode.EXECUTION_FAILED
