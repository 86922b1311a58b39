"""Every package reads the work cell and the UR5e model from scoop_description, the one source.

cell.yaml is what the nodes get as parameters; the pure cores (used without ROS by the
simulator's data collection, the dataset loader, the planner's tests) read the same file
through scoop_description's loader. If a package carried its own copy, simulated data and
deployment could disagree silently.
"""

from __future__ import annotations

import pathlib
import re

import numpy as np
import yaml

from scoop_description import CELL, UR5E, load_cell, load_ur5e

ROOT = pathlib.Path(__file__).resolve().parents[1]
CELL_YAML = ROOT / "scoop_description" / "config" / "cell.yaml"
PARAMS = yaml.safe_load(CELL_YAML.read_text())["/**"]["ros__parameters"]


def test_the_installed_description_is_the_source_file():
    assert load_cell(CELL_YAML) == CELL
    assert load_ur5e(ROOT / "scoop_description" / "config" / "ur5e.yaml") == UR5E
    assert CELL.tray_size == tuple(PARAMS["tray.size"])
    assert CELL.T_flange_tip == tuple(PARAMS["cell.T_flange_tip"])


def test_simulator_uses_the_description():
    from scoop_sim import robot
    from scoop_sim.cell import CELL as sim

    assert sim is CELL
    assert (robot.UR5E_A, robot.UR5E_D, robot.UR5E_ALPHA) == (UR5E.dh_a, UR5E.dh_d, UR5E.dh_alpha)
    assert robot.JOINT_NAMES == UR5E.joint_names
    assert robot.JOINT_LIMITS == tuple(zip(UR5E.joint_lower, UR5E.joint_upper, strict=True))


def test_perception_defaults_are_the_description():
    from scoop_perception import cell

    assert cell.TRAY_SIZE == CELL.tray_size
    assert cell.T_TRAY_CAMERA_POSE == CELL.T_tray_camera
    assert cell.T_TRAY_MEASURE_POSE == CELL.T_tray_measure
    assert cell.SCOOP_WIDTH == CELL.scoop_width
    assert (cell.CAMERA_WIDTH, cell.CAMERA_HEIGHT) == (CELL.camera_width, CELL.camera_height)
    np.testing.assert_array_equal(cell.K_cell(), CELL.intrinsics())


def test_planner_defaults_are_the_description():
    from scoop_planner import ur5e_kinematics as kin
    from scoop_planner.action_grid import SCOOP_WIDTH
    from scoop_planner.cell_geometry import DEFAULT_POSES, DEFAULT_SCOOP_WIDTH, DEFAULT_TRAY_SIZE

    assert DEFAULT_POSES == {
        "T_tray_base": list(CELL.T_tray_base),
        "T_flange_tip": list(CELL.T_flange_tip),
        "T_tray_measure": list(CELL.T_tray_measure),
    }
    assert DEFAULT_TRAY_SIZE == CELL.tray_size
    assert DEFAULT_SCOOP_WIDTH == SCOOP_WIDTH == CELL.scoop_width
    assert (kin.DH_A, kin.DH_D, kin.DH_ALPHA) == (UR5E.dh_a, UR5E.dh_d, UR5E.dh_alpha)
    assert (kin.DEFAULT_LOWER, kin.DEFAULT_UPPER, kin.JOINT_NAMES) == (
        UR5E.joint_lower,
        UR5E.joint_upper,
        UR5E.joint_names,
    )


def test_the_dh_numbers_appear_in_one_source_file():
    """The UR5e's DH lengths (d1, a2, a3, d4, d5, d6) are written only in ur5e.yaml."""
    numbers = [f"{v:g}" for v in (UR5E.dh_d[0], UR5E.dh_a[1], UR5E.dh_a[2], *UR5E.dh_d[3:])]
    pattern = re.compile(r"(?<![\d.])-?(" + "|".join(re.escape(n.lstrip("-")) for n in numbers) + r")(?!\d)")
    found = set()
    for path in ROOT.glob("scoop_*/**/*"):
        if path.suffix not in {".py", ".yaml", ".xml", ".urdf", ".xacro", ".json"} or not path.is_file():
            continue
        if {"build", "install", "log", "results", "models"} & set(path.relative_to(ROOT).parts):
            continue
        if pattern.search(path.read_text(errors="replace")):
            found.add(str(path.relative_to(ROOT)))
    assert found == {"scoop_description/config/ur5e.yaml"}


def test_pose_conventions_agree_across_packages():
    """The three pose-vector -> matrix conversions read [x, y, z, roll, pitch, yaw] alike."""
    from scoop_perception.poses import pose_to_matrix as perception_pose
    from scoop_planner.rigid_transforms import matrix_from_pose as planner_pose
    from scoop_sim.cell import pose_to_matrix as sim_pose

    rng = np.random.default_rng(0)
    for _ in range(20):
        pose = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-np.pi, np.pi, 3)])
        T = sim_pose(pose)
        assert np.allclose(perception_pose(pose), T)
        assert np.allclose(planner_pose(pose), T)
