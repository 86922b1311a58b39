"""Lens distortion removed from a camera's colour and aligned depth before anything else sees them.

A RealSense publishes its colour camera_info with distortion coefficients D; everything downstream
(tray geometry, patches, volumes) assumes a pinhole camera with K. :class:`Undistorter` remaps
both images onto the pinhole image of the same K (OpenCV's undistortion maps, computed once per
camera_info): colour bilinearly, depth by nearest neighbour, so no depth is invented by mixing a
near and a far surface at an edge. All-zero D passes the images through unchanged.

Pure numpy / OpenCV; imports no rclpy.
"""

from __future__ import annotations

import cv2
import numpy as np

from scoop_perception.errors import InvalidImageError

# camera_info distortion models handled, with the number of coefficients OpenCV reads from D
MODELS = {"plumb_bob": 5, "rational_polynomial": 8, "equidistant": 4}


class Undistorter:
    """Undistortion maps for one camera (K, D, model, size), reused while they stay the same."""

    def __init__(self) -> None:
        # (camera key, maps) in one attribute: concurrent captures read a consistent pair
        self._cached: tuple[tuple, tuple[np.ndarray, np.ndarray]] | None = None

    def apply(
        self, rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, D: np.ndarray, model: str
    ) -> tuple[np.ndarray, np.ndarray]:
        """(H, W, 3) uint8 colour and (H, W) float depth (m) as a pinhole camera with K would see them.

        Args:
            rgb, depth: the camera's images, depth aligned to colour (same distortion).
            K: (3, 3) intrinsics; D: distortion coefficients; model: camera_info distortion_model.

        Returns:
            The same arrays when D is all zero (or empty), else undistorted copies.

        Raises:
            InvalidImageError: non-zero D with a model not in :data:`MODELS`, or too few coefficients.
        """
        D = np.asarray(D, dtype=np.float64).reshape(-1)
        if D.size == 0 or not np.any(D):
            return rgb, depth
        if model not in MODELS:
            raise InvalidImageError(
                f"camera_info distortion model {model!r} with non-zero D {D.tolist()} is not supported; "
                f"valid: {', '.join(MODELS)} (or D all zero)"
            )
        n = MODELS[model]
        if D.size < n:
            raise InvalidImageError(
                f"camera_info distortion model {model!r} needs {n} coefficients; D has {D.size}"
            )
        height, width = depth.shape[:2]
        key = (model, tuple(D[:n]), tuple(np.asarray(K, dtype=np.float64).ravel()), width, height)
        cached = self._cached
        if cached is None or cached[0] != key:
            cached = (key, _maps(np.asarray(K, dtype=np.float64), D[:n], model, (width, height)))
            self._cached = cached
        map_u, map_v = cached[1]
        colour = cv2.remap(rgb, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        metric = cv2.remap(
            np.ascontiguousarray(depth, dtype=np.float32),
            map_u,
            map_v,
            cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0.0,
        )
        return colour, metric


def _maps(K: np.ndarray, D: np.ndarray, model: str, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) float32 source u and v of every pinhole pixel (new camera matrix = K)."""
    if model == "equidistant":
        return cv2.fisheye.initUndistortRectifyMap(K, D, np.eye(3), K, size, cv2.CV_32FC1)
    return cv2.initUndistortRectifyMap(K, D, np.eye(3), K, size, cv2.CV_32FC1)
