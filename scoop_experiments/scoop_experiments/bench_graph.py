"""One node of the graph started for a benchmark, in its own ROS domain, with a client node.

Used by the benchmarks that measure a live node (``scoring_load_bench``, ``plan_bench``): the
node runs under scoop_bringup's supervisor with loopback-only discovery, and the benchmark's
own rclpy node (spun in a thread) shares its domain.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from scoop_bringup.graph_spec import load_graph
from scoop_bringup.supervisor import Supervisor, graph_environment


@contextmanager
def one_node_graph(spec: dict, domain_id: int, client_name: str) -> Iterator[tuple[object, Supervisor]]:
    """Start the node of ``spec`` (a graph-file entry) and yield (client rclpy node, supervisor);
    everything is stopped on exit."""
    import rclpy

    env = graph_environment(domain_id)
    sup = Supervisor(load_graph([spec]), env, log=lambda _line: None)
    sup.start()
    os.environ.update(env)  # the same domain and loopback discovery as the node
    rclpy.init()
    node = rclpy.create_node(client_name)
    threading.Thread(target=rclpy.spin, args=(node,), daemon=True).start()
    try:
        yield node, sup
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        sup.stop()
