"""Start the nodes of a graph as processes, stream their logs, stop them cleanly.

The stand-in for ``ros2 launch`` on a machine without ros2cli/launch (not on PyPI).
Each node runs in its own process group so a Ctrl-C reaches only the supervisor,
which then sends SIGINT to every node, waits, and escalates to SIGTERM and SIGKILL
by process-group id. Pure module: no rclpy.
"""

from __future__ import annotations

import argparse
import collections
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from scoop_bringup.graph_spec import NodeSpec, command_line, inline_parameter_file

DEFAULT_DOMAIN_ID = 42
LOG_DRAIN_S = 2.0  # s a node's last log lines may take to arrive after it exits
MAX_DOMAIN_ID = 232  # the largest ROS_DOMAIN_ID whose Fast DDS ports are valid (default port mapping)


def domain_id_arg(text: str) -> int:
    """argparse type of ``--domain-id``: a whole number in [0, MAX_DOMAIN_ID]."""
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a whole number; give one in [0, {MAX_DOMAIN_ID}]"
        ) from None
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise argparse.ArgumentTypeError(f"{value} is outside [0, {MAX_DOMAIN_ID}]")
    return value


domain_id_arg.__name__ = "whole number"


def loopback_profile() -> str:
    """Path of the Fast DDS profile that keeps a graph on the loopback interface, without SHM."""
    try:
        from ament_index_python.packages import get_package_share_directory

        path = os.path.join(get_package_share_directory("scoop_bringup"), "config", "fastdds_loopback.xml")
    except (ImportError, LookupError):
        path = ""
    if not os.path.isfile(path):
        path = os.path.join(
            os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config", "fastdds_loopback.xml"
        )
    return path


def graph_environment(
    domain_id: int, base: Mapping[str, str] | None = None, profile: str | None = None
) -> dict[str, str]:
    """The environment of a graph's processes: isolated domain, loopback-only discovery, no SHM.

    Unless the caller chose a Fast DDS profile or a discovery range of their own, the graph
    uses ``config/fastdds_loopback.xml`` (UDP on 127.0.0.1 only; see the file for why this
    beats ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``). ``profile``: a Fast DDS profile file
    that replaces whatever the environment chose (a graph split across computers: the
    unicast-peers profile of ``scoop_bringup.dds_profile``).
    """
    if not 0 <= int(domain_id) <= MAX_DOMAIN_ID:
        raise ValueError(f"ROS_DOMAIN_ID must be in 0..{MAX_DOMAIN_ID}, got {domain_id}")
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(int(domain_id))
    if profile is not None:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = os.path.abspath(profile)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"  # LOCALHOST would ignore the profile
    elif (
        "FASTRTPS_DEFAULT_PROFILES_FILE" not in env
        and env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET") == "SUBNET"
    ):
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = loopback_profile()
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    return env


@dataclass
class NodeProcess:
    """A running (or finished) node of the graph."""

    spec: NodeSpec
    popen: subprocess.Popen
    started: float
    lines: collections.deque = field(default_factory=lambda: collections.deque(maxlen=2000))
    reader: threading.Thread | None = None
    reported: bool = False
    exited_at: float | None = None  # monotonic time its exit was reaped

    @property
    def label(self) -> str:
        return self.spec.label

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def output(self) -> str:
        """Everything the node printed (last 2000 lines), stdout and stderr merged."""
        return "\n".join(self.lines)


class Supervisor:
    """Owns the processes of one graph."""

    def __init__(
        self,
        specs: list[NodeSpec],
        env: Mapping[str, str],
        log: Callable[[str], None] | None = None,
        workdir: str | None = None,
    ) -> None:
        self.specs = specs
        self.env = dict(env)
        self.log = log if log is not None else (lambda line: print(line, flush=True))
        self.workdir = workdir
        self.processes: dict[str, NodeProcess] = {}
        self.restarts: dict[str, int] = {}  # label -> times respawned
        self._respawn_at: dict[str, float] = {}  # label -> monotonic time of its next start
        self.ended_by = ""  # why spin() ended the graph by itself ("" while it runs)
        self._stopping = threading.Event()
        self._lock = threading.RLock()  # start/poll/stop from the watch thread and the caller
        self._watcher: threading.Thread | None = None
        self._tmpfiles: list[str] = []

    # -- starting ---------------------------------------------------------------------------------
    def start(self) -> None:
        """Start every node of the graph, in file order."""
        for spec in self.specs:
            self.start_node(spec)

    def start_node(self, spec: NodeSpec) -> NodeProcess:
        """Start (or restart) one node."""
        with self._lock:
            return self._start_node(spec)

    def _start_node(self, spec: NodeSpec) -> NodeProcess:
        inline = inline_parameter_file(spec, self.workdir)
        if inline:
            self._tmpfiles.append(inline)
        argv = command_line(spec, inline)
        env = dict(self.env)
        env.update(spec.env)
        popen = subprocess.Popen(
            argv,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            cwd=self.workdir,
        )
        proc = NodeProcess(spec=spec, popen=popen, started=time.monotonic())
        proc.reader = threading.Thread(target=self._pump, args=(proc,), daemon=True)
        proc.reader.start()
        self.processes[spec.label] = proc
        self.log(f"[launch] started {spec.label} ({spec.package}/{spec.executable}) pid {popen.pid}")
        return proc

    def _pump(self, proc: NodeProcess) -> None:
        assert proc.popen.stdout is not None
        for raw in iter(proc.popen.stdout.readline, b""):
            line = raw.decode(errors="replace").rstrip("\n")
            proc.lines.append(line)
            self.log(f"[{proc.label}] {line}")
        proc.popen.stdout.close()

    # -- watching ---------------------------------------------------------------------------------
    def poll(self, wait_logs: bool = True) -> list[NodeProcess]:
        """Report nodes that exited since the last call; returns them.

        Every exited node is reaped at once (a zombie still answers ``kill(pid, 0)``). A node is
        reported after its last log lines: with ``wait_logs`` this call waits up to
        ``LOG_DRAIN_S`` for them; without, a node whose log pipe is still open (a child of it
        holds the pipe) is reported by a later call, at most ``LOG_DRAIN_S`` after its exit.
        """
        with self._lock:
            return self._poll(wait_logs)

    def _poll(self, wait_logs: bool) -> list[NodeProcess]:
        now = time.monotonic()
        for proc in self.processes.values():
            if proc.exited_at is None and proc.popen.poll() is not None:
                proc.exited_at = now
        exited = []
        for proc in list(self.processes.values()):
            if proc.reported or proc.exited_at is None:
                continue
            if proc.reader is not None:
                if wait_logs:
                    proc.reader.join(timeout=max(0.0, proc.exited_at + LOG_DRAIN_S - time.monotonic()))
                elif proc.reader.is_alive() and now - proc.exited_at < LOG_DRAIN_S:
                    continue
            proc.reported = True
            code = proc.popen.returncode
            how = f"signal {-code}" if code < 0 else f"code {code}"
            self.log(f"[launch] {proc.label} (pid {proc.pid}) exited with {how}")
            exited.append(proc)
        return exited

    def spin(self, stop_event: threading.Event | None = None, period: float = 0.2) -> int:
        """Watch the graph until a required node exits, all nodes exit or ``stop_event`` is set.

        Returns the process exit status to use: 0 normally, 1 if a node failed.
        """
        failed = False
        while (stop_event is None or not stop_event.is_set()) and not self._stopping.is_set():
            bad, required = self._react(self.poll(wait_logs=False))
            failed = failed or bad
            if required:
                return 1
            self._respawn_due()
            if not self._respawn_at and all(not p.alive() for p in self.processes.values()):
                # The exits not reported yet (their last log lines were still on their way) get the
                # same treatment: a respawning node among them is restarted, not given up (CI: a
                # node killed while its log pipe drained was reported here and left down).
                bad, required = self._react(self.poll())
                failed = failed or bad
                if required:
                    return 1
                if self._respawn_at:
                    continue
                self.log("[launch] every node has exited")
                return 1 if failed else 0
            time.sleep(period)
        return 1 if failed else 0

    def _react(self, exited: list[NodeProcess]) -> tuple[bool, bool]:
        """Respawn or give up the nodes just reported exited: (one failed, a required one exited
        for good, which ends the graph)."""
        failed = False
        for proc in exited:
            if proc.popen.returncode not in (0, -signal.SIGINT):
                failed = True
            if self._schedule_respawn(proc):
                continue
            if proc.spec.required:
                self.ended_by = f"required node {proc.label} exited"
                self.log(f"[launch] {self.ended_by}: stopping the graph")
                return failed, True
        return failed, False

    def _schedule_respawn(self, proc: NodeProcess) -> bool:
        """Schedule a respawning node's restart; False when it stays down (no respawn, or spent)."""
        spec, label = proc.spec, proc.label
        done = self.restarts.get(label, 0)
        if not spec.respawn or self._stopping.is_set():
            return False
        if done >= spec.max_restarts:
            self.log(
                f"[launch] {label} exited after {done} restarts (max_restarts {spec.max_restarts}): it stays down"
            )
            return False
        self._respawn_at[label] = time.monotonic() + spec.respawn_delay
        self.log(
            f"[launch] respawning {label} in {spec.respawn_delay:g} s (restart {done + 1} of {spec.max_restarts})"
        )
        return True

    def _respawn_due(self) -> None:
        now = time.monotonic()
        for label, at in list(self._respawn_at.items()):
            if at <= now:
                with self._lock:
                    if self._stopping.is_set():
                        return
                    del self._respawn_at[label]
                    self.restarts[label] = self.restarts.get(label, 0) + 1
                    self._start_node(self.processes[label].spec)

    def watch(self, on_exit: Callable[[int], None] | None = None) -> None:
        """Run :meth:`spin` (reports, respawns, required nodes) on a thread until :meth:`stop`.

        ``on_exit(status)`` is called if the graph ends by itself (a required node exited for
        good, or every node exited).
        """

        def run() -> None:
            status = self.spin()
            if on_exit is not None and not self._stopping.is_set():
                on_exit(status)

        self._watcher = threading.Thread(target=run, name="graph-watch", daemon=True)
        self._watcher.start()

    def wait_one_shots(self, timeout: float, stop_event: threading.Event | None = None) -> list[str]:
        """Wait up to ``timeout`` s for the graph's ``one_shot`` entries (e.g. the controller
        switch of sim_mission) to exit; returns a sentence for each that failed (its exit code
        and last output line) or still runs; empty when every one exited 0."""
        deadline = time.monotonic() + timeout
        shots = [p for p in self.processes.values() if p.spec.one_shot]
        while any(p.alive() for p in shots) and time.monotonic() < deadline:
            if stop_event is not None and stop_event.is_set():
                break
            time.sleep(0.1)
        problems = []
        for proc in shots:
            code = proc.popen.poll()
            if code is not None and proc.reader is not None:
                proc.reader.join(timeout=LOG_DRAIN_S)  # its last lines
            last = proc.lines[-1] if proc.lines else "(no output)"
            if code is None:
                problems.append(f"{proc.label} has not finished after {timeout:g} s: {last}")
            elif code != 0:
                problems.append(f"{proc.label} exited with code {code}: {last}")
        return problems

    # -- stopping ---------------------------------------------------------------------------------
    def signal_node(self, label: str, sig: int) -> None:
        """Send ``sig`` to a node's process group."""
        proc = self.processes[label]
        if proc.alive():
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                pass

    def stop_node(self, label: str, timeout: float = 10.0, escalate: float = 3.0) -> int | None:
        """Stop one node (SIGINT, then SIGTERM, then SIGKILL ``escalate`` s apart); its exit code."""
        proc = self.processes[label]
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, escalate), (signal.SIGKILL, escalate)):
            if not proc.alive():
                break
            self.signal_node(label, sig)
            try:
                proc.popen.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                self.log(f"[launch] {label} did not stop on {signal.Signals(sig).name}")
        self.poll()
        return proc.popen.returncode

    def stop(self, timeout: float = 10.0, escalate: float = 3.0) -> None:
        """Stop every node: SIGINT to all at once, ``timeout`` s, then SIGTERM and SIGKILL."""
        self._stopping.set()  # no respawn from here on
        with self._lock:
            self._respawn_at.clear()
        if self._watcher is not None and self._watcher is not threading.current_thread():
            self._watcher.join(timeout=2.0)
        for label in self.processes:
            self.signal_node(label, signal.SIGINT)
        deadline = time.monotonic() + timeout
        for proc in self.processes.values():
            remaining = max(0.1, deadline - time.monotonic())
            try:
                proc.popen.wait(timeout=remaining)
            except subprocess.TimeoutExpired:
                pass
        for label in self.processes:
            self.stop_node(label, timeout=0.1, escalate=escalate)
        for path in self._tmpfiles:
            try:
                os.unlink(path)
            except OSError:
                pass
        self._tmpfiles.clear()


def main_loop(supervisor: Supervisor) -> int:
    """Run a graph in the foreground until Ctrl-C (SIGINT/SIGTERM) or a required node exits."""
    stop = threading.Event()

    def _on_signal(signum, _frame):
        supervisor.log(f"[launch] {signal.Signals(signum).name}: stopping the graph")
        stop.set()

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        supervisor.start()
        status = supervisor.spin(stop)
    finally:
        supervisor.stop()
        for s, h in old.items():
            signal.signal(s, h)
    sys.stdout.flush()
    return status
