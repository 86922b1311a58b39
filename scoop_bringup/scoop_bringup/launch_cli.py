"""``scoop_launch GRAPH.yaml``: start a graph of nodes here, without ros2cli/launch."""

from __future__ import annotations

import argparse
import os
import sys

from scoop_bringup.errors import BringupError
from scoop_bringup.foxglove_bridge import BRIDGE_GRAPH, DEFAULT_PORT
from scoop_bringup.graph_spec import NodeSpec, load_graph, shell_command
from scoop_bringup.supervisor import (
    DEFAULT_DOMAIN_ID,
    MAX_DOMAIN_ID,
    Supervisor,
    domain_id_arg,
    graph_environment,
    main_loop,
)


def resolve_graph(ref: str) -> str:
    """A graph file path, or the name of one in scoop_bringup's config (``sim_mission``)."""
    if os.path.isfile(ref):
        return ref
    from ament_index_python.packages import get_package_share_directory

    share = os.path.join(get_package_share_directory("scoop_bringup"), "config")
    for candidate in (ref, ref + ".yaml"):
        path = os.path.join(share, candidate)
        if os.path.isfile(path):
            return path
    graphs = sorted(f[:-5] for f in os.listdir(share) if f.endswith(".yaml"))
    raise BringupError(f"graph '{ref}' is neither a file nor one of scoop_bringup's graphs {graphs}")


def port_arg(text: str) -> int:
    """argparse type of ``--foxglove PORT``: a TCP port in [0, 65535] (0: a free one)."""
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a whole number; give a port in [0, 65535]"
        ) from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{value} is outside [0, 65535]")
    return value


def add_foxglove_argument(parser: argparse.ArgumentParser) -> None:
    """``--foxglove [PORT]``: also start the Foxglove bridge (off by default)."""
    parser.add_argument(
        "--foxglove",
        nargs="?",
        type=port_arg,
        const=DEFAULT_PORT,
        default=None,
        metavar="PORT",
        help=f"also start the Foxglove bridge on ws://127.0.0.1:PORT (default port {DEFAULT_PORT}); "
        "open it in the Foxglove app with scoop_bringup's layout",
    )


def with_foxglove(specs: list[NodeSpec], port: int | None) -> list[NodeSpec]:
    """``specs`` plus the Foxglove bridge of ``config/foxglove_bridge.yaml`` serving ``port``
    (None: ``specs`` unchanged; a graph that already has the bridge keeps its own)."""
    if port is None:
        return specs
    bridge = load_graph(resolve_graph(BRIDGE_GRAPH))
    names = {(s.namespace, s.label) for s in specs}
    for spec in bridge:
        spec.parameters["port"] = port
    return specs + [s for s in bridge if (s.namespace, s.label) not in names]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="scoop_launch",
        description="Start the nodes of a graph YAML file in an isolated ROS 2 domain; Ctrl-C stops them.",
    )
    parser.add_argument("graph", help="graph YAML file, or the name of a graph in scoop_bringup/config")
    parser.add_argument(
        "--domain-id",
        type=domain_id_arg,
        default=None,
        help=f"ROS_DOMAIN_ID of the graph, 0..{MAX_DOMAIN_ID} (default: $ROS_DOMAIN_ID or {DEFAULT_DOMAIN_ID})",
    )
    parser.add_argument("--list", action="store_true", help="print the command lines and exit")
    add_foxglove_argument(parser)
    args = parser.parse_args(argv)
    if args.domain_id is None:
        try:
            args.domain_id = domain_id_arg(os.environ.get("ROS_DOMAIN_ID", str(DEFAULT_DOMAIN_ID)))
        except argparse.ArgumentTypeError as exc:
            parser.error(f"$ROS_DOMAIN_ID: {exc}")
    try:
        specs = with_foxglove(load_graph(resolve_graph(args.graph)), args.foxglove)
        env = graph_environment(args.domain_id)
        supervisor = Supervisor(specs, env)
        if args.list:
            for spec in specs:
                print(shell_command(spec))
            return 0
    except (BringupError, ValueError) as exc:
        print(f"scoop_launch: {exc}", file=sys.stderr)
        return 2
    print(
        f"[launch] graph {args.graph}: {len(specs)} nodes in ROS_DOMAIN_ID={args.domain_id} "
        f"(Fast DDS profile {env.get('FASTRTPS_DEFAULT_PROFILES_FILE', 'default')})",
        flush=True,
    )
    return main_loop(supervisor)


if __name__ == "__main__":
    sys.exit(main())
