"""Deterministic filling of any ROS 2 message with pseudo-random contents.

Used by the interface round-trip test and the echo node: both sides fill a message
from the same seed and compare, so every field of every interface is exercised.
Pure Python over rosidl's type introspection; imports no rclpy.
"""

from __future__ import annotations

import hashlib
import importlib
import random
import re
from typing import Any

import numpy as np

from scoop_node.ros2msg import message_class  # from an introspection name, e.g. ``std_msgs/Header``

_INT_RANGES = {
    "int8": (-(2**7), 2**7 - 1),
    "uint8": (0, 2**8 - 1),
    "int16": (-(2**15), 2**15 - 1),
    "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1),
    "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1),
    "uint64": (0, 2**64 - 1),
    "octet": (0, 255),
}
_SEQUENCE = re.compile(r"^sequence<(?P<inner>[^,>]+)(?:, ?(?P<bound>\d+))?>$")
_ARRAY = re.compile(r"^(?P<inner>.+)\[(?P<size>\d+)\]$")
_BOUNDED_STRING = re.compile(r"^(?:w?string)<(?P<bound>\d+)>$")


def _scalar(type_name: str, rng: random.Random) -> Any:
    if type_name in _INT_RANGES:
        lo, hi = _INT_RANGES[type_name]
        return rng.randint(lo, hi)
    if type_name == "boolean":
        return rng.random() < 0.5
    if type_name == "float":
        return float(np.float32(rng.uniform(-1e3, 1e3)))
    if type_name in ("double", "long double"):
        return rng.uniform(-1e6, 1e6)
    if type_name == "char":
        return rng.randint(0, 127)
    if type_name in ("string", "wstring"):
        return "".join(
            rng.choice("abcdefghijklmnopqrstuvwxyz_/0123456789 ") for _ in range(rng.randint(0, 12))
        )
    bounded = _BOUNDED_STRING.match(type_name)
    if bounded:
        return "".join(rng.choice("abcdef") for _ in range(rng.randint(0, int(bounded["bound"]))))
    return fill_message(message_class(type_name)(), rng)


def _value(type_name: str, rng: random.Random, max_len: int) -> Any:
    seq = _SEQUENCE.match(type_name)
    if seq:
        bound = int(seq["bound"]) if seq["bound"] else max_len
        return [_scalar(seq["inner"], rng) for _ in range(rng.randint(0, min(bound, max_len)))]
    arr = _ARRAY.match(type_name)
    if arr:
        return [_scalar(arr["inner"], rng) for _ in range(int(arr["size"]))]
    return _scalar(type_name, rng)


def fill_message(msg: Any, rng: random.Random | int, max_len: int = 4) -> Any:
    """Fill every field of ``msg`` (recursively) from ``rng`` and return it.

    Sequences get 0..``max_len`` elements; floats are chosen representable in their width
    so the filled message equals itself after a round trip.
    """
    if not isinstance(rng, random.Random):
        rng = random.Random(rng)
    for field, type_name in msg.get_fields_and_field_types().items():
        setattr(msg, field, _value(type_name, rng, max_len))
    return msg


def canonical(value: Any) -> Any:
    """A plain-Python image of a message (nested tuples of field values), stable across processes.

    Serialised CDR bytes are not: alignment padding may hold arbitrary bytes.
    """
    if hasattr(value, "get_fields_and_field_types"):
        return tuple((f, canonical(getattr(value, f))) for f in value.get_fields_and_field_types())
    if isinstance(value, (list, tuple)) or type(value).__name__ in ("array", "ndarray"):
        return tuple(canonical(v) for v in value)
    if isinstance(value, bytes):
        return tuple(value)
    return value


def seed_of(msg: Any) -> int:
    """A stable seed derived from a message's contents."""
    return int.from_bytes(hashlib.sha256(repr(canonical(msg)).encode()).digest()[:8], "little")


def interface_types(package: str = "scoop_msgs") -> dict[str, list[type]]:
    """All interfaces of a package: ``{"msg": [...], "srv": [...], "action": [...]}``."""
    import pathlib

    from ament_index_python.packages import get_package_share_directory

    share = pathlib.Path(get_package_share_directory(package))
    found: dict[str, list[type]] = {}
    for kind in ("msg", "srv", "action"):
        module = importlib.import_module(f"{package}.{kind}")
        names = sorted(p.stem for p in (share / kind).glob(f"*.{kind}"))
        found[kind] = [getattr(module, n) for n in names]
    return found
