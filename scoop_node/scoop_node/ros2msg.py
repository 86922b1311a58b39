"""ROS 2 message types by name and their ``ros2msg`` definitions, as the tools read them.

- :func:`message_class`: the rosidl Python class of a type name (``sensor_msgs/msg/Image``
  or ``sensor_msgs/Image``), imported by name, so one function serves every installed type;
- :func:`message_definition`: the (schema name, definition text) of a message class: its
  installed ``.msg`` file followed by the file of every message it uses, each after a line
  of 80 ``=`` and ``MSG: pkg/msg/Name`` (the concatenated form ``ros2 bag``'s MCAP storage,
  mcap_ros2 and Foxglove read). The mission's MCAP record and the Foxglove bridge both take
  their schemas from here.

No rclpy: the classes are the generated modules, the files come from the ament index.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

from scoop_node.errors import NodeError

SEPARATOR = "=" * 80
_TYPE = re.compile(r"^(?P<package>[A-Za-z][A-Za-z0-9_]*)/(?:msg/)?(?P<name>[A-Z][A-Za-z0-9]*)$")


class MessageTypeError(NodeError):
    """A type name is not an installed ROS 2 message, or its definition file is missing."""


def message_class(type_name: str) -> type:
    """The rosidl message class of ``pkg/msg/Name`` (or ``pkg/Name``).

    Raises:
        MessageTypeError: the name is not of a message (services' and actions' types are
            not), or its package is not installed.
    """
    match = _TYPE.match(type_name)
    if match is None:
        raise MessageTypeError(f"{type_name!r} is not a message type name (pkg/msg/Name)")
    package, name = match["package"], match["name"]
    try:
        module = importlib.import_module(f"{package}.msg")
    except ImportError as exc:
        raise MessageTypeError(f"message package {package} is not installed (source tools/env.sh)") from exc
    cls = getattr(module, name, None)
    if not isinstance(cls, type) or not hasattr(cls, "get_fields_and_field_types"):
        raise MessageTypeError(f"{package} has no message {name}")
    return cls


def _msg_file(package: str, name: str) -> Path:
    """The installed .msg file of ``package/name`` (looked up in the ament index)."""
    try:
        path = Path(get_package_share_directory(package)) / "msg" / f"{name}.msg"
    except PackageNotFoundError as exc:
        raise MessageTypeError(f"message package {package} is not installed (source tools/env.sh)") from exc
    if not path.is_file():
        raise MessageTypeError(f"message definition {path} is missing")
    return path


def _used_type(field_type: str) -> str:
    """The message type a field's type names (``pkg/Name``), or "" for a primitive."""
    inner = re.sub(r"^sequence<([^,>]+).*>$", r"\1", field_type)
    inner = re.sub(r"\[\d*\]$", "", inner)
    return inner if "/" in inner else ""


def message_definition(msg_class: type) -> tuple[str, str]:
    """The (schema name ``pkg/msg/Name``, ros2msg text with dependencies) of a message class.

    Raises:
        MessageTypeError: a .msg file of the type or of one it uses is not installed.
    """
    package = msg_class.__module__.split(".")[0]
    name = msg_class.__name__
    text = [_msg_file(package, name).read_text()]
    seen = {f"{package}/{name}"}
    queue = [msg_class]
    while queue:
        cls = queue.pop(0)
        for field_type in cls.get_fields_and_field_types().values():
            used = _used_type(field_type)
            if not used or used in seen:
                continue
            seen.add(used)
            dep_package, dep_name = used.split("/")
            queue.append(message_class(used))
            text.append(
                f"{SEPARATOR}\nMSG: {dep_package}/msg/{dep_name}\n"
                + _msg_file(dep_package, dep_name).read_text()
            )
    return f"{package}/msg/{name}", "\n".join(text)
