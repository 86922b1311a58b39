"""Type-valid nonsense for any ROS 2 message: the values a hostile or broken client sends.

Every field gets a value of its declared type that no interface of the graph may accept as
meaningful: floats NaN, +-inf or near the type's limit, integers at their limits, strings
empty, huge or path-like, sequences empty or oversized, nested messages filled the same way.
``is_nonsense`` says whether a message holds at least one value that is nonsense on its own
(a non-finite or huge float, an oversized sequence or string), so a success answer to it is
a defect. Pure Python over rosidl's type introspection; imports no rclpy.
"""

from __future__ import annotations

import math
import random
import re
from typing import Any

from scoop_bringup.message_fill import _INT_RANGES, message_class

OVERSIZED = 50_000  # elements of an oversized numeric sequence
HUGE_STRING = 20_000  # characters of a huge string
_SEQUENCE = re.compile(r"^sequence<(?P<inner>[^,>]+)(?:, ?(?P<bound>\d+))?>$")
_ARRAY = re.compile(r"^(?P<inner>.+)\[(?P<size>\d+)\]$")
_FLOAT_LIMIT = {"float": 3.0e38, "double": 1.0e308, "long double": 1.0e308}
_STRINGS = [
    "",
    "x" * HUGE_STRING,
    "../../../etc/passwd",
    "no_such_frame",
    "\u00e9\u4e2d\U0001f600",
    "nan",
    "{[:",
]


def _float(type_name: str, rng: random.Random) -> float:
    limit = _FLOAT_LIMIT[type_name]
    return rng.choice([math.nan, math.inf, -math.inf, limit, -limit])


def _scalar(type_name: str, rng: random.Random) -> Any:
    if type_name in _INT_RANGES:
        lo, hi = _INT_RANGES[type_name]
        return rng.choice([lo, hi] if lo == 0 else [lo, hi, -1])
    if type_name == "boolean":
        return rng.random() < 0.5
    if type_name in _FLOAT_LIMIT:
        return _float(type_name, rng)
    if type_name == "char":
        return rng.choice([0, 127])
    if type_name in ("string", "wstring") or type_name.startswith(("string<", "wstring<")):
        text = rng.choice(_STRINGS)
        bound = re.match(r"^w?string<(\d+)>$", type_name)
        return text[: int(bound.group(1))] if bound else text
    return hostile_message(message_class(type_name)(), rng)


def _value(type_name: str, rng: random.Random) -> Any:
    seq = _SEQUENCE.match(type_name)
    if seq:
        inner = seq["inner"]
        numeric = inner in _INT_RANGES or inner in _FLOAT_LIMIT
        size = rng.choice([0, 1, 3, OVERSIZED if numeric else 20])
        if seq["bound"]:
            size = min(size, int(seq["bound"]))
        if inner in ("uint8", "octet") and size:
            return bytes(rng.getrandbits(8) for _ in range(size))
        return [_scalar(inner, rng) for _ in range(size)]
    arr = _ARRAY.match(type_name)
    if arr:
        return [_scalar(arr["inner"], rng) for _ in range(int(arr["size"]))]
    return _scalar(type_name, rng)


def hostile_message(msg: Any, rng: random.Random | int) -> Any:
    """Fill every field of ``msg`` (recursively) with type-valid nonsense; returns it."""
    if not isinstance(rng, random.Random):
        rng = random.Random(rng)
    for field, type_name in msg.get_fields_and_field_types().items():
        setattr(msg, field, _value(type_name, rng))
    return msg


def is_nonsense(value: Any) -> bool:
    """Whether ``value`` (a message, sequence or scalar) holds a value no request may mean."""
    if hasattr(value, "get_fields_and_field_types"):
        return any(is_nonsense(getattr(value, f)) for f in value.get_fields_and_field_types())
    if isinstance(value, float):
        return not math.isfinite(value) or abs(value) >= 1e30
    if isinstance(value, str):
        return len(value) >= HUGE_STRING
    if isinstance(value, (bytes, bytearray)):
        return len(value) >= OVERSIZED
    if isinstance(value, (list, tuple)) or type(value).__name__ in ("array", "ndarray"):
        return len(value) >= OVERSIZED or any(is_nonsense(v) for v in value)
    return False
