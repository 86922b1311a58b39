"""Message classes by type name and their concatenated ros2msg definitions (no ROS graph)."""

from __future__ import annotations

import pathlib

import pytest
from ament_index_python.packages import get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from scoop_node.ros2msg import SEPARATOR, MessageTypeError, message_class, message_definition


def test_a_type_name_gives_its_class_in_both_spellings():
    assert message_class("diagnostic_msgs/msg/DiagnosticArray") is DiagnosticArray
    assert message_class("diagnostic_msgs/DiagnosticStatus") is DiagnosticStatus


@pytest.mark.parametrize(
    ("name", "why"),
    [
        ("diagnostic_msgs/srv/SelfTest", "not a message type name"),
        ("scoop_msgs/action/CollectSample_FeedbackMessage", "not a message type name"),
        ("no_such_msgs/msg/Thing", "not installed"),
        ("diagnostic_msgs/msg/NoSuchThing", "has no message NoSuchThing"),
        ("DiagnosticArray", "not a message type name"),
    ],
)
def test_what_is_not_an_installed_message_is_refused(name, why):
    with pytest.raises(MessageTypeError, match=why):
        message_class(name)


def _file(package: str, name: str) -> str:
    return (pathlib.Path(get_package_share_directory(package)) / "msg" / f"{name}.msg").read_text()


def test_the_definition_is_the_file_then_each_used_message_once():
    name, text = message_definition(DiagnosticArray)
    assert name == "diagnostic_msgs/msg/DiagnosticArray"
    root, *deps = text.split(SEPARATOR + "\n")
    assert root == _file("diagnostic_msgs", "DiagnosticArray") + "\n"
    headers = [d.split("\n", 1)[0] for d in deps]
    # breadth first: what DiagnosticArray uses, then what those use; each type once
    assert headers == [
        "MSG: std_msgs/msg/Header",
        "MSG: diagnostic_msgs/msg/DiagnosticStatus",
        "MSG: builtin_interfaces/msg/Time",
        "MSG: diagnostic_msgs/msg/KeyValue",
    ]
    for dep in deps:
        package, _, dep_name = dep.split("\n", 1)[0][len("MSG: ") :].split("/")
        assert dep.split("\n", 1)[1].rstrip("\n") == _file(package, dep_name).rstrip("\n")
