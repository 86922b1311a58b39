"""The generated URDF is the workspace's chain: its FK equals the DH chain and the cell's frames."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from scoop_description.kinematics import fk_base_flange
from scoop_description.loader import CELL, UR5E
from scoop_description.tf_tree import static_transforms
from scoop_description.transforms import matrix_from_pose
from scoop_description.urdf import cell_urdf, link_transform, main, rpy_from_matrix, tool_joint_xml


def _fk(urdf: str, q: np.ndarray, target: str) -> np.ndarray:
    return link_transform(urdf, q, target)


def test_the_urdf_chain_is_the_dh_chain_to_tool0_and_scoop_tip():
    urdf = cell_urdf()
    rng = np.random.default_rng(0)
    T_flange_tip = matrix_from_pose(CELL.T_flange_tip)
    for q in rng.uniform(-math.pi, math.pi, (20, 6)):
        np.testing.assert_allclose(_fk(urdf, q, "tool0"), fk_base_flange(q), atol=1e-9)
        np.testing.assert_allclose(_fk(urdf, q, "scoop_tip"), fk_base_flange(q) @ T_flange_tip, atol=1e-9)
    root = ET.fromstring(urdf)
    assert root.find("link").get("name") == "base_link"
    revolute = [j for j in root.findall("joint") if j.get("type") == "revolute"]
    assert [j.get("name") for j in revolute] == list(UR5E.joint_names)
    assert [float(j.find("limit").get("lower")) for j in revolute] == pytest.approx(UR5E.joint_lower)


def test_the_cell_frames_are_cell_yamls():
    urdf = cell_urdf()
    static = {e.child: e.matrix for e in static_transforms(CELL)}
    np.testing.assert_allclose(_fk(urdf, np.zeros(6), "tray"), static["tray"], atol=1e-9)
    T_base_camera = static["tray"] @ static["camera_color_optical_frame"]
    np.testing.assert_allclose(_fk(urdf, np.zeros(6), "camera_color_optical_frame"), T_base_camera, atol=1e-9)


def test_rpy_round_trips_including_gimbal_lock():
    rng = np.random.default_rng(1)
    for rpy in [*rng.uniform(-3, 3, (20, 3)), (0.3, math.pi / 2, -0.7), (0.0, -math.pi / 2, 1.2)]:
        T = matrix_from_pose([0, 0, 0, *rpy])
        np.testing.assert_allclose(matrix_from_pose([0, 0, 0, *rpy_from_matrix(T)]), T, atol=1e-9)


def test_the_tool_joint_and_the_command(tmp_path, capsys):
    joint = ET.fromstring("<r>" + tool_joint_xml() + "</r>")
    assert (
        joint.find("joint/parent").get("link") == "tool0"
        and joint.find("joint/child").get("link") == "scoop_tip"
    )
    assert main(["--out", str(tmp_path / "cell.urdf")]) == 0
    assert ET.parse(tmp_path / "cell.urdf").getroot().get("name") == "scoop_cell"
    assert main(["--out", str(tmp_path / "missing" / "cell.urdf")]) == 2
    assert "cannot write" in capsys.readouterr().err


def test_the_committed_urdf_is_the_generated_one():
    from pathlib import Path

    committed = Path(__file__).resolve().parents[1] / "urdf" / "scoop_cell.urdf"
    assert committed.read_text() == cell_urdf(), (
        "stale urdf/scoop_cell.urdf: run python -m scoop_description.urdf --out scoop_description/urdf/scoop_cell.urdf"
    )
