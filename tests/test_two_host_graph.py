"""A mission across two computers: the arm PC and the perception PC as two network namespaces.

Each namespace is a computer of its own: its own loopback, one veth end with a 10.x address,
no other route. In the arm namespace ``scoop_launch sim_mission --only ARM --interface A
--peers P`` runs the nodes that live on the arm PC (the simulator stands for the UR5e, its
controller and the camera; the arm driver; the tf node); in the perception namespace
``scoop_mission --exclude ARM --interface P --peers A`` runs the rest of the graph (capture,
patches, volume, scorer, planner, mission node) and the mission, as scoop_bringup's README
tells an operator to. The mission succeeds only if DDS discovery and traffic crossed the
veth pair: the loopback-only profile (which this test process exports, as every graph test
does) cannot reach the other namespace, and the nodes of both sides must find each other
through the generated unicast profile alone (no multicast).

The namespaces get names unique to the test run and are deleted at the end, pass or fail.
Skipped (with the reason) where network namespaces cannot be made: not root, no ``ip``.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from scoop_bringup.dds_profile import peers_profile, write_profile
from scoop_planner.mission_record import read_record

pytestmark = [pytest.mark.graph, pytest.mark.slow]

ARM_NODES = ("scoop_sim", "scoop_arm_driver", "scoop_tf")  # the arm PC's part of sim_mission.yaml
PERCEPTION_NODES = ("scoop_capture", "scoop_patches", "scoop_volume", "scoop_scorer", "scoop_trajectory")
_counter = itertools.count()


@dataclass(frozen=True)
class Host:
    """One network namespace standing for a computer."""

    netns: str
    device: str
    address: str

    def exec(self, *argv: str) -> list[str]:
        """The argv that runs ``argv`` inside this namespace."""
        return ["ip", "netns", "exec", self.netns, *argv]

    def counters(self) -> tuple[int, int]:
        """(received, sent) bytes of this host's veth end."""
        base = Path("/sys/class/net") / self.device / "statistics"
        out = subprocess.run(
            self.exec("cat", str(base / "rx_bytes"), str(base / "tx_bytes")),
            capture_output=True, text=True, check=True, timeout=10,
        )  # fmt: skip
        rx, tx = out.stdout.split()
        return int(rx), int(tx)


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)


@pytest.fixture
def two_hosts():
    """Two network namespaces joined by a veth pair (10.x.y.1 and .2, lo up in both); deleted after."""
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root (ip netns add); this test runs as root in CI")
    if shutil.which("ip") is None:
        pytest.skip("iproute2's `ip` is not installed: no network namespaces")
    n = next(_counter)
    tag = f"{os.getpid() % 100000}{n}"
    subnet = f"10.{200 + os.getpid() % 50}.{n % 250}"
    arm = Host(f"scoop_arm_{tag}", f"sarm{tag}", f"{subnet}.1")
    perception = Host(f"scoop_perc_{tag}", f"sper{tag}", f"{subnet}.2")
    made: list[Host] = []
    try:
        for host in (arm, perception):
            res = _ip("netns", "add", host.netns)
            if res.returncode != 0:
                pytest.skip(f"`ip netns add` failed ({res.stderr.strip()}): no network namespaces here")
            made.append(host)
        steps = [
            ("link", "add", arm.device, "type", "veth", "peer", "name", perception.device),
            ("link", "set", arm.device, "netns", arm.netns),
            ("link", "set", perception.device, "netns", perception.netns),
        ]
        for host in (arm, perception):
            steps += [
                ("-n", host.netns, "addr", "add", f"{host.address}/24", "dev", host.device),
                ("-n", host.netns, "link", "set", host.device, "up"),
                ("-n", host.netns, "link", "set", "lo", "up"),
            ]
        for step in steps:
            res = _ip(*step)
            assert res.returncode == 0, f"ip {' '.join(step)}: {res.stderr}"
        yield arm, perception
    finally:
        for host in made:
            # Whatever still runs in a namespace of this test was started by it: end it by pid.
            pids = _ip("netns", "pids", host.netns).stdout.split()
            for pid in pids:
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except ProcessLookupError:
                    pass
            _ip("netns", "del", host.netns)  # takes its veth end, and so the pair, with it
        left = _ip("netns", "list").stdout
        assert not [h.netns for h in made if re.search(rf"^{h.netns}\b", left, re.M)], left


PROBE = r"""
import sys, time, rclpy
want = set(sys.argv[1].split(","))
rclpy.init()
node = rclpy.create_node("scoop_probe")
t0 = time.monotonic()
seen = set()
while not want <= seen and time.monotonic() < t0 + 90:
    rclpy.spin_once(node, timeout_sec=0.2)
    seen = set(node.get_node_names())
print(",".join(sorted(seen)), flush=True)
print(f"{time.monotonic() - t0:.1f} s", file=sys.stderr, flush=True)
"""


def start_probe(host: Host, profile: str, want: list[str], domain: int) -> subprocess.Popen:
    """A fresh participant in ``host``'s namespace that waits (up to 90 s) to discover ``want``."""
    env = {**os.environ, "FASTRTPS_DEFAULT_PROFILES_FILE": profile, "ROS_DOMAIN_ID": str(domain)}
    return subprocess.Popen(
        host.exec(sys.executable, "-c", PROBE, ",".join(want)),
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip


def probe_result(host: Host, probe: subprocess.Popen) -> set[str]:
    """The node names the probe discovered."""
    out, err = probe.communicate(timeout=120)
    assert probe.returncode == 0, err
    print(f"[test] a participant in {host.netns} found {out.strip()} in {err.strip()}")
    return set(out.strip().split(","))


def udp_sockets(host: Host) -> dict[str, set[str]]:
    """Local address -> names of the processes with a UDP socket bound there, in ``host``'s namespace."""
    res = subprocess.run(host.exec("ss", "-uanp"), capture_output=True, text=True, timeout=30)
    assert res.returncode == 0, res.stderr
    sockets: dict[str, set[str]] = {}
    for line in res.stdout.splitlines()[1:]:
        fields = line.split()
        if len(fields) >= 6 and "users:" in line:
            address = fields[3].rsplit(":", 1)[0]
            sockets.setdefault(address, set()).update(re.findall(r'\(\("([^"]+)"', line))
    return sockets


def wait_for_line(path: Path, pattern: str, proc: subprocess.Popen, timeout: float) -> str:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        text = path.read_text() if path.exists() else ""
        m = re.search(pattern, text, re.M)
        if m:
            return m.group(0)
        if proc.poll() is not None:
            break
        time.sleep(0.5)
    raise AssertionError(f"no line matching {pattern!r} within {timeout} s in {path}:\n{text}")


def stop(proc: subprocess.Popen, timeout: float = 20.0) -> int:
    """SIGINT to a command's process group (Ctrl-C), then SIGKILL; its exit status."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    return proc.returncode


def test_a_mission_succeeds_with_the_graph_split_across_two_network_namespaces(
    two_hosts, tmp_path, ros_domain_id
):
    for exe in ("scoop_launch", "scoop_mission"):
        if shutil.which(exe) is None:
            pytest.skip(f"{exe} is not installed yet")
    arm, perception = two_hosts
    domain = ros_domain_id
    env = dict(os.environ)
    # Every graph test exports the loopback-only profile; --interface/--peers must replace it.
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"].endswith("fastdds_loopback.xml")
    only = ",".join(ARM_NODES)
    arm_log, mission_log, out = tmp_path / "arm.log", tmp_path / "mission.log", tmp_path / "run"
    before = arm.counters()
    with open(arm_log, "w") as f:
        arm_side = subprocess.Popen(
            arm.exec(
                "scoop_launch", "sim_mission", "--only", only, "--domain-id", str(domain),
                "--interface", arm.address, "--peers", perception.address,
            ),
            env=env, stdout=f, stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
    mission = None
    try:
        with open(mission_log, "w") as f:
            mission = subprocess.Popen(
                perception.exec(
                    "scoop_mission", "--exclude", only, "--domain-id", str(domain),
                    "--interface", perception.address, "--peers", arm.address,
                    "--policy", "vol-max", "--threshold", "2e-6", "--budget", "3", "--seed", "2",
                    "--mission-id", "two-host", "--out", str(out), "--timeout", "600",
                ),
                env=env, stdout=f, stderr=subprocess.STDOUT, start_new_session=True,
            )  # fmt: skip
        # The goal is sent once the simulator answered across the link: the whole graph runs.
        wait_for_line(mission_log, r"^\[mission\] goal:.*", mission, timeout=600)
        # Every DDS socket of both computers is on its veth address: none on 127.0.0.1 or 0.0.0.0.
        if shutil.which("ss") is not None:
            for host, executables in (
                (arm, {"sim_node", "arm_driver_node", "tf_node"}),
                (perception, {"capture_node", "mission_node", "scoop_mission"}),
            ):
                sockets = udp_sockets(host)
                print(f"[test] UDP sockets in {host.netns}: {sockets}")
                assert set(sockets) == {host.address}, (host.netns, sockets)
                assert executables <= sockets[host.address], (executables, sockets)
        # A participant started on either computer finds every node of both.
        everything = [*ARM_NODES, *PERCEPTION_NODES, "scoop_mission", "scoop_mission_cli"]
        probes = {
            host: start_probe(
                host, write_profile(peers_profile(host.address, [other.address]), tmp_path / f"{host.netns}.xml"),
                everything, domain,
            )
            for host, other in ((arm, perception), (perception, arm))
        }  # fmt: skip
        for host, probe in probes.items():
            seen = probe_result(host, probe)
            assert set(everything) <= seen, (host.netns, sorted(set(everything) - seen))
        code = mission.wait(timeout=900)
    finally:
        if mission is not None:
            stop(mission)
        arm_code = stop(arm_side)
        mission_text, arm_text = mission_log.read_text(), arm_log.read_text()
        graph_log = (out / "graph.log").read_text() if (out / "graph.log").exists() else ""
        print(f"\n--- perception namespace: scoop_mission\n{mission_text}\n{graph_log[-20000:]}")
        print(f"--- arm namespace: scoop_launch\n{arm_text[-20000:]}")
    after = arm.counters()
    received, sent = after[0] - before[0], after[1] - before[1]
    print(f"[test] arm veth: {sent / 1e6:.1f} MB sent (camera, state), {received / 1e6:.2f} MB received")
    assert code == 0, mission_text
    summary = json.loads((out / "result.json").read_text())
    assert summary["result"]["success"], summary["result"]
    assert summary["result"]["best_volume"] >= 2e-6
    attempts = [o.attempt for o in read_record(out / "records" / "two-host.mcap", "two-host").outcomes]
    assert attempts == list(range(1, summary["result"]["attempts"] + 1)), attempts
    # Each side ran its part only, on the generated unicast profile, not the loopback one.
    started = set(re.findall(r"\[launch\] started (\S+) ", graph_log))
    assert started.isdisjoint(ARM_NODES) and set(PERCEPTION_NODES) | {"scoop_mission"} <= started, started
    assert set(re.findall(r"\[launch\] started (\S+) ", arm_text)) == set(ARM_NODES), arm_text
    assert f"unicast UDP on {perception.address} to peers {arm.address}" in mission_text
    arm_profile = re.search(r"Fast DDS profile (\S+)\)", arm_text).group(1)
    assert "fastdds_loopback" not in arm_profile and "scoop_fastdds_peers_" in arm_profile
    assert not Path(arm_profile).exists()  # scoop_launch removes its generated profile on exit
    profile = (out / "fastdds_peers.xml").read_text()
    assert f"<address>{perception.address}</address>" in profile and "127.0.0.1" not in profile
    # The camera's images crossed the link (a 640x480 RGB frame alone is 0.9 MB).
    assert sent > 5e6 and received > 1e5, (sent, received)
    assert arm_code == 0, arm_text
