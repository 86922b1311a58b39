"""The one numpy -> sensor_msgs/Image builder: layout, step, millimetre depth, refusals."""

from __future__ import annotations

import numpy as np
import pytest
from std_msgs.msg import Header

from scoop_node.images import depth_mm, image_message


def test_each_encoding_is_row_major_little_endian_with_its_step():
    rgb = np.arange(2 * 5 * 3, dtype=np.uint8).reshape(2, 5, 3)
    msg = image_message(rgb, "rgb8", Header(frame_id="cam"))
    assert (msg.height, msg.width, msg.step, msg.encoding, msg.header.frame_id) == (2, 5, 15, "rgb8", "cam")
    assert bytes(msg.data) == rgb.tobytes()
    depth = np.array([[0.5, np.nan], [1.25, 2.0]])
    msg = image_message(depth, "32FC1", Header())
    assert msg.step == 8 and msg.is_bigendian == 0
    back = np.frombuffer(bytes(msg.data), dtype="<f4").reshape(2, 2)
    assert back[0, 0] == 0.5 and np.isnan(back[0, 1])  # NaN kept in 32FC1


def test_depth_in_millimetres_rounds_and_clips_and_maps_nan_to_no_return():
    mm = depth_mm(np.array([[0.0004, 0.0006, np.nan], [70.0, -1.0, 0.9004]], dtype=np.float32))
    assert mm.dtype == np.dtype("<u2") and mm.tolist() == [[0, 1, 0], [65535, 0, 900]]
    assert image_message(mm, "16UC1", Header()).step == 6


@pytest.mark.parametrize(
    ("pixels", "encoding", "words"),
    [(np.zeros((2, 2)), "rgb8", "expected (H, W, 3)"), (np.zeros((2, 2, 3)), "32FC1", "expected (H, W)"),
     (np.zeros((2, 2)), "mono8", "expected one of rgb8, 32FC1, 16UC1")],
)  # fmt: skip
def test_a_shape_or_encoding_that_does_not_fit_is_refused_with_the_valid_options(pixels, encoding, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")):
        image_message(pixels, encoding, Header())
