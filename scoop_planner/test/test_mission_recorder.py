"""The mission recorder's rules: which views an attempt keeps, and when the arm's topics count."""

import numpy as np
import pytest
from geometry_msgs.msg import TransformStamped, WrenchStamped

from scoop_msgs.msg import ScoopOutcome
from scoop_planner.errors import PlannerError
from scoop_planner.mission import Decision
from scoop_planner.mission_record import MissionRecordWriter, codec, read_record, record_path
from scoop_planner.mission_recorder import MissionRecorder, RecordOptions, StaticFrames
from tf2_msgs.msg import TFMessage

WRENCH = "/force_torque_sensor_broadcaster/wrench"
ONLY_THE_ARM = RecordOptions(observation=False, posterior=False, markers=False, trajectory=False)


def outcome(attempt):
    o = ScoopOutcome(mission_id="s1", attempt=attempt, volume=1e-5 * attempt, threshold_volume=1e-4)
    o.header.stamp.sec = 100 + attempt
    return o


def wrench(fz):
    w = WrenchStamped()
    w.wrench.force.z = float(fz)
    return codec(WrenchStamped).encode(w)


def decision(attempt):
    """A decision whose views are all switched off (the recorder then reads none of its fields)."""
    return Decision(attempt, None, None, 0, 0, None, None, [])


def test_the_arm_topics_count_only_while_the_scoop_executes_and_up_to_the_cap(tmp_path):
    path = record_path(tmp_path, "s1")
    options = RecordOptions(**{**ONLY_THE_ARM.__dict__, "max_stream_messages": 3})
    recorder = MissionRecorder(MissionRecordWriter(path, {"mission_id": "s1"}), 1e-4, options)
    recorder.decided(decision(1))
    recorder.stream(WRENCH, WrenchStamped, wrench(-1))  # before the scoop: not kept
    recorder.stage("executing")
    for k in range(5):
        recorder.stream(WRENCH, WrenchStamped, wrench(k))
    recorder.stage("measuring")
    recorder.stream(WRENCH, WrenchStamped, wrench(-2))  # after it: not kept
    assert recorder.dropped == 2
    recorder.record(outcome(1), np.zeros((1, 2, 2), np.float32))
    # attempt 2 never reached its decision hook: what streams in is no view of it
    recorder.stage("executing")
    recorder.stream(WRENCH, WrenchStamped, wrench(9))
    recorder.record(outcome(2), None)
    recorder.close()
    rec = read_record(path, "s1")
    assert [v.decode().wrench.force.z for v in rec.views[1]] == [0.0, 1.0, 2.0]
    assert 2 not in rec.views and [o.attempt for o in rec.outcomes] == [1, 2]


def edge(parent, child, x=0.0):
    t = TransformStamped(child_frame_id=child)
    t.header.frame_id, t.transform.translation.x, t.transform.rotation.w = parent, float(x), 1.0
    return t


def test_each_scoop_starts_with_the_static_tree_of_every_publisher_then_streams_tf(tmp_path):
    path = record_path(tmp_path, "s1")
    frames = StaticFrames()
    recorder = MissionRecorder(
        MissionRecordWriter(path, {"mission_id": "s1"}), 1e-4, ONLY_THE_ARM, static_frames=frames
    )
    recorder.decided(decision(1))
    recorder.stage("executing")  # nothing on /tf_static yet: no tree to record
    recorder.stage("measuring")
    recorder.record(outcome(1), None)
    frames.add(TFMessage(transforms=[edge("base_link", "tray"), edge("tray", "camera", 0.9)]))
    frames.add(TFMessage(transforms=[edge("tray", "camera", 0.91)]))  # a calibration's own publisher
    recorder.decided(decision(2))
    recorder.stage("executing")
    recorder.stage("executing")  # the same stage again is the same scoop: the tree once
    tf = TFMessage(transforms=[edge("base_link", "tool0", 0.3)])
    recorder.stream("/tf", TFMessage, codec(TFMessage).encode(tf))
    recorder.stage("measuring")
    recorder.record(outcome(2), None)
    recorder.close()
    rec = read_record(path, "s1")
    assert 1 not in rec.views
    static, streamed = rec.views[2]
    assert (static.topic, streamed.topic) == ("/tf_static", "/tf")
    tree = {
        t.child_frame_id: (t.header.frame_id, t.transform.translation.x) for t in static.decode().transforms
    }
    assert tree == {"tray": ("base_link", 0.0), "camera": ("tray", 0.91)}
    assert streamed.decode().transforms[0].child_frame_id == "tool0"


def test_switched_off_groups_are_not_recorded_and_bad_formats_are_refused(tmp_path):
    path = record_path(tmp_path, "s2")
    options = RecordOptions(**{**ONLY_THE_ARM.__dict__, "execution": False})
    recorder = MissionRecorder(MissionRecordWriter(path, {"mission_id": "s2"}), 1e-4, options)
    recorder.decided(decision(1))
    recorder.stage("executing")
    recorder.stream(WRENCH, WrenchStamped, wrench(1))
    recorder.record(ScoopOutcome(mission_id="s2", attempt=1), None)
    recorder.close()
    assert read_record(path, "s2").views == {}
    with pytest.raises(PlannerError, match="png or jpeg"):
        RecordOptions(image_format="bmp")
    with pytest.raises(PlannerError, match="32FC1 or 16UC1"):
        RecordOptions(depth_encoding="8UC1")


def test_an_observation_as_messages_round_trips_png_and_millimetre_depth():
    from scoop_perception.observation import Observation
    from scoop_planner.conversions import observation_messages, rgb_from_compressed

    rgb = np.random.default_rng(0).integers(0, 255, (6, 8, 3), dtype=np.uint8)
    depth = np.full((6, 8), 0.8125, np.float32)
    depth[0, 0] = np.nan
    K = np.array([[10.0, 0, 4], [0, 10.0, 3], [0, 0, 1]])
    T = np.eye(4)
    T[:3, 3] = (0.1, -0.2, 1.0)
    msgs = observation_messages(Observation("o", 12.5, "cam", rgb, depth, K, T), "png", "16UC1")
    assert msgs["rgb"].format == "png" and msgs["rgb"].header.frame_id == "cam"
    np.testing.assert_array_equal(rgb_from_compressed(msgs["rgb"].data), rgb)  # lossless
    mm = np.frombuffer(bytes(msgs["depth"].data), "<u2").reshape(6, 8)
    assert msgs["depth"].encoding == "16UC1" and mm[0, 0] == 0 and mm[1, 1] == 812
    assert list(msgs["camera_info"].k) == K.ravel().tolist()
    pose = msgs["camera_pose"]
    assert pose.header.frame_id == "tray" and (pose.pose.position.x, pose.pose.position.z) == (0.1, 1.0)
    assert (msgs["rgb"].header.stamp.sec, msgs["rgb"].header.stamp.nanosec) == (12, 500_000_000)
    jpeg = observation_messages(Observation("o", 0.0, "cam", rgb, depth, K, T), "jpeg")["rgb"]
    assert jpeg.format == "jpeg" and rgb_from_compressed(jpeg.data).shape == (6, 8, 3)
    with pytest.raises(PlannerError, match="not a png or jpeg"):
        rgb_from_compressed(b"\x00" * 10)
