"""Bringing managed (lifecycle) nodes up, as plain logic: which transitions lead to active, when
a node is a new process to bring up again, what each outcome says and exits with.

A ROS 2 managed node (``rclpy.lifecycle`` / ``rclcpp_lifecycle``) starts *unconfigured* and does
nothing useful until a manager drives it through ``~/change_state``: ``configure`` (to
*inactive*) then ``activate`` (to *active*); ``~/get_state`` reports where it is. nav2's
lifecycle_manager does this for its servers with ``autostart``; ``lifecycle_node`` (the graph's
``scoop_lifecycle``) and the one-shot ``scoop_lifecycle`` command do it for ours, with the
rclpy side in :mod:`scoop_bringup.lifecycle_node`. Pure module: no rclpy (the state and
transition ids are lifecycle_msgs' constants, their one source).
"""

from __future__ import annotations

from dataclasses import dataclass

from lifecycle_msgs.msg import State, Transition

from scoop_bringup.errors import BringupError

# exit codes of the one-shot `scoop_lifecycle` (argparse's usage error is 2)
EXIT_OK = 0
EXIT_NOT_FOUND = 3  # no ~/get_state answered within the timeout: the node is not running
EXIT_FAILED = 4  # a transition failed, or the node is finalized or stuck in a transition
EXIT_INTERRUPTED = 5  # SIGINT / SIGTERM before the nodes were up

PRIMARY_LABELS = {
    State.PRIMARY_STATE_UNKNOWN: "unknown",
    State.PRIMARY_STATE_UNCONFIGURED: "unconfigured",
    State.PRIMARY_STATE_INACTIVE: "inactive",
    State.PRIMARY_STATE_ACTIVE: "active",
    State.PRIMARY_STATE_FINALIZED: "finalized",
}
TRANSITION_LABELS = {
    Transition.TRANSITION_CONFIGURE: "configure",
    Transition.TRANSITION_ACTIVATE: "activate",
}
# The primary state each bring-up transition ends in when it succeeds.
TRANSITION_GOALS = {
    Transition.TRANSITION_CONFIGURE: State.PRIMARY_STATE_INACTIVE,
    Transition.TRANSITION_ACTIVATE: State.PRIMARY_STATE_ACTIVE,
}


class LifecycleError(BringupError):
    """A managed node could not be brought up (the message says which and why)."""

    def __init__(self, message: str, exit_code: int = EXIT_FAILED) -> None:
        super().__init__(message)
        self.exit_code = exit_code


def state_label(state_id: int, label: str = "") -> str:
    """The name of a lifecycle state (``label`` as the node reported it, else lifecycle_msgs')."""
    return label or PRIMARY_LABELS.get(int(state_id), f"transition state {int(state_id)}")


def next_transition(node: str, state_id: int, label: str = "") -> int | None:
    """The transition that takes ``node`` from ``state_id`` one step toward active.

    Returns the lifecycle_msgs/Transition id (configure from unconfigured, activate from
    inactive), or None when it is active. Raises LifecycleError for a finalized node (only a
    new process can serve again) or one in a transition state (configuring, ...: another
    manager is driving it, or a transition hangs) or an unknown state.
    """
    state_id = int(state_id)
    if state_id == State.PRIMARY_STATE_ACTIVE:
        return None
    if state_id == State.PRIMARY_STATE_UNCONFIGURED:
        return Transition.TRANSITION_CONFIGURE
    if state_id == State.PRIMARY_STATE_INACTIVE:
        return Transition.TRANSITION_ACTIVATE
    if state_id == State.PRIMARY_STATE_FINALIZED:
        raise LifecycleError(f"{node} is finalized: only a new process of it can be activated")
    raise LifecycleError(
        f"{node} is {state_label(state_id, label)}, not a primary state: another manager is driving it "
        "or a transition hangs"
    )


def failed_transition(node: str, transition: int, before: str, after: str) -> LifecycleError:
    """The error of a ``~/change_state`` that answered success false."""
    name = TRANSITION_LABELS.get(int(transition), f"transition {int(transition)}")
    return LifecycleError(
        f"{node} refused to {name} (it was {before}, it is {after}): see its log for why "
        "(a configure fails on a name ROS refuses, for one)"
    )


@dataclass
class RespawnWatch:
    """Tells when a managed node is a new process: one to bring up again.

    Fed, at every look, the GIDs of the processes that answer the node's ``~/get_state`` (the
    writers of its reply topic). A GID not seen before is a new process (a respawned node starts
    unconfigured); a node deactivated or cleaned up on purpose keeps its GID and is left alone.
    """

    known: frozenset[bytes] = frozenset()

    def new_process(self, gids: set[bytes]) -> bool:
        """Whether ``gids`` holds a process not seen before (remembered from now on)."""
        fresh = set(gids) - self.known
        self.known = self.known | frozenset(gids)
        return bool(fresh)
