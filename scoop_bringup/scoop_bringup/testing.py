"""pytest plugin for graph tests: isolated ROS domains, node processes, waits.

Loaded by the repository's root ``conftest.py``. Fixtures:

- ``ros_domain_id``: a ROS_DOMAIN_ID of this test process (distinct per xdist worker and
  per test run); exported to this process before rclpy starts and to every node started.
- ``graph``: ``graph.start(spec)`` starts the nodes of a graph YAML path or a list of node
  entries (the graph-file format of ``scoop_bringup.graph_spec``) as real processes and
  returns a :class:`Graph`; every process is stopped by pid at the end of the test.
- ``ros_node``: an rclpy node in the test's domain, spun by a background executor.

Helpers: :func:`wait_for_service`, :func:`wait_for_action`, :func:`wait_for_topic`, :func:`wait_for_node`,
:func:`call`, :func:`send_goal`, :func:`get_result`, :func:`receive`; :func:`activate` brings a
managed node (the arm driver) up, :func:`lifecycle_state` reads its state; for a graph with the
simulator (or any ros2_control controller manager): :func:`switch_controllers`,
:func:`activate_compliance_controller` (what sim_mission's one-shot does, for a test that starts
the simulator and a driver itself) and :func:`controller_states`.
"""

from __future__ import annotations

import hashlib
import itertools
import os
import signal
import threading
import time
from typing import Any

import pytest

from controller_manager_msgs.srv import ListControllers, SwitchController
from scoop_bringup.graph_spec import load_graph
from scoop_bringup.launch_cli import resolve_graph
from scoop_bringup.supervisor import Supervisor, graph_environment
from scoop_bringup.switch_controllers import COMPLIANCE_ON, DEFAULT_CONTROLLER_MANAGER, parse_plan
from scoop_msgs.srv import ResetTerrain
from scoop_node.goals import send_goal_once

_counter = itertools.count()


def _domain_for_this_process() -> int:
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID") or f"{os.getpid()}-{time.time_ns()}"
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    index = int(worker[2:]) if worker[2:].isdigit() else 0
    base = int(hashlib.sha256(run.encode()).hexdigest(), 16) % 50
    return 1 + (base * 2 + index) % 101


class Graph:
    """The processes of one started graph."""

    def __init__(self, supervisor: Supervisor) -> None:
        self.supervisor = supervisor

    @property
    def names(self) -> list[str]:
        return list(self.supervisor.processes)

    @property
    def long_running(self) -> list[str]:
        """The names of the nodes that stay up (every entry but the ``one_shot`` ones)."""
        return [label for label, p in self.supervisor.processes.items() if not p.spec.one_shot]

    def wait_one_shots(self, timeout: float = 180.0) -> None:
        """Wait for the graph's one_shot entries to exit 0; AssertionError naming any that did not."""
        problems = self.supervisor.wait_one_shots(timeout)
        assert not problems, "; ".join(problems)

    def pid(self, name: str) -> int:
        return self.supervisor.processes[name].pid

    def alive(self, name: str) -> bool:
        self.supervisor.poll()
        return self.supervisor.processes[name].alive()

    def returncode(self, name: str) -> int | None:
        return self.supervisor.processes[name].popen.poll()

    def output(self, name: str) -> str:
        return self.supervisor.processes[name].output()

    def wait_exit(self, name: str, timeout: float) -> int:
        """Wait until a node exits by itself; returns its exit code."""
        return self.supervisor.processes[name].popen.wait(timeout=timeout)

    def interrupt(self, name: str, timeout: float) -> tuple[int, float]:
        """Send one node SIGINT (Ctrl-C) and wait for it to exit: (exit code, s it took)."""
        t0 = time.monotonic()
        self.supervisor.signal_node(name, signal.SIGINT)
        code = self.wait_exit(name, timeout=timeout)
        return code, time.monotonic() - t0

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        """Send a signal to one node (default: kill it, as a crash would) and wait for it to end."""
        self.supervisor.signal_node(name, sig)
        self.supervisor.processes[name].popen.wait(timeout=15)
        self.supervisor.poll()

    def restart(self, name: str) -> None:
        """Start a node again with its original command line."""
        proc = self.supervisor.processes[name]
        if proc.alive():
            self.supervisor.stop_node(name)
        self.supervisor.start_node(proc.spec)

    def stop(self) -> None:
        self.supervisor.stop()


class GraphLauncher:
    """Factory behind the ``graph`` fixture."""

    def __init__(self, domain_id: int, tmp_path) -> None:
        self.domain_id = domain_id
        self.tmp_path = tmp_path
        self.graphs: list[Graph] = []

    def start(self, spec: str | os.PathLike | list[dict[str, Any]], base_dir: str | None = None) -> Graph:
        specs = load_graph(spec, base_dir=base_dir)
        supervisor = Supervisor(
            specs, graph_environment(self.domain_id), log=print, workdir=str(self.tmp_path)
        )
        graph = Graph(supervisor)
        self.graphs.append(graph)
        supervisor.start()
        return graph

    def stop_all(self) -> None:
        for g in self.graphs:
            g.stop()
        leaked = [p.pid for g in self.graphs for p in g.supervisor.processes.values() if p.alive()]
        assert not leaked, f"graph processes still running after stop: {leaked}"


@pytest.fixture(scope="session")
def ros_domain_id() -> int:
    domain = _domain_for_this_process()
    for key, value in graph_environment(domain).items():
        if key.startswith(("ROS_", "FASTRTPS_", "RMW_")):
            os.environ[key] = value
    return domain


@pytest.fixture(scope="session")
def ros_context(ros_domain_id):
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    yield context
    rclpy.try_shutdown(context=context)


@pytest.fixture
def ros_node(ros_context):
    import rclpy
    from rclpy.executors import MultiThreadedExecutor

    node = rclpy.create_node(f"test_client_{os.getpid()}_{next(_counter)}", context=ros_context)
    executor = MultiThreadedExecutor(num_threads=4, context=ros_context)
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set() and ros_context.ok():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    yield node
    stop.set()
    thread.join(timeout=5)
    executor.remove_node(node)
    executor.shutdown()
    node.destroy_node()


@pytest.fixture
def graph(ros_domain_id, tmp_path):
    launcher = GraphLauncher(ros_domain_id, tmp_path)
    yield launcher
    launcher.stop_all()


# -- helpers ----------------------------------------------------------------------------------------
def wait_for_service(node, srv_type, name: str, timeout: float = 30.0):
    """A client of service ``name``, once the service is available."""
    client = node.create_client(srv_type, name)
    if not client.wait_for_service(timeout_sec=timeout):
        raise TimeoutError(f"service {name} ({srv_type.__name__}) did not appear within {timeout} s")
    return client


def wait_for_action(node, action_type, name: str, timeout: float = 30.0):
    """An ActionClient of action ``name``, once its server is available."""
    from rclpy.action import ActionClient

    client = ActionClient(node, action_type, name)
    if not client.wait_for_server(timeout_sec=timeout):
        raise TimeoutError(f"action {name} ({action_type.__name__}) did not appear within {timeout} s")
    return client


def wait_for_topic(node, name: str, timeout: float = 30.0) -> list[str]:
    """Wait until ``name`` has a publisher; returns its type names."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if node.count_publishers(name) > 0:
            return dict(node.get_topic_names_and_types()).get(name, [])
        time.sleep(0.05)
    raise TimeoutError(f"no publisher of {name} appeared within {timeout} s")


def wait_for_node(node, name: str, timeout: float = 30.0) -> None:
    """Wait until a node called ``name`` (without namespace) is discovered."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if name in node.get_node_names():
            return
        time.sleep(0.05)
    raise TimeoutError(f"node {name} was not discovered within {timeout} s; seen: {node.get_node_names()}")


def wait_future(future, timeout: float, what: str):
    """Wait for an rclpy future (a call, goal or result) and return its result."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout):
        raise TimeoutError(f"{what} did not complete within {timeout} s")
    return future.result()


# Services that only answer a question: a call to one is safely asked again (see ``call``).
READ_ONLY_SERVICES = frozenset(
    {
        "GetParameters",
        "GetParameterTypes",
        "ListParameters",
        "DescribeParameters",
        "GetState",
        "GetAvailableStates",
        "GetAvailableTransitions",
        "ListControllers",
        "ListHardwareInterfaces",
    }
)
CALL_RESEND_S = 3.0


def call(client, request, timeout: float = 30.0):
    """Call a service and return its response.

    A call to a read-only service (``READ_ONLY_SERVICES``) left unanswered for ``CALL_RESEND_S``
    is asked again until ``timeout``: DDS drops an answer sent before the server has matched a
    new client's reply reader (rmw: "failed to send response"), which a loaded machine makes
    likely. Any other call is sent once (asking twice could act twice).
    """
    if client.srv_type.__name__ not in READ_ONLY_SERVICES:
        return wait_future(client.call_async(request), timeout, f"call to {client.srv_name}")
    end = time.monotonic() + timeout
    while True:
        future = client.call_async(request)
        try:
            return wait_future(future, max(0.0, min(CALL_RESEND_S, end - time.monotonic())), "")
        except TimeoutError:
            client.remove_pending_request(future)
            if time.monotonic() >= end:
                raise TimeoutError(f"call to {client.srv_name} did not complete within {timeout} s") from None


class _PrintLogger:
    @staticmethod
    def warning(message: str) -> None:
        print(f"[testing] {message}", flush=True)


def send_goal(client, goal, timeout: float = 30.0, feedback_callback=None, resend: int = 2):
    """Send an action goal and return its (accepted or rejected) goal handle.

    ``resend``: how many times a goal left unanswered for ``timeout`` s is sent again, with the
    same goal id (``scoop_node.goals.send_goal_once``: it runs at most once, and a copy refused
    after a lost answer is followed by its id), before TimeoutError. DDS drops a service answer
    sent before the server has matched a new client's reader, which on a loaded machine can
    take longer than the server waits; the hostile-input suite measured 1 of 60 goals lost so.
    The default (2) makes such a loss cost ``timeout`` s, not the test; ``resend=0`` counts it."""

    def wait(future, seconds: float) -> bool:
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        return done.wait(seconds)

    handle = send_goal_once(
        client,
        client._action_type,
        goal,
        feedback_callback,
        wait,
        _PrintLogger() if resend else None,
        resend_s=timeout,
        total_s=timeout * (resend + 1),
    )
    if handle is None:
        raise TimeoutError(
            f"goal to {client._action_name} was not answered within {timeout} s ({resend} resends)"
        )
    return handle


def get_result(goal_handle, timeout: float = 60.0):
    """Wait for an accepted goal's result; returns the GetResult response (``.status``, ``.result``)."""
    return wait_future(goal_handle.get_result_async(), timeout, "action result")


def receive(node, msg_type, topic: str, timeout: float = 30.0, qos: Any = 10, count: int = 1):
    """Subscribe to ``topic`` and return the first message (or a list of ``count`` messages)."""
    got: list = []
    done = threading.Event()

    def on_msg(msg) -> None:
        if len(got) < count:
            got.append(msg)
            if len(got) >= count:
                done.set()

    sub = node.create_subscription(msg_type, topic, on_msg, qos)
    try:
        if not done.wait(timeout):
            raise TimeoutError(f"received {len(got)} of {count} messages on {topic} within {timeout} s")
    finally:
        node.destroy_subscription(sub)
    return got[0] if count == 1 else got


def activate(node, name: str = "/scoop_arm_driver", timeout: float = 60.0) -> list[str]:
    """Configure and activate a managed (lifecycle) node as the graph's ``scoop_lifecycle`` does
    (waits up to ``timeout`` s for its services and each transition); returns the states and
    transitions passed. Raises ``scoop_bringup.lifecycle.LifecycleError``."""
    from scoop_bringup.lifecycle_node import LifecycleClient

    client = LifecycleClient(node, name)
    try:
        return client.bring_up(timeout)
    finally:
        client.destroy()


def lifecycle_state(node, name: str = "/scoop_arm_driver", timeout: float = 30.0) -> str:
    """The lifecycle state label (``unconfigured``, ``inactive``, ``active``, ...) of a managed node."""
    from scoop_bringup.lifecycle_node import LifecycleClient

    client = LifecycleClient(node, name)
    try:
        return client.state(timeout)[1]
    finally:
        client.destroy()


def sim_mission_nodes(record_dir) -> tuple[list[dict], str]:
    """The node entries of scoop_bringup's ``sim_mission`` graph with the mission node's records
    under ``record_dir``, and the graph's folder (for ``graph.start(nodes, base_dir=...)``).
    Skips the test while the graph's executables are not installed."""
    import shutil
    from pathlib import Path

    import pytest
    import yaml

    path = resolve_graph("sim_mission")
    with open(path) as f:
        nodes = yaml.safe_load(f)["nodes"]
    missing = [f"{n['package']}/{n['executable']}" for n in nodes if shutil.which(n["executable"]) is None]
    if missing:
        pytest.skip(f"graph executables not installed yet: {', '.join(missing)}")
    for n in nodes:
        if n["executable"] == "mission_node":
            n["parameters"] = [*n.get("parameters", []), {"record_dir": str(record_dir)}]
    base_dir = str(Path(path).parent)
    load_graph(nodes, base_dir=base_dir)  # validates
    return nodes, base_dir


def reset_test_terrain(node, seed: int) -> None:
    """Reset the simulator's tray to a seeded Rock/Sand partition (waits for the service)."""
    import yaml

    reset = wait_for_service(node, ResetTerrain, "/scoop_sim/reset_terrain", timeout=120)
    spec = {"composition": "partition", "materials": ["Rock", "Sand"]}
    res = call(reset, ResetTerrain.Request(seed=seed, spec_yaml=yaml.safe_dump(spec)), timeout=60)
    assert res.error_code == 0, res.error_msg


def switch_controllers(node, argv: list[str] | None = None, timeout: float = 120.0):
    """Send the switch that ``scoop_switch_controllers`` arguments ``argv`` describe (default: the
    compliance controller on, the trajectory controller off, strict) from ``node``, waiting up to
    ``timeout`` s for the controller manager; returns the SwitchController response."""
    plan = parse_plan(COMPLIANCE_ON if argv is None else argv)
    client = wait_for_service(node, SwitchController, plan.switch_service, timeout=timeout)
    return call(client, plan.request(), timeout=plan.switch_timeout_s + 30.0)


def activate_compliance_controller(node, timeout: float = 120.0) -> None:
    """Switch the (simulated) cartesian_compliance_controller on, as sim_mission's one-shot and the
    real cell's operator do, for a graph a test starts without it; RuntimeError if refused."""
    res = switch_controllers(node, None, timeout)
    if not res.ok:
        raise RuntimeError(f"switch_controller refused the compliance controller: {res.message}")


def controller_states(
    node, controller_manager: str = DEFAULT_CONTROLLER_MANAGER, timeout: float = 60.0
) -> dict:
    """``{name: state}`` of every controller list_controllers reports."""
    client = wait_for_service(
        node, ListControllers, f"{controller_manager}/list_controllers", timeout=timeout
    )
    return {c.name: c.state for c in call(client, ListControllers.Request()).controller}
