"""numpy arrays as sensor_msgs/Image: the one builder the simulator, perception and the
planner's views share (row-major, little-endian, ``step`` = width x pixel bytes)."""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import Image
from std_msgs.msg import Header

# encoding -> (numpy dtype, channels) of the images the graph makes
ENCODINGS = {"rgb8": (np.uint8, 3), "32FC1": (np.dtype("<f4"), 1), "16UC1": (np.dtype("<u2"), 1)}


def image_message(pixels: np.ndarray, encoding: str, header: Header) -> Image:
    """An Image of ``pixels``: (H, W, 3) for rgb8, (H, W) for 32FC1 / 16UC1 (cast to the
    encoding's dtype).

    Raises:
        ValueError: an encoding not in :data:`ENCODINGS` or a shape that does not fit it.
    """
    if encoding not in ENCODINGS:
        raise ValueError(f"image encoding {encoding!r}: expected one of {', '.join(ENCODINGS)}")
    dtype, channels = ENCODINGS[encoding]
    arr = np.ascontiguousarray(pixels, dtype=dtype)
    if arr.ndim != (2 if channels == 1 else 3) or (channels > 1 and arr.shape[2] != channels):
        expected = "(H, W)" if channels == 1 else f"(H, W, {channels})"
        raise ValueError(f"{encoding} image of shape {arr.shape}: expected {expected}")
    height, width = arr.shape[:2]
    return Image(
        header=header,
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=width * channels * arr.dtype.itemsize,
        data=arr.tobytes(),
    )


def depth_mm(depth_m: np.ndarray) -> np.ndarray:
    """(H, W) metres -> (H, W) uint16 millimetres as a RealSense sends them (NaN and none -> 0),
    rounded in the input's float precision (the simulator's float32 renders)."""
    depth = np.asarray(depth_m)
    if not np.issubdtype(depth.dtype, np.floating):
        depth = depth.astype(np.float64)
    return np.clip(np.rint(np.nan_to_num(depth, nan=0.0) * 1000.0), 0, 65535).astype("<u2")
