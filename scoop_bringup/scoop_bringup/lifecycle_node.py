"""``lifecycle_node`` (``/scoop_lifecycle``): brings the graph's managed nodes up and keeps them
up, as nav2's lifecycle_manager does with ``autostart`` and ``attempt_respawn_reconnection``;
and ``scoop_lifecycle``, the same bring-up as a one-shot command.

At start the node configures and activates each of ``node_names`` in order through its
``<node>/change_state`` (lifecycle_msgs/srv/ChangeState), waiting up to ``timeout`` s for its
``<node>/get_state``; then every ``poll_period`` s it looks for a new process of each node (a
respawned driver starts unconfigured: a new writer of its ``get_state`` replies) and brings that
one up again. A node deactivated or cleaned up on purpose (``ros2 lifecycle set``) keeps its
process and is left as it is. ``/diagnostics``: OK once every node is active, WARN while one is
being brought up or is not active, ERROR when a bring-up failed (the sentence says which and why).

The command::

    scoop_lifecycle --activate /scoop_arm_driver [NODE ...] [--timeout S]
    scoop_lifecycle --state /scoop_arm_driver [NODE ...]

prints one line per node (``/scoop_arm_driver: unconfigured -> configure -> inactive ->
activate -> active``) and exits 0 when every node is active (``--state``: reachable), 3 when
a node's ``get_state`` did not answer within the timeout, 4 when a transition failed or a node
cannot be activated (finalized, stuck in a transition), 5 when interrupted, 2 on bad arguments.

The transition logic is :mod:`scoop_bringup.lifecycle` (pure).
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from collections.abc import Callable

import rclpy
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from scoop_bringup.lifecycle import (
    EXIT_INTERRUPTED,
    EXIT_NOT_FOUND,
    EXIT_OK,
    TRANSITION_GOALS,
    TRANSITION_LABELS,
    LifecycleError,
    RespawnWatch,
    failed_transition,
    next_transition,
    state_label,
)
from scoop_node import Param, Parameters, run
from scoop_node.diagnostics import DIAGNOSTIC_PARAMETERS, Diagnostics
from scoop_node.health import Level

NODE_NAME = "scoop_lifecycle"
MAX_STEPS = 4  # transitions one bring-up takes at most (configure, activate) plus retries of a race
RESEND_S = 2.0  # s without an answer before a lifecycle service call is asked again (see _call)


def _node_names(names: list[str]) -> str:
    bad = [n for n in names if not n.startswith("/") or n.rstrip("/") != n or not n.strip("/")]
    return f"fully qualified node names (/name), not {bad}" if bad else ""


PARAMETERS = (
    Param(
        "node_names",
        "str[]",
        ["/scoop_arm_driver"],
        "managed nodes to configure and activate, in this order (fully qualified names)",
        read_only=True,
        check=_node_names,
        constraint="fully qualified node names",
    ),
    Param(
        "autostart",
        "bool",
        True,
        "bring the nodes up at start (false: only report their states)",
        read_only=True,
    ),
    Param(
        "attempt_respawn_reconnection",
        "bool",
        True,
        "bring a node up again when a new process of it appears (a respawned node starts unconfigured)",
        read_only=True,
    ),
    Param(
        "timeout",
        "float",
        60.0,
        "longest wait for a node's lifecycle services, and for each of its transitions, s",
        range=(0.1, 3600.0),
    ),
    Param("poll_period", "float", 0.5, "s between looks for new processes of the nodes", range=(0.05, 60.0)),
    *DIAGNOSTIC_PARAMETERS,
)


class LifecycleClient:
    """The lifecycle services of one managed node, called from a thread other than the
    executor's (each call waits on its future).

    Args:
        node: an rclpy node spun by an executor on another thread.
        name: the managed node's fully qualified name (``/scoop_arm_driver``).
        stop: set to end every wait at once (LifecycleError EXIT_INTERRUPTED).
    """

    def __init__(self, node: Node, name: str, stop: threading.Event | None = None) -> None:
        self.node = node
        self.name = "/" + name.strip("/")
        self.stop = stop or threading.Event()
        group = ReentrantCallbackGroup()
        self._get = node.create_client(GetState, f"{self.name}/get_state", callback_group=group)
        self._change = node.create_client(ChangeState, f"{self.name}/change_state", callback_group=group)

    def destroy(self) -> None:
        self.node.destroy_client(self._get)
        self.node.destroy_client(self._change)

    def _interrupted(self) -> bool:
        return self.stop.is_set() or not self.node.context.ok()

    def _wait_service(self, client, deadline: float) -> None:
        while not client.wait_for_service(timeout_sec=0.1):
            if self._interrupted():
                raise LifecycleError(f"{self.name}: interrupted", EXIT_INTERRUPTED)
            if time.monotonic() >= deadline:
                raise LifecycleError(
                    f"{self.name}: no {client.srv_name} within the timeout: the node is not running "
                    "(or not a lifecycle node)",
                    EXIT_NOT_FOUND,
                )

    def _call(self, client, request, deadline: float, on_silence: Callable[[], object] | None = None):
        """Send ``request`` and wait for its answer until ``deadline`` (monotonic s).

        A reply can be lost: a server that has not yet matched this client's reply reader (a
        client made moments ago, on a loaded machine) drops it ("failed to send response").
        Every ``RESEND_S`` without an answer ``on_silence`` is asked; what it returns (not None)
        is taken as the answer. Without it the request is sent again (get_state: a question).
        """
        self._wait_service(client, deadline)
        while True:
            future = client.call_async(request)
            done = threading.Event()
            future.add_done_callback(lambda _f, d=done: d.set())
            silent_until = time.monotonic() + RESEND_S
            while not done.wait(0.1):
                if self._interrupted() or time.monotonic() >= deadline:
                    client.remove_pending_request(future)
                    if self._interrupted():
                        raise LifecycleError(f"{self.name}: interrupted", EXIT_INTERRUPTED)
                    raise LifecycleError(f"{self.name}: {client.srv_name} gave no answer within the timeout")
                if time.monotonic() >= silent_until:
                    if on_silence is None:
                        client.remove_pending_request(future)
                        break  # ask again
                    answer = on_silence()
                    if answer is not None:
                        client.remove_pending_request(future)
                        return answer
                    silent_until = time.monotonic() + RESEND_S
            else:
                if future.exception() is not None:
                    raise LifecycleError(f"{self.name}: {client.srv_name} failed: {future.exception()}")
                return future.result()

    def state(self, timeout: float) -> tuple[int, str]:
        """The node's lifecycle state (lifecycle_msgs/State id, label); waits up to ``timeout`` s."""
        answer = self._call(self._get, GetState.Request(), time.monotonic() + timeout)
        return int(answer.current_state.id), str(answer.current_state.label)

    def _moved_on(self, transition: int) -> ChangeState.Response | None:
        """A change_state answer lost on the way back: once the node is in the state
        ``transition`` ends in (TRANSITION_GOALS), it ran (its answer: success true). None while
        the node is elsewhere (before or in the transition), or when get_state is silent too."""
        try:
            state_id, _label = self.state(RESEND_S)
        except LifecycleError:
            return None  # silent too: keep waiting for the answer
        return ChangeState.Response(success=True) if state_id == TRANSITION_GOALS.get(transition) else None

    def bring_up(self, timeout: float) -> list[str]:
        """Configure (if unconfigured) and activate the node; the states and transitions passed
        (``["unconfigured", "configure", "inactive", "activate", "active"]``).

        ``timeout`` (s) bounds the wait for the services and each call (a deactivation of the
        driver mid-scoop answers only after its retraction). Raises LifecycleError.
        """
        state_id, label = self.state(timeout)
        steps = [state_label(state_id, label)]
        for _ in range(MAX_STEPS):
            transition = next_transition(self.name, state_id, label)
            if transition is None:
                return steps
            request = ChangeState.Request()
            request.transition.id = transition
            answer = self._call(
                self._change,
                request,
                time.monotonic() + timeout,
                on_silence=lambda t=transition: self._moved_on(t),
            )
            before = steps[-1]
            state_id, label = self.state(timeout)
            if not answer.success and next_transition(self.name, state_id, label) == transition:
                raise failed_transition(self.name, transition, before, state_label(state_id, label))
            steps += [TRANSITION_LABELS[transition], state_label(state_id, label)]
        raise LifecycleError(f"{self.name}: not active after {MAX_STEPS} transitions ({' -> '.join(steps)})")

    def process_gids(self) -> set[bytes]:
        """GIDs of the processes answering the node's get_state (the writers of its reply topic)."""
        topic = f"rr{self.name}/get_stateReply"  # the DDS topic of a ROS 2 service's replies (rmw naming)
        return {bytes(i.endpoint_gid) for i in self.node.get_publishers_info_by_topic(topic, no_mangle=True)}


class LifecycleManagerNode(Node):
    """Brings ``node_names`` up at start and again after a respawn (module docstring)."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.params = Parameters(self, PARAMETERS)
        self.names = [str(n) for n in self.get_parameter("node_names").value]
        self.diagnostics = Diagnostics(self)
        self.stop = threading.Event()
        self._lifecycle_clients = {n: LifecycleClient(self, n, self.stop) for n in self.names}
        self.states = {n: "not seen yet" for n in self.names}
        self.failed: dict[str, str] = {}
        health = self.diagnostics.health
        health.add_values(lambda: [(f"{n} state", s) for n, s in self.states.items()])
        self._report()
        self._worker = threading.Thread(target=self._manage, name="lifecycle", daemon=True)
        self._worker.start()

    def _report(self) -> None:
        health = self.diagnostics.health
        if self.failed:
            health.set_state(Level.ERROR, "; ".join(self.failed.values()))
        elif all(s == "active" for s in self.states.values()):
            health.set_state(Level.OK, f"active: {', '.join(self.names)}")
        else:
            waiting = [f"{n} {s}" for n, s in self.states.items() if s != "active"]
            health.set_state(Level.WARN, f"not active yet: {', '.join(waiting)}")

    def _p(self, name: str):
        return self.get_parameter(name).value

    def _up(self, name: str) -> None:
        client = self._lifecycle_clients[name]
        t0 = time.monotonic()
        try:
            steps = client.bring_up(float(self._p("timeout")))
        except LifecycleError as err:
            if self.stop.is_set():
                return
            self.failed[name] = str(err)
            self.states[name] = "failed"
            self.diagnostics.health.error(str(err))
            self.get_logger().error(str(err))
        else:
            self.failed.pop(name, None)
            self.states[name] = steps[-1]
            self.get_logger().info(f"{name}: {' -> '.join(steps)} ({time.monotonic() - t0:.1f} s)")
        self._report()

    def _manage(self) -> None:
        watches = {n: RespawnWatch() for n in self.names}
        autostart = bool(self._p("autostart"))
        for name in self.names:
            if self.stop.is_set():
                return
            if autostart:
                self._up(name)
            watches[name].new_process(self._lifecycle_clients[name].process_gids())
        while not self.stop.wait(float(self._p("poll_period"))):
            if not bool(self._p("attempt_respawn_reconnection")) or not autostart:
                continue
            for name in self.names:
                if (
                    watches[name].new_process(self._lifecycle_clients[name].process_gids())
                    and not self.stop.is_set()
                ):
                    self.get_logger().info(f"{name}: a new process serves it (respawned): bringing it up")
                    self._up(name)

    def close(self) -> None:
        """End the bring-ups and the watch (called once spinning ended)."""
        self.stop.set()
        self._worker.join(timeout=2.0)


def main(args: list[str] | None = None) -> None:
    run(LifecycleManagerNode, args=args, on_stop=lambda node: node.close())


# -- the one-shot command ------------------------------------------------------------------------
def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="scoop_lifecycle",
        description="Configure and activate managed (lifecycle) nodes, or print their states.",
    )
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument(
        "--activate", nargs="+", metavar="NODE", help="configure (if needed) and activate, in order"
    )
    what.add_argument("--state", nargs="+", metavar="NODE", help="print the lifecycle state of each")
    ap.add_argument("--timeout", type=float, default=30.0, help="s to wait for each node and transition (30)")
    return ap


def run_command(
    node: Node,
    args: argparse.Namespace,
    out: Callable[[str], None] = print,
    stop: threading.Event | None = None,
) -> int:
    """``scoop_lifecycle`` on ``node`` (spun elsewhere): prints a line per node; the exit code."""
    if args.timeout <= 0:
        out(f"scoop_lifecycle: --timeout must be positive, not {args.timeout:g}")
        return 2
    for name in args.activate or args.state:
        client = LifecycleClient(node, name, stop)
        try:
            if args.activate:
                out(f"{client.name}: {' -> '.join(client.bring_up(args.timeout))}")
            else:
                state_id, label = client.state(args.timeout)
                out(f"{client.name}: {state_label(state_id, label)}")
        except LifecycleError as err:
            out(f"scoop_lifecycle: {err}")
            return err.exit_code
        finally:
            client.destroy()
    return EXIT_OK


def cli_main(argv: list[str] | None = None) -> int:
    """Entry point of ``scoop_lifecycle``."""
    argv = sys.argv[1:] if argv is None else argv
    args = parser().parse_args(remove_ros_args(["scoop_lifecycle", *argv])[1:])
    rclpy.init(args=["scoop_lifecycle", *argv])
    node = rclpy.create_node(f"scoop_lifecycle_cli_{os.getpid()}")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    done = threading.Event()

    def spin() -> None:  # until the command is done; joined before the node is destroyed
        while not done.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        code = run_command(node, args, out=lambda line: print(line, flush=True))
    except KeyboardInterrupt:
        code = EXIT_INTERRUPTED
    finally:
        done.set()
        thread.join(timeout=5.0)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    main()
