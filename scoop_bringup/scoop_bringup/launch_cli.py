"""``scoop_launch GRAPH.yaml``: start a graph of nodes here, without ros2cli/launch."""

from __future__ import annotations

import argparse
import os
import sys

from scoop_bringup.dds_profile import add_network_arguments, profile_from_args, write_profile
from scoop_bringup.errors import BringupError
from scoop_bringup.foxglove_bridge import BRIDGE_GRAPH, DEFAULT_PORT
from scoop_bringup.graph_spec import NodeSpec, load_graph, node_names, select_nodes, shell_command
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


def _node_names_arg(text: str) -> list[str]:
    try:
        return node_names(text)
    except BringupError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


_node_names_arg.__name__ = "node list"


def add_split_arguments(parser: argparse.ArgumentParser) -> None:
    """``--only``/``--exclude`` and the network options: this computer's part of a split graph."""
    group = parser.add_argument_group(
        "part of a graph",
        "start only some nodes of the graph here: --only X on one computer and --exclude X on the "
        "other start each node once",
    )
    group.add_argument(
        "--only", type=_node_names_arg, default=None, metavar="NODE,...", help="start only these nodes"
    )
    group.add_argument(
        "--exclude", type=_node_names_arg, default=None, metavar="NODE,...", help="start all but these nodes"
    )
    add_network_arguments(parser)


def graph_part(specs: list[NodeSpec], args: argparse.Namespace) -> list[NodeSpec]:
    """The nodes of ``specs`` that ``--only``/``--exclude`` leave to this computer."""
    if args.only is None and args.exclude is None:
        return specs
    return select_nodes(specs, args.only, args.exclude)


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
    add_split_arguments(parser)
    args = parser.parse_args(argv)
    if args.domain_id is None:
        try:
            args.domain_id = domain_id_arg(os.environ.get("ROS_DOMAIN_ID", str(DEFAULT_DOMAIN_ID)))
        except argparse.ArgumentTypeError as exc:
            parser.error(f"$ROS_DOMAIN_ID: {exc}")
    profile = None
    try:
        specs = with_foxglove(graph_part(load_graph(resolve_graph(args.graph)), args), args.foxglove)
        xml = profile_from_args(args)
        if args.list:
            for spec in specs:
                print(shell_command(spec))
            return 0
        profile = write_profile(xml) if xml is not None else None
        env = graph_environment(args.domain_id, profile=profile)
        supervisor = Supervisor(specs, env)
    except (BringupError, ValueError) as exc:
        print(f"scoop_launch: {exc}", file=sys.stderr)
        return 2
    try:
        print(
            f"[launch] graph {args.graph}: {len(specs)} nodes in ROS_DOMAIN_ID={args.domain_id} "
            f"(Fast DDS profile {env.get('FASTRTPS_DEFAULT_PROFILES_FILE', 'default')})",
            flush=True,
        )
        if profile is not None:
            print(
                f"[launch] across computers: unicast UDP on {args.interface} to peers {','.join(args.peers)}",
                flush=True,
            )
        return main_loop(supervisor)
    finally:
        if profile is not None:
            os.unlink(profile)


if __name__ == "__main__":
    sys.exit(main())
