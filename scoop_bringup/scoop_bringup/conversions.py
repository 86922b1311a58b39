"""scoop_bringup's message conversions: the cell's frame tree as tf2_msgs/TFMessage and back."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion, Transform, TransformStamped, Vector3
from std_msgs.msg import Header

from scoop_description.tf_tree import FrameTransform
from scoop_description.transforms import matrix_from_pose7, pose7_from_matrix
from tf2_msgs.msg import TFMessage

__all__ = ["frame_transform", "tf_message", "transform_stamped"]


def transform_stamped(edge: FrameTransform, stamp: Time) -> TransformStamped:
    """One edge as a TransformStamped: header.frame_id the parent, child_frame_id the child (m)."""
    x, y, z, qx, qy, qz, qw = (float(v) for v in pose7_from_matrix(edge.matrix))
    return TransformStamped(
        header=Header(stamp=stamp, frame_id=edge.parent),
        child_frame_id=edge.child,
        transform=Transform(translation=Vector3(x=x, y=y, z=z), rotation=Quaternion(x=qx, y=qy, z=qz, w=qw)),
    )


def tf_message(edges: Iterable[FrameTransform], stamp: Time) -> TFMessage:
    """The edges, all stamped ``stamp``, as the TFMessage of /tf or /tf_static."""
    return TFMessage(transforms=[transform_stamped(e, stamp) for e in edges])


def frame_transform(msg: TransformStamped) -> FrameTransform:
    """A TransformStamped as an edge of the tree (``T_parent_child``, 4 x 4)."""
    t, r = msg.transform.translation, msg.transform.rotation
    matrix = matrix_from_pose7(np.array([t.x, t.y, t.z, r.x, r.y, r.z, r.w]))
    return FrameTransform(msg.header.frame_id, msg.child_frame_id, matrix)
