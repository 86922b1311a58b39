"""The mission's ports: a busy server is asked again with backoff, within the call's timeout."""

from __future__ import annotations

import itertools
import threading
import time

import pytest

from scoop_planner.mission import MissionCode, StageError
from scoop_planner.mission_ports import retry_while_busy


def gave_up(answer):
    return StageError(MissionCode.SCORING_FAILED, f"still busy: {answer}")


def test_busy_answers_are_retried_with_growing_waits():
    asked: list[float] = []
    answers = iter(["busy", "busy", "busy", "scored"])

    def attempt(left: float) -> str:
        asked.append(time.monotonic())
        return next(answers)

    out = retry_while_busy(attempt, lambda a: a == "busy", 10.0, threading.Event(), gave_up, (0.05, 0.1))
    assert out == "scored" and len(asked) == 4
    waits = [b - a for a, b in itertools.pairwise(asked)]
    assert waits[0] >= 0.05 and waits[1] >= 0.1 and waits[2] >= 0.1  # doubled, then capped


def test_a_server_busy_past_the_timeout_fails_the_stage():
    t0 = time.monotonic()
    with pytest.raises(StageError) as err:
        retry_while_busy(
            lambda left: "busy", lambda a: a == "busy", 0.5, threading.Event(), gave_up, (0.05, 0.2)
        )
    assert err.value.code == MissionCode.SCORING_FAILED and "still busy" in str(err.value)
    assert time.monotonic() - t0 < 1.0


def test_a_shutdown_ends_the_wait_at_once():
    stop = threading.Event()
    threading.Timer(0.1, stop.set).start()
    t0 = time.monotonic()
    with pytest.raises(StageError) as err:
        retry_while_busy(lambda left: "busy", lambda a: a == "busy", 30.0, stop, gave_up, (5.0, 5.0))
    assert err.value.code == MissionCode.CANCELED and time.monotonic() - t0 < 1.0
