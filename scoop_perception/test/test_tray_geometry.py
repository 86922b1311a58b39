"""Pixel <-> tray mapping, image yaw, height maps and hole filling."""

from __future__ import annotations

import numpy as np
import pytest

from scoop_description.transforms import (
    matrix_from_pose,
)
from scoop_perception import cell
from scoop_perception.errors import InvalidDepthError, InvalidImageError, InvalidInputError
from scoop_perception.tray_geometry import (
    GridSpec,
    fill_nearest,
    height_map,
    inside_tray,
    pixel_to_tray,
    surface_height,
    tray_to_pixel,
    yaw_tray_to_image,
)

K = cell.K_cell()
T_CELL = cell.T_tray_camera_cell()
# An oblique camera: 0.25 m off to the side, tilted by 17 degrees, yawed, looking near the centre.
T_OBLIQUE = matrix_from_pose((0.0, -0.25, 0.8, np.pi + 0.3, 0.0, 0.4))


def _plane_depth(T_tray_camera: np.ndarray, normal_offset: tuple[float, float, float]) -> np.ndarray:
    """Depth image of the plane z = a x + b y + c (tray frame) by exact ray intersection."""
    a, b, c = normal_offset
    v, u = np.mgrid[0 : cell.CAMERA_HEIGHT, 0 : cell.CAMERA_WIDTH].astype(np.float64)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
    R, t = T_tray_camera[:3, :3], T_tray_camera[:3, 3]
    direction = rays @ R.T  # tray-frame ray per unit optical depth
    normal = np.array([-a, -b, 1.0])
    depth = (c - normal @ t) / (direction @ normal)
    return depth.astype(np.float32)


@pytest.mark.parametrize("T", [T_CELL, T_OBLIQUE], ids=["overhead", "oblique"])
def test_pixel_tray_round_trip_within_a_millimetre(T: np.ndarray) -> None:
    rng = np.random.default_rng(1)
    xyz = np.column_stack(
        [rng.uniform(-0.4, 0.4, 500), rng.uniform(-0.28, 0.28, 500), rng.uniform(0.0, 0.2, 500)]
    )
    uv, depth = tray_to_pixel(xyz, K, T)
    assert np.all(depth > 0)
    back = pixel_to_tray(uv, depth, K, T)
    assert np.max(np.linalg.norm(back - xyz, axis=1)) < 1e-3
    # And from pixels: integer pixels with a depth, projected back to the same pixels.
    uv_pixels = np.column_stack([rng.integers(0, 640, 200), rng.integers(0, 480, 200)]).astype(float)
    depths = rng.uniform(0.6, 0.9, 200)
    uv_again, depth_again = tray_to_pixel(pixel_to_tray(uv_pixels, depths, K, T), K, T)
    assert np.allclose(uv_again, uv_pixels, atol=1e-6)
    assert np.allclose(depth_again, depths, atol=1e-9)


def test_overhead_camera_sees_tray_centre_at_image_centre_and_x_along_u() -> None:
    uv, depth = tray_to_pixel([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]], K, T_CELL)
    assert np.allclose(uv[0], (319.5, 239.5)) and depth[0] == pytest.approx(0.9)
    assert uv[1, 0] > uv[0, 0] and uv[1, 1] == pytest.approx(uv[0, 1])  # tray +x -> image +u
    assert uv[2, 1] < uv[0, 1]  # tray +y -> image -v


def test_points_behind_the_camera_have_no_pixel() -> None:
    uv, depth = tray_to_pixel([[0.0, 0.0, 1.5]], K, T_CELL)
    assert depth[0] < 0 and np.all(np.isnan(uv))


def test_image_yaw_is_minus_tray_yaw_for_the_overhead_camera() -> None:
    yaw = np.linspace(-3, 3, 13)
    assert np.allclose(np.angle(np.exp(1j * (yaw_tray_to_image(yaw, T_CELL) + yaw))), 0.0, atol=1e-12)


def test_image_yaw_follows_the_projection_for_an_oblique_camera() -> None:
    rng = np.random.default_rng(2)
    xyz = np.column_stack([rng.uniform(-0.3, 0.3, 50), rng.uniform(-0.2, 0.2, 50), np.zeros(50)])
    yaw = rng.uniform(-np.pi, np.pi, 50)
    image_yaw = yaw_tray_to_image(yaw, T_OBLIQUE, K, xyz)
    ahead = xyz + 0.05 * np.column_stack([np.cos(yaw), np.sin(yaw), np.zeros(50)])
    uv0, _ = tray_to_pixel(xyz, K, T_OBLIQUE)
    uv1, _ = tray_to_pixel(ahead, K, T_OBLIQUE)
    expected = np.arctan2(uv1[:, 1] - uv0[:, 1], uv1[:, 0] - uv0[:, 0])
    # A 5 cm step bends slightly under perspective; the local direction agrees to ~1 degree.
    assert np.max(np.abs(np.angle(np.exp(1j * (image_yaw - expected))))) < np.radians(1.5)


def test_tilted_plane_gives_its_height_map() -> None:
    plane = (np.tan(np.radians(20.0)), -0.15, 0.08)
    depth = _plane_depth(T_CELL, plane)
    grid = GridSpec(-0.4, 0.4, -0.25, 0.25, 0.01)
    hm = height_map(depth, K, T_CELL, grid)
    x, y = grid.cell_centres()
    expected = plane[0] * x + plane[1] * y + plane[2]
    assert hm.heights.shape == (50, 80) and hm.observed.all()
    assert np.max(np.abs(hm.heights - expected)) < 1e-3
    # surface_height interpolates the map: on a plane, between cell centres too.
    xs, ys = np.array([0.013, -0.2, 0.33]), np.array([0.021, 0.1, -0.17])
    assert np.allclose(surface_height(hm, xs, ys), plane[0] * xs + plane[1] * ys + plane[2], atol=1e-3)


def test_oblique_camera_height_map_of_a_tilted_plane() -> None:
    plane = (-0.2, 0.3, 0.05)
    depth = _plane_depth(T_OBLIQUE, plane)
    grid = GridSpec(-0.1, 0.1, -0.1, 0.1, 0.01)
    hm = height_map(depth, K, T_OBLIQUE, grid)
    x, y = grid.cell_centres()
    expected = plane[0] * x + plane[1] * y + plane[2]
    assert hm.observed.all()
    assert np.max(np.abs(hm.heights - expected)) < 1e-3


def test_height_map_ignores_invalid_depth_and_fills_unseen_cells() -> None:
    depth = _plane_depth(T_CELL, (0.0, 0.0, 0.05))
    depth[200:280, 280:360] = 0.0
    depth[0:50, :] = np.nan
    hm = height_map(depth, K, T_CELL, GridSpec(resolution=0.01))
    assert not hm.observed.all()
    assert np.allclose(hm.heights, 0.05, atol=1e-4)
    with pytest.raises(InvalidDepthError, match="no valid depth"):
        height_map(np.zeros_like(depth), K, T_CELL)


def test_fill_nearest_takes_the_nearest_valid_value() -> None:
    rng = np.random.default_rng(3)
    values = rng.normal(size=(30, 40))
    valid = rng.random((30, 40)) < 0.2
    filled = fill_nearest(values, valid)
    vy, vx = np.nonzero(valid)
    for y, x in [(0, 0), (15, 20), (29, 39), (7, 33)]:
        distances = np.hypot(vy - y, vx - x)
        nearest = distances == distances.min()
        assert filled[y, x] in set(values[vy[nearest], vx[nearest]])
    assert np.array_equal(filled[valid], values[valid])


def test_bad_intrinsics_and_transforms_are_rejected_with_a_sentence() -> None:
    with pytest.raises(InvalidImageError, match="fx, fy > 0"):
        tray_to_pixel([0, 0, 0], np.diag([0.0, 1.0, 1.0]), T_CELL)
    with pytest.raises(InvalidInputError, match="rigid transform"):
        tray_to_pixel([0, 0, 0], K, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(InvalidInputError, match=r"\(N, 3\)"):
        tray_to_pixel(np.zeros((4, 2)), K, T_CELL)


def test_inside_tray() -> None:
    xy = np.array([[0.0, 0.0], [0.45, 0.3], [0.46, 0.0], [0.0, -0.31]])
    assert inside_tray(xy).tolist() == [True, True, False, False]
    assert inside_tray(xy, margin=0.01).tolist() == [True, False, False, False]


def test_the_cell_camera_looks_straight_down() -> None:
    assert np.allclose(T_CELL[:3, 2], (0.0, 0.0, -1.0))  # optical z = -tray z


def test_yaw_with_intrinsics_only_scales_by_the_focal_lengths():
    """K without start points: the rotation-only mapping, stretched by fx and fy."""
    from scoop_perception import cell
    from scoop_perception.tray_geometry import yaw_tray_to_image

    yaw = np.linspace(-np.pi, np.pi, 9)
    T = cell.T_tray_camera_cell()
    K = cell.K_cell()
    np.testing.assert_allclose(
        np.cos(yaw_tray_to_image(yaw, T, K)), np.cos(yaw_tray_to_image(yaw, T)), atol=1e-12
    )
    K_stretched = K.copy()
    K_stretched[1, 1] *= 2.0  # fy = 2 fx: a 45 deg tray direction looks steeper in the image
    got = yaw_tray_to_image(np.array([np.pi / 4]), T, K_stretched)
    np.testing.assert_allclose(np.tan(got), [-2.0], rtol=1e-9)
