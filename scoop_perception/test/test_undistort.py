"""Lens distortion: points land where the pinhole camera puts them; depth is never blended."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from scoop_perception.errors import InvalidImageError
from scoop_perception.undistort import Undistorter

K = np.array([[460.0, 0.0, 320.0], [0.0, 460.0, 240.0], [0.0, 0.0, 1.0]])
D = np.array([-0.12, 0.05, 0.001, -0.002, 0.0])  # a RealSense colour camera's order of magnitude


def _dots(pixels: np.ndarray) -> np.ndarray:
    img = np.zeros((480, 640, 3), np.uint8)
    for u, v in pixels:
        cv2.circle(img, (round(u), round(v)), 3, (255, 255, 255), -1)
    return img


def _centres(img: np.ndarray) -> np.ndarray:
    n, _labels, _stats, centres = cv2.connectedComponentsWithStats((img[:, :, 0] > 127).astype(np.uint8))
    return centres[1:n]


def test_distorted_points_come_out_at_their_pinhole_pixels():
    grid = np.stack(np.meshgrid(np.linspace(-0.5, 0.5, 5), np.linspace(-0.35, 0.35, 4)), -1).reshape(-1, 2)
    points = np.column_stack([grid, np.ones(len(grid))])  # on a plane 1 m in front of the camera
    seen, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), K, D)
    pinhole, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), K, np.zeros(5))
    depth = np.full((480, 640), 1.0, np.float32)
    rgb, _ = Undistorter().apply(_dots(seen.reshape(-1, 2)), depth, K, D, "plumb_bob")
    found = _centres(rgb)
    expected = pinhole.reshape(-1, 2)
    assert len(found) == len(expected)
    nearest = np.min(np.linalg.norm(found[:, None] - expected[None], axis=2), axis=1)
    assert nearest.max() < 1.0  # px; the raw image's corners are several px off
    raw_error = np.linalg.norm(seen.reshape(-1, 2) - expected, axis=1).max()
    assert raw_error > 5.0


def test_depth_keeps_measured_values_only_and_zero_d_passes_the_images_through():
    rng = np.random.default_rng(0)
    depth = np.where(rng.random((480, 640)) < 0.5, 0.8, 1.1).astype(np.float32)  # two surfaces
    rgb = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    undistorter = Undistorter()
    _, out = undistorter.apply(rgb, depth, K, D, "plumb_bob")
    assert set(np.unique(out)) <= {0.0, np.float32(0.8), np.float32(1.1)}  # nearest: nothing in between
    same_rgb, same_depth = undistorter.apply(rgb, depth, K, np.zeros(5), "plumb_bob")
    assert same_rgb is rgb and same_depth is depth
    assert undistorter.apply(rgb, depth, K, [], "")[1] is depth


def test_an_unsupported_model_or_short_d_is_refused_with_the_valid_models():
    rgb, depth = np.zeros((4, 4, 3), np.uint8), np.ones((4, 4), np.float32)
    with pytest.raises(InvalidImageError, match="valid: plumb_bob, rational_polynomial, equidistant"):
        Undistorter().apply(rgb, depth, K, D, "kannala_brandt_custom")
    with pytest.raises(InvalidImageError, match="needs 8 coefficients"):
        Undistorter().apply(rgb, depth, K, D, "rational_polynomial")
