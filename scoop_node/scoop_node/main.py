"""The Jazzy node main every executable of the graph uses: init, build, spin, shut down.

    def main(args: list[str] | None = None) -> None:
        run(MyNode, args=args)                               # multi-threaded, 4 threads

:func:`run` initialises rclpy, builds the node (and any companion nodes it owns), spins them
in one executor with ``spin_once`` in a loop (rclpy 7.1.6's ``MultiThreadedExecutor.spin()``
can miss SIGINT), and on Ctrl-C, SIGTERM or an external shutdown ends quietly: the executor
is shut down, every node destroyed, and the context shut down if nothing else did.

The executor is an argument because the nodes need different ones:

- ``"multi"`` (default, ``threads`` workers): a service that waits for topics or other
  services (capture, volume, trajectory, mission) needs callbacks to run while it waits;
- ``"single"``: one thread serves every callback. The arm driver uses it on purpose (its
  goals run in a worker thread of their own; a thread-pool dispatch of every state message
  cost several times the CPU), the simulator runs its two nodes (``/scoop_sim`` and the
  compliance controller) in one, and the scorer's coroutine service needs nothing more.

A node that must finish work after SIGINT (the arm driver retracts a running scoop) passes
``stop``: rclpy's signal handlers are then not installed, SIGINT and SIGTERM set that event,
spinning ends when it is set, and the executor keeps spinning while ``drain()`` is true, at
most ``drain_timeout`` s more, so the work can still receive messages.

A lifecycle node (``rclpy.lifecycle.LifecycleNode``: the arm driver) runs here as any other:
its ``~/change_state`` and ``~/get_state`` services are served by the same executor; it passes
``on_stop`` to take itself to the finalized state once spinning (and the drain) ended.

A node whose construction fails on its configuration (a :class:`ParameterError`, or an error
type in ``startup_errors``) is not a crash: its one-line reason goes to stderr and the
process exits with code 2.

A shutdown that takes longer than ``SLOW_SHUTDOWN_S`` after spinning ended prints one stderr
line with the seconds of each phase (on_stop, executor, destroy_node, rclpy shutdown), so that a
slow exit in a graph's log says where it went; one still running ``HUNG_SHUTDOWN_DUMP_S`` after
spinning ended also prints every thread's stack (``faulthandler``).
"""

from __future__ import annotations

import faulthandler
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import Executor, ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from scoop_node.errors import NodeError, ParameterError

SPIN_PERIOD_S = 0.2  # spin_once timeout: how often the loop looks at rclpy.ok() and ``stop``
DRAIN_PERIOD_S = 0.05
SLOW_SHUTDOWN_S = 2.0  # s: a shutdown longer than this says on stderr where its time went
# s after spinning ended: a shutdown still running prints every thread's stack (faulthandler),
# before scoop_bringup's supervisor escalates to SIGKILL
HUNG_SHUTDOWN_DUMP_S = 2.5
EXECUTORS = ("multi", "single")


def make_executor(kind: str, threads: int | None = None) -> Executor:
    """A MultiThreadedExecutor (``"multi"``, ``threads`` workers, rclpy's default count if None)
    or a SingleThreadedExecutor (``"single"``)."""
    if kind == "multi":
        return MultiThreadedExecutor(num_threads=threads)
    if kind == "single":
        return SingleThreadedExecutor()
    raise NodeError(f"executor must be one of {', '.join(EXECUTORS)}, got {kind!r}")


def _report_slow_shutdown(marks: list[tuple[str, float]]) -> None:
    """One stderr line naming where a shutdown longer than SLOW_SHUTDOWN_S went (marks: the
    phases' names and their monotonic end times, the first the moment spinning ended)."""
    total = marks[-1][1] - marks[0][1]
    if total <= SLOW_SHUTDOWN_S:
        return
    parts = ", ".join(
        f"{name} {t - prev:.1f} s" for (name, t), (_, prev) in zip(marks[1:], marks[:-1], strict=True)
    )
    exe = sys.argv[0].rsplit("/", 1)[-1]
    print(
        f"{exe}: shutting down took {total:.1f} s after spinning ended ({parts})", file=sys.stderr, flush=True
    )


def run(
    make_node: Callable[[], Node],
    *,
    args: list[str] | None = None,
    executor: str = "multi",
    threads: int | None = 4,
    companions: Callable[[Node], Sequence[Node]] | None = None,
    stop: Callable[[Node], threading.Event] | None = None,
    drain: Callable[[Node], bool] | None = None,
    drain_timeout: float = 0.0,
    on_stop: Callable[[Node], None] | None = None,
    shutdown_timeout: float | None = None,
    startup_errors: tuple[type[BaseException], ...] = (),
) -> None:
    """Run one node (and its companions) until Ctrl-C, SIGTERM or an external shutdown.

    Args:
        make_node: builds the node (called after ``rclpy.init``).
        args: command-line arguments for ``rclpy.init`` (None: ``sys.argv``).
        executor: ``"multi"`` or ``"single"`` (see the module docstring for which node needs which).
        threads: worker threads of the multi-threaded executor (None: rclpy's default, the CPU count).
        companions: the other nodes the node owns, spun in the same executor and destroyed
            before it (the simulator's compliance-controller node).
        stop: the node's stop event: rclpy's signal handlers are not installed and SIGINT /
            SIGTERM set it instead; spinning ends once it is set.
        drain: after spinning ends, keep spinning while this is true (the node's work in
            progress), at most ``drain_timeout`` s.
        drain_timeout: longest drain, s.
        on_stop: called once spinning ended, before the executor shuts down (a node tells its
            worker threads to end).
        shutdown_timeout: longest wait for the executor's running callbacks, s (None: no limit).
        startup_errors: exception types of ``make_node`` that mean a bad configuration: printed
            as one line and the process exits with code 2 (ParameterError always is one).
    """
    options = SignalHandlerOptions.NO if stop is not None else SignalHandlerOptions.ALL
    rclpy.init(args=args, signal_handler_options=options)
    try:
        node = make_node()
    except (ParameterError, *startup_errors) as exc:
        print(f"{sys.argv[0].rsplit('/', 1)[-1]}: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        sys.exit(2)
    except BaseException:
        rclpy.try_shutdown()
        raise
    nodes = [*(companions(node) if companions else ()), node]
    stop_event = stop(node) if stop is not None else None
    if stop_event is not None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop_event.set())
    spinner = make_executor(executor, threads)
    for n in nodes:
        spinner.add_node(n)
    try:
        while rclpy.ok() and not (stop_event is not None and stop_event.is_set()):
            spinner.spin_once(timeout_sec=SPIN_PERIOD_S)
        if drain is not None:
            end = time.monotonic() + drain_timeout
            while drain(node) and time.monotonic() < end and rclpy.ok():
                spinner.spin_once(timeout_sec=DRAIN_PERIOD_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok():  # a real failure, not a publish racing the shutdown
            raise
    finally:
        # a shutdown that hangs (CI: scoop_lifecycle ignored SIGINT and SIGTERM until SIGKILL)
        # prints every thread's stack to stderr; cancelled once the process is about to return
        faulthandler.dump_traceback_later(HUNG_SHUTDOWN_DUMP_S, exit=False)
        marks = [("", time.monotonic())]
        if on_stop is not None:
            on_stop(node)
            marks.append(("on_stop", time.monotonic()))
        spinner.shutdown(timeout_sec=shutdown_timeout)
        marks.append(("executor", time.monotonic()))
        for n in nodes:
            n.destroy_node()
        marks.append(("destroy_node", time.monotonic()))
        rclpy.try_shutdown()
        marks.append(("rclpy shutdown", time.monotonic()))
        _report_slow_shutdown(marks)
        faulthandler.cancel_dump_traceback_later()
