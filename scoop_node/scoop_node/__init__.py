"""The node shape shared by every package: declarative parameters and the Jazzy main.

- :mod:`scoop_node.params`: :class:`Param` (one parameter's spec) and :class:`Parameters`
  (declare, validate on set, apply after set);
- :mod:`scoop_node.main`: :func:`run`, the node main (executor choice documented there);
- :mod:`scoop_node.docs`: the README parameter tables generated from the specs;
- :mod:`scoop_node.ros2msg`: message classes by type name and their ros2msg definitions;
- :mod:`scoop_node.images`: numpy arrays as sensor_msgs/Image (the one builder).
"""

from scoop_node.errors import NodeError, ParameterError
from scoop_node.main import run
from scoop_node.params import Param, Parameters

__all__ = ["NodeError", "Param", "ParameterError", "Parameters", "run"]
