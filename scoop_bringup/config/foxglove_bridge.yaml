# The Foxglove bridge alone: `scoop_launch foxglove_bridge` beside a running graph (same
# ROS_DOMAIN_ID) serves its topics on ws://127.0.0.1:8765. `scoop_launch GRAPH --foxglove [PORT]`,
# `scoop_mission --foxglove [PORT]` (make mission ARGS="--foxglove") and the launch file's
# `foxglove:=PORT` add this node to the graph they start. Open the connection in the Foxglove app
# and import config/foxglove_layout.json (scoop_bringup's README says how).
nodes:
  - package: scoop_bringup
    executable: foxglove_bridge_node
    name: scoop_foxglove
    parameters:
      - {host: 127.0.0.1, port: 8765}   # loopback only; 0.0.0.0 serves other computers too
    required: false                    # a viewer: the mission runs without it
    respawn: true
    respawn_delay: 1.0
    max_restarts: 5
