import math
import pathlib
import re
import shutil

import numpy as np
import pytest

from scoop_msgs.msg import ScoopOutcome
from scoop_planner.mission_record import (
    OUTCOME_TOPIC,
    STAGE_FIELDS,
    MissionRecordWriter,
    RecordError,
    codec,
    older_definition_problem,
    read_record,
    record_path,
    validate_mission_id,
)


def outcome(attempt, volume, mission_id="m1"):
    o = ScoopOutcome()
    o.mission_id = mission_id
    o.attempt = attempt
    o.header.stamp.sec = 1000 + attempt
    o.header.frame_id = "tray"
    o.observation_id = f"obs-{attempt}"
    o.action.x, o.action.y, o.action.yaw, o.action.depth, o.action.stiffness = 0.1, -0.02, 0.785, 0.05, 1
    o.policy = "codega-ucb"
    o.predicted_mean, o.predicted_std, o.acquisition = 2e-5, 1e-5, 4e-5
    o.volume = volume
    o.threshold_volume = 1e-4
    o.reached_threshold = volume >= 1e-4
    o.error_msg = ""
    return o


def patch(seed):
    return np.random.default_rng(seed).standard_normal((4, 8, 6)).astype(np.float32)


def test_round_trip_outcomes_patches_and_metadata(tmp_path):
    path = record_path(tmp_path, "m1")
    with MissionRecordWriter(path, {"mission_id": "m1", "threshold_volume": "0.0001"}) as w:
        w.append(outcome(1, 3e-5), patch(1))
        w.append(outcome(2, 5e-5), patch(2))
    rec = read_record(path)
    assert [o.attempt for o in rec.outcomes] == [1, 2]
    assert rec.outcomes[1] == outcome(2, 5e-5)  # every field survives
    np.testing.assert_array_equal(rec.patches[2], patch(2))
    assert rec.metadata["threshold_volume"] == "0.0001" and not rec.truncated


def test_each_append_is_on_disk_before_close_and_a_cut_file_still_reads(tmp_path):
    path = record_path(tmp_path, "crash")
    w = MissionRecordWriter(path, {"mission_id": "crash"})
    w.append(outcome(1, 1e-5, "crash"), patch(1))
    w.append(outcome(2, 2e-5, "crash"), patch(2))
    # Without close (a crash): a second reader sees both attempts now.
    assert [o.attempt for o in read_record(path).outcomes] == [1, 2]
    # Cut the file in the middle of the last record, as a crash during a write would.
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:-20])
    rec = read_record(cut)
    assert [o.attempt for o in rec.outcomes] == [1] and rec.truncated
    assert 1 in rec.patches


def test_reopening_keeps_everything_and_appends(tmp_path):
    path = record_path(tmp_path, "m2")
    w = MissionRecordWriter(path, {"mission_id": "m2"})
    w.append(outcome(1, 1e-5, "m2"), patch(1))  # then "crash": never closed
    w2 = MissionRecordWriter(path, {"resumed": "1"})
    w2.append(outcome(2, 2e-5, "m2"), patch(2))
    w2.close()
    rec = read_record(path)
    assert [o.attempt for o in rec.outcomes] == [1, 2]
    np.testing.assert_array_equal(rec.patches[1], patch(1))
    assert rec.metadata == {"mission_id": "m2", "resumed": "1"}


def test_bytes_are_what_rclpy_serialises(tmp_path):
    serialization = pytest.importorskip("rclpy.serialization")
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    path = record_path(tmp_path, "m3")
    with MissionRecordWriter(path) as w:
        w.append(outcome(1, 7e-5), patch(3))
    channels, raw = {}, []
    with open(path, "rb") as f:
        for r in StreamReader(f).records:
            if isinstance(r, Channel):
                channels[r.id] = r.topic
            elif isinstance(r, Message) and channels[r.channel_id] == OUTCOME_TOPIC:
                raw.append(r.data)
    # CDR padding bytes are unspecified, so compare by decoding both ways.
    assert serialization.deserialize_message(raw[0], ScoopOutcome) == outcome(1, 7e-5)
    theirs = serialization.serialize_message(outcome(1, 7e-5))
    assert len(theirs) == len(raw[0])
    assert codec(ScoopOutcome).decode(theirs) == outcome(1, 7e-5)


def test_bad_ids_and_missing_files(tmp_path):
    with pytest.raises(RecordError, match="letters, digits"):
        validate_mission_id("../etc/passwd")
    with pytest.raises(RecordError, match="no mission record"):
        read_record(tmp_path / "nope.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an mcap file at all")
    with pytest.raises(RecordError, match="not a readable"):
        read_record(junk)


def finished_record(tmp_path, mission_id="m5", attempts=4):
    path = record_path(tmp_path, mission_id)
    with MissionRecordWriter(path, {"mission_id": mission_id, "threshold_volume": "0.0001"}) as w:
        for n in range(1, attempts + 1):
            w.append(outcome(n, n * 1e-5, mission_id), patch(n))
    return path


def test_random_bytes_anywhere_in_a_record_are_refused_naming_the_attempt(tmp_path):
    path = finished_record(tmp_path)
    clean = read_record(path, "m5")
    data = path.read_bytes()
    rng = np.random.default_rng(0)
    damaged = tmp_path / "damaged.mcap"
    refused = 0
    for offset in range(8, len(data) - 64, max(1, (len(data) - 72) // 60)):
        bad = bytearray(data)
        bad[offset : offset + 64] = rng.bytes(64)
        damaged.write_bytes(bytes(bad))
        try:
            rec = read_record(damaged, "m5")
        except RecordError as err:
            refused += 1
            assert re.search(r"attempt \d+|not a readable", str(err)), str(err)
            continue
        # Only bytes no decision depends on (e.g. a message's log time) may pass, unchanged data out.
        assert rec.outcomes == clean.outcomes and rec.metadata == clean.metadata
        for n, p in clean.patches.items():
            np.testing.assert_array_equal(rec.patches[n], p)
    assert refused >= 15  # most of the file is message definitions, which no reading depends on


def test_a_changed_outcome_value_names_its_attempt(tmp_path):
    path = finished_record(tmp_path)
    data = bytearray(path.read_bytes())
    # attempt 3's measured volume: the float64 3e-5 in its outcome message
    at = data.index(np.float64(3 * 1e-5).tobytes())
    data[at : at + 8] = np.float64(1.8e34).tobytes()
    path.write_bytes(bytes(data))
    with pytest.raises(RecordError, match="attempt 3 does not match its checksum"):
        read_record(path, "m5")


def test_a_foreign_record_is_refused(tmp_path):
    path = finished_record(tmp_path, "m6")
    foreign = record_path(tmp_path, "other")
    foreign.write_bytes(path.read_bytes())
    with pytest.raises(RecordError, match="record of mission 'm6', not 'other'"):
        read_record(foreign, "other")
    with pytest.raises(RecordError, match="foreign"):
        MissionRecordWriter(foreign, {"mission_id": "other"})


def test_a_tiny_file_says_why(tmp_path):
    path = finished_record(tmp_path)
    tiny = tmp_path / "tiny.mcap"
    tiny.write_bytes(path.read_bytes()[:30])
    with pytest.raises(RecordError, match=r"\(30 bytes\) is not a readable MCAP mission record: \w+"):
        read_record(tiny)


def test_standard_readers_open_finished_and_crashed_records(tmp_path):
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    path = finished_record(tmp_path)
    with open(path, "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == 8  # 4 patches + 4 outcomes
    w = MissionRecordWriter(record_path(tmp_path, "m7"), {"mission_id": "m7"})
    for n in (1, 2):
        w.append(outcome(n, 1e-5, "m7"), patch(n))
    crashed = tmp_path / "crashed.mcap"  # never closed, then cut inside attempt 2's bytes
    crashed.write_bytes(record_path(tmp_path, "m7").read_bytes()[:-100])
    messages = []
    with open(crashed, "rb") as f:
        try:
            messages.extend(r for r in StreamReader(f).records if isinstance(r, Message))
        except McapError:  # the cut: everything before it was read
            pass
    assert len(messages) >= 2  # the documented call reads what is there
    assert [o.attempt for o in read_record(crashed, "m7").outcomes] == [1]


def test_graph_parameters_in_the_header_bind_a_resume():
    from scoop_planner.mission_record import parameter_changes, parameter_header

    header = parameter_header({"grid.x_count": 20, "timeouts.score": 60.0, "models.greedy": ""})
    assert parameter_changes(header, {"grid.x_count": 20, "timeouts.score": 5.0, "models.greedy": ""}) == []
    assert parameter_changes(header, {"grid.x_count": 10, "timeouts.score": 60.0, "models.greedy": "m"}) == [
        "grid.x_count: 20 -> 10",
        "models.greedy: '' -> 'm'",
    ]


OLD_RECORD = pathlib.Path(__file__).parent / "data" / "old-outcome-schema.mcap"  # written before stage_times


def test_a_record_from_before_stage_times_reads_with_nan_stage_times(tmp_path):
    rec = read_record(OLD_RECORD, "old")
    assert [o.attempt for o in rec.outcomes] == [1, 2]
    assert [o.volume for o in rec.outcomes] == [3e-5, 5e-5] and rec.outcomes[0].observation_id == "obs-1"
    assert all(math.isnan(getattr(o.stage_times, s)) for o in rec.outcomes for s in STAGE_FIELDS)
    np.testing.assert_array_equal(rec.patches[1], np.arange(12, dtype=np.float32).reshape(1, 3, 4))
    assert sorted(rec.patches) == [1]


def test_resuming_an_old_record_keeps_its_messages_under_their_definition_beside_the_new(tmp_path):
    path = tmp_path / "old.mcap"
    shutil.copy(OLD_RECORD, path)
    new = outcome(3, 7e-5, "old")
    new.stage_times.observe, new.stage_times.execute, new.stage_times.record = 0.5, 8.0, math.nan
    with MissionRecordWriter(path, {"mission_id": "old"}) as w:
        w.append(new, patch(3))
        w.note_times(3, {"record": 0.02})
    rec = read_record(path, "old")
    assert [o.attempt for o in rec.outcomes] == [1, 2, 3]
    assert math.isnan(rec.outcomes[0].stage_times.observe)
    times = rec.outcomes[2].stage_times
    assert (times.observe, times.execute, times.record) == (0.5, 8.0, 0.02)
    # any MCAP reader decodes every message with its own channel's definition
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        decoded = [
            (channel.topic, msg.attempt if channel.topic == OUTCOME_TOPIC else None)
            for _schema, channel, _m, msg in make_reader(
                f, decoder_factories=[DecoderFactory()]
            ).iter_decoded_messages()
        ]
    assert [a for t, a in decoded if t == OUTCOME_TOPIC] == [1, 2, 3]


def test_the_record_time_noted_after_an_append_is_read_back(tmp_path):
    path = record_path(tmp_path, "t1")
    o = outcome(1, 1e-5, "t1")
    o.stage_times.record = math.nan
    w = MissionRecordWriter(path, {"mission_id": "t1"})
    w.append(o, patch(1))
    w.note_times(1, {"record": 0.031, "unknown": 1.0})
    w.append(outcome(2, 2e-5, "t1"), None)  # the note is on disk with the next append
    assert read_record(path, "t1").outcomes[0].stage_times.record == 0.031
    w.close()
    with MissionRecordWriter(path, {"mission_id": "t1"}):  # a resume copies the note
        pass
    assert read_record(path, "t1").outcomes[0].stage_times.record == 0.031


def test_an_older_definition_is_accepted_but_a_changed_field_is_not():
    installed = codec(ScoopOutcome).schema_text
    own, rest = installed.split("=" * 80, 1)
    older = own.split("StageTimes stage_times")[0] + "=" * 80 + rest  # before the fields appended since
    assert older_definition_problem(older, installed) == ""
    assert older_definition_problem(installed.replace("# m^3", "# cubic metres"), installed) == ""
    assert "fields" in older_definition_problem(
        installed.replace("float64 volume", "float32 volume", 1), installed
    )
    assert "differs" in older_definition_problem(
        installed.replace("uint32 nanosec", "int64 nanosec"), installed
    )


# -- views ------------------------------------------------------------------------------------------
def views(n, big=0):
    """An attempt's views: a depth image (``big`` extra rows of 640 float32), a pose, a wrench."""
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from sensor_msgs.msg import Image

    from scoop_planner.mission_record import encode_view

    depth = np.full((2 + big, 640), 0.5 + n, np.float32)
    image = Image(height=depth.shape[0], width=640, encoding="32FC1", step=4 * 640, data=depth.tobytes())
    pose = PoseStamped()
    pose.header.frame_id, pose.pose.position.x = "base_link", 0.1 * n
    wrench = WrenchStamped()
    wrench.wrench.force.z = -10.0 * n
    t = 5_000_000_000 + n * 1_000_000
    return [
        encode_view("/scoop_mission/observation/depth", image, t),
        encode_view("/cartesian_compliance_controller/current_pose", pose, t + 1),
        encode_view("/force_torque_sensor_broadcaster/wrench", wrench, t + 2),
    ]


def test_views_round_trip_in_order_and_standard_readers_decode_them(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages

    path = record_path(tmp_path, "v1")
    with MissionRecordWriter(path, {"mission_id": "v1"}) as w:
        w.append(outcome(1, 1e-5, "v1"), patch(1), views(1))
        w.append(outcome(2, 2e-5, "v1"), None, views(2))
    rec = read_record(path, "v1")
    assert sorted(rec.views) == [1, 2]
    got = rec.views[2]
    assert [v.topic for v in got] == [v.topic for v in views(2)]
    assert [v.log_time_ns for v in got] == [v.log_time_ns for v in views(2)]
    assert got[2].schema_name == "geometry_msgs/msg/WrenchStamped" and got[2].decode().wrench.force.z == -20.0
    depth = got[0].decode()
    assert np.frombuffer(bytes(depth.data), np.float32)[0] == 2.5
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    assert schemas["/force_torque_sensor_broadcaster/wrench"].encoding == "ros2msg"
    assert "MSG: geometry_msgs/msg/Wrench" in schemas["/force_torque_sensor_broadcaster/wrench"].data.decode()
    with open(path, "rb") as f:
        decoded = [(m.channel.topic, m.ros_msg) for m in read_ros2_messages(f)]
    poses = [msg.pose.position.x for topic, msg in decoded if topic.endswith("current_pose")]
    assert poses == [pytest.approx(0.1), pytest.approx(0.2)]
    assert [msg.volume for topic, msg in decoded if topic == OUTCOME_TOPIC] == [1e-5, 2e-5]


def test_a_changed_view_byte_names_its_attempt_and_a_resume_copies_the_views(tmp_path):
    path = record_path(tmp_path, "v2")
    w = MissionRecordWriter(path, {"mission_id": "v2"})
    for n in (1, 2, 3):
        w.append(outcome(n, n * 1e-5, "v2"), patch(n), views(n))
    # never closed (a crash); the resume copies every view with its attempt
    with MissionRecordWriter(path, {"mission_id": "v2"}) as w2:
        w2.append(outcome(4, 4e-5, "v2"), patch(4), views(4))
    rec = read_record(path, "v2")
    assert sorted(rec.views) == [1, 2, 3, 4]
    assert [v.data for v in rec.views[2]] == [v.data for v in views(2)]
    data = bytearray(path.read_bytes())
    at = data.index(np.float64(-20.0).tobytes())  # attempt 2's wrench force z
    data[at : at + 8] = np.float64(-21.0).tobytes()
    path.write_bytes(bytes(data))
    with pytest.raises(RecordError, match="attempt 2 does not match its checksum"):
        read_record(path, "v2")


def test_a_crash_inside_a_first_attempts_large_view_is_a_cut_not_damage(tmp_path):
    path = record_path(tmp_path, "v3")
    w = MissionRecordWriter(path, {"mission_id": "v3"})
    w.append(outcome(1, 1e-5, "v3"), patch(1), views(1, big=480))  # a 1.2 MB depth image
    data = path.read_bytes()
    start = data.index(np.float32(1.5).tobytes() * 64)  # inside the image's pixels
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: start + 600_000])  # the crash: 600 kB of the 1.2 MB image written
    rec = read_record(cut, "v3")
    assert rec.outcomes == [] and rec.truncated
    with MissionRecordWriter(cut, {"mission_id": "v3"}) as w2:  # a resume starts from nothing
        w2.append(outcome(1, 3e-5, "v3"), patch(1), views(1))
    assert [o.volume for o in read_record(cut, "v3").outcomes] == [3e-5]


def test_the_mission_result_is_read_back_and_a_resume_drops_it(tmp_path):
    path = record_path(tmp_path, "v4")
    w = MissionRecordWriter(path, {"mission_id": "v4"})
    w.append(outcome(1, 1e-5, "v4"), patch(1))
    w.close({"code": "BUDGET_EXHAUSTED", "message": "1 attempts", "attempts": "1"})
    assert read_record(path, "v4").result == {
        "code": "BUDGET_EXHAUSTED",
        "message": "1 attempts",
        "attempts": "1",
    }
    data = path.read_bytes()
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(data.replace(b"BUDGET_EXHAUSTED", b"SUCCESS_________"))
    with pytest.raises(RecordError, match="mission result does not match its checksum"):
        read_record(bad)
    MissionRecordWriter(path, {"mission_id": "v4"}).close()  # resumed, then stopped without a result
    assert read_record(path, "v4").result == {}
