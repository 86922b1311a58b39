"""The Foxglove bridge's pure parts: the topic allow-list, the channels' schemas, the rate gate,
the bridge added to a graph, and the app layout (no ROS graph)."""

from __future__ import annotations

import json
import pathlib

import pytest
from mcap_ros2._dynamic import generate_dynamic
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image

from scoop_bringup.errors import BringupError
from scoop_bringup.foxglove_bridge import (
    DEFAULT_PORT,
    DEFAULT_TOPICS,
    RateGate,
    TopicFilter,
    channel_spec,
    patterns_problem,
)
from scoop_bringup.graph_spec import NodeSpec, load_graph
from scoop_bringup.launch_cli import main as launch_main
from scoop_bringup.launch_cli import with_foxglove
from scoop_bringup.message_fill import fill_message
from scoop_msgs.msg import ScoopOutcome
from scoop_node.ros2msg import MessageTypeError

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"


# -- the allow-list -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "topic",
    [
        "/camera/camera/color/image_raw",
        "/camera/camera/color/camera_info",
        "/camera/camera/aligned_depth_to_color/image_raw",
        "/scoop_mission/posterior/ucb",
        "/scoop_mission/posterior/std/raw",
        "/scoop_mission/decision_markers",
        "/scoop_mission/planned_trajectory",
        "/scoop_mission/planned_path",
        "/scoop/outcomes",
        "/force_torque_sensor_broadcaster/wrench",
        "/cartesian_compliance_controller/current_pose",
        "/joint_states",
        "/diagnostics",
        "/tf_static",
    ],
)
def test_the_default_list_forwards_what_an_operator_looks_at(topic):
    assert TopicFilter(DEFAULT_TOPICS).allows(topic)


@pytest.mark.parametrize(
    "topic",
    [
        "/rosout",
        "/parameter_events",
        "/clock",
        "/scoop_mission/collect_sample/_action/feedback",
        "/scoop_mission/posterior/ucb/raw/extra",  # whole names only
        "/scoop/outcomes2",
        "/scoop_capture/observation",  # the bulk RGB-D observation: the camera topics show it
    ],
)
def test_the_default_list_leaves_out_internals_and_partial_matches(topic):
    assert not TopicFilter(DEFAULT_TOPICS).allows(topic)


def test_select_keeps_allowed_topics_of_one_type():
    listing = [
        ("/a", ["std_msgs/msg/String"]),
        ("/b", ["std_msgs/msg/String", "std_msgs/msg/Int32"]),  # two types: no single schema
        ("/c", ["std_msgs/msg/Int32"]),
    ]
    assert TopicFilter([r"/[ab]"]).select(listing) == {"/a": "std_msgs/msg/String"}


def test_bad_patterns_are_named():
    assert patterns_problem([r"/ok/.*", r"/bad/(unclosed"]).startswith("topic pattern '/bad/(unclosed'")
    assert "empty" in patterns_problem([""])
    assert patterns_problem(DEFAULT_TOPICS) == ""
    with pytest.raises(BringupError, match="not a regular expression"):
        TopicFilter(["["])


# -- schemas --------------------------------------------------------------------------------------
def assert_same(decoded, msg, where: str = "") -> None:
    """A message decoded by the ros2msg definition has every field of the rosidl message."""
    for name in msg.get_fields_and_field_types():
        got, want = getattr(decoded, name), getattr(msg, name)
        if hasattr(want, "get_fields_and_field_types"):
            assert_same(got, want, f"{where}{name}.")
        elif isinstance(want, list) and want and hasattr(want[0], "get_fields_and_field_types"):
            assert len(got) == len(want), f"{where}{name}"
            for i, (g, w) in enumerate(zip(got, want, strict=True)):
                assert_same(g, w, f"{where}{name}[{i}].")
        elif isinstance(got, bytes | bytearray):
            assert got == bytes(want), f"{where}{name}"
        elif isinstance(want, str | int | float):
            assert got == want, f"{where}{name}"
        else:  # arrays and sequences of numbers
            assert list(got) == list(want), f"{where}{name}"


def test_a_channel_is_cdr_under_the_ros2msg_definition_that_decodes_rclpy_bytes():
    spec = channel_spec("/camera/camera/color/image_raw", "sensor_msgs/msg/Image")
    assert (spec.message_encoding, spec.schema_encoding) == ("cdr", "ros2msg")
    assert spec.schema_name == "sensor_msgs/msg/Image"
    assert spec.schema_text.count("MSG: std_msgs/msg/Header") == 1
    assert spec.schema_text.count("MSG: builtin_interfaces/msg/Time") == 1
    image = Image(height=2, width=3, encoding="rgb8", step=9, data=bytes(range(18)))
    image.header.frame_id = "camera_color_optical_frame"
    image.header.stamp.sec = 42
    decode = generate_dynamic(spec.schema_name, spec.schema_text)[spec.schema_name]
    decoded = decode(serialize_message(image))  # what a ros2msg reader (Foxglove) makes of the bytes
    assert_same(decoded, image)


def test_a_nested_message_of_this_workspace_decodes_field_for_field():
    spec = channel_spec("/scoop/outcomes", "scoop_msgs/msg/ScoopOutcome")
    outcome = fill_message(ScoopOutcome(), 7)
    assert_same(
        generate_dynamic(spec.schema_name, spec.schema_text)[spec.schema_name](serialize_message(outcome)),
        outcome,
    )


@pytest.mark.parametrize(
    "type_name", ["scoop_msgs/action/CollectSample_FeedbackMessage", "no_such_msgs/msg/Thing"]
)
def test_a_type_without_an_installed_message_definition_is_refused(type_name):
    with pytest.raises(MessageTypeError):
        channel_spec("/x", type_name)


# -- rate -----------------------------------------------------------------------------------------
def test_the_rate_gate_lets_one_message_per_period_through_per_topic():
    gate = RateGate(10.0)
    assert [gate.admit("/a", t) for t in (0.0, 0.05, 0.099, 0.1, 0.15, 0.25)] == [
        True,
        False,
        False,
        True,
        False,
        True,
    ]
    assert gate.admit("/b", 0.26)  # topics are independent
    gate.forget("/a")
    assert gate.admit("/a", 0.27)
    assert all(RateGate(0.0).admit("/a", 0.0) for _ in range(5))  # 0: no limit
    with pytest.raises(BringupError):
        RateGate(-1.0)


# -- in a graph -----------------------------------------------------------------------------------
def test_the_option_adds_the_bridge_with_its_port_once():
    base = [NodeSpec(package="scoop_sim", executable="sim_node", name="scoop_sim")]
    assert with_foxglove(base, None) == base
    specs = with_foxglove(base, 9001)
    assert [s.executable for s in specs] == ["sim_node", "foxglove_bridge_node"]
    bridge = specs[-1]
    assert (bridge.package, bridge.name, bridge.required) == ("scoop_bringup", "scoop_foxglove", False)
    assert bridge.parameters == {"host": "127.0.0.1", "port": 9001}
    assert with_foxglove(load_graph(CONFIG / "foxglove_bridge.yaml"), 9002)[0].parameters["port"] == 8765


def test_scoop_launch_lists_the_bridge_with_the_option_only(capsys):
    assert launch_main(["sim_mission", "--list", "--domain-id", "3"]) == 0
    assert "foxglove_bridge_node" not in capsys.readouterr().out
    assert launch_main(["sim_mission", "--list", "--domain-id", "3", "--foxglove"]) == 0
    line = [x for x in capsys.readouterr().out.splitlines() if "foxglove_bridge_node" in x]
    assert len(line) == 1 and f"port:={DEFAULT_PORT}" in line[0]
    with pytest.raises(SystemExit) as exc:
        launch_main(["sim_mission", "--list", "--foxglove", "70000"])
    assert exc.value.code == 2
    assert "outside [0, 65535]" in capsys.readouterr().err


# -- the layout -----------------------------------------------------------------------------------
def _leaves(tree) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    assert tree["direction"] in ("row", "column") and 0 < tree["splitPercentage"] < 100
    return _leaves(tree["first"]) + _leaves(tree["second"])


def _topics(config: dict) -> set[str]:
    out = set(config.get("topics", {}))
    out |= {p["value"].split(".", 1)[0] for p in config.get("paths", [])}
    for key in ("topicPath", "topicToRender"):
        if key in config:
            out.add(config[key].split(".", 1)[0])
    if "imageMode" in config:
        out.add(config["imageMode"]["imageTopic"])
    return out


def test_the_layout_places_every_panel_and_shows_only_forwarded_topics():
    layout = json.loads((CONFIG / "foxglove_layout.json").read_text())
    panels = layout["configById"]
    assert sorted(_leaves(layout["layout"])) == sorted(panels)
    kinds = {pid.split("!")[0] for pid in panels}
    assert {"Image", "3D", "Plot", "RawMessages"} <= kinds
    shown = set().union(*(_topics(c) for c in panels.values()))
    allowed = TopicFilter(DEFAULT_TOPICS)
    assert [t for t in sorted(shown) if not allowed.allows(t)] == []
    for topic in (
        "/camera/camera/color/image_raw",
        "/scoop_mission/posterior/ucb",
        "/scoop_mission/posterior/mean",
        "/scoop_mission/posterior/std",
        "/scoop_mission/decision_markers",
        "/force_torque_sensor_broadcaster/wrench",
        "/scoop/outcomes",
    ):
        assert topic in shown, topic
    frames = {c["followTf"] for c in panels.values() if "followTf" in c}
    assert frames == {"tray"}, "one fixed frame: tf_node puts base_link, the tool and the camera in it"
