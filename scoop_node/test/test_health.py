"""A node's Health: topic rates and ages, request latencies, the last error, and the level and
sentence of its report (no ROS graph: a fake clock drives it)."""

from __future__ import annotations

import math

import pytest

from scoop_node.health import CallStats, Health, Level, TopicWatch, format_number, response_error, utc_text


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def clock():
    return FakeClock()


def values(report) -> dict[str, str]:
    return dict(report.values)


def test_a_topic_rate_is_counted_over_its_window_and_its_age_from_the_newest(clock):
    watch = TopicWatch("/cam", max_age=2.0, window_s=10.0, clock=clock)
    assert math.isinf(watch.age()) and watch.rate() == 0.0
    assert watch.problem() == "no message on /cam yet"
    for _ in range(21):  # 20 intervals of 0.5 s: 2 Hz
        watch.tick()
        clock.t += 0.5
    assert watch.rate() == pytest.approx(2.0, rel=0.03)
    assert watch.age() == pytest.approx(0.5)
    assert watch.problem() == ""
    clock.t += 2.0
    assert watch.problem() == "/cam is 2.5 s old (limit 2 s)"
    clock.t += 20.0  # the window holds nothing any more
    assert watch.rate() == 0.0 and watch.count == 21


def test_an_optional_topic_never_warns(clock):
    watch = TopicWatch("/targets", required=False, clock=clock)
    assert watch.problem() == ""


def test_call_stats_keep_count_failures_latency_and_request_time(clock):
    stats = CallStats("~/score", clock=clock, wall=lambda: 1_700_000_000.25)
    started = stats.start()
    assert stats.active == 1
    clock.t += 0.75
    assert stats.finish(started, ok=False) == pytest.approx(0.75)
    started = stats.start()
    clock.t += 0.25
    stats.finish(started)
    got = dict(stats.values())
    assert got["~/score requests"] == "2" and got["~/score failed"] == "1"
    assert got["~/score in progress"] == "0"
    assert got["~/score last latency (s)"] == "0.25" and got["~/score max latency (s)"] == "0.75"
    assert got["~/score last request (UTC)"] == "2023-11-14T22:13:20.250Z"


def test_the_report_is_ok_with_fresh_topics_and_warns_naming_a_stale_one(clock):
    health = Health("/node", clock=clock, wall=lambda: 0.0)
    joints = health.topic("/joint_states", max_age=1.0)
    joints.tick()
    health.set_state(Level.OK, "idle")
    report = health.report()
    assert report.level == Level.OK and report.message == "idle"
    assert values(report)["/joint_states age (s)"] == "0"
    clock.t += 3.0
    report = health.report()
    assert report.level == Level.WARN
    assert report.message == "/joint_states is 3.0 s old (limit 1 s)"


def test_an_error_warns_for_its_hold_time_and_stays_the_last_error(clock):
    health = Health("/node", error_hold_s=10.0, clock=clock, wall=lambda: 0.0)
    health.error("capture failed (code 2): no pair")
    clock.t += 4.0
    report = health.report()
    assert report.level == Level.WARN
    assert "last error 4 s ago: capture failed (code 2): no pair" in report.message
    assert values(report)["last error"] == "capture failed (code 2): no pair"
    assert values(report)["errors"] == "1"
    clock.t += 10.0
    report = health.report()
    assert report.level == Level.OK and values(report)["last error"].startswith("capture failed")


def test_an_error_state_wins_and_topic_problems_are_appended(clock):
    health = Health("/node", clock=clock)
    health.topic("/wrench", max_age=1.0)
    health.set_state(Level.ERROR, "controller inactive")
    report = health.report()
    assert report.level == Level.ERROR
    assert report.message == "controller inactive; no message on /wrench yet"


def test_values_are_text_and_a_broken_value_function_is_reported_not_raised(clock):
    health = Health("/node", clock=clock)
    health.set("force limit (N)", 60.0)
    health.set("executing", False)
    health.add_values(lambda: [("queue", 3)])
    health.add_values(lambda: 1 / 0)
    got = values(health.report())
    assert got["force limit (N)"] == "60" and got["executing"] == "false" and got["queue"] == "3"
    assert got["values error"].startswith("ZeroDivisionError")


def test_response_error_reads_error_code_and_message():
    class Answer:
        error_code = 3
        error_msg = "not calibrated"

    class Fine:
        error_code = 0
        error_msg = ""

    assert response_error(Answer()) == "code 3: not calibrated"
    assert response_error(Fine()) == "" and response_error(object()) == ""


def test_number_and_time_formats():
    assert format_number(0.123456) == "0.1235" and format_number(math.inf) == "inf"
    assert utc_text(0.0) == "" and utc_text(86400.5) == "1970-01-02T00:00:00.500Z"
