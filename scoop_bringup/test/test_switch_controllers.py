"""scoop_switch_controllers' pure part: arguments -> SwitchController request, answers -> exit codes."""

from __future__ import annotations

import pytest

from controller_manager_msgs.srv import SwitchController
from scoop_bringup.switch_controllers import (
    COMPLIANCE_ON,
    EXIT_OK,
    EXIT_REFUSED,
    EXIT_USAGE,
    format_controllers,
    outcome,
    parse_plan,
)

REQ = SwitchController.Request


def test_the_compliance_switch_is_one_strict_request():
    plan = parse_plan(COMPLIANCE_ON)
    req = plan.request()
    assert list(req.activate_controllers) == ["cartesian_compliance_controller"]
    assert list(req.deactivate_controllers) == ["scaled_joint_trajectory_controller"]
    assert req.strictness == REQ.STRICT and not req.activate_asap
    assert (req.timeout.sec, req.timeout.nanosec) == (5, 0)  # ros2 control switch_controllers' default
    assert plan.switch_service == "/controller_manager/switch_controller"
    assert plan.list_service == "/controller_manager/list_controllers"
    assert "activate [cartesian_compliance_controller]" in plan.describe() and "(strict)" in plan.describe()


def test_options_reach_the_request():
    plan = parse_plan(
        ["--activate", "a", "b", "--best-effort", "--activate-asap", "--switch-timeout", "2.25",
         "-c", "ur/controller_manager", "--controller-manager-timeout", "7"]
    )  # fmt: skip
    req = plan.request()
    assert list(req.activate_controllers) == ["a", "b"] and list(req.deactivate_controllers) == []
    assert req.strictness == REQ.BEST_EFFORT and req.activate_asap
    assert (req.timeout.sec, req.timeout.nanosec) == (2, 250_000_000)
    assert plan.switch_service == "/ur/controller_manager/switch_controller"  # a relative name made absolute
    assert plan.manager_timeout_s == 7.0
    # neither flag: strictness 0, the manager's default (best effort), as upstream's CLI sends
    assert parse_plan(["--deactivate", "x"]).request().strictness == 0


@pytest.mark.parametrize(
    "argv, why",
    [
        ([], "nothing to switch"),
        (["--activate", "9lives"], "not a controller name"),
        (["--activate", "a/b"], "not a controller name"),
        (["--activate", "a", "--switch-timeout", "nan"], "--switch-timeout"),
        (["--activate", "a", "--controller-manager-timeout", "-1"], "--controller-manager-timeout"),
        (["--activate", "a", "-c", "controller manager"], "not a ROS node name"),
        (["--activate", "a", "--strict", "--best-effort"], "not allowed with"),
        (["--activate"], "expected at least one argument"),
    ],
)
def test_bad_arguments_exit_with_the_usage_code_and_a_sentence(argv, why, capsys):
    with pytest.raises(SystemExit) as exc:
        parse_plan(argv)
    assert exc.value.code == EXIT_USAGE
    assert why in capsys.readouterr().err


def test_answers_become_exit_codes():
    assert outcome(True, "Successfully switched controllers!") == (
        EXIT_OK,
        "Successfully switched controllers!",
    )
    code, text = outcome(False, "Controller with name 'x' is already active.")
    assert code == EXIT_REFUSED and text == "switch refused: Controller with name 'x' is already active."
    assert outcome(False, "") == (EXIT_REFUSED, "switch refused: the controller manager refused the switch")


def test_the_listing_is_aligned():
    text = format_controllers([("a", "t/A", "active"), ("longer_name", "t/B", "inactive")])
    lines = text.splitlines()
    assert lines[0].split() == ["a", "t/A", "active"] and lines[1].split() == [
        "longer_name",
        "t/B",
        "inactive",
    ]
    assert lines[0].index("t/A") == lines[1].index("t/B")
    assert format_controllers([]) == "(no controllers loaded)"
