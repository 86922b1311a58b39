"""The durable record of a mission: one MCAP file (rosbag2's format) per mission id.

What is recorded, per executed attempt, in this order and flushed to disk (fsync) before
the mission makes its next decision:

- ``/scoop/support_patches`` (std_msgs/msg/Float32MultiArray): the RGB-D patch (C x H x W,
  layout dims ``channels``, ``height``, ``width``) the model saw for the executed action.
  Together with the outcome's depth, stiffness and measured volume it is one support-set
  sample, so a resumed mission rebuilds exactly the support set it had, without any
  service and even if the patch extractor changed since.
- ``/scoop/outcomes`` (scoop_msgs/msg/ScoopOutcome): the outcome as published.
- before them, the attempt's *views* (:class:`ViewMessage`; optional, any rosidl message type,
  each channel with its full ros2msg definition): what an operator's tools draw of the attempt,
  e.g. the observation's images, the posterior images, the decision markers, the planned
  trajectory and the arm's pose, wrench and joint states during the scoop (which ones is the
  mission node's ``record.*`` parameters; scoop_planner.mission_recorder builds them). They
  carry their own log times (when the mission node had them); no decision depends on them.

Every message of an attempt carries the attempt number as the MCAP message ``sequence``; the
support patch and the outcome share the outcome's stamp as log time. The outcome carries the attempt's stage times (``stage_times``) but for
the record stage itself, which ends after the outcome is written: it follows as an MCAP
metadata record ``scoop_attempt_times`` (``attempt``, ``record`` in s; outside the checksum,
it is timing, not data), and ``read_record`` puts it into the outcome. Records written before
ScoopOutcome had ``stage_times`` stay readable: every message is decoded with the definition
stored in its file (their stage times read as NaN), and resuming such a record keeps its
old messages under a channel of their old definition beside the new one. Mission-level facts (id, threshold, policy, gamma) are an MCAP metadata
record ``scoop_mission``. Messages are CDR-encoded with the message definitions stored in
the file (any MCAP/rosbag2 reader decodes them); encoding uses mcap-ros2-support's
serializer, which produces the bytes rclpy's serializer does (checked by the tests).

Integrity: after an attempt's messages comes an MCAP metadata record ``scoop_attempt``
(``attempt``, ``sha256`` of the mission id, the attempt number, both messages' bytes and each
view's topic and bytes, in file order; an attempt without views has the digest records had
before views existed), written and fsync'd with them. ``read_record(path, mission_id)`` checks the record's mission
id (header and every outcome) and every attempt's checksum, in order: a foreign record, a
damaged or unchecksummed attempt, or a finished file that cannot be read to its end is a
``RecordError`` naming the attempt, and nothing after it is trusted. The one thing tolerated
is what a crash leaves: a file cut inside its last attempt's bytes (that attempt was never
published, since the mission publishes only after the fsync) is read up to the attempt before.
A mission that ends writes an MCAP metadata record ``scoop_mission_result`` (``code``,
``message``, ``attempts``, ``best_volume``, ``sha256`` of the rest) before the footer; a resume
drops it (the mission goes on) and its end writes a new one.

The file is written without chunks, so every flushed message is on disk. ``close()`` (a
mission's end, or the node's clean stop) finishes it with summary and footer, and any MCAP
reader opens it (``mcap.reader.make_reader(f).iter_messages()``). A file left by a crash has
no footer: read it with ``read_record(path)`` or with mcap's stream reader as it streams,
``[r for r in mcap.stream_reader.StreamReader(f).records]`` up to the ``McapError``/``EOFError``
at the cut. Reopening a record to resume copies its verified attempts into a fresh file that
atomically replaces the old one, then appends. Imports no rclpy.
"""

from __future__ import annotations

import array
import functools
import hashlib
import math
import os
import re
import struct
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
from std_msgs.msg import Float32MultiArray, MultiArrayDimension

from scoop_msgs.msg import ScoopOutcome, StageTimes
from scoop_node.ros2msg import message_definition
from scoop_planner.errors import PlannerError

OUTCOME_TOPIC = "/scoop/outcomes"
SUPPORT_TOPIC = "/scoop/support_patches"
METADATA_NAME = "scoop_mission"
ATTEMPT_METADATA = "scoop_attempt"  # per attempt: {"attempt": n, "sha256": hex}
TIMES_METADATA = "scoop_attempt_times"  # per attempt, after it is recorded: {"attempt": n, "record": s}
RESULT_METADATA = "scoop_mission_result"  # at the mission's end: code, message, attempts, best_volume, sha256
STAGE_FIELDS = tuple(StageTimes.get_fields_and_field_types())
_MISSION_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$")


class RecordError(PlannerError):
    """The mission record cannot be written or read."""


def validate_mission_id(mission_id: str) -> str:
    """``mission_id`` if it is usable as a file name, else RecordError saying what is allowed."""
    if not _MISSION_ID.match(mission_id):
        raise RecordError(
            f"mission id {mission_id!r}: use 1-128 characters from letters, digits, '_', '-', '.', "
            "starting with a letter or digit"
        )
    return mission_id


def new_mission_id() -> str:
    """A fresh mission id: ``mission-<local date-time>-<6 hex digits>``."""
    import secrets

    return time.strftime("mission-%Y%m%d-%H%M%S-") + secrets.token_hex(3)


def record_path(directory: str | os.PathLike, mission_id: str) -> Path:
    """Path of the record of ``mission_id`` under ``directory``."""
    return Path(directory).expanduser() / f"{validate_mission_id(mission_id)}.mcap"


# -- (de)serialisation (the definitions: scoop_node.ros2msg) ---------------------------------------
@functools.cache
def cached_definition(msg_class: type) -> tuple[str, str]:
    """:func:`message_definition` of ``msg_class``, read once per process."""
    return message_definition(msg_class)


class _Codec:
    """CDR encoder/decoder of one message class, from a definition text (default: the installed one).

    Decoding with the definition a file was written with reads records of an older definition:
    fields that definition lacks keep the message's defaults and are named in ``missing``.
    """

    def __init__(self, msg_class: type, schema: tuple[str, str] | None = None) -> None:
        self.msg_class = msg_class
        self.schema_name, self.schema_text = schema or cached_definition(msg_class)
        self._encode = serialize_dynamic(self.schema_name, self.schema_text)[self.schema_name]
        self._decode = generate_dynamic(self.schema_name, self.schema_text)[self.schema_name]

    def encode(self, msg: Any) -> bytes:
        return self._encode(_SerializerView(msg))

    def decode(self, data: bytes, missing: list[str] | None = None) -> Any:
        """The rosidl message of ``data``; top-level fields absent from the definition are
        appended to ``missing``."""
        return _to_rosidl(self._decode(data), self.msg_class, missing)


class _SerializerView:
    """A rosidl message as mcap-ros2-support's serializer reads it: fixed-size array fields, which
    rosidl holds as numpy arrays, as lists (the serializer takes lists, tuples, bytes, arrays)."""

    __slots__ = ("_msg",)

    def __init__(self, msg: Any) -> None:
        self._msg = msg

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._msg, name)
        if isinstance(value, np.ndarray):
            return value.tolist()
        if hasattr(value, "get_fields_and_field_types"):
            return _SerializerView(value)
        if isinstance(value, list) and value and hasattr(value[0], "get_fields_and_field_types"):
            return [_SerializerView(v) for v in value]
        return value


def _to_rosidl(decoded: Any, msg_class: type, missing: list[str] | None = None) -> Any:
    """A rosidl message of ``msg_class`` filled from a decoded mcap_ros2 message (fields the
    decoded message lacks keep their defaults; their names go to ``missing``)."""
    msg = msg_class()
    for name, type_name in msg_class.get_fields_and_field_types().items():
        if not hasattr(decoded, name):
            if missing is not None:
                missing.append(name)
            continue
        value = getattr(decoded, name)
        inner = re.sub(r"^sequence<([^,>]+).*>$", r"\1", type_name)
        if "/" in inner:
            package, cname = inner.split("/")
            cls = getattr(__import__(f"{package}.msg", fromlist=[cname]), cname)
            if type_name.startswith("sequence"):
                value = [_to_rosidl(v, cls) for v in value]
            else:  # a nested message's missing fields go to ``missing`` as "name.field"
                inner_missing: list[str] = []
                value = _to_rosidl(value, cls, inner_missing)
                if missing is not None:
                    missing.extend(f"{name}.{field}" for field in inner_missing)
        elif type_name.startswith("sequence<float>"):
            value = array.array("f", value)
        elif isinstance(value, (bytes, bytearray)) and type_name.startswith("sequence"):
            value = list(value)
        setattr(msg, name, value)
    return msg


def definition_fields(text: str) -> dict[str, list[str]]:
    """The fields of every message in a ros2msg definition with dependencies: ``""`` for the
    root and ``pkg/msg/Name`` for each dependency -> ["type name", ...] in order (comments,
    blank lines and constants left out)."""
    out: dict[str, list[str]] = {"": []}
    current = ""
    for raw in text.splitlines():
        if raw.startswith("MSG: "):
            current = raw[5:].strip()
            out[current] = []
            continue
        line = raw.split("#", 1)[0].strip()
        if not line or set(line) == {"="}:
            continue
        parts = line.split()
        if len(parts) < 2 or "=" in parts[1] or (len(parts) > 2 and parts[2].startswith("=")):
            continue  # a constant (TYPE NAME=VALUE), not a field
        out[current].append(" ".join(parts[:2]))
    return out


def older_definition_problem(file_text: str, installed_text: str) -> str:
    """ "" if a file's definition is the installed one or an older one of it (the same fields in
    the same order, possibly fewer at the end of the root message; dependencies unchanged),
    else what differs. Comments may differ (they do between versions)."""
    old, new = definition_fields(file_text), definition_fields(installed_text)
    if not old[""] or old[""] != new[""][: len(old[""])]:
        return "its fields are not the installed message's (nor an older version's)"
    for name, fields in old.items():
        if name and name in new and new[name] != fields:
            return f"its {name} differs from the installed one"
    return ""


_CODECS: dict[tuple[type, str | None], _Codec] = {}


def codec(msg_class: type, schema: tuple[str, str] | None = None) -> _Codec:
    """The cached codec of a message class, for a (schema name, definition text) read from a
    file, or (None) for the installed definition."""
    key = (msg_class, None if schema is None else schema[1])
    if key not in _CODECS:
        _CODECS[key] = _Codec(msg_class, schema)
    return _CODECS[key]


def patch_to_message(patch: np.ndarray) -> Float32MultiArray:
    """A (C, H, W) float32 patch as a Float32MultiArray with dims channels, height, width."""
    arr = np.ascontiguousarray(patch, dtype=np.float32)
    if arr.ndim != 3:
        raise RecordError(f"patch of shape {arr.shape}: expected (C, H, W)")
    msg = Float32MultiArray()
    c, h, w = arr.shape
    msg.layout.dim = [
        MultiArrayDimension(label="channels", size=c, stride=c * h * w),
        MultiArrayDimension(label="height", size=h, stride=h * w),
        MultiArrayDimension(label="width", size=w, stride=w),
    ]
    msg.data = array.array("f", arr.ravel().tobytes())
    return msg


def patch_from_message(msg: Float32MultiArray) -> np.ndarray:
    """The (C, H, W) float32 patch of a Float32MultiArray written by :func:`patch_to_message`."""
    shape = tuple(int(d.size) for d in msg.layout.dim)
    data = np.frombuffer(array.array("f", msg.data).tobytes(), dtype=np.float32)
    if len(shape) != 3 or int(np.prod(shape)) != data.size:
        raise RecordError(f"support patch with dims {shape} and {data.size} values: not a (C, H, W) patch")
    return data.reshape(shape).copy()


# -- views: what an operator's tools draw of an attempt --------------------------------------------
@dataclass(frozen=True)
class ViewMessage:
    """One message of an attempt's views, to be recorded with the attempt.

    Attributes:
        topic: its channel's topic (the graph's name of the topic it is published or received on).
        msg_class: its rosidl message class (the channel's ros2msg schema).
        data: the message's CDR bytes (with the encapsulation header, as rclpy serialises it).
        log_time_ns: when the mission node had it, ns since the epoch (wall clock).
        publish_time_ns: ns; 0 = the log time.
    """

    topic: str
    msg_class: type
    data: bytes
    log_time_ns: int
    publish_time_ns: int = 0


def encode_view(topic: str, msg: Any, log_time_ns: int | None = None) -> ViewMessage:
    """A rosidl message as a :class:`ViewMessage` (CDR-encoded now; log time default: now)."""
    now = time.time_ns() if log_time_ns is None else int(log_time_ns)
    return ViewMessage(topic, type(msg), codec(type(msg)).encode(msg), now)


@functools.cache
def _dynamic_decoder(schema_name: str, schema_text: str) -> Any:
    return generate_dynamic(schema_name, schema_text)[schema_name]


@dataclass(frozen=True)
class RecordedView:
    """A view message as a record stores it (see :class:`ViewMessage`).

    Attributes:
        topic, schema_name (``pkg/msg/Name``), schema_text (its ros2msg definition), log_time_ns,
        publish_time_ns, data (CDR bytes).
    """

    topic: str
    schema_name: str
    schema_text: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes

    def decode(self) -> Any:
        """The message, decoded with the definition stored in the file (an object with the
        message's fields as attributes, as mcap-ros2-support decodes it; no rosidl class needed)."""
        return _dynamic_decoder(self.schema_name, self.schema_text)(self.data)


# -- reading ----------------------------------------------------------------------------------------
@dataclass
class RecordedMission:
    """Everything a record holds.

    Attributes:
        outcomes: every recorded ScoopOutcome, in attempt order.
        patches: attempt -> (C, H, W) float32 support patch of that attempt.
        metadata: the ``scoop_mission`` metadata (strings).
        truncated: the file ended inside a record (a crash while writing).
        views: attempt -> its view messages in file order (verified with the attempt; empty for
            records written before views existed or with every ``record.*`` switched off).
        result: the ``scoop_mission_result`` metadata (code, message, attempts, best_volume;
            strings), empty while the mission runs, after a crash, or in older records.
    """

    outcomes: list[ScoopOutcome] = field(default_factory=list)
    patches: dict[int, np.ndarray] = field(default_factory=dict)
    metadata: dict[str, str] = field(default_factory=dict)
    truncated: bool = False
    views: dict[int, list[RecordedView]] = field(default_factory=dict)
    result: dict[str, str] = field(default_factory=dict)


def attempt_checksum(
    mission_id: str,
    attempt: int,
    patch_data: bytes,
    outcome_data: bytes,
    views: Sequence[tuple[str, bytes]] = (),
) -> str:
    """sha256 (hex) of one attempt: mission id, attempt number, patch and outcome message bytes,
    then each view's (topic, bytes) in order (no views: the digest of records before views)."""
    h = hashlib.sha256()
    parts = [mission_id.encode(), str(int(attempt)).encode(), patch_data, outcome_data]
    for topic, data in views:
        parts += [topic.encode(), bytes(data)]
    for part in parts:
        h.update(len(part).to_bytes(8, "little"))
        h.update(part)
    return h.hexdigest()


def header_checksum(metadata: dict[str, str]) -> str:
    """sha256 (hex) of the ``scoop_mission`` metadata (every key but ``sha256``, sorted)."""
    h = hashlib.sha256()
    for key in sorted(k for k in metadata if k != "sha256"):
        for part in (key.encode(), str(metadata[key]).encode()):
            h.update(len(part).to_bytes(8, "little"))
            h.update(part)
    return h.hexdigest()


PARAMETER_PREFIX = "param."  # header keys of the mission node's parameters
# Parameters a resumed mission must share with its record: they define the actions and the
# model the recorded support set belongs to. The rest (timeouts, service names) may change.
BINDING_PARAMETERS = ("grid.", "tray.", "models.")


def parameter_header(parameters: dict[str, Any]) -> dict[str, str]:
    """Header entries (``param.<name>``: repr) of the mission node's parameters."""
    return {PARAMETER_PREFIX + name: repr(value) for name, value in sorted(parameters.items())}


def parameter_changes(recorded: dict[str, str], parameters: dict[str, Any]) -> list[str]:
    """``name: recorded -> now`` for each binding parameter that differs from the record's."""
    now = parameter_header(parameters)
    changes = []
    for key in sorted(set(recorded) | set(now)):
        name = key[len(PARAMETER_PREFIX) :]
        if key.startswith(PARAMETER_PREFIX) and name.startswith(BINDING_PARAMETERS):
            if recorded.get(key) != now.get(key):
                changes.append(f"{name}: {recorded.get(key, 'unset')} -> {now.get(key, 'unset')}")
    return changes


@dataclass
class _Attempt:
    """The raw records of one attempt: its messages (topic -> Message) and its checksum record."""

    messages: dict[str, Message] = field(default_factory=dict)
    schemas: dict[str, tuple[str, str]] = field(default_factory=dict)  # topic -> (name, ros2msg text)
    # the views, in file order: (topic, message, (schema name, ros2msg text))
    views: list[tuple[str, Message, tuple[str, str]]] = field(default_factory=list)
    checksum: str = ""
    times: dict[str, str] = field(default_factory=dict)  # TIMES_METADATA (stage -> s, as text)
    size: int = 0  # bytes of its records in the file


@dataclass
class _RawRecord:
    attempts: dict[int, _Attempt]
    metadata: dict[str, str]
    truncated: bool
    unread_bytes: int  # bytes after the last record read (0 when the file was read to its end)
    finished: bool  # the file ends with MCAP's magic (closed by the writer)
    result: dict[str, str] = field(default_factory=dict)  # RESULT_METADATA
    cut_record: int = 0  # bytes the record cut by the end of the file declares (0: none, or implausible)


# a record longer than this is no record the writer makes: its length field is damaged, not cut
_MAX_RECORD_BYTES = 1 << 31


def _cut_record_length(stream: Any, position: int, size: int) -> int:
    """Bytes of the record starting at ``position`` if its declared length runs past the end of
    the file (what a crash inside a write leaves), else 0."""
    stream.seek(position)
    head = stream.read(9)  # opcode, uint64 length
    if len(head) < 9:
        return 9
    length = int.from_bytes(head[1:], "little")
    return 9 + length if length < _MAX_RECORD_BYTES and position + 9 + length > size else 0


def _raw_records(path: Path) -> _RawRecord:
    """The attempts and metadata of a possibly cut-off MCAP file, as stored."""
    schemas: dict[int, tuple[str, str]] = {}
    channels: dict[int, tuple[str, int]] = {}  # id -> (topic, schema id)
    attempts: dict[int, _Attempt] = {}
    metadata: dict[str, str] = {}
    result: dict[str, str] = {}
    truncated = False
    cut = 0
    size = path.stat().st_size
    position = 0
    with open(path, "rb") as stream:
        finished = size > 8 and (stream.seek(size - 8), stream.read(8))[1] == b"\x89MCAP0\r\n"
        stream.seek(0)
        try:
            for record in StreamReader(stream, skip_magic=False).records:
                length, position = stream.tell() - position, stream.tell()
                if isinstance(record, Schema):
                    schemas[record.id] = (record.name, record.data.decode("utf-8", "replace"))
                elif isinstance(record, Channel):
                    channels[record.id] = (record.topic, record.schema_id)
                elif isinstance(record, Message) and record.channel_id in channels:
                    a = attempts.setdefault(int(record.sequence), _Attempt())
                    topic, schema_id = channels[record.channel_id]
                    if topic in (OUTCOME_TOPIC, SUPPORT_TOPIC):
                        a.messages[topic] = record
                        if schema_id in schemas:
                            a.schemas[topic] = schemas[schema_id]
                    else:
                        a.views.append((topic, record, schemas.get(schema_id, ("", ""))))
                    a.size += length
                elif isinstance(record, Metadata) and record.name == METADATA_NAME:
                    metadata.update(record.metadata)
                elif isinstance(record, Metadata) and record.name == ATTEMPT_METADATA:
                    try:
                        a = attempts.setdefault(int(record.metadata.get("attempt", "")), _Attempt())
                    except ValueError:
                        continue
                    a.checksum = record.metadata.get("sha256", "")
                    a.size += length
                elif isinstance(record, Metadata) and record.name == TIMES_METADATA:
                    try:
                        a = attempts.setdefault(int(record.metadata.get("attempt", "")), _Attempt())
                    except ValueError:
                        continue
                    a.times = {k: v for k, v in record.metadata.items() if k != "attempt"}
                    a.size += length
                elif isinstance(record, Metadata) and record.name == RESULT_METADATA:
                    result = dict(record.metadata)
        except (McapError, EOFError, ValueError, IndexError, OSError, struct.error) as exc:
            if not attempts and not metadata and size > 8:
                # Nothing readable at all: not a mission record.
                raise RecordError(
                    f"{path} ({size} bytes) is not a readable MCAP mission record: "
                    f"{type(exc).__name__}{f' {exc}' if str(exc) else ''}"
                ) from exc
            truncated = True
            cut = _cut_record_length(stream, position, size)
    return _RawRecord(
        attempts, metadata, truncated, size - position if truncated else 0, finished, result, cut
    )


def _verified(raw: _RawRecord, path: Path, mission_id: str | None) -> list[tuple[int, _Attempt]]:
    """The record's attempts in order, each checked; RecordError naming the first bad one.

    ``mission_id`` (when given) must be the record's (header and every outcome). Every attempt
    needs its checksum; the last one may lack it only if the file was cut inside its bytes (a
    crash while it was written: it is dropped, it was never published).
    """
    if raw.metadata and raw.metadata.get("sha256") != header_checksum(raw.metadata):
        raise RecordError(
            f"{path}: the mission header (id, goal, graph parameters) does not match its checksum: "
            "the record is damaged from attempt 1 on"
        )
    recorded_id = raw.metadata.get("mission_id")
    if mission_id is not None and recorded_id is not None and recorded_id != mission_id:
        raise RecordError(
            f"{path} is the record of mission {recorded_id!r}, not {mission_id!r}: a foreign record; "
            "move it away or resume that mission by its own id"
        )
    expected_id = mission_id if mission_id is not None else recorded_id
    numbers = sorted(raw.attempts)
    good: list[tuple[int, _Attempt]] = []
    largest = 0
    for i, n in enumerate(numbers):
        a = raw.attempts[n]
        last = i == len(numbers) - 1
        if not a.checksum and last and raw.truncated:
            break  # the attempt being written when the process died
        outcome = a.messages.get(OUTCOME_TOPIC)
        patch = a.messages.get(SUPPORT_TOPIC)
        if outcome is None or not a.checksum:
            raise RecordError(
                f"{path}: attempt {n} is incomplete (no {'outcome' if outcome is None else 'checksum'}): "
                f"the record is damaged from attempt {n} on"
            )
        id_for_sum = expected_id if expected_id is not None else ""
        views = [(topic, rec.data) for topic, rec, _schema in a.views]
        if a.checksum != attempt_checksum(id_for_sum, n, patch.data if patch else b"", outcome.data, views):
            raise RecordError(
                f"{path}: attempt {n} does not match its checksum"
                f"{'' if expected_id is None else f' for mission {expected_id!r}'}: the record is damaged "
                f"(or foreign) from attempt {n} on"
            )
        good.append((n, a))
        largest = max(largest, a.size)
    # A crash cuts inside the attempt being written; more unread bytes than two attempts' worth
    # (or than the cut record declares: one large view of a first attempt) or any unread bytes
    # in a finished file mean a damaged record header, not a crash.
    after = good[-1][0] if good else 0
    allowed = 2 * max(largest, 64 * 1024, raw.cut_record)
    if raw.truncated and (raw.finished or raw.unread_bytes > allowed):
        raise RecordError(
            f"{path}: the record cannot be read past attempt {after} ({raw.unread_bytes} bytes unread"
            f"{' in a finished file' if raw.finished else ''}): damaged from attempt {after + 1} on"
        )
    return good


def _file_codec(a: _Attempt, topic: str, msg_class: type) -> _Codec:
    """The codec of an attempt's message: the installed definition, or the older one its file
    stores (RecordError if the stored one is neither: a damaged or foreign record)."""
    schema = a.schemas.get(topic)
    installed = codec(msg_class)
    if schema is None or schema[1] == installed.schema_text:
        return installed
    if why := older_definition_problem(schema[1], installed.schema_text):
        raise RecordError(f"its {topic} message definition ({schema[0]}) is unusable: {why}")
    return codec(msg_class, schema)


def _decode_outcome(a: _Attempt) -> ScoopOutcome:
    """An attempt's outcome, decoded with the definition its file stores (records written
    before ScoopOutcome had stage_times, or a stage, read with those stage times NaN), its record time
    from the attempt's TIMES_METADATA."""
    missing: list[str] = []
    outcome = _file_codec(a, OUTCOME_TOPIC, ScoopOutcome).decode(a.messages[OUTCOME_TOPIC].data, missing)
    for stage in STAGE_FIELDS:  # a stage the record's definition lacks was not timed
        if "stage_times" in missing or f"stage_times.{stage}" in missing:
            setattr(outcome.stage_times, stage, math.nan)
    for stage, text in a.times.items():
        if stage in STAGE_FIELDS:
            try:
                setattr(outcome.stage_times, stage, float(text))
            except ValueError:
                continue
    return outcome


def read_record(path: str | os.PathLike, mission_id: str | None = None) -> RecordedMission:
    """Read and verify a mission record (see the module's Integrity); outcomes in attempt order.

    ``mission_id``: the mission the caller resumes; the record must be that mission's.
    RecordError names the first attempt that is damaged, foreign or cannot be read.
    """
    path = Path(path)
    if not path.is_file():
        raise RecordError(f"no mission record at {path}")
    raw = _raw_records(path)
    header = {k: v for k, v in raw.metadata.items() if k != "sha256"}
    out = RecordedMission(metadata=header, truncated=raw.truncated)
    if raw.result:
        if raw.result.get("sha256") != header_checksum(raw.result):
            raise RecordError(
                f"{path}: the mission result does not match its checksum: the record is damaged"
            )
        out.result = {k: v for k, v in raw.result.items() if k != "sha256"}
    for n, a in _verified(raw, path, mission_id):
        try:
            outcome = _decode_outcome(a)
            if SUPPORT_TOPIC in a.messages:
                patch_codec = _file_codec(a, SUPPORT_TOPIC, Float32MultiArray)
                out.patches[n] = patch_from_message(patch_codec.decode(a.messages[SUPPORT_TOPIC].data))
        except Exception as exc:  # any decoding failure is a damaged record, named by its attempt
            raise RecordError(
                f"{path}: attempt {n} cannot be decoded ({exc}): the record is damaged"
            ) from exc
        expected = mission_id if mission_id is not None else raw.metadata.get("mission_id")
        if int(outcome.attempt) != n or (expected is not None and outcome.mission_id != expected):
            raise RecordError(
                f"{path}: attempt {n} holds the outcome of mission {outcome.mission_id!r} attempt "
                f"{outcome.attempt}: a foreign or damaged record"
            )
        out.outcomes.append(outcome)
        if a.views:
            out.views[n] = [
                RecordedView(topic, schema[0], schema[1], int(rec.log_time), int(rec.publish_time), rec.data)
                for topic, rec, schema in a.views
            ]
    return out


# -- writing ----------------------------------------------------------------------------------------
class MissionRecordWriter:
    """Appends a mission's outcomes (with support patches and views) to its MCAP record, durably.

    Opening an existing record keeps all its complete messages (the file is rewritten once,
    atomically) so a resumed mission appends to the same file.
    """

    def __init__(self, path: str | os.PathLike, metadata: dict[str, str] | None = None) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            previous: list[tuple[int, _Attempt]] = []
            old_meta: dict[str, str] = {}
            meta = dict(metadata or {})
            if self.path.exists():
                raw = _raw_records(self.path)
                old_meta = raw.metadata
                previous = _verified(raw, self.path, meta.get("mission_id"))
            meta = {**old_meta, **meta}
            self.mission_id = meta.get("mission_id", "")
            tmp = self.path.with_suffix(".mcap.tmp")
            self._file = open(tmp, "wb")
            self._writer = McapWriter(
                self._file, use_chunking=False, compression=CompressionType.NONE, use_statistics=True
            )
            self._writer.start(profile="ros2", library="scoop_planner.mission_record")
            self._channels: dict[tuple[str, str], int] = {}  # (topic, definition text) -> channel id
            self._schemas: dict[tuple[str, str], int] = {}  # (schema name, definition text) -> schema id
            self._classes = {SUPPORT_TOPIC: Float32MultiArray, OUTCOME_TOPIC: ScoopOutcome}
            for topic in self._classes:
                self._channel(topic)
            if meta:
                header = {k: str(v) for k, v in meta.items() if k != "sha256"}
                self._writer.add_metadata(METADATA_NAME, {**header, "sha256": header_checksum(header)})
            for n, attempt in previous:  # verified attempts only, each with its checksum
                for topic, rec, schema in attempt.views:  # first, as they were written
                    self._writer.add_message(
                        self._channel(topic, schema), rec.log_time, rec.data, rec.publish_time, rec.sequence
                    )
                for topic in (SUPPORT_TOPIC, OUTCOME_TOPIC):
                    rec = attempt.messages.get(topic)
                    if rec is not None:  # under the definition it was written with (its bytes, its checksum)
                        self._writer.add_message(
                            self._channel(topic, attempt.schemas.get(topic)),
                            rec.log_time,
                            rec.data,
                            rec.publish_time,
                            rec.sequence,
                        )
                self._writer.add_metadata(ATTEMPT_METADATA, {"attempt": str(n), "sha256": attempt.checksum})
                if attempt.times:
                    self._writer.add_metadata(TIMES_METADATA, {"attempt": str(n), **attempt.times})
            self._sync()
            os.replace(tmp, self.path)
        except OSError as exc:
            raise RecordError(f"cannot write the mission record {self.path}: {exc}") from exc
        self._closed = False

    def _channel(self, topic: str, schema: tuple[str, str] | None = None) -> int:
        """The channel of ``topic`` under a definition (default: the installed one), registered once.

        A resumed record written before a message definition changed keeps its old messages
        under a channel of their own definition: same topic, two channels, every message
        decodable by any MCAP reader."""
        c = codec(self._classes[topic]) if schema is None else None
        name, text = (c.schema_name, c.schema_text) if c is not None else schema
        if (topic, text) not in self._channels:
            if (name, text) not in self._schemas:  # one schema record per definition, shared by topics
                self._schemas[(name, text)] = self._writer.register_schema(name, "ros2msg", text.encode())
            schema_id = self._schemas[(name, text)]
            self._channels[(topic, text)] = self._writer.register_channel(topic, "cdr", schema_id)
        return self._channels[(topic, text)]

    def note_times(self, attempt: int, times: dict[str, float]) -> None:
        """Note stage times (s) of a recorded attempt known only after its outcome was written
        (its record time); on disk with the next append or the close, not fsync'd now."""
        if self._closed:
            raise RecordError(f"the record {self.path} is closed")
        entries = {k: repr(float(v)) for k, v in times.items() if k in STAGE_FIELDS}
        try:
            self._writer.add_metadata(TIMES_METADATA, {"attempt": str(int(attempt)), **entries})
        except OSError as exc:
            raise RecordError(f"cannot append to the mission record {self.path}: {exc}") from exc

    def _sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())

    def append(
        self, outcome: ScoopOutcome, patch: np.ndarray | None = None, views: Sequence[ViewMessage] = ()
    ) -> None:
        """Write one attempt (its views, then its support patch, if any, then the outcome and the
        attempt's checksum) and fsync."""
        if self._closed:
            raise RecordError(f"the record {self.path} is closed")
        stamp = int(outcome.header.stamp.sec) * 1_000_000_000 + int(outcome.header.stamp.nanosec)
        stamp = stamp or time.time_ns()
        seq = int(outcome.attempt)
        if self.mission_id and outcome.mission_id != self.mission_id:
            raise RecordError(
                f"outcome of mission {outcome.mission_id!r} cannot go into the record of {self.mission_id!r}"
            )
        try:
            for v in views:
                definition = cached_definition(v.msg_class)
                self._writer.add_message(
                    self._channel(v.topic, definition), int(v.log_time_ns), bytes(v.data),
                    int(v.publish_time_ns or v.log_time_ns), seq,
                )  # fmt: skip
            patch_data = b""
            if patch is not None:
                patch_data = codec(Float32MultiArray).encode(patch_to_message(patch))
                self._writer.add_message(self._channel(SUPPORT_TOPIC), stamp, patch_data, stamp, seq)
            data = codec(ScoopOutcome).encode(outcome)
            self._writer.add_message(self._channel(OUTCOME_TOPIC), stamp, data, stamp, seq)
            checksum = attempt_checksum(
                self.mission_id, seq, patch_data, data, [(v.topic, bytes(v.data)) for v in views]
            )
            self._writer.add_metadata(ATTEMPT_METADATA, {"attempt": str(seq), "sha256": checksum})
            self._sync()
        except OSError as exc:
            raise RecordError(f"cannot append to the mission record {self.path}: {exc}") from exc

    def close(self, result: dict[str, str] | None = None) -> None:
        """Finish the file (``result``, if given, as RESULT_METADATA with its checksum, then
        summary and footer); appending afterwards is an error."""
        if self._closed:
            return
        self._closed = True
        try:
            if result:
                entries = {k: str(v) for k, v in result.items() if k != "sha256"}
                self._writer.add_metadata(RESULT_METADATA, {**entries, "sha256": header_checksum(entries)})
            self._writer.finish()
            self._sync()
        finally:
            self._file.close()

    def __enter__(self) -> MissionRecordWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
