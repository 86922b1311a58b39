"""The simulator's controller manager switches controllers by ros2_control Jazzy's rules.

Pure: no ROS graph. The manager starts as the UR driver leaves the real cell (the compliance
controller loaded inactive, the trajectory controller holding the joints); each test is one
switch request an operator or our one-shot client could send, and what upstream answers.
"""

from __future__ import annotations

import math

import pytest

from controller_manager_msgs.srv import SwitchController
from scoop_description import UR5E
from scoop_sim.controller_manager import (
    ACTIVE,
    COMPLIANCE_CONTROLLER,
    FT_BROADCASTER,
    INACTIVE,
    JOINT_TRAJECTORY_CONTROLLER,
    ControllerManager,
    ControllerSpec,
    Strictness,
)

CCC, SJTC = COMPLIANCE_CONTROLLER, JOINT_TRAJECTORY_CONTROLLER
S = Strictness


@pytest.fixture
def cm() -> ControllerManager:
    return ControllerManager.ur_cell()


def _states(cm: ControllerManager) -> dict[str, str]:
    return {c.name: c.state for c in cm.controllers()}


def test_the_cell_starts_with_the_compliance_controller_inactive(cm):
    states = _states(cm)
    assert states[CCC] == INACTIVE
    assert states[SJTC] == ACTIVE and states[FT_BROADCASTER] == ACTIVE
    assert states["joint_state_broadcaster"] == ACTIVE and states["io_and_status_controller"] == ACTIVE
    views = {c.name: c for c in cm.controllers()}
    joints = tuple(f"{j}/position" for j in UR5E.joint_names)
    assert views[SJTC].claimed_interfaces == joints
    assert views[CCC].claimed_interfaces == () and views[CCC].required_command_interfaces == joints
    assert views[CCC].type == "cartesian_compliance_controller/CartesianComplianceController"


@pytest.mark.parametrize("strictness", [S.STRICT, S.BEST_EFFORT, S.DEFAULT, S.AUTO, S.FORCE_AUTO])
def test_switching_the_compliance_controller_on_hands_it_the_joints(cm, strictness):
    res = cm.switch([CCC], [SJTC], strictness)
    assert res.ok, res.message
    assert res.activated == (CCC,) and res.deactivated == (SJTC,)
    assert cm.is_active(CCC) and not cm.is_active(SJTC)
    assert res.message.startswith("Successfully switched controllers!")
    if strictness == S.STRICT:
        assert res.message == "Successfully switched controllers!"
    else:
        assert f"Activated controllers: [ {CCC} ]" in res.message
    views = {c.name: c for c in cm.controllers()}
    assert views[SJTC].claimed_interfaces == () and len(views[CCC].claimed_interfaces) == 6
    back = cm.switch([SJTC], [CCC], S.STRICT)  # and back, as an operator does after a mission
    assert back.ok and cm.is_active(SJTC) and not cm.is_active(CCC)


@pytest.mark.parametrize("strictness", [S.STRICT, S.BEST_EFFORT])
def test_two_controllers_never_claim_the_same_joints(cm, strictness):
    res = cm.switch([CCC], [], strictness)  # the trajectory controller still holds them
    assert not res.ok
    assert f"Unable to activate controller '{CCC}'" in res.message and "currently claimed" in res.message
    assert SJTC in res.message
    assert not cm.is_active(CCC) and cm.is_active(SJTC)  # nothing switched
    cm.switch([], [SJTC], strictness)
    both = cm.switch([CCC, "joint_trajectory_controller"], [], strictness)
    assert not both.ok and "being activated" in both.message
    assert not cm.is_active(CCC) and not cm.is_active("joint_trajectory_controller")


def test_strict_fails_the_whole_request_on_an_unknown_name(cm):
    res = cm.switch([CCC, "cartesian_complaince_controller"], [SJTC], S.STRICT)
    assert not res.ok
    assert res.message == (
        "Could not activate controller with name 'cartesian_complaince_controller' because no "
        "controller with this name exists"
    )
    assert not cm.is_active(CCC) and cm.is_active(SJTC)
    res = cm.switch([CCC], [SJTC, "nope"], S.STRICT)
    assert not res.ok and "deactivate controller with name 'nope'" in res.message
    assert cm.is_active(SJTC)


def test_best_effort_skips_unknown_names(cm):
    res = cm.switch([CCC, "nope"], ["also_nope", SJTC], S.BEST_EFFORT)
    assert res.ok, res.message
    assert res.activated == (CCC,) and res.deactivated == (SJTC,)
    assert cm.is_active(CCC)


def test_best_effort_fails_when_every_name_of_a_list_is_unknown(cm):
    res = cm.switch(["nope", "nix"], [], S.BEST_EFFORT)
    assert not res.ok and "'nope'" in res.message and "'nix'" in res.message
    res = cm.switch([CCC], ["nope"], S.BEST_EFFORT)
    assert not res.ok and "deactivate controller with name 'nope'" in res.message
    assert not cm.is_active(CCC)


def test_already_in_the_wanted_state(cm):
    # strict: activating an active controller, or deactivating an inactive one, fails
    res = cm.switch([SJTC], [], S.STRICT)
    assert not res.ok and res.message == f"Controller with name '{SJTC}' is already active."
    res = cm.switch([], [CCC], S.STRICT)
    assert not res.ok and "can not be deactivated since it is not active" in res.message
    # best effort: dropped from the request, and nothing left is a success that switches nothing
    res = cm.switch([SJTC], [CCC], S.BEST_EFFORT)
    assert res.ok and res.activated == () and res.deactivated == ()
    assert "no controllers need to be activated or deactivated" in res.message
    assert _states(cm)[SJTC] == ACTIVE and _states(cm)[CCC] == INACTIVE
    # a second activation by a respawned one-shot (best effort) is harmless
    assert cm.switch([CCC], [SJTC], S.BEST_EFFORT).ok
    again = cm.switch([CCC], [SJTC], S.BEST_EFFORT)
    assert again.ok and again.activated == () and cm.is_active(CCC)
    assert not cm.switch([CCC], [SJTC], S.STRICT).ok


def test_a_controller_restarted_in_one_request_keeps_its_interfaces(cm):
    res = cm.switch([SJTC], [SJTC], S.STRICT)
    assert res.ok and cm.is_active(SJTC) and res.activated == (SJTC,) and res.deactivated == (SJTC,)


def test_an_empty_request_succeeds_and_switches_nothing(cm):
    res = cm.switch([], [], S.STRICT)
    assert res.ok and res.activated == () and res.deactivated == ()


@pytest.mark.parametrize("strictness", [-1, 5, 99])
def test_an_unknown_strictness_is_refused_with_the_valid_ones(cm, strictness):
    res = cm.switch([CCC], [SJTC], strictness)
    assert not res.ok and "BEST_EFFORT (1), STRICT (2)" in res.message
    assert not cm.is_active(CCC)


@pytest.mark.parametrize("timeout", [-1.0, math.nan, math.inf])
def test_a_bad_timeout_is_refused(cm, timeout):
    res = cm.switch([CCC], [SJTC], S.STRICT, timeout_s=timeout)
    assert not res.ok and "timeout" in res.message and not cm.is_active(CCC)


def test_activate_asap_and_a_timeout_are_accepted(cm):
    res = cm.switch([CCC], [SJTC], S.STRICT, activate_asap=True, timeout_s=5.0)
    assert res.ok and cm.is_active(CCC)


def test_the_strictness_values_are_the_service_constants():
    req = SwitchController.Request
    assert (S.BEST_EFFORT, S.STRICT, S.AUTO, S.FORCE_AUTO) == (
        req.BEST_EFFORT,
        req.STRICT,
        req.AUTO,
        req.FORCE_AUTO,
    )


def test_a_manager_refuses_start_states_that_share_an_interface():
    a = ControllerSpec("a", "x/A", command_interfaces=("j/position",))
    b = ControllerSpec("b", "x/B", command_interfaces=("j/position",))
    with pytest.raises(ValueError, match="both claim"):
        ControllerManager.with_controllers([(a, True), (b, True)])
    with pytest.raises(ValueError, match="two controllers"):
        ControllerManager.with_controllers([(a, True), (a, False)])
    with pytest.raises(KeyError):
        ControllerManager.with_controllers([(a, True)]).state("b")
