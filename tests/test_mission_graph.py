"""The whole simulated graph (scoop_bringup/config/sim_mission.yaml) running sampling missions.

- A mission with a small budget returns a result whose every attempt is both on
  /scoop/outcomes and in the mission's MCAP record.
- Killing the mission node mid-mission (SIGKILL) and restarting it loses no outcome: the
  same goal resumes the mission from its record.
"""

from __future__ import annotations

import threading
import time

import pytest

from scoop_bringup.testing import (
    get_result,
    reset_test_terrain,
    send_goal,
    sim_mission_nodes,
    wait_for_action,
)
from scoop_msgs.action import CollectSample
from scoop_msgs.msg import ScoopOutcome
from scoop_planner.mission_record import read_record

pytestmark = [pytest.mark.graph, pytest.mark.slow]
ACTION = "/scoop_mission/collect_sample"
UNREACHABLE_B = 1.0  # m^3: no scoop reaches it, so a mission runs exactly its budget


def _graph_spec(tmp_path):
    return sim_mission_nodes(tmp_path / "records")


class Outcomes:
    def __init__(self, node):
        self.got: list[ScoopOutcome] = []
        self.lock = threading.Lock()
        node.create_subscription(ScoopOutcome, "/scoop/outcomes", self._on, 100)

    def _on(self, msg):
        with self.lock:
            self.got.append(msg)

    def wait(self, n, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                if len(self.got) >= n:
                    return list(self.got)
            time.sleep(0.1)
        raise TimeoutError(f"{len(self.got)} of {n} outcomes within {timeout} s")


def _prepare(ros_node, seed):
    reset_test_terrain(ros_node, seed)  # the mission node calibrates the empty scoop itself


def _policy():
    """codega-ucb with scoop_model's committed default model; vol-max (no model) until it exists."""
    from scoop_model.model_io import model_paths
    from scoop_model.scoring_node import default_model_path

    return "codega-ucb" if all(p.is_file() for p in model_paths(default_model_path())) else "vol-max"


def _goal(mission_id, budget):
    g = CollectSample.Goal()
    g.threshold_volume, g.max_attempts, g.policy, g.gamma = UNREACHABLE_B, budget, _policy(), -1.0
    g.mission_id = mission_id
    return g


def test_mission_outcomes_are_on_the_topic_and_in_the_record(graph, ros_node, tmp_path):
    nodes, base_dir = _graph_spec(tmp_path)
    outcomes = Outcomes(ros_node)
    graph.start(nodes, base_dir=base_dir)
    _prepare(ros_node, seed=11)
    client = wait_for_action(ros_node, CollectSample, ACTION, timeout=120)
    handle = send_goal(client, _goal("graph-small", 2), timeout=30)
    assert handle.accepted
    res = get_result(handle, timeout=600).result
    assert res.error_code == CollectSample.Result.BUDGET_EXHAUSTED, res.error_msg
    assert res.attempts == 2 and [o.attempt for o in res.outcomes] == [1, 2]
    # Every attempt is an executed, measured scoop (SUCCESS, or EXECUTION_FAILED = aborted and retracted,
    # then measured at the measuring pose).
    executed = (ScoopOutcome.SUCCESS, ScoopOutcome.EXECUTION_FAILED)
    assert all(o.error_code in executed and o.volume >= 0 for o in res.outcomes), [
        o.error_msg for o in res.outcomes
    ]
    got = outcomes.wait(2, timeout=30)
    rec = read_record(res.record_path)
    assert [o.attempt for o in got] == [o.attempt for o in rec.outcomes] == [1, 2]
    assert [o.volume for o in got] == [o.volume for o in rec.outcomes] == [o.volume for o in res.outcomes]
    assert sorted(rec.patches) == [1, 2]  # each scoop's support patch is recorded


def test_killed_mission_node_loses_no_outcome(graph, ros_node, tmp_path):
    nodes, base_dir = _graph_spec(tmp_path)
    outcomes = Outcomes(ros_node)
    g = graph.start(nodes, base_dir=base_dir)
    _prepare(ros_node, seed=12)
    client = wait_for_action(ros_node, CollectSample, ACTION, timeout=120)
    assert send_goal(client, _goal("graph-crash", 3), timeout=30).accepted
    outcomes.wait(1, timeout=600)
    g.kill("scoop_mission")
    seen = {o.attempt for o in outcomes.got}
    before = [o.attempt for o in read_record(tmp_path / "records" / "graph-crash.mcap").outcomes]
    assert seen <= set(before)
    g.restart("scoop_mission")
    end = time.monotonic() + 60
    while "ready:" not in g.output("scoop_mission") and time.monotonic() < end:
        time.sleep(0.2)
    client = wait_for_action(ros_node, CollectSample, ACTION, timeout=60)
    handle = None
    for _ in range(5):  # a just-restarted server may miss a request until discovery settles
        try:
            handle = send_goal(client, _goal("graph-crash", 3), timeout=5)
            break
        except TimeoutError:
            continue
    assert handle is not None and handle.accepted
    res = get_result(handle, timeout=600).result
    assert res.error_code == CollectSample.Result.BUDGET_EXHAUSTED, res.error_msg
    attempts = [o.attempt for o in res.outcomes]
    assert attempts == [1, 2, 3] and attempts[: len(before)] == before
    assert [o.attempt for o in read_record(res.record_path).outcomes] == attempts
    assert seen <= set(attempts)
