"""Start a scoop graph file with ``ros2 launch scoop_bringup scoop.launch.py graph:=NAME``.

For machines with a full ROS 2 install (launch and launch_ros). It reads the same graph
YAML files as ``scoop_launch`` (scoop_bringup/config/*.yaml, or any path) through the
same parser, so the two ways of starting a graph never drift apart. ``foxglove:=8765`` adds
the Foxglove bridge (``config/foxglove_bridge.yaml``), as ``scoop_launch --foxglove`` does;
``only:=a,b`` / ``exclude:=a,b`` start part of the graph, as ``scoop_launch --only/--exclude``
(for a graph across computers export the profile of ``scoop_dds_profile`` first).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from scoop_bringup.graph_spec import inline_parameter_file, load_graph, node_names, select_nodes
from scoop_bringup.launch_cli import port_arg, resolve_graph, with_foxglove


def _nodes(context, *args, **kwargs):
    foxglove = LaunchConfiguration("foxglove").perform(context)
    only, exclude = (LaunchConfiguration(k).perform(context) for k in ("only", "exclude"))
    specs = load_graph(resolve_graph(LaunchConfiguration("graph").perform(context)))
    if only or exclude:
        specs = select_nodes(
            specs, node_names(only) if only else None, node_names(exclude) if exclude else None
        )
    specs = with_foxglove(specs, port_arg(foxglove) if foxglove else None)
    actions = []
    for spec in specs:
        params = list(spec.parameter_files)
        inline = inline_parameter_file(spec)
        if inline:
            params.append(inline)
        actions.append(
            Node(
                package=spec.package,
                executable=spec.executable,
                name=spec.name or None,
                namespace=spec.namespace or None,
                parameters=params,
                remappings=list(spec.remappings.items()),
                arguments=spec.arguments,
                additional_env=spec.env,
                output="screen",
                respawn=spec.respawn,  # launch has no max_restarts: it respawns without a limit
                respawn_delay=spec.respawn_delay if spec.respawn else None,
            )
        )
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "graph",
                default_value="sim_mission",
                description="graph YAML file or scoop_bringup graph name",
            ),
            DeclareLaunchArgument(
                "foxglove",
                default_value="",
                description="a TCP port (8765): also start the Foxglove bridge on ws://127.0.0.1:PORT; empty: no bridge",
            ),
            DeclareLaunchArgument(
                "only", default_value="", description="comma-separated node names: start only these"
            ),
            DeclareLaunchArgument(
                "exclude", default_value="", description="comma-separated node names: start all but these"
            ),
            OpaqueFunction(function=_nodes),
        ]
    )
