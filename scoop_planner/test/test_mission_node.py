"""The mission node as a process, against fake perception/model/planner/driver servers in the test.

Checks the ROS side of the mission: goal validation, the result, outcomes on /scoop/outcomes and in
the MCAP record, cancel, and resuming after the node is killed mid-mission.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from rclpy.action import ActionServer, CancelResponse
from rclpy.callback_groups import ReentrantCallbackGroup

from scoop_bringup.testing import get_result, send_goal, wait_for_action
from scoop_msgs.action import CollectSample, ExecuteScoop
from scoop_msgs.msg import ScoopOutcome
from scoop_msgs.srv import (
    CaptureObservation,
    ExtractPatches,
    MeasureVolume,
    PlanFirstFeasible,
    PlanScoopTrajectory,
    ScoreActions,
)
from scoop_perception.conversions import observation_to_msg
from scoop_perception.observation import Observation
from scoop_planner.mission_record import read_record

pytestmark = pytest.mark.graph
ACTION = "/scoop_mission/collect_sample"
B = 1e-4


class FakeGraph:
    """Services and the arm action on the test's node; volumes come from a script. While it
    executes a scoop it publishes the arm's tool pose, wrench and joint states (ARM_STATES each)."""

    ARM_STATES = 5

    def __init__(self, node, volumes, exec_delay=0.0):
        from geometry_msgs.msg import PoseStamped, WrenchStamped
        from sensor_msgs.msg import JointState

        self.arm_pubs = [
            node.create_publisher(PoseStamped, "/cartesian_compliance_controller/current_pose", 100),
            node.create_publisher(WrenchStamped, "/force_torque_sensor_broadcaster/wrench", 100),
            node.create_publisher(JointState, "/joint_states", 100),
        ]
        self.arm_messages = (PoseStamped, WrenchStamped, JointState)
        self.volumes = list(volumes)
        self.exec_delay = exec_delay
        self.support_sizes: list[int] = []
        self.executed = 0
        self.n_obs = 0
        group = ReentrantCallbackGroup()
        node.create_service(CaptureObservation, "/scoop_capture/capture", self.capture, callback_group=group)
        node.create_service(
            ExtractPatches, "/scoop_patches/extract_patches", self.patches, callback_group=group
        )
        node.create_service(ScoreActions, "/scoop_scorer/score_actions", self.score, callback_group=group)
        node.create_service(PlanScoopTrajectory, "/scoop_trajectory/plan", self.plan, callback_group=group)
        node.create_service(
            PlanFirstFeasible, "/scoop_trajectory/plan_first", self.plan_first, callback_group=group
        )
        node.create_service(MeasureVolume, "/scoop_volume/measure", self.measure, callback_group=group)
        self.server = ActionServer(
            node,
            ExecuteScoop,
            "/scoop_arm_driver/execute_scoop",
            self.execute,
            cancel_callback=lambda _g: CancelResponse.ACCEPT,
            callback_group=group,
        )

    def capture(self, req, res):
        self.n_obs += 1
        K = np.array([[4.0, 0.0, 1.5], [0.0, 4.0, 1.5], [0.0, 0.0, 1.0]])
        blank = Observation(
            f"obs-{self.n_obs}",
            0.0,
            "camera",
            np.zeros((4, 4, 3), np.uint8),
            np.ones((4, 4), np.float32),
            K,
            np.eye(4),
        )
        res.observation = observation_to_msg(blank)
        return res

    def patches(self, req, res):
        n = len(req.x)
        res.count, res.channels, res.height, res.width = n, 4, 2, 2
        p = np.zeros((n, 4, 2, 2), np.float32)
        p[:, 0, 0, 0] = np.arange(n)
        res.patches = p.ravel().tolist()
        res.surface_z = [0.1] * n
        res.observation_id = req.observation_id
        return res

    def score(self, req, res):
        n = len(req.patch_index)
        self.support_sizes.append(len(req.support_volume))
        res.mean = np.linspace(3e-5, 1e-5, n).tolist()
        res.std = [1e-5] * n
        return res

    def plan(self, req, res):
        res.trajectory.time_from_start = [0.0, 1.0]
        return res

    def plan_first(self, req, res):
        res.index, res.planned = 0, 1
        t = res.trajectory
        t.header.frame_id, t.tool_frame = "base_link", "scoop_tip"
        t.joint_names = [f"joint_{i}" for i in range(6)]
        t.time_from_start = [0.0, 1.0]
        t.joint_positions = [0.1 * i for i in range(12)]
        t.tool_poses = [0.4, 0.1, 0.2, 0.0, 0.0, 0.0, 1.0] * 2
        t.phase = bytes([0, 1])
        return res

    def execute(self, goal_handle):
        for k in range(self.ARM_STATES):  # the arm's state during the scoop
            pose, wrench, joints = (cls() for cls in self.arm_messages)
            pose.header.frame_id, pose.pose.position.z = "base_link", 0.2 - 0.01 * k
            wrench.header.frame_id, wrench.wrench.force.z = "tool0_controller", -5.0 * k
            joints.name, joints.position = [f"joint_{i}" for i in range(6)], [0.1 * k] * 6
            for pub, msg in zip(self.arm_pubs, (pose, wrench, joints), strict=True):
                pub.publish(msg)
            time.sleep(0.02)
        # delivered before the scoop ends (a loaded machine held one back 0.2 s: 14 of 15 recorded)
        time.sleep(1.0)
        end = time.monotonic() + self.exec_delay
        while time.monotonic() < end:
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                return ExecuteScoop.Result(error_code=ExecuteScoop.Result.CANCELED, error_msg="cancelled")
            time.sleep(0.02)
        self.executed += 1
        goal_handle.succeed()
        return ExecuteScoop.Result(error_code=ExecuteScoop.Result.SUCCESS)

    def measure(self, req, res):
        res.volume = self.volumes[min(self.executed, len(self.volumes)) - 1]
        return res


def start_mission_node(graph, tmp_path, **params):
    spec = [
        {
            "package": "scoop_planner",
            "executable": "mission_node",
            "name": "scoop_mission",
            "parameters": [
                {
                    "record_dir": str(tmp_path / "records"),
                    "grid.x_count": 3,
                    "grid.y_count": 2,
                    "calibrate_on_start": False,
                    "observe.clear_view": False,  # the fake world has no arm to move out of view
                    **params,
                }
            ],
        }
    ]
    return graph.start(spec)


def wait_until(condition, timeout):
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise TimeoutError("condition not met")
        time.sleep(0.1)


def send_goal_retrying(client, g, tries=5):
    """Send a goal; a server that just restarted may miss requests until discovery settles."""
    for _ in range(tries - 1):
        try:
            return send_goal(client, g, timeout=5)
        except TimeoutError:
            continue
    return send_goal(client, g, timeout=5)


def goal(mission_id="", budget=5, policy="", threshold=B):
    g = CollectSample.Goal()
    g.threshold_volume, g.max_attempts, g.policy, g.gamma, g.mission_id = (
        threshold,
        budget,
        policy,
        -1.0,
        mission_id,
    )
    return g


class Outcomes:
    def __init__(self, node):
        self.got: list[ScoopOutcome] = []
        self.lock = threading.Lock()
        node.create_subscription(ScoopOutcome, "/scoop/outcomes", self._on, 100)

    def _on(self, msg):
        with self.lock:
            self.got.append(msg)

    def wait(self, n, timeout=30.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                if len(self.got) >= n:
                    return list(self.got)
            time.sleep(0.05)
        raise TimeoutError(f"{len(self.got)} of {n} outcomes")


def test_mission_result_topic_and_record_agree_and_bad_goals_are_answered(graph, ros_node, tmp_path):
    fake = FakeGraph(ros_node, volumes=[1e-5, 2e-5, 2e-4])
    outcomes = Outcomes(ros_node)
    g = start_mission_node(graph, tmp_path)
    client = wait_for_action(ros_node, CollectSample, ACTION, timeout=30)

    bad = get_result(send_goal(client, goal(policy="thompson")), timeout=30).result
    assert (
        bad.error_code == CollectSample.Result.INVALID_GOAL
        and "codega-ucb, greedy, vol-max, random" in bad.error_msg
    )
    bad = get_result(send_goal(client, goal(threshold=-1.0)), timeout=30).result
    assert bad.error_code == CollectSample.Result.INVALID_GOAL and "threshold_volume" in bad.error_msg

    feedback = []
    handle = send_goal(client, goal("m-ok"), feedback_callback=lambda fb: feedback.append(fb.feedback))
    assert handle.accepted
    res = get_result(handle, timeout=60).result
    assert res.success and res.error_code == CollectSample.Result.SUCCESS and res.attempts == 3
    assert [o.attempt for o in res.outcomes] == [1, 2, 3]
    assert res.best_volume == pytest.approx(2e-4) and res.outcomes[-1].reached_threshold
    assert fake.support_sizes == [0, 1, 2]  # codega-ucb sends the support set
    got = outcomes.wait(3)
    rec = read_record(res.record_path)
    assert [o.attempt for o in got] == [o.attempt for o in rec.outcomes] == [1, 2, 3]
    assert [o.volume for o in got] == [o.volume for o in rec.outcomes] == [o.volume for o in res.outcomes]
    assert sorted(rec.patches) == [1, 2, 3] and rec.patches[1].shape == (4, 2, 2)
    assert {fb.stage for fb in feedback} >= {"observing", "scoring", "planning", "executing", "measuring"}
    check_record_views(res.record_path, attempts=3)
    # The record copied under another mission id is foreign; a damaged one names its attempt.
    records = tmp_path / "records"
    (records / "m-copy.mcap").write_bytes((records / "m-ok.mcap").read_bytes())
    bad = get_result(send_goal(client, goal("m-copy")), timeout=30).result
    assert bad.error_code == CollectSample.Result.RECORD_FAILED and "not 'm-copy'" in bad.error_msg, (
        bad.error_msg
    )
    data = bytearray((records / "m-ok.mcap").read_bytes())
    at = data.index(np.float64(2e-5).tobytes())  # attempt 2's measured volume
    data[at : at + 8] = np.float64(1.8e34).tobytes()
    (records / "m-ok.mcap").write_bytes(bytes(data))
    bad = get_result(send_goal(client, goal("m-ok")), timeout=30).result
    assert bad.error_code == CollectSample.Result.RECORD_FAILED and "attempt 2" in bad.error_msg, (
        bad.error_msg
    )

    # Greedy is non-adaptive: no support set reaches the scorer.
    fake.volumes, fake.executed, fake.support_sizes = [1e-5], 0, []
    res = get_result(send_goal(client, goal("m-greedy", budget=2, policy="greedy")), timeout=60).result
    assert res.error_code == CollectSample.Result.BUDGET_EXHAUSTED and res.attempts == 2
    assert fake.support_sizes == [0, 0]
    assert g.alive("scoop_mission")


def check_record_views(path, attempts):
    """The record opened by the standard MCAP readers: every attempt's views are there, decoded."""
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    counts = summary.statistics.channel_message_counts
    by_topic = {
        c.topic: (summary.schemas[c.schema_id].name, counts.get(c.id, 0)) for c in summary.channels.values()
    }
    per_attempt = {
        "/scoop_mission/observation/rgb/compressed": "sensor_msgs/msg/CompressedImage",
        "/scoop_mission/observation/depth": "sensor_msgs/msg/Image",
        "/scoop_mission/observation/camera_info": "sensor_msgs/msg/CameraInfo",
        "/scoop_mission/observation/camera_pose": "geometry_msgs/msg/PoseStamped",
        "/scoop_mission/posterior/ucb": "sensor_msgs/msg/Image",
        "/scoop_mission/posterior/mean/raw": "sensor_msgs/msg/Image",
        "/scoop_mission/decision_markers": "visualization_msgs/msg/MarkerArray",
        "/scoop_mission/planned_trajectory": "trajectory_msgs/msg/JointTrajectory",
        "/scoop_mission/planned_path": "nav_msgs/msg/Path",
        "/scoop/outcomes": "scoop_msgs/msg/ScoopOutcome",
    }
    for topic, schema in per_attempt.items():
        assert by_topic.get(topic) == (schema, attempts), (topic, by_topic.get(topic))
    streams = {
        "/cartesian_compliance_controller/current_pose": "geometry_msgs/msg/PoseStamped",
        "/force_torque_sensor_broadcaster/wrench": "geometry_msgs/msg/WrenchStamped",
        "/joint_states": "sensor_msgs/msg/JointState",
    }
    for topic, schema in streams.items():  # only what arrived while a scoop executed
        assert by_topic.get(topic) == (schema, attempts * FakeGraph.ARM_STATES), (topic, by_topic.get(topic))
    with open(path, "rb") as f:
        decoded = {}
        for m in read_ros2_messages(f):
            decoded.setdefault(m.channel.topic, []).append(m)
    rgb = decoded["/scoop_mission/observation/rgb/compressed"][0].ros_msg
    assert rgb.format == "png" and bytes(rgb.data[:4]) == b"\x89PNG"
    assert decoded["/scoop_mission/observation/depth"][0].ros_msg.encoding == "32FC1"
    assert decoded["/scoop_mission/posterior/ucb/raw"][0].ros_msg.header.frame_id == "tray"
    wrench = [m.ros_msg.wrench.force.z for m in decoded["/force_torque_sensor_broadcaster/wrench"]]
    assert wrench[: FakeGraph.ARM_STATES] == [-5.0 * k for k in range(FakeGraph.ARM_STATES)]
    poses = decoded["/cartesian_compliance_controller/current_pose"]
    assert poses[0].ros_msg.header.frame_id == "base_link"
    jt = decoded["/scoop_mission/planned_trajectory"][0].ros_msg
    assert [list(p.positions) for p in jt.points] == [
        [0.1 * i for i in range(6)],
        [0.1 * i for i in range(6, 12)],
    ]
    # each attempt's views are logged before its outcome, which follows its scoop
    outcomes = decoded["/scoop/outcomes"]
    assert [m.ros_msg.attempt for m in outcomes] == list(range(1, attempts + 1))
    assert all(p.log_time_ns <= outcomes[p.sequence_count - 1].log_time_ns for p in poses)
    assert read_record(path).result["code"] == "SUCCESS"


def test_cancel_stops_the_mission(graph, ros_node, tmp_path):
    fake = FakeGraph(ros_node, volumes=[1e-5] * 20, exec_delay=1.0)
    start_mission_node(graph, tmp_path)
    client = wait_for_action(ros_node, CollectSample, ACTION, timeout=30)
    handle = send_goal(client, goal("m-cancel", budget=20))
    wait_until(lambda: fake.executed >= 1, 30)  # mid-mission: one scoop done, more to come
    handle.cancel_goal_async()
    res = get_result(handle, timeout=30)
    assert res.result.error_code == CollectSample.Result.CANCELED
    assert 1 <= res.result.attempts < 20 and fake.executed < 20


def test_killed_mission_node_resumes_from_its_record_without_losing_an_outcome(graph, ros_node, tmp_path):
    fake = FakeGraph(ros_node, volumes=[1e-5, 1e-5, 1e-5, 1e-5, 3e-4], exec_delay=0.3)
    outcomes = Outcomes(ros_node)
    g = start_mission_node(graph, tmp_path)
    client = wait_for_action(ros_node, CollectSample, ACTION, timeout=30)
    send_goal(client, goal("m-crash", budget=10))
    outcomes.wait(2, timeout=60)
    g.kill("scoop_mission")  # SIGKILL mid-mission, as a crash would
    seen_before = {o.attempt for o in outcomes.got}
    recorded_before = [o.attempt for o in read_record(tmp_path / "records" / "m-crash.mcap").outcomes]
    assert seen_before <= set(recorded_before)  # published only after it was on disk
    g.restart("scoop_mission")
    wait_until(lambda: "ready:" in g.output("scoop_mission"), 30)
    client = wait_for_action(ros_node, CollectSample, ACTION, timeout=30)
    scores_before = len(fake.support_sizes)
    res = get_result(send_goal_retrying(client, goal("m-crash", budget=10)), timeout=60).result
    assert res.success, res.error_msg
    attempts = [o.attempt for o in res.outcomes]
    assert attempts == list(range(1, res.attempts + 1))
    assert seen_before <= set(attempts)  # nothing published before the crash is lost
    rec = read_record(res.record_path)
    assert [o.attempt for o in rec.outcomes] == attempts
    assert attempts[: len(recorded_before)] == recorded_before
    # The first decision after the restart saw every support sample recorded before the crash.
    assert fake.support_sizes[scores_before] == len(recorded_before)


def test_each_decision_is_published_as_views_until_their_parameters_switch_them_off(
    graph, ros_node, tmp_path
):
    from nav_msgs.msg import Path
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image
    from trajectory_msgs.msg import JointTrajectory
    from visualization_msgs.msg import MarkerArray

    from scoop_bringup.testing import call, wait_for_service

    FakeGraph(ros_node, volumes=[1e-5] * 4)
    qos = QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    got: dict[str, list] = {}
    for name, msg_type in (
        ("posterior/ucb", Image),
        ("posterior/ucb/raw", Image),
        ("posterior/mean/raw", Image),
        ("posterior/std", Image),
        ("decision_markers", MarkerArray),
        ("planned_trajectory", JointTrajectory),
        ("planned_path", Path),
    ):
        got[name] = []
        ros_node.create_subscription(msg_type, f"/scoop_mission/{name}", got[name].append, qos)
    start_mission_node(graph, tmp_path, **{"view.top_k": 3})
    client = wait_for_action(ros_node, CollectSample, ACTION, timeout=30)
    res = get_result(send_goal(client, goal("m-views", budget=1), resend=2), timeout=60).result
    assert res.attempts == 1
    wait_until(lambda: all(got.values()), 10)
    raw = got["posterior/ucb/raw"][-1]
    assert (raw.header.frame_id, raw.encoding, raw.height, raw.width) == ("tray", "32FC1", 2, 3)
    assert got["posterior/std"][-1].encoding == "rgb8"
    markers = got["decision_markers"][-1].markers
    assert [m.ns for m in markers[1:]] == ["chosen", "candidates", "candidates", "candidates"]
    jt = got["planned_trajectory"][-1]
    assert jt.header.frame_id == "base_link" and [list(p.positions) for p in jt.points] == [
        [0.1 * i for i in range(6)],
        [0.1 * i for i in range(6, 12)],
    ]
    assert len(got["planned_path"][-1].poses) == 2
    setter = wait_for_service(ros_node, SetParameters, "/scoop_mission/set_parameters")
    off = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=False)
    names = ("view.posterior", "view.markers", "view.trajectory")
    answers = call(setter, SetParameters.Request(parameters=[Parameter(name=n, value=off) for n in names]))
    assert all(r.successful for r in answers.results)
    before = {k: len(v) for k, v in got.items()}
    res = get_result(send_goal(client, goal("m-no-views", budget=1), resend=2), timeout=60).result
    assert res.attempts == 1
    time.sleep(1.0)
    assert {k: len(v) for k, v in got.items()} == before
