"""scoop_mission's command line: every bad value is refused before anything is started or written."""

from __future__ import annotations

import json
import math
import os

import pytest

from scoop_experiments import mission_cli
from scoop_experiments.mission_cli import main, mission_domain, parser


@pytest.mark.parametrize(
    "flags",
    [
        ["--budget", "-1"],
        ["--budget", "70000"],
        ["--seed", "-3"],
        ["--seed", "abc"],
        ["--gamma", "nan"],
        ["--gamma", "inf"],
        ["--gamma", "101"],
        ["--threshold", "2"],
        ["--threshold", "0"],
        ["--threshold", "-1e-5"],
        ["--threshold", "nan"],
        ["--domain-id", "999"],
        ["--domain-id", "-1"],
        ["--timeout", "0"],
        ["--policy", "best"],
        ["--mission-id", "../../etc/passwd"],
        ["--foxglove", "70000"],
        ["--foxglove", "ws"],
        ["--interface", "127.0.0.1"],
        ["--peers", "perception-pc"],
        ["--only", ","],
        ["--max-participants", "0"],
    ],
)
def test_a_bad_value_exits_2_with_one_sentence_before_any_side_effect(flags, tmp_path, capsys, monkeypatch):
    started = []
    monkeypatch.setattr(mission_cli, "_run", lambda *a: started.append(a) or 0)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_:
        main([*flags, "--out", str(out), "--no-graph"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("scoop_mission: error: argument " + flags[0]), err
    assert "Traceback" not in "\n".join(err) and not out.exists() and not started


def test_an_output_folder_that_cannot_be_made_is_refused(capsys, monkeypatch):
    monkeypatch.setattr(mission_cli, "_run", lambda *a: pytest.fail("started"))
    with pytest.raises(SystemExit) as exit_:
        main(["--out", "/dev/null/x", "--no-graph"])
    assert exit_.value.code == 2 and "--out /dev/null/x" in capsys.readouterr().err


def test_no_graph_uses_the_running_graphs_domain():
    ap = parser()
    assert mission_domain(ap.parse_args(["--no-graph"]), {"ROS_DOMAIN_ID": "17"}) == 17
    assert mission_domain(ap.parse_args(["--no-graph"]), {}) == 42  # scoop_launch's default
    assert mission_domain(ap.parse_args(["--no-graph", "--domain-id", "5"]), {"ROS_DOMAIN_ID": "17"}) == 5


def test_split_graph_options_are_checked_before_anything_starts(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(mission_cli, "_run", lambda *a: pytest.fail("started"))
    out = tmp_path / "out"
    for flags, message in [
        (["--no-graph", "--only", "scoop_sim"], "--no-graph starts none"),
        (["--interface", "10.0.0.2"], "--interface and --peers go together"),
        (["--exclude", "scoop_simm"], "not nodes of this graph"),
    ]:
        with pytest.raises(SystemExit) as exit_:
            main([*flags, "--threshold", "1e-5", "--out", str(out)])
        assert exit_.value.code == 2 and message in capsys.readouterr().err, flags
        assert not out.exists()


def test_across_computers_the_mission_talks_through_the_peers_profile(tmp_path, monkeypatch):
    """--interface/--peers: the domain is the other computer's, and this process's own DDS
    participant (and the graph's) use the unicast profile, not the loopback one."""
    ap = parser()
    peers = ["--interface", "10.0.0.2", "--peers", "10.0.0.1"]
    assert mission_domain(ap.parse_args(peers), {"ROS_DOMAIN_ID": "17"}) == 17
    assert mission_domain(ap.parse_args(peers), {}) == 42  # scoop_launch's default, on the arm PC
    for key in ("FASTRTPS_DEFAULT_PROFILES_FILE", "ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, os.environ.get(key, ""))  # main exports the graph's; restored after
    seen = {}
    monkeypatch.setattr(
        mission_cli,
        "_run",
        lambda args, out, domain, sup: seen.update(domain=domain, env=dict(os.environ)) or 0,
    )
    out = tmp_path / "out"
    flags = ["--no-graph", *peers, "--domain-id", "9", "--threshold", "1e-5", "--policy", "vol-max"]
    assert main([*flags, "--out", str(out)]) == 0
    profile = out / "fastdds_peers.xml"
    assert seen["env"]["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(profile)
    assert seen["domain"] == 9 and seen["env"]["ROS_DOMAIN_ID"] == "9"
    assert "<address>10.0.0.2</address>" in profile.read_text()


def test_good_values_parse():
    args = parser().parse_args(["--budget", "0", "--gamma", "-1", "--threshold", "4e-5", "--seed", "14"])
    assert (args.budget, args.gamma, args.threshold, args.seed) == (0, -1.0, 4e-5, 14)


def test_the_foxglove_bridge_is_off_by_default_and_needs_the_graph(tmp_path, capsys, monkeypatch):
    assert parser().parse_args([]).foxglove is None
    assert parser().parse_args(["--foxglove"]).foxglove == 8765
    assert parser().parse_args(["--foxglove", "9000", "--seed", "3"]).foxglove == 9000
    monkeypatch.setattr(mission_cli, "_run", lambda *a: pytest.fail("started"))
    with pytest.raises(SystemExit) as exit_:
        main(["--no-graph", "--foxglove", "--out", str(tmp_path / "out")])
    assert exit_.value.code == 2 and "scoop_launch foxglove_bridge" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_result_json_has_no_nan():
    from scoop_model.cli_args import finite_or_none

    text = json.dumps(finite_or_none({"a": [math.nan, 1.0, {"b": math.inf}]}), allow_nan=False)
    assert json.loads(text) == {"a": [None, 1.0, {"b": None}]}


class _Future:
    def __init__(self, handle=None, answered: bool = True) -> None:
        self._handle, self._answered = handle, answered

    def done(self) -> bool:
        return self._answered

    def result(self):
        return self._handle


class _Handle:
    def __init__(self, accepted: bool) -> None:
        self.accepted = accepted


class _Client:
    """An action client whose goal answers come from a script: None = lost, else accepted?"""

    def __init__(self, answers: list) -> None:
        self.answers, self.sent, self.ids = list(answers), 0, []

    def send_goal_async(self, _goal, feedback_callback=None, goal_uuid=None):
        self.sent += 1
        self.ids.append(bytes(goal_uuid.uuid))
        a = self.answers.pop(0)
        return _Future(None, False) if a is None else _Future(_Handle(a))


def test_a_goal_whose_answer_is_lost_is_sent_again_with_its_id(monkeypatch, capsys):
    import threading

    monkeypatch.setattr(mission_cli, "GOAL_ANSWER_S", 0.1)
    never = threading.Event()
    lost_then_accepted = _Client([None, True])
    assert mission_cli._send_goal(lost_then_accepted, object(), never, timeout=5.0).accepted
    assert lost_then_accepted.sent == 2 and "sending it again" in capsys.readouterr().out
    assert len(set(lost_then_accepted.ids)) == 1  # the copy carries the same goal id
    # Refused after a lost answer: the lost copy runs (the node takes one mission, an id once):
    # followed by its id, not sent again and again (a new id would be refused while it runs).
    refused_while_running = _Client([None, False, True])
    handle = mission_cli._send_goal(refused_while_running, object(), never, timeout=5.0)
    assert handle.accepted and refused_while_running.sent == 2
    assert bytes(handle.goal_id.uuid) == refused_while_running.ids[0]
    # Refused at the first answer: refused, not sent again.
    refused = _Client([False, True])
    assert mission_cli._send_goal(refused, object(), never, timeout=5.0) is None and refused.sent == 1
    # Never answered: None once the timeout is spent.
    assert mission_cli._send_goal(_Client([None] * 50), object(), never, timeout=0.35) is None


def test_keep_terrain_resets_nothing_and_a_default_run_resets_the_simulator(capsys):
    from types import SimpleNamespace

    def refuse(*_a):
        pytest.fail("--keep-terrain called a service")

    kept = mission_cli.prepare_terrain(parser().parse_args(["--keep-terrain", "--no-graph"]), refuse)
    assert kept == ("", "", []) and "as it is" in capsys.readouterr().out

    calls = []

    def reset(srv_type, name, request):
        calls.append((srv_type.__name__, name, request.seed))
        return SimpleNamespace(
            error_code=0, error_msg="", terrain_id="t5", composition="single", materials=["Sand"]
        )

    assert mission_cli.prepare_terrain(parser().parse_args(["--seed", "5"]), reset) == (
        "t5",
        "single",
        ["Sand"],
    )
    assert calls == [("ResetTerrain", "/scoop_sim/reset_terrain", 5)]

    def fail(*_a):
        return SimpleNamespace(error_code=1, error_msg="no such material")

    assert mission_cli.prepare_terrain(parser().parse_args([]), fail) is None
    assert "no such material" in capsys.readouterr().out


def test_every_attempt_prints_its_stage_times_and_the_result_a_table_with_medians():
    from scoop_msgs.msg import ScoopOutcome

    outcomes = []
    for n, execute in ((1, 8.0), (2, 6.0), (3, 7.0)):
        o = ScoopOutcome(attempt=n)
        for stage in mission_cli.STAGES:
            setattr(o.stage_times, stage, 0.5)
        o.stage_times.execute = execute
        outcomes.append(o)
    outcomes[2].stage_times.record = math.nan  # as published: recorded after the message was made
    line = mission_cli.format_stages(outcomes[2])
    assert "observe 0.50 s" in line and "record" not in line.split("total")[0]
    table = mission_cli.stage_table(outcomes).splitlines()
    assert table[0].split() == ["attempt", *mission_cli.STAGES]
    assert table[3].split()[-1] == "-"  # attempt 3's record time unknown
    assert table[-2].split()[0] == "median" and table[-2].split()[7] == "7.00"  # execute
    # the overhead leaves out the arm's motion (move, execute): 7 stages x 0.5 s, attempt 3's 6
    assert table[-1] == "overhead outside arm motion (move, execute): median 3.50 s over 3 attempts"
