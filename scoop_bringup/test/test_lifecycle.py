"""The bring-up logic of managed nodes (scoop_bringup.lifecycle), without a ROS graph."""

from __future__ import annotations

import pytest
from lifecycle_msgs.msg import State, Transition

from scoop_bringup.lifecycle import (
    EXIT_FAILED,
    LifecycleError,
    RespawnWatch,
    failed_transition,
    next_transition,
    state_label,
)


def test_an_unconfigured_node_is_configured_then_activated_and_an_active_one_left_alone():
    assert next_transition("/d", State.PRIMARY_STATE_UNCONFIGURED) == Transition.TRANSITION_CONFIGURE
    assert next_transition("/d", State.PRIMARY_STATE_INACTIVE) == Transition.TRANSITION_ACTIVATE
    assert next_transition("/d", State.PRIMARY_STATE_ACTIVE) is None


@pytest.mark.parametrize(
    ("state", "label", "words"),
    [
        (State.PRIMARY_STATE_FINALIZED, "finalized", "new process"),
        (State.TRANSITION_STATE_CONFIGURING, "configuring", "not a primary state"),
        (State.PRIMARY_STATE_UNKNOWN, "unknown", "not a primary state"),
    ],
)
def test_a_node_that_cannot_be_activated_says_why(state, label, words):
    with pytest.raises(LifecycleError) as err:
        next_transition("/scoop_arm_driver", state, label)
    assert "/scoop_arm_driver" in str(err.value) and words in str(err.value)
    assert err.value.exit_code == EXIT_FAILED


def test_a_refused_transition_names_the_node_the_transition_and_the_states():
    err = failed_transition(
        "/scoop_arm_driver", Transition.TRANSITION_CONFIGURE, "unconfigured", "unconfigured"
    )
    assert str(err).startswith("/scoop_arm_driver refused to configure (it was unconfigured")
    assert state_label(State.PRIMARY_STATE_INACTIVE) == "inactive"
    assert state_label(State.TRANSITION_STATE_ACTIVATING, "activating") == "activating"


def test_only_a_new_process_is_brought_up_again():
    watch = RespawnWatch()
    assert watch.new_process({b"a"})  # the first process
    assert not watch.new_process({b"a"})  # the same process, whatever its state (a deliberate deactivate)
    assert not watch.new_process(set())  # gone (killed): nothing to bring up
    assert watch.new_process({b"a", b"b"})  # respawned while the dead one lingers in discovery
    assert not watch.new_process({b"b"})
