"""scoop_description's loader: what it reads, and how a broken file is reported."""

from __future__ import annotations

import math

import pytest

from scoop_description import CELL, UR5E, DescriptionError, config_path, load_cell, load_ur5e


def test_the_installed_files_load():
    assert config_path("cell.yaml").is_file()
    assert len(CELL.tray_size) == 3 and all(v > 0 for v in CELL.tray_size)
    assert len(UR5E.joint_names) == len(UR5E.dh_a) == 6
    assert all(lo < hi for lo, hi in zip(UR5E.joint_lower, UR5E.joint_upper, strict=True))


def test_intrinsics_scale_with_the_image():
    K = CELL.intrinsics()
    assert K[0, 0] == CELL.camera_fx and K[1, 2] == CELL.camera_cy
    half = CELL.intrinsics(CELL.camera_width // 2, CELL.camera_height // 2)
    assert half[0, 0] == pytest.approx(CELL.camera_fx / 2)
    # pixel centres: the image centre stays the image centre
    assert half[0, 2] == pytest.approx((CELL.camera_cx + 0.5) / 2 - 0.5)


def test_a_missing_parameter_is_named(tmp_path):
    text = config_path("cell.yaml").read_text().replace("scoop.width", "scoop.breadth")
    (tmp_path / "cell.yaml").write_text(text)
    with pytest.raises(DescriptionError, match=r"scoop\.width is missing"):
        load_cell(tmp_path / "cell.yaml")


def test_a_malformed_pose_is_named(tmp_path):
    text = config_path("cell.yaml").read_text().replace("cell.T_tray_base: [0.0,", "cell.T_tray_base: [.nan,")
    (tmp_path / "cell.yaml").write_text(text)
    with pytest.raises(DescriptionError, match=r"cell\.T_tray_base must be 6 finite numbers"):
        load_cell(tmp_path / "cell.yaml")


def test_a_short_dh_table_is_refused(tmp_path):
    text = config_path("ur5e.yaml").read_text().replace("a: [0.0, ", "a: [")
    (tmp_path / "ur5e.yaml").write_text(text)
    with pytest.raises(DescriptionError, match=r"dh\.a must be 6 finite numbers"):
        load_ur5e(tmp_path / "ur5e.yaml")


def test_alpha_is_the_published_quarter_turns():
    assert UR5E.dh_alpha == (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
