"""Yaw-aligned RGB-D patches: rotation equivalence, layout, depth reference, bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from scoop_perception.errors import InvalidDepthError, InvalidImageError, InvalidInputError, OutsideError
from scoop_perception.patches import (
    PatchSpec,
    extract_packed_patches,
    extract_patches,
    pack_patches,
    patch_sample_points,
    start_depth,
    unpack_patches,
)

H, W = 480, 640


def _smooth_scene() -> tuple[np.ndarray, np.ndarray]:
    """An asymmetric, smooth RGB pattern and a depth of a tilted plane with a bump."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    r = 127.5 + 120 * np.sin(u / 23.0 + 0.3) * np.cos(v / 31.0)
    g = 127.5 + 120 * np.sin((u + 2 * v) / 41.0)
    b = 127.5 + 120 * np.cos((3 * u - v) / 53.0 + 1.0)
    rgb = np.clip(np.stack([r, g, b], axis=-1), 0, 255).astype(np.uint8)
    depth = (
        0.85
        - 0.0002 * (u - 320)
        + 0.0001 * (v - 240)
        - 0.03 * np.exp(-((u - 350) ** 2 + (v - 200) ** 2) / 800.0)
    )
    return rgb, depth.astype(np.float32)


def _rotate_about(image: np.ndarray, centre: tuple[float, float], theta: float) -> np.ndarray:
    """The image rotated by -theta about centre: output p samples input centre + R(theta)(p - centre)."""
    c, s = np.cos(theta), np.sin(theta)
    rotation = np.array([[c, -s], [s, c]])
    offset = np.asarray(centre) - rotation @ np.asarray(centre)
    M = np.column_stack([rotation, offset])
    return cv2.warpAffine(
        image,
        M,
        (image.shape[1], image.shape[0]),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE,
    )


@pytest.mark.parametrize("theta_deg", [45, 90, 135, 180, -45, -90, 30])
def test_patch_at_yaw_equals_yaw_zero_patch_of_counter_rotated_image(theta_deg: float) -> None:
    rgb, depth = _smooth_scene()
    start = (330.0, 215.0)
    theta = np.radians(theta_deg)
    patch = extract_patches(rgb, depth, [start], [theta])[0]
    rotated_rgb = _rotate_about(rgb, start, theta)
    rotated_depth = _rotate_about(depth, start, theta)
    reference = extract_patches(rotated_rgb, rotated_depth, [start], [0.0])[0]
    # Two bilinear resamplings against one: agreement up to interpolation error.
    assert np.max(np.abs(patch[:3] - reference[:3])) < 0.04
    assert np.max(np.abs(patch[3] - reference[3])) < 5e-4
    # Control: the opposite rotation gives a clearly different patch, so the check has teeth.
    wrong = extract_patches(_rotate_about(rgb, start, -theta), rotated_depth, [start], [0.0])[0]
    if theta_deg not in (180,):
        assert np.max(np.abs(patch[:3] - wrong[:3])) > 0.2


def test_yaw_zero_patch_is_a_crop_with_the_drag_direction_along_columns() -> None:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    depth = np.full((H, W), 0.8, np.float32)
    spec = PatchSpec(extent_px=32, width_px=32, back_px=8, out_px=32)
    u0, v0 = 200, 100  # the start; pixel centres then fall exactly on source pixels
    patch = extract_patches(rgb, depth, [(u0 + 0.5, v0 + 0.5)], [0.0], spec)[0]
    crop = rgb[v0 - 16 + 1 : v0 + 16 + 1, u0 - 8 + 1 : u0 + 24 + 1].astype(np.float32) / 255
    assert np.allclose(patch[:3].transpose(1, 2, 0), crop, atol=1e-5)
    # Yaw +90 deg (drag along +v): the patch's columns walk down the image.
    points = patch_sample_points(np.array([[u0, v0]]), np.array([np.pi / 2]), spec)[0]
    assert np.all(np.diff(points[:, :, 1], axis=1) > 0) and np.allclose(
        np.diff(points[:, :, 0], axis=1), 0, atol=1e-4
    )
    # The start lies between the two centre rows, back_px behind column 0's far edge.
    assert np.allclose(points[15:17, :, 0].mean(axis=0), u0, atol=1e-4)
    assert points[16, 0, 1] == pytest.approx(v0 - 8 + 0.5, abs=1e-4)


def test_depth_channel_is_height_above_the_start_surface() -> None:
    rgb = np.zeros((H, W, 3), np.uint8)
    depth = np.full((H, W), 0.80, np.float32)
    depth[:, 330:] = 0.77  # a 3 cm step up ahead of the start
    patch = extract_patches(
        rgb, depth, [(310.0, 240.0)], [0.0], PatchSpec(extent_px=64, back_px=8, out_px=64)
    )[0]
    assert np.allclose(patch[3, :, :20], 0.0, atol=1e-6)
    assert np.allclose(patch[3, :, 40:], 0.03, atol=1e-5)
    # The same step behind a start on the plateau reads as 3 cm below.
    patch_high = extract_patches(rgb, depth, [(360.0, 240.0)], [np.pi], PatchSpec(out_px=64))[0]
    assert np.allclose(patch_high[3, :, 50:], -0.03, atol=1e-5)


def test_invalid_depth_is_filled_from_neighbours_and_ignored_at_the_start() -> None:
    rgb, depth = _smooth_scene()
    holed = depth.copy()
    holed[212:218, 327:333] = 0.0  # a hole around the first start
    holed[300:305, :] = np.nan  # a stripe through the second patch
    xy, yaw = np.array([(330.0, 215.0), (100.0, 302.0)]), np.array([0.3, 1.0])
    clean = extract_patches(rgb, depth, xy, yaw)
    patched = extract_patches(rgb, holed, xy, yaw)
    assert np.all(np.isfinite(patched))
    # The start surface still comes from valid pixels of its window.
    assert start_depth(holed, xy[:1], PatchSpec(surface_window_px=9))[0] == pytest.approx(
        depth[215, 330], abs=1e-3
    )
    # Away from the holes the depth channel is unchanged up to the start-surface shift.
    points = patch_sample_points(xy, yaw, PatchSpec())
    far = np.ones(points.shape[:3], bool)
    far[0] &= np.hypot(points[0, ..., 0] - 329.5, points[0, ..., 1] - 214.5) > 6
    far[1] &= np.abs(points[1, ..., 1] - 302.0) > 4
    for i in range(2):
        shift = (clean[i, 3] - patched[i, 3])[far[i]]
        assert np.ptp(shift) < 1e-5 and np.max(np.abs(shift)) < 3e-3
    # Inside the holes the nearest valid depth stands in: within the bump's local relief.
    assert np.max(np.abs(clean[:, 3] - patched[:, 3])) < 0.01
    with pytest.raises(InvalidDepthError, match="valid"):
        extract_patches(rgb, np.zeros_like(depth), [(330.0, 215.0)], [0.0])


def test_bad_input_raises_specific_errors() -> None:
    rgb, depth = _smooth_scene()
    with pytest.raises(InvalidImageError, match="same size"):
        extract_patches(rgb, depth[:-1], [(1.0, 1.0)], [0.0])
    with pytest.raises(InvalidImageError, match="uint8"):
        extract_patches(rgb.astype(np.float32), depth, [(1.0, 1.0)], [0.0])
    with pytest.raises(InvalidImageError, match="float"):
        extract_patches(rgb, (depth * 1000).astype(np.uint16), [(1.0, 1.0)], [0.0])
    with pytest.raises(OutsideError, match="outside the 640x480 image"):
        extract_patches(rgb, depth, [(1.0, 1.0), (700.0, 10.0)], [0.0, 0.0])
    with pytest.raises(InvalidInputError, match="finite"):
        extract_patches(rgb, depth, [(np.nan, 1.0)], [0.0])
    with pytest.raises(InvalidInputError, match="rows"):
        extract_patches(rgb, depth, [(1.0, 1.0)], [0.0, 1.0])
    with pytest.raises(InvalidInputError, match="back_px"):
        PatchSpec(back_px=100.0)


def test_many_patches_match_one_by_one_and_handle_remap_limits() -> None:
    rgb, depth = _smooth_scene()
    rng = np.random.default_rng(4)
    xy = rng.uniform((40, 40), (600, 440), (50, 2))
    yaw = rng.choice(np.radians(np.arange(8) * 45.0), 50)
    batch = extract_patches(rgb, depth, xy, yaw)
    assert batch.shape == (50, 4, 32, 32) and batch.dtype == np.float32
    for i in (0, 17, 49):
        assert np.array_equal(batch[i], extract_patches(rgb, depth, xy[i : i + 1], yaw[i : i + 1])[0])
    # More patches than one remap map may hold (OpenCV caps map sides at 32767).
    many = rng.uniform((40, 40), (600, 440), (33000, 2))
    tiny = PatchSpec(extent_px=4, width_px=4, back_px=1, out_px=2)
    out = extract_patches(rgb, depth, many, np.zeros(33000), tiny)
    assert out.shape == (33000, 4, 2, 2)
    assert np.array_equal(out[-1], extract_patches(rgb, depth, many[-1:], [0.0], tiny)[0])
    assert extract_patches(rgb, depth, np.zeros((0, 2)), np.zeros(0)).shape == (0, 4, 32, 32)


def test_packed_patches_are_the_float32_patches_bit_for_bit_and_packing_refuses_other_colour() -> None:
    rng = np.random.default_rng(4)
    rgb = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    depth = rng.uniform(0.85, 0.9, (120, 160)).astype(np.float32)
    depth[10:20, 30:50] = 0.0  # holes are filled the same way in both forms
    xy = np.column_stack([rng.uniform(20, 140, 50), rng.uniform(20, 100, 50)])
    yaw = rng.uniform(-np.pi, np.pi, 50)
    patches = extract_patches(rgb, depth, xy, yaw)
    colour, rel = extract_packed_patches(rgb, depth, xy, yaw)
    assert colour.dtype == np.uint8 and colour.shape == (50, 3, 32, 32) and rel.shape == (50, 1, 32, 32)
    assert np.array_equal(unpack_patches(colour, rel).view(np.uint32), patches.view(np.uint32))
    again = pack_patches(patches)
    assert np.array_equal(again[0], colour) and np.array_equal(again[1], rel)
    off_levels = patches.copy()
    off_levels[0, 0, 0, 0] += 0.4 / 255.0  # not an extracted patch: packing would change it
    with pytest.raises(InvalidInputError, match="1/255 levels"):
        pack_patches(off_levels)
    with pytest.raises(InvalidInputError, match="depth must be"):
        unpack_patches(colour, rel[:-1])


def test_the_reference_camera_is_the_cells_and_gets_the_spec_unchanged() -> None:
    from scoop_perception import cell
    from scoop_perception.patches import REFERENCE_DISTANCE_M, REFERENCE_FX_PX

    assert REFERENCE_FX_PX == cell.K_cell()[0, 0]
    assert REFERENCE_DISTANCE_M == cell.T_tray_camera_cell()[2, 3]
    spec = PatchSpec()
    assert spec.for_camera(REFERENCE_FX_PX, REFERENCE_DISTANCE_M) is spec  # the databases' patches
    wide = spec.for_camera(2 * REFERENCE_FX_PX, REFERENCE_DISTANCE_M)
    assert (wide.extent_px, wide.width_px, wide.back_px, wide.out_px) == (128.0, 128.0, 16.0, 32)
    assert wide.surface_window_px % 2 == 1 and wide.surface_window_px > spec.surface_window_px
    far = spec.for_camera(REFERENCE_FX_PX, 2 * REFERENCE_DISTANCE_M)
    assert far.extent_px == 32.0  # twice as far: half the pixels for the same tray area
    with pytest.raises(InvalidInputError, match="must be > 0"):
        spec.for_camera(0.0, 0.9)


def test_patches_cover_the_same_tray_area_at_two_camera_resolutions() -> None:
    from scoop_perception import cell
    from scoop_perception.observation import Observation
    from scoop_perception.patch_service import PatchExtractor
    from scoop_perception.synthetic_scene import heightfield_points, render
    from scoop_perception.tray_geometry import GridSpec

    grid = GridSpec(-0.45, 0.45, -0.3, 0.3, 0.0008)  # finer than a pixel of either camera
    x, y = grid.cell_centres()
    heights = 0.05 + 0.02 * np.sin(2 * np.pi * x / 0.15) * np.cos(2 * np.pi * y / 0.1)
    colours = np.stack(
        [120 + 80 * np.sin(2 * np.pi * x / 0.08), 120 + 80 * np.cos(2 * np.pi * y / 0.06), 120 + 0 * x], -1
    ).astype(np.uint8)
    cloud = heightfield_points(heights, grid, np.eye(4), colours)
    K1 = cell.K_cell()
    K2 = K1.copy()
    K2[:2] *= 2.0  # the same lens at twice the resolution
    views = {}
    for name, K, (w, h) in (("640", K1, (640, 480)), ("1280", K2, (1280, 960))):
        rgb, depth = render(cloud, K=K, width=w, height=h, floor_z=0.0)
        views[name] = Observation(name, 0.0, "cam", rgb, depth, K, cell.T_tray_camera_cell())
    rng = np.random.default_rng(1)
    xs, ys, yaws = rng.uniform(-0.3, 0.3, 40), rng.uniform(-0.18, 0.18, 40), rng.uniform(-np.pi, np.pi, 40)
    scaled = PatchExtractor(scale_to_camera=True)  # as /scoop_patches extracts them
    low = scaled.extract(views["640"], xs, ys, yaws).patches
    high = scaled.extract(views["1280"], xs, ys, yaws).patches
    unscaled = PatchExtractor().extract(views["1280"], xs, ys, yaws).patches
    same = np.abs(high - low).mean(axis=(0, 2, 3))  # per channel
    other = np.abs(unscaled - low).mean(axis=(0, 2, 3))
    assert np.all(same[:3] < 0.02) and same[3] < 0.001, same  # colour levels, depth m
    varying = [0, 1, 3]  # red, green and depth vary over the tray (blue is constant)
    assert np.all(same[varying] < 0.25 * other[varying]), (same, other)  # fixed px: half the area
