# A one-node graph answering every scoop_msgs interface (see scoop_bringup/echo_node.py).
# Used by the interface round-trip test and `make smoke`.
nodes:
  - package: scoop_bringup
    executable: echo_node
    name: scoop_echo
    parameters:
      - package://scoop_description/config/cell.yaml
      - {feedback_count: 3, feedback_period: 0.1}
