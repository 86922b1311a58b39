"""scoop_replay on records written by the mission code (the mission loop with the mission node's
recorder, over fake ports that stand for the graph), then read by the standard MCAP readers."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped

from scoop_experiments.replay import EXIT_DAMAGED, EXIT_NO_OBSERVATION, EXIT_OK, EXIT_USAGE, main
from scoop_msgs.msg import ScoopTrajectory
from scoop_perception.observation import Observation
from scoop_planner.action_grid import GridSpec, build_grid
from scoop_planner.conversions import attempt_to_outcome
from scoop_planner.mission import ExecutionReport, Mission, Patches, PlanResult, Posterior, validate_goal
from scoop_planner.mission_record import MissionRecordWriter, codec, parameter_header, record_path
from scoop_planner.mission_recorder import MissionRecorder

SPEC = GridSpec(x_count=3, y_count=2, yaw_count=4, depths=(0.03, 0.08))
GRID = build_grid(SPEC)
B = 1e-4
WRENCH = "/force_torque_sensor_broadcaster/wrench"


class Ports:
    """The graph as the mission sees it: a 48 x 64 camera 1 m above the tray looking down, a prior
    that likes action 0, a scripted volume per scoop; while a scoop executes the arm's wrench
    arrives (as raw CDR, as the node's subscription hands it over) at ``recorder.stream``."""

    def __init__(self, volumes):
        self.volumes = list(volumes)
        self.recorder: MissionRecorder | None = None
        self.n = 0

    def observe(self):
        self.n += 1
        rng = np.random.default_rng(self.n)
        K = np.array([[50.0, 0.0, 32.0], [0.0, 50.0, 24.0], [0.0, 0.0, 1.0]])
        T = np.diag([1.0, -1.0, -1.0, 1.0])
        T[2, 3] = 1.0
        rgb = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
        return Observation(
            f"obs-{self.n}", 10.0 + self.n, "camera", rgb, np.full((48, 64), 0.9, np.float32), K, T
        )

    def extract_patches(self, observation, grid):
        return Patches(np.zeros((grid.n_starts, 4, 2, 2), np.float32), np.full(grid.n_starts, 0.1))

    def score(self, observation, patches, grid, support):
        mean = np.linspace(5e-5, 1e-5, len(grid))
        return Posterior(mean, np.full(len(grid), 1e-5 / (1 + len(support))))

    def height_map(self, observation):
        raise AssertionError("model policies only")

    def plan(self, action, surface_z):
        t = ScoopTrajectory()
        t.header.frame_id, t.tool_frame = "base_link", "scoop_tip"
        t.joint_names = [f"joint_{i}" for i in range(6)]
        t.time_from_start = [0.0, 1.0]
        t.joint_positions = [0.1 * i for i in range(12)]
        t.tool_poses = [0.4, 0.1, 0.2, 0.0, 0.0, 0.0, 1.0] * 2
        t.phase = bytes([0, 1])
        return PlanResult(True, plan=t)

    def execute(self, plan, action):
        for k in range(4):
            w = WrenchStamped()
            w.wrench.force.z = -10.0 * k
            self.recorder.stream(WRENCH, WrenchStamped, codec(WrenchStamped).encode(w))
        return ExecutionReport(True, True)

    def measure(self):
        return self.volumes.pop(0)


def run_mission(tmp_path, mission_id="r1", volumes=(2e-5, 3e-5, 2e-4), budget=5):
    """A mission as the node runs it, its record under tmp_path/records; returns the record's path."""
    path = record_path(tmp_path / "records", mission_id)
    goal = validate_goal(B, budget, "codega-ucb", 2.0, mission_id)
    params = {
        "grid.x_count": SPEC.x_count, "grid.x_step": SPEC.x_step, "grid.y_count": SPEC.y_count,
        "grid.y_step": SPEC.y_step, "grid.center": list(SPEC.center), "grid.yaw_count": SPEC.yaw_count,
        "grid.depths": list(SPEC.depths), "grid.stiffnesses": list(SPEC.stiffnesses),
        "models.codega_ucb": "", "models.greedy": "",
    }  # fmt: skip
    header = {
        "mission_id": mission_id, "threshold_volume": repr(B), "policy": goal.policy, "gamma": repr(goal.gamma),
        "max_attempts": str(budget), **parameter_header(params),
    }  # fmt: skip
    recorder = MissionRecorder(MissionRecordWriter(path, header), B)
    ports = Ports(volumes)
    ports.recorder = recorder
    mission = Mission(
        goal,
        GRID,
        ports,
        lambda a, patch: recorder.record(attempt_to_outcome(a, mission_id), patch),
        feedback=lambda _n, stage, _last, _best: recorder.stage(stage),
        decided=recorder.decided,
    )
    recorder.close(mission.run())
    return path


def test_standard_readers_list_and_decode_the_views_of_a_mission(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages

    path = run_mission(tmp_path)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    for topic, schema in {
        "/scoop_mission/observation/rgb/compressed": "sensor_msgs/msg/CompressedImage",
        "/scoop_mission/observation/depth": "sensor_msgs/msg/Image",
        "/scoop_mission/posterior/ucb": "sensor_msgs/msg/Image",
        "/scoop_mission/planned_path": "nav_msgs/msg/Path",
        WRENCH: "geometry_msgs/msg/WrenchStamped",
        "/scoop/outcomes": "scoop_msgs/msg/ScoopOutcome",
    }.items():
        assert topics[topic] == schema, topic
    with open(path, "rb") as f:
        decoded = [(m.channel.topic, m.ros_msg) for m in read_ros2_messages(f)]
    assert [msg.volume for t, msg in decoded if t == "/scoop/outcomes"] == [2e-5, 3e-5, 2e-4]
    assert [msg.wrench.force.z for t, msg in decoded if t == WRENCH][:4] == [0.0, -10.0, -20.0, -30.0]
    path_msg = next(msg for t, msg in decoded if t == "/scoop_mission/planned_path")
    assert path_msg.header.frame_id == "base_link" and len(path_msg.poses) == 2


def test_replay_prints_the_summary_and_redraws_the_figures_from_the_record_alone(tmp_path, capsys):
    path = run_mission(tmp_path)
    out = tmp_path / "replay"
    assert main([str(path), "--out", str(out)]) == EXIT_OK
    text = capsys.readouterr().out
    lines = text.splitlines()
    assert lines[0].startswith("[replay] mission r1: 3 attempts of a budget of 5, policy codega-ucb")
    assert "B = 100.0 cm^3" in lines[0]
    assert "[replay] grid 3 x 2 starts x 4 yaws x 2 depths x 2 stiffnesses" in text
    assert "[replay] terrain: not in the record" in text
    assert sum(line.startswith("attempt ") for line in lines) == 3
    assert "measured  200.0 cm^3 >= B" in text
    assert "[replay] volumes: 20.0, 30.0, 200.0 cm^3 vs B = 100.0 cm^3: attempt 3 reached B" in text
    assert "[replay] result: SUCCESS: attempt 3 scooped" in text
    for name in ("attempts.png", "strip.png"):
        data = (out / name).read_bytes()
        assert data[:4] == b"\x89PNG" and len(data) > 10_000, name


def test_a_run_folders_terrain_is_named_and_an_unfinished_mission_says_so(tmp_path, capsys):
    import json

    path = run_mission(tmp_path, "r2", volumes=(1e-5, 1e-5), budget=2)
    result = {"terrain": {"id": "t7", "seed": 3, "composition": "Partition", "materials": ["Gravel", "Sand"]},
              "result": {"mission_id": "r2"}}  # fmt: skip
    (tmp_path / "result.json").write_text(json.dumps(result))
    cut = tmp_path / "records" / "r2-cut.mcap"
    data = path.read_bytes()
    name = len(b"scoop_attempt").to_bytes(4, "little") + b"scoop_attempt"  # a metadata record's name
    second = data.index(name, data.index(name) + 1)  # attempt 2's checksum record
    cut.write_bytes(data[: second - 2000])  # a crash inside attempt 2's messages
    assert main([str(path), "--out", str(tmp_path / "a")]) == EXIT_OK
    text = capsys.readouterr().out
    assert "[replay] terrain: Partition of Gravel, Sand (terrain t7, seed 3" in text
    assert "[replay] result: BUDGET_EXHAUSTED: 2 attempts without reaching" in text
    assert main([str(cut), "--out", str(tmp_path / "b")]) == EXIT_OK
    text = capsys.readouterr().out
    assert "[replay] mission r2: 1 attempts" in text
    assert "[replay] result: no result recorded (the file was cut by a crash)" in text


def test_missing_damaged_and_older_records_exit_with_a_code_and_a_sentence(tmp_path, capsys):
    assert main([str(tmp_path / "nope.mcap")]) == EXIT_USAGE
    assert "no mission record at" in capsys.readouterr().err
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all, " * 10)
    assert main([str(junk)]) == EXIT_DAMAGED
    assert "not a readable MCAP mission record" in capsys.readouterr().err
    path = run_mission(tmp_path, "r3")
    data = bytearray(path.read_bytes())
    at = data.index(np.float64(-20.0).tobytes())  # attempt 1's wrench
    data[at : at + 8] = np.float64(-25.0).tobytes()
    path.write_bytes(bytes(data))
    assert main([str(path)]) == EXIT_DAMAGED
    assert "attempt 1 does not match its checksum" in capsys.readouterr().err
    old = record_path(tmp_path, "old")  # as records were before they held views
    with MissionRecordWriter(old, {"mission_id": "old", "threshold_volume": repr(B)}) as w:
        o = attempt_to_outcome(run_outcome(), "old")
        w.append(o, np.zeros((4, 2, 2), np.float32))
    assert main([str(old), "--out", str(tmp_path / "old-out")]) == EXIT_NO_OBSERVATION
    captured = capsys.readouterr()
    assert "[replay] mission old: 1 attempts" in captured.out and "holds no observation" in captured.err
    assert not (tmp_path / "old-out").exists()


def run_outcome():
    from scoop_planner.mission import Action, Attempt, OutcomeCode

    return Attempt(1, "obs-1", Action(0.0, 0.0, 0.0, 0.05, 1), 0.1, "codega-ucb", 3e-5, 1e-5, 5e-5, 0,
                   2e-5, B, False, OutcomeCode.SUCCESS, stamp_ns=1)  # fmt: skip


@pytest.mark.parametrize("argv", [[], ["a.mcap", "--bogus"]])
def test_bad_arguments_exit_2(argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
