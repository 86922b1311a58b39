"""The shared main: a node spins until SIGINT and then ends cleanly (exit 0, no traceback);
a node with a bad parameter exits 2 with one line; a node with a stop event finishes its work
after SIGINT."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

SCRIPT = textwrap.dedent(
    """
    import sys, threading
    from rclpy.node import Node
    from scoop_node import Param, Parameters, run

    class Tiny(Node):
        def __init__(self):
            super().__init__("tiny_main_test")
            self.params = Parameters(self, (Param("mode", "str", "a", "m", choices=("a", "b")),))
            self.stopping = threading.Event()
            self.create_timer(0.05, lambda: print("spinning", flush=True))

    kind = sys.argv[1]
    if kind == "stop":
        left = [3]
        def busy(node):
            left[0] -= 1
            print("draining", flush=True)
            return left[0] > 0
        run(Tiny, executor="single", stop=lambda n: n.stopping, drain=busy, drain_timeout=5.0,
            on_stop=lambda n: print("stopped", flush=True))
    else:
        run(Tiny, executor=kind, args=sys.argv[2:])
    print("exited", flush=True)
    """
)


def _start(*args: str) -> subprocess.Popen:
    env = dict(os.environ, ROS_DOMAIN_ID=str(100 + os.getpid() % 100))
    return subprocess.Popen(
        [sys.executable, "-c", SCRIPT, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,
    )


def _wait_for_line(proc: subprocess.Popen, text: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if text in line:
            return
        if not line and proc.poll() is not None:
            break
    raise AssertionError(f"no {text!r} line: {proc.stderr.read()}")


def test_sigint_ends_a_spinning_node_cleanly_with_either_executor():
    for kind in ("multi", "single"):
        proc = _start(kind)
        try:
            _wait_for_line(proc, "spinning")
            proc.send_signal(signal.SIGINT)
            out, err = proc.communicate(timeout=15)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 0 and "exited" in out and "Traceback" not in err, (kind, err)


def test_a_bad_parameter_at_start_exits_2_with_one_line():
    proc = _start("multi", "--ros-args", "-p", "mode:=c")
    _out, err = proc.communicate(timeout=30)
    assert proc.returncode == 2, err
    assert "mode must be one of a, b" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_a_node_with_a_stop_event_drains_its_work_after_sigint():
    proc = _start("stop")
    try:
        _wait_for_line(proc, "spinning")
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert out.count("draining") == 3 and out.index("draining") < out.index("stopped") < out.index("exited")


def test_a_slow_shutdown_says_where_its_time_went(capsys):
    from scoop_node.main import SLOW_SHUTDOWN_S, _report_slow_shutdown

    _report_slow_shutdown([("", 10.0), ("executor", 10.1), ("destroy_node", 10.2), ("rclpy shutdown", 10.3)])
    assert capsys.readouterr().err == ""  # a quick one says nothing
    slow = SLOW_SHUTDOWN_S + 2.0
    _report_slow_shutdown(
        [("", 10.0), ("executor", 10.1), ("destroy_node", 10.1 + slow), ("rclpy shutdown", 10.2 + slow)]
    )
    err = capsys.readouterr().err
    assert f"shutting down took {slow + 0.2:.1f} s" in err and f"destroy_node {slow:.1f} s" in err, err
