"""What a node knows about its own health, as plain data: the core of ``/diagnostics``.

A node keeps one :class:`Health` and tells it what happens: a message arrived on a topic it
needs (:meth:`Health.topic` -> :class:`TopicWatch`, ``tick()``), a request was served and how
long it took (:meth:`Health.call` -> :class:`CallStats`, ``record()``), something went wrong
(:meth:`Health.error`), what state it is in (:meth:`Health.set_state`) and any value worth
showing (:meth:`Health.set`, or a function read at report time, :meth:`Health.add_values`).
:meth:`Health.report` turns that into one :class:`Report`: a level (OK, WARN, ERROR, as
``diagnostic_msgs/DiagnosticStatus``), one sentence and the key/value pairs, the worst of:

- the node's own state (default OK);
- every topic it needs: a required topic never heard from, or older than its ``max_age``,
  is WARN (the sentence names it);
- the last error, WARN for ``error_hold_s`` after it happened.

Times are seconds: ages and latencies from a monotonic clock, request times as wall-clock
UTC. Thread-safe (nodes tick from executor threads and report from a timer). Imports no rclpy;
:mod:`scoop_node.diagnostics` publishes the reports.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

ERROR_HOLD_S = 30.0  # a node's status stays WARN this long after its last error
RATE_WINDOW_S = 10.0  # topic rates are averaged over this window


class Level(IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


def format_number(value: float, digits: int = 4) -> str:
    """A float as a diagnostics value: ``digits`` significant digits, ``nan`` / ``inf`` spelled out."""
    if not math.isfinite(value):
        return str(value)
    return f"{value:.{digits}g}"


def utc_text(wall_s: float) -> str:
    """A wall-clock time (s since the epoch) as ISO 8601 UTC with milliseconds; "" for 0."""
    if wall_s <= 0:
        return ""
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(wall_s)) + f".{int(wall_s % 1 * 1000):03d}Z"


@dataclass
class Report:
    """One node's status: level, a sentence, key/value pairs (values as text)."""

    level: Level
    message: str
    values: list[tuple[str, str]] = field(default_factory=list)


class TopicWatch:
    """Arrivals on one topic: rate over the last ``window_s`` s and age of the newest.

    Args:
        name: the topic as the status shows it.
        max_age: s after which a ``required`` topic makes the status WARN (None: never).
        required: a topic the node cannot work without (a silent one is a warning).
        window_s: rate window, s.
        clock: monotonic seconds.
    """

    def __init__(
        self,
        name: str,
        max_age: float | None = None,
        required: bool = True,
        window_s: float = RATE_WINDOW_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.name = name
        self.max_age = max_age
        self.required = required
        self.window_s = float(window_s)
        self._clock = clock
        self._lock = threading.Lock()
        self._arrivals: deque[float] = deque()
        self.count = 0
        self.last = math.nan  # monotonic time of the newest arrival

    def tick(self) -> None:
        """One message arrived now."""
        now = self._clock()
        with self._lock:
            self._arrivals.append(now)
            self.count += 1
            self.last = now
            self._trim(now)

    def _trim(self, now: float) -> None:
        while self._arrivals and self._arrivals[0] < now - self.window_s:
            self._arrivals.popleft()

    def age(self, now: float | None = None) -> float:
        """s since the newest message (inf if none arrived)."""
        now = self._clock() if now is None else now
        with self._lock:
            return math.inf if math.isnan(self.last) else max(0.0, now - self.last)

    def rate(self, now: float | None = None) -> float:
        """Messages per s between the first and the newest arrival of the window (0 if fewer
        than two arrived in it; a topic gone silent drops to 0 once the window has passed)."""
        now = self._clock() if now is None else now
        with self._lock:
            self._trim(now)
            if len(self._arrivals) < 2:
                return 0.0
            span = self._arrivals[-1] - self._arrivals[0]
            return (len(self._arrivals) - 1) / span if span > 0 else 0.0

    def problem(self, now: float | None = None) -> str:
        """ "" if the topic is fine, else a sentence (never heard from, or too old)."""
        if not self.required:
            return ""
        age = self.age(now)
        if math.isinf(age):
            return f"no message on {self.name} yet"
        if self.max_age is not None and age > self.max_age:
            return f"{self.name} is {age:.1f} s old (limit {self.max_age:g} s)"
        return ""


class CallStats:
    """Requests of one service or action: count, failures, latency of the last, when it came.

    Args:
        name: the call as the status shows it (e.g. ``~/score_actions``).
        clock: monotonic seconds (latencies); ``wall``: s since the epoch (request times).
    """

    def __init__(
        self,
        name: str,
        clock: Callable[[], float] = time.monotonic,
        wall: Callable[[], float] = time.time,
    ) -> None:
        self.name = name
        self._clock = clock
        self._wall = wall
        self._lock = threading.Lock()
        self.count = 0
        self.failures = 0
        self.last_latency = math.nan  # s
        self.max_latency = math.nan  # s
        self.last_request = 0.0  # wall s of the last request's arrival
        self.active = 0  # requests being served now

    def start(self) -> float:
        """A request arrived: returns its start time (pass it to :meth:`finish`)."""
        with self._lock:
            self.last_request = self._wall()
            self.active += 1
        return self._clock()

    def finish(self, started: float, ok: bool = True) -> float:
        """The request started at ``started`` was answered (``ok``: without an error code); its latency, s."""
        latency = self._clock() - started
        with self._lock:
            self.active = max(0, self.active - 1)
            self.count += 1
            self.failures += 0 if ok else 1
            self.last_latency = latency
            self.max_latency = latency if math.isnan(self.max_latency) else max(self.max_latency, latency)
        return latency

    def values(self) -> list[tuple[str, str]]:
        """The key/value pairs of this call."""
        with self._lock:
            return [
                (f"{self.name} requests", str(self.count)),
                (f"{self.name} failed", str(self.failures)),
                (f"{self.name} in progress", str(self.active)),
                (f"{self.name} last latency (s)", format_number(self.last_latency)),
                (f"{self.name} max latency (s)", format_number(self.max_latency)),
                (f"{self.name} last request (UTC)", utc_text(self.last_request)),
            ]


def response_error(response: Any) -> str:
    """The error of a service response or action result with ``error_code`` / ``error_msg``
    fields ("" when the code is 0 or the message has no code)."""
    code = getattr(response, "error_code", 0)
    if not code:
        return ""
    return f"code {int(code)}: {getattr(response, 'error_msg', '')}".strip()


class Health:
    """One node's health (see the module docstring).

    Args:
        name: the status name (the node's fully qualified name, e.g. ``/scoop_scorer``).
        error_hold_s: how long the last error keeps the status at WARN, s.
        clock: monotonic seconds; ``wall``: s since the epoch.
    """

    def __init__(
        self,
        name: str,
        error_hold_s: float = ERROR_HOLD_S,
        clock: Callable[[], float] = time.monotonic,
        wall: Callable[[], float] = time.time,
    ) -> None:
        self.name = name
        self.error_hold_s = float(error_hold_s)
        self._clock = clock
        self._wall = wall
        self._lock = threading.Lock()
        self._topics: dict[str, TopicWatch] = {}
        self._calls: dict[str, CallStats] = {}
        self._values: dict[str, str] = {}
        self._value_fns: list[Callable[[], Iterable[tuple[str, Any]]]] = []
        self._state = (Level.OK, "running")
        self._error = ""
        self._error_mono = math.nan
        self._error_wall = 0.0
        self.errors = 0

    # -- what the node tells it ------------------------------------------------------------------
    def topic(self, name: str, max_age: float | None = None, required: bool = True) -> TopicWatch:
        """The watch of a topic the node needs (created on first use)."""
        with self._lock:
            if name not in self._topics:
                self._topics[name] = TopicWatch(name, max_age, required, clock=self._clock)
            return self._topics[name]

    def call(self, name: str) -> CallStats:
        """The statistics of a service or action the node serves (created on first use)."""
        with self._lock:
            if name not in self._calls:
                self._calls[name] = CallStats(name, clock=self._clock, wall=self._wall)
            return self._calls[name]

    def error(self, text: str) -> None:
        """Something went wrong now (a failed request, a rejected input): the last error."""
        with self._lock:
            self._error = str(text)
            self._error_mono = self._clock()
            self._error_wall = self._wall()
            self.errors += 1

    def set_state(self, level: Level, sentence: str) -> None:
        """The node's own state (OK "idle", ERROR "no model", ...): the status's floor."""
        with self._lock:
            self._state = (Level(level), str(sentence))

    def set(self, key: str, value: Any) -> None:
        """A value shown under ``key`` until set again (floats with 4 significant digits)."""
        with self._lock:
            self._values[key] = _text(value)

    def add_values(self, fn: Callable[[], Iterable[tuple[str, Any]]]) -> None:
        """A function giving (key, value) pairs, read at every report (live state: queue length, ...)."""
        with self._lock:
            self._value_fns.append(fn)

    # -- the report -------------------------------------------------------------------------------
    def report(self) -> Report:
        """The status now: worst level of state, topics and recent error; the sentence of the worst."""
        now = self._clock()
        with self._lock:
            topics, calls = list(self._topics.values()), list(self._calls.values())
            state_level, state_text = self._state
            values = dict(self._values)
            fns = list(self._value_fns)
            error, error_mono, error_wall, errors = (
                self._error,
                self._error_mono,
                self._error_wall,
                self.errors,
            )
        level, message = state_level, state_text
        pairs: list[tuple[str, str]] = [("state", state_text)]
        warnings = []
        for watch in topics:
            pairs.append((f"{watch.name} rate (Hz)", format_number(watch.rate(now), 3)))
            pairs.append((f"{watch.name} age (s)", format_number(watch.age(now), 3)))
            if why := watch.problem(now):
                warnings.append(why)
        if warnings and level < Level.WARN:
            level, message = Level.WARN, "; ".join(warnings)
        elif warnings:
            message = f"{message}; {'; '.join(warnings)}"
        error_age = now - error_mono if error else math.inf
        if error and error_age <= self.error_hold_s and level < Level.WARN:
            level, message = Level.WARN, f"{message}; last error {error_age:.0f} s ago: {error}"
        for call in calls:
            pairs.extend(call.values())
        pairs.append(("errors", str(errors)))
        pairs.append(("last error", error))
        pairs.append(("last error (UTC)", utc_text(error_wall)))
        pairs.append(("last error age (s)", format_number(error_age, 3) if error else ""))
        pairs.extend(values.items())
        for fn in fns:
            try:
                pairs.extend((str(k), _text(v)) for k, v in fn())
            except Exception as exc:  # a broken value function must not end the reports
                pairs.append(("values error", f"{type(exc).__name__}: {exc}"))
        return Report(Level(level), message, pairs)


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return format_number(value)
    return str(value)
