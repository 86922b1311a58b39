"""The scoop_launch supervisor: starts a graph, reports exits, stops cleanly, leaks nothing."""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

import pytest

from scoop_bringup.graph_spec import load_graph
from scoop_bringup.supervisor import Supervisor, graph_environment

pytestmark = pytest.mark.graph


def _shm_in_use(pid: int) -> list[str]:
    """Fast DDS /dev/shm files a process has mapped or open (what a SIGKILL would leak).

    LTTng's lttng-ust-wait-* files are shared by every traced process and not per process.
    """
    proc = pathlib.Path(f"/proc/{pid}")
    used = [line.split()[-1] for line in (proc / "maps").read_text().splitlines() if "/dev/shm/" in line]
    for fd in (proc / "fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("/dev/shm/"):
            used.append(target)
    return [u for u in used if "/dev/shm/fast" in u]


def test_environment_isolates_domain_and_discovery():
    env = graph_environment(17, base={})
    assert env["ROS_DOMAIN_ID"] == "17"
    profile = pathlib.Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).read_text()
    assert "<address>127.0.0.1</address>" in profile
    assert "<useBuiltinTransports>false</useBuiltinTransports>" in profile
    assert (
        graph_environment(17, base={"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}).get(
            "FASTRTPS_DEFAULT_PROFILES_FILE"
        )
        is None
    ), "a discovery range the user chose is kept"
    with pytest.raises(ValueError, match=r"0\.\.232"):
        graph_environment(500)


def test_a_profile_given_replaces_the_environments():
    """--interface/--peers: the generated profile wins over an exported one and over LOCALHOST."""
    base = {
        "FASTRTPS_DEFAULT_PROFILES_FILE": "/x/fastdds_loopback.xml",
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }
    env = graph_environment(17, base=base, profile="peers.xml")
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(pathlib.Path("peers.xml").resolve())
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and env["ROS_DOMAIN_ID"] == "17"
    assert graph_environment(17, base=base)["FASTRTPS_DEFAULT_PROFILES_FILE"] == "/x/fastdds_loopback.xml"


def test_supervisor_reports_an_exited_node_and_stops_the_rest(tmp_path, ros_domain_id):
    lines: list[str] = []
    specs = load_graph(
        [
            {"package": "scoop_bringup", "executable": "echo_node", "name": "keeper"},
            {"package": "scoop_bringup", "executable": "echo_node", "name": "victim"},
        ]
    )
    sup = Supervisor(specs, graph_environment(ros_domain_id), log=lines.append, workdir=str(tmp_path))
    sup.start()
    try:
        deadline = time.monotonic() + 30
        while not all(any("echoing" in line for line in p.lines) for p in sup.processes.values()):
            assert time.monotonic() < deadline, lines
            time.sleep(0.1)
        for proc in sup.processes.values():
            assert _shm_in_use(proc.pid) == [], "a killed node would leak Fast DDS shared-memory files"
        sup.signal_node("victim", signal.SIGKILL)
        sup.processes["victim"].popen.wait(timeout=10)
        exited = sup.poll()
        assert [p.label for p in exited] == ["victim"]
        assert any("victim" in line and "exited with signal 9" in line for line in lines)
        assert sup.processes["keeper"].alive()
    finally:
        sup.stop()
    assert not any(p.alive() for p in sup.processes.values())
    assert sup.processes["keeper"].popen.returncode == 0, "SIGINT should end a node cleanly"


def test_scoop_launch_stops_the_graph_on_ctrl_c(tmp_path, ros_domain_id, ros_node):
    """The command's nodes are visible in its domain; Ctrl-C stops them all."""
    from scoop_bringup.testing import wait_for_node

    env = graph_environment(ros_domain_id)
    proc = subprocess.Popen(
        [sys.executable, "-m", "scoop_bringup.launch_cli", "echo", "--domain-id", str(ros_domain_id)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    out = []
    try:
        deadline = time.monotonic() + 30
        for line in proc.stdout:
            out.append(line)
            if "echoing" in line:
                break
            assert time.monotonic() < deadline
        pids = [int(line.split("pid ")[1]) for line in out if line.startswith("[launch] started")]
        assert len(pids) == 1
        assert any(f"ROS_DOMAIN_ID={ros_domain_id}" in line for line in out)
        wait_for_node(ros_node, "scoop_echo", timeout=30)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        rest, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, "".join(out) + rest
    assert "stopping the graph" in rest
    for pid in pids:
        assert (
            not pathlib.Path(f"/proc/{pid}").exists()
            or "zombie" in pathlib.Path(f"/proc/{pid}/status").read_text()
        )


def test_scoop_launch_rejects_an_unknown_graph():
    proc = subprocess.run(
        [sys.executable, "-m", "scoop_bringup.launch_cli", "no_such_graph"], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "no_such_graph" in proc.stderr and "echo" in proc.stderr


def test_a_respawning_node_is_restarted_until_max_restarts(tmp_path, ros_domain_id):
    lines: list[str] = []
    specs = load_graph(
        [
            {
                "package": "scoop_bringup",
                "executable": "echo_node",
                "name": "phoenix",
                "respawn": True,
                "respawn_delay": 0.2,
                "max_restarts": 2,
                "required": True,
            }
        ]
    )
    sup = Supervisor(specs, graph_environment(ros_domain_id), log=lines.append, workdir=str(tmp_path))
    ended: list[int] = []
    sup.start()
    sup.watch(on_exit=ended.append)
    try:
        pids = [sup.processes["phoenix"].pid]
        for _ in range(2):
            sup.signal_node("phoenix", signal.SIGKILL)
            deadline = time.monotonic() + 20
            while sup.processes["phoenix"].pid == pids[-1] or not sup.processes["phoenix"].alive():
                assert time.monotonic() < deadline, lines
                time.sleep(0.05)
            pids.append(sup.processes["phoenix"].pid)
        assert len(set(pids)) == 3 and sup.restarts["phoenix"] == 2
        sup.signal_node("phoenix", signal.SIGKILL)  # the third exit: restarts spent, required -> graph ends
        deadline = time.monotonic() + 20
        while not ended:
            assert time.monotonic() < deadline, lines
            time.sleep(0.05)
        assert ended == [1] and any("stays down" in line for line in lines)
    finally:
        sup.stop()
    assert not sup.processes["phoenix"].alive()


def test_a_respawning_node_killed_while_its_log_pipe_drains_is_restarted(monkeypatch):
    """CI: a respawning node was SIGKILLed while its log pipe was still open; its exit was first
    held back for the last log lines, then reported by the all-exited check, which left it down
    and ended the graph. Here a process outside the node's group holds the pipe 1.5 s."""
    import scoop_bringup.supervisor as supervisor_module
    from scoop_bringup.graph_spec import NodeSpec

    monkeypatch.setattr(
        supervisor_module,
        "command_line",
        lambda spec, inline=None: ["sh", "-c", "setsid sleep 1.5 & exec sleep 30"],
    )
    lines: list[str] = []
    spec = NodeSpec("x", "sh", name="phoenix", respawn=True, respawn_delay=0.2, max_restarts=1, required=True)
    sup = Supervisor([spec], env=dict(os.environ), log=lines.append)
    ended: list[int] = []
    sup.start()
    sup.watch(on_exit=ended.append)
    try:
        first = sup.processes["phoenix"].pid
        time.sleep(0.3)
        sup.signal_node("phoenix", signal.SIGKILL)
        deadline = time.monotonic() + 10
        while sup.processes["phoenix"].pid == first or not sup.processes["phoenix"].alive():
            assert time.monotonic() < deadline, lines
            time.sleep(0.05)
        assert sup.restarts["phoenix"] == 1 and not ended
        assert not any("every node has exited" in line for line in lines), lines
    finally:
        sup.stop()


def test_an_exited_node_is_reaped_at_once_while_another_nodes_log_pipe_stays_open(monkeypatch):
    """A node whose child keeps its log pipe open must not keep other exited nodes as zombies."""
    import scoop_bringup.supervisor as supervisor_module
    from scoop_bringup.graph_spec import NodeSpec

    scripts = {
        "holder": "(sleep 6) & echo holder-done",  # exits at once; its child holds the pipe 6 s
        "quick": "sleep 0.5; echo quick-done",
    }
    monkeypatch.setattr(
        supervisor_module, "command_line", lambda spec, inline=None: ["sh", "-c", scripts[spec.name]]
    )
    lines: list[str] = []
    sup = Supervisor([NodeSpec("x", "sh", name=n) for n in scripts], env=dict(os.environ), log=lines.append)
    sup.start()
    sup.watch()
    try:
        quick = sup.processes["quick"]
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not any(
            "quick (pid" in line and "exited" in line for line in lines
        ):
            time.sleep(0.05)
        state = pathlib.Path(f"/proc/{quick.pid}/stat")
        reaped_after = time.monotonic() - quick.started
        assert not state.exists(), "the quick node is still a zombie"
        assert reaped_after < 1.8, f"the quick node was reported {reaped_after:.1f} s after its start"
        assert "[quick] quick-done" in lines, "its last line came before its exit report"
        # The holder is reported once its log pipe closes or LOG_DRAIN_S after its exit.
        holder = sup.processes["holder"]
        while time.monotonic() < deadline and not holder.reported:
            time.sleep(0.05)
        assert (
            holder.reported and time.monotonic() - holder.started < 1.0 + supervisor_module.LOG_DRAIN_S + 0.5
        )
        assert "[holder] holder-done" in lines
    finally:
        sup.stop(timeout=1.0, escalate=1.0)


def test_one_shots_that_exit_end_nothing(tmp_path, ros_domain_id):
    """A one_shot entry (sim_mission's controller switch) exits by itself; the graph goes on, and
    wait_one_shots names one that failed with its exit code and last line."""
    lines: list[str] = []
    specs = load_graph(
        [
            {"package": "scoop_bringup", "executable": "echo_node", "name": "keeper", "required": True},
            {
                "package": "scoop_bringup",
                "executable": "scoop_switch_controllers",
                "name": "done",
                "arguments": ["--help"],  # exits 0 at once
                "one_shot": True,
            },
            {
                "package": "scoop_bringup",
                "executable": "scoop_switch_controllers",
                "name": "no_manager",  # no controller manager in this graph: exits 3
                "arguments": ["--activate", "x", "--controller-manager-timeout", "1"],
                "one_shot": True,
            },
        ]
    )
    sup = Supervisor(specs, graph_environment(ros_domain_id), log=lines.append, workdir=str(tmp_path))
    sup.start()
    stop = threading.Event()
    status: list[int] = []
    spin = threading.Thread(target=lambda: status.append(sup.spin(stop)))
    spin.start()
    try:
        problems = sup.wait_one_shots(120)
        assert len(problems) == 1 and problems[0].startswith("no_manager exited with code 3"), problems
        assert "/controller_manager/switch_controller did not appear" in problems[0]
        deadline = time.monotonic() + 30
        while sum("exited with code" in line for line in lines) < 2:  # the watcher reported both exits
            assert time.monotonic() < deadline, lines
            time.sleep(0.1)
        assert spin.is_alive() and sup.processes["keeper"].alive(), lines
        assert not sup.ended_by
    finally:
        stop.set()
        spin.join(timeout=10)
        sup.stop()
    assert status == [1]  # a one-shot failed: the graph's exit status says so
