"""A node's parameter spec: declared with its descriptors, checked at start, validated on set
with a reason naming the valid values, applied after set."""

from __future__ import annotations

import math

import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter

from scoop_node import Param, ParameterError, Parameters

SPEC = (
    Param("rate", "float", 10, "publication rate, Hz", range=(0.1, 100.0)),
    Param("count", "int", 3, "retries", range=(0, 5)),
    Param("mode", "str", "fast", "how to run", choices=("fast", "slow")),
    Param("pose", "float[]", [0, 0, 1], "a point, m", length=3),
    Param(
        "axis",
        "float[]",
        [0.0, 0.0, 1.0],
        "a direction",
        check=lambda v: "" if any(v) else "not all 0",
        constraint="not all 0",
    ),
    Param("frame", "str", "base_link", "frame id", read_only=True),
    Param("flag", "bool", True, "a switch"),
)


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _node(context, overrides=None, **kwargs):
    node = Node(
        "spec_test",
        context=context,
        parameter_overrides=[Parameter(k, value=v) for k, v in (overrides or {}).items()],
    )
    return node, Parameters(node, SPEC, **kwargs)


def test_defaults_are_declared_with_their_types_ranges_and_constraints(context):
    node, params = _node(context)
    assert params.values() == {
        "rate": 10.0,
        "count": 3,
        "mode": "fast",
        "pose": [0.0, 0.0, 1.0],
        "axis": [0.0, 0.0, 1.0],
        "frame": "base_link",
        "flag": True,
    }
    rate = node.describe_parameter("rate")
    assert rate.type == ParameterType.PARAMETER_DOUBLE and rate.description == "publication rate, Hz"
    assert (rate.floating_point_range[0].from_value, rate.floating_point_range[0].to_value) == (0.1, 100.0)
    count = node.describe_parameter("count")
    assert count.type == ParameterType.PARAMETER_INTEGER and count.integer_range[0].to_value == 5
    assert node.describe_parameter("mode").additional_constraints == "one of fast, slow"
    assert node.describe_parameter("pose").type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert node.describe_parameter("frame").read_only
    node.destroy_node()


def test_a_bad_value_is_refused_with_the_valid_values_and_the_old_one_stays(context):
    node, params = _node(context)
    cases = {
        "rate": (250.0, "0.1"),  # rclpy's own range check names the bounds too
        "mode": ("medium", "one of fast, slow"),
        "pose": ([1.0, 2.0], "3 values"),
        "axis": ([0.0, 0.0, 0.0], "not all 0"),
        "frame": ("tool0", "read-only"),
    }
    for name, (value, words) in cases.items():
        before = params[name]
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and words in result.reason, (name, result.reason)
        assert params[name] == before
    for bad in (math.nan, math.inf):
        result = node.set_parameters([Parameter("pose", value=[bad, 0.0, 0.0])])[0]
        assert not result.successful and "finite" in result.reason
    node.destroy_node()


def test_validate_sees_the_changes_and_refuses_with_its_reason_then_apply_gets_the_accepted(context):
    applied = []

    def validate(changes):
        return "count and rate: at most 10 per s in all" if changes.get("count", 0) * 4 > 10 else ""

    node, params = _node(context, validate=validate, apply=applied.append)
    result = node.set_parameters([Parameter("count", value=4)])[0]
    assert not result.successful and result.reason == "count and rate: at most 10 per s in all"
    assert node.set_parameters([Parameter("count", value=2)])[0].successful
    assert applied == [{"count": 2}] and params["count"] == 2
    node.destroy_node()


def test_a_validator_that_raises_refuses_the_set_instead_of_ending_the_node(context):
    def validate(_changes):
        raise ZeroDivisionError("division by zero")

    node, params = _node(context, validate=validate)
    result = node.set_parameters([Parameter("rate", value=5.0)])[0]
    assert not result.successful and result.reason == "ZeroDivisionError: division by zero"
    assert params["rate"] == 10.0
    node.destroy_node()


def test_an_override_that_breaks_the_spec_fails_at_start(context):
    with pytest.raises(ParameterError, match="mode must be one of fast, slow"):
        _node(context, {"mode": "medium"})


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"kind": "double"}, "kind"),
        ({"kind": "str", "default": "a", "range": (0, 1)}, "range needs kind int or float"),
        ({"choices": ("a",)}, "choices need kind str"),
        ({"range": (2.0, 1.0)}, "empty"),
        ({"default": 7.0, "range": (0.0, 1.0)}, "default is invalid"),
        ({"kind": "float[]", "default": []}, "one element"),
    ],
)
def test_a_malformed_spec_entry_is_refused_where_it_is_written(kwargs, words):
    fields = {"name": "x", "kind": "float", "default": 0.5, "description": "d", **kwargs}
    with pytest.raises(ParameterError, match=words):
        Param(**fields)


def test_a_spec_with_a_name_twice_is_refused(context):
    node = Node("twice", context=context)
    with pytest.raises(ParameterError, match="twice"):
        Parameters(node, (SPEC[0], SPEC[0]))
    node.destroy_node()


def test_every_parameter_refuses_huge_numbers_oversized_arrays_and_huge_strings():
    axis = Param("up_axis", "float[]", [0.0, 0.0, 1.0], "direction (3)")
    path = Param("record_dir", "str", "/tmp/records", "folder of the records")
    gain = Param("gain", "float", 1.0, "a gain with a range of its own", range=(0.0, 1e15))
    assert axis.problem([0.0, 0.0, 2.0]) == "" and path.problem("/data/missions") == ""
    assert "within +-1e+12" in axis.problem([1e308, 0.0, 1.0])
    assert "at most 1024 values" in axis.problem([0.0] * 100_000)
    assert "at most 4096 characters, got 20000" in path.problem("x" * 20_000)
    assert gain.problem(1e14) == ""  # a declared range decides instead
