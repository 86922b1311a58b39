"""``scoop_mission`` on the whole simulated graph, as an operator runs it (``make mission``).

One run: after the first attempt the mission node is killed (kill -9); the graph respawns it
and scoop_mission sends the goal again, so the mission resumes from its record by itself.
After the next attempt, Ctrl-C (SIGINT) to scoop_mission: it cancels the mission, waits for
its result, stops the graph and exits within 10 s, and no process of the graph is left. The
record holds every executed attempt exactly once.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import threading
import time

import pytest

from scoop_planner.mission_record import read_record

pytestmark = [pytest.mark.graph, pytest.mark.slow]


class Cli:
    """scoop_mission as a child process in its own session (the operator's terminal)."""

    def __init__(self, args: list[str], env: dict[str, str]) -> None:
        self.proc = subprocess.Popen(
            ["scoop_mission", *args],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            text=True,
        )
        self.lines: list[str] = []
        self.times: list[float] = []  # monotonic time each line arrived
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.times.append(time.monotonic())
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, pattern: str, timeout: float) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in list(self.lines):
                if re.search(pattern, line):
                    return line
            if self.proc.poll() is not None:
                break
            time.sleep(0.2)
        raise AssertionError(f"no line matching {pattern!r} within {timeout} s:\n" + "\n".join(self.lines))

    def count(self, pattern: str) -> int:
        return sum(1 for line in list(self.lines) if re.search(pattern, line))


def graph_pids(log: str) -> dict[str, list[int]]:
    """Every pid the graph started, per node (respawns included), from graph.log."""
    pids: dict[str, list[int]] = {}
    for m in re.finditer(r"\[launch\] started (\S+) \(\S+\) pid (\d+)", log):
        pids.setdefault(m.group(1), []).append(int(m.group(2)))
    return pids


def wait_mid_scoop(log) -> None:
    """Wait until the arm driver starts its next trajectory (graph.log), then 1 s into it."""
    moves = log.read_text().count("executing a trajectory")
    end = time.monotonic() + 300
    while log.read_text().count("executing a trajectory") == moves and time.monotonic() < end:
        time.sleep(0.1)
    time.sleep(1.0)


def alive(pid: int) -> bool:
    """Whether ``pid`` still runs: an exited process that its parent has not reaped yet (a
    zombie, state Z) has exited, though ``kill(pid, 0)`` still reaches it."""
    try:
        os.kill(pid, 0)
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
    except (ProcessLookupError, FileNotFoundError):
        return False
    return state not in ("Z", "X")


def test_mission_survives_a_killed_mission_node_and_stops_cleanly_on_ctrl_c(tmp_path, ros_domain_id):
    if shutil.which("scoop_mission") is None:
        pytest.skip("scoop_mission is not installed yet")
    out = tmp_path / "run"
    env = dict(os.environ)
    cli = Cli(
        [
            "--policy", "vol-max", "--threshold", "1.0", "--budget", "6", "--seed", "4",
            "--mission-id", "cli-crash", "--out", str(out), "--domain-id", str(ros_domain_id),
        ],
        env,
    )  # fmt: skip
    try:
        cli.wait_for(r"^attempt  1:", timeout=600)
        pids = graph_pids((out / "graph.log").read_text())
        os.killpg(pids["scoop_mission"][0], signal.SIGKILL)
        cli.wait_for(r"the mission node died; mission cli-crash resumes", timeout=15)
        cli.wait_for(r"^attempt  2:", timeout=600)  # from the respawned node, resuming the record
        pids = graph_pids((out / "graph.log").read_text())
        assert len(pids["scoop_mission"]) == 2  # respawned once, no operator step
        wait_mid_scoop(out / "graph.log")
        t0 = time.monotonic()
        os.kill(cli.proc.pid, signal.SIGINT)  # Ctrl-C, mid-mission
        code = cli.proc.wait(timeout=15)
        took = time.monotonic() - t0
    finally:
        if cli.proc.poll() is None:
            os.killpg(cli.proc.pid, signal.SIGKILL)
    text = "\n".join(cli.lines)
    print(f"\n{text}\n[test] scoop_mission exited {code} {took:.1f} s after SIGINT")
    assert code == 130 and took < 10.0, (code, took, text)
    assert "cancelling the mission" in text and "graph stopped" in text
    log_text = (out / "graph.log").read_text()
    left = [(name, pid) for name, ps in graph_pids(log_text).items() for pid in ps if alive(pid)]
    assert not left, left
    exits = re.findall(r"\[launch\] (\S+) \(pid \d+\) exited with (.+)", log_text)
    print("[test] node exits:", exits)
    # the kill -9'd mission node, then every node (one-shots included) ends with code 0
    assert [e for e in exits if e[1] != "code 0"] == [("scoop_mission", "signal 9")], exits
    rec = read_record(out / "records" / "cli-crash.mcap", "cli-crash")
    attempts = [o.attempt for o in rec.outcomes]
    assert attempts == list(range(1, len(attempts) + 1)) and len(attempts) >= 2, attempts
    assert cli.count(r"^attempt  1:") == 1  # printed once although both nodes reported the mission
    # The record replays: attempt 1's views, written by the killed node, survived the resume.
    assert sorted(rec.views) == attempts and rec.result["code"] == "CANCELED", (sorted(rec.views), rec.result)
    topics = {v.topic for v in rec.views[1]}
    assert {"/scoop_mission/observation/rgb/compressed", "/force_torque_sensor_broadcaster/wrench"} <= topics
    replay = subprocess.run(
        ["scoop_replay", str(out / "records" / "cli-crash.mcap"), "--out", str(tmp_path / "replay")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    print(replay.stdout, replay.stderr)
    assert replay.returncode == 0, replay.stderr
    assert "[replay] mission cli-crash:" in replay.stdout and "[replay] result: CANCELED" in replay.stdout
    for name in ("attempts.png", "strip.png"):
        assert (tmp_path / "replay" / name).stat().st_size > 10_000


@pytest.mark.parametrize("victim", ["scoop_arm_driver", "scoop_scorer", "scoop_sim"])
def test_a_killed_node_is_respawned_or_named(tmp_path, ros_domain_id, victim):
    """kill -9 a node mid-mission: the mission completes (respawned node) or ends within 10 s with
    a message naming the dead node (it leaves discovery within the 4 s lease); every executed
    attempt is in the record once."""
    if shutil.which("scoop_mission") is None:
        pytest.skip("scoop_mission is not installed yet")
    out = tmp_path / "run"
    policy = "codega-ucb" if victim == "scoop_scorer" else "vol-max"
    cli = Cli(
        [
            "--policy", policy, "--threshold", "1.0", "--budget", "3", "--seed", "5",
            "--mission-id", "kill", "--out", str(out), "--domain-id", str(ros_domain_id),
        ],
        dict(os.environ),
    )  # fmt: skip
    try:
        cli.wait_for(r"^attempt  1:", timeout=600)
        log = out / "graph.log"
        if victim == "scoop_arm_driver":
            wait_mid_scoop(log)
        pids = graph_pids(log.read_text())
        os.killpg(pids[victim][0], signal.SIGKILL)
        t_kill = time.monotonic()
        code = cli.proc.wait(timeout=600)
        took = time.monotonic() - t_kill
    finally:
        if cli.proc.poll() is None:
            os.killpg(cli.proc.pid, signal.SIGKILL)
    text = "\n".join(cli.lines)
    print(f"\n{text}\n[test] {victim} killed; scoop_mission exited {code} {took:.1f} s later")
    completed = "BUDGET_EXHAUSTED" in text
    named = (
        victim in text
        or {"scoop_arm_driver": "arm driver", "scoop_scorer": "score", "scoop_sim": "scoop_sim"}[victim]
        in text
    )
    assert completed or named, text
    if not completed:  # the result names the dead node within 10 s of the kill
        t_result = next(
            t for t, line in zip(cli.times, cli.lines, strict=True) if t > t_kill and "[mission] " in line
        )
        assert t_result - t_kill < 10.0, (t_result - t_kill, text)
    attempts = [o.attempt for o in read_record(out / "records" / "kill.mcap", "kill").outcomes]
    assert attempts == list(range(1, len(attempts) + 1)), attempts
    left = [(n, p) for n, ps in graph_pids((out / "graph.log").read_text()).items() for p in ps if alive(p)]
    assert not left, left


def test_every_node_exits_within_5_s_of_sigint_mid_scoop(tmp_path, ros_domain_id):
    """SIGINT straight to every node of the graph while the arm is scooping (no cancel first)."""
    if shutil.which("scoop_mission") is None:
        pytest.skip("scoop_mission is not installed yet")
    out = tmp_path / "run"
    cli = Cli(
        [
            "--policy", "vol-max", "--threshold", "1.0", "--budget", "3", "--seed", "6",
            "--mission-id", "sigint", "--out", str(out), "--domain-id", str(ros_domain_id),
        ],
        dict(os.environ),
    )  # fmt: skip
    log = out / "graph.log"
    try:
        cli.wait_for(r"^attempt  1:", timeout=600)
        wait_mid_scoop(log)
        # every node still running (the one-shot controller switch exited at start)
        pids = {name: ps[-1] for name, ps in graph_pids(log.read_text()).items() if alive(ps[-1])}
        t0 = time.monotonic()
        for pid in pids.values():
            os.killpg(pid, signal.SIGINT)
        took: dict[str, float] = {}
        while len(took) < len(pids) and time.monotonic() - t0 < 20:
            for name, pid in pids.items():
                if name not in took and not alive(pid):
                    took[name] = time.monotonic() - t0
            time.sleep(0.05)
    finally:
        os.killpg(cli.proc.pid, signal.SIGINT)
        try:
            cli.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(cli.proc.pid, signal.SIGKILL)
    print(f"\n[test] seconds from SIGINT to exit: { {k: round(v, 1) for k, v in took.items()} }")
    text = log.read_text()
    slow = [line for line in text.splitlines() if "shutting down took" in line]  # scoop_node.main
    assert set(took) == set(pids) and max(took.values()) < 5.0, (took, slow)
    # The driver stopped its scoop before it exited: retracting, or (the simulated controller
    # stops at the same moment) giving up on a controller that no longer answers.
    driver_lines = [line for line in text.splitlines() if line.startswith("[scoop_arm_driver]")]
    assert any(
        w in line for line in driver_lines[-3:] for w in ("retract", "scoop aborted", "scoop stopped")
    ), driver_lines[-3:]
    attempts = [o.attempt for o in read_record(out / "records" / "sigint.mcap", "sigint").outcomes]
    assert attempts == list(range(1, len(attempts) + 1)), attempts
