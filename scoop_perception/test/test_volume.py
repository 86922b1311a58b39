"""Volume at the measuring pose: synthetic scoops of known contents, calibration, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from scoop_description.transforms import matrix_from_pose
from scoop_perception import cell
from scoop_perception.errors import InvalidDepthError, InvalidInputError
from scoop_perception.synthetic_scene import SyntheticScoop, render
from scoop_perception.volume import EmptyScoopReference, ScoopOpening, measure_volume

K = cell.K_cell()
T_CAMERA = cell.T_tray_camera_cell()
T_MEASURE = cell.T_tray_measure_cell()


@pytest.fixture(scope="module")
def reference() -> EmptyScoopReference:
    _, depth = render(SyntheticScoop().cloud(T_MEASURE), floor_z=0.05)
    return EmptyScoopReference.from_frames([depth], K, T_CAMERA, T_MEASURE, ScoopOpening())


@pytest.mark.parametrize(
    ("layer", "mound"), [(0.005, 0.0), (0.01, 0.0), (0.025, 0.0), (0.005, 0.03), (0.02, 0.015), (0.03, 0.02)]
)
def test_known_contents_measured_within_five_percent(reference, layer: float, mound: float) -> None:
    scoop = SyntheticScoop(layer=layer, mound=mound)
    _, depth = render(scoop.cloud(T_MEASURE), floor_z=0.05)
    result = measure_volume(depth, K, T_CAMERA, reference)
    assert result.volume == pytest.approx(scoop.volume, rel=0.05)
    assert result.valid_pixels > 1000


def test_empty_scoop_measures_nothing(reference) -> None:
    _, depth = render(SyntheticScoop().cloud(T_MEASURE), floor_z=0.05)
    noisy = depth + np.random.default_rng(0).normal(0, 0.0005, depth.shape).astype(np.float32)
    assert measure_volume(noisy, K, T_CAMERA, reference).volume < 2e-6  # < 2 cm^3 of noise


def test_occlusion_by_the_walls_limits_accuracy_for_mounds_at_the_cell_pose(reference) -> None:
    """A mound falling to zero at the walls is partly hidden by the camera-side walls at the
    cell's off-axis measuring pose; the hidden band takes the nearest visible height, so
    such shapes read high (documented limit), far less so right under the camera."""
    scoop = SyntheticScoop(mound=0.02)
    _, depth = render(scoop.cloud(T_MEASURE), floor_z=0.05)
    assert measure_volume(depth, K, T_CAMERA, reference).volume == pytest.approx(scoop.volume, rel=0.10)
    T_overhead = matrix_from_pose((0.0, 0.0, 0.40, 0.0, 0.0, 0.0))
    _, empty = render(SyntheticScoop().cloud(T_overhead), floor_z=0.05)
    ref_overhead = EmptyScoopReference.from_frames([empty], K, T_CAMERA, T_overhead)
    _, depth = render(scoop.cloud(T_overhead), floor_z=0.05)
    assert measure_volume(depth, K, T_CAMERA, ref_overhead).volume == pytest.approx(scoop.volume, rel=0.05)


def test_calibration_averages_frames_and_holes_are_tolerated(reference) -> None:
    rng = np.random.default_rng(1)
    _, depth = render(SyntheticScoop().cloud(T_MEASURE), floor_z=0.05)
    frames = [depth + rng.normal(0, 0.001, depth.shape).astype(np.float32) for _ in range(4)]
    averaged = EmptyScoopReference.from_frames(frames, K, T_CAMERA, T_MEASURE)
    assert averaged.frames == 4 and averaged.valid_pixels == pytest.approx(
        4 * reference.valid_pixels, rel=0.01
    )
    scoop = SyntheticScoop(layer=0.015)
    _, full = render(scoop.cloud(T_MEASURE), floor_z=0.05)
    full[rng.random(full.shape) < 0.1] = np.nan  # 10 % dropouts
    assert measure_volume(full, K, T_CAMERA, averaged).volume == pytest.approx(scoop.volume, rel=0.05)


def test_no_scoop_in_view_is_an_error(reference) -> None:
    _, depth = render(SyntheticScoop().cloud(matrix_from_pose((-0.3, 0.2, 0.4, 0, 0, 0))), floor_z=0.05)
    with pytest.raises(InvalidDepthError, match="scoop opening"):
        measure_volume(depth, K, T_CAMERA, reference)
    with pytest.raises(InvalidDepthError):
        measure_volume(np.zeros_like(depth), K, T_CAMERA, reference)
    with pytest.raises(InvalidInputError, match="at least one depth image"):
        EmptyScoopReference.from_frames([], K, T_CAMERA, T_MEASURE)
    with pytest.raises(InvalidInputError, match="z_min"):
        ScoopOpening(z_min=0.2, z_max=0.1)
