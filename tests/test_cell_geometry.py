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
    from scoop_sim import robot, sim

    assert sim.CELL is CELL and robot.CELL is CELL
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


# Files generated from the one source and kept equal to their generator's output by a test
# (scoop_description/test/test_urdf.py): outputs of it, not second sources.
GENERATED = {"scoop_description/urdf/scoop_cell.urdf"}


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
        if str(path.relative_to(ROOT)) in GENERATED:
            continue
        if pattern.search(path.read_text(errors="replace")):
            found.add(str(path.relative_to(ROOT)))
    assert found == {"scoop_description/config/ur5e.yaml"}


def test_pose_conversions_are_written_once():
    """Pose vectors and quaternions become matrices in scoop_description.transforms only: no other
    source file converts [x, y, z, roll, pitch, yaw] ("xyz" Euler angles) or quaternions itself."""
    pattern = re.compile(r"""from_euler\(\s*["']xyz|as_euler\(|from_quat\(|as_quat\(""")
    found = set()
    for path in [*ROOT.glob("scoop_*/**/*.py"), *ROOT.glob("tests/*.py")]:
        if {"build", "install", "log"} & set(path.relative_to(ROOT).parts) or path.name == pathlib.Path(
            __file__
        ).name:
            continue
        if pattern.search(path.read_text()):
            found.add(str(path.relative_to(ROOT)))
    assert found == {"scoop_description/scoop_description/transforms.py"}


def test_pose_conventions_round_trip():
    """[x, y, z, roll, pitch, yaw] is fixed-axis XYZ (R = Rz Ry Rx); pose7 and pose vectors round-trip."""
    from scoop_description.transforms import (
        matrix_from_pose,
        matrix_from_pose7,
        pose7_from_matrix,
        pose_from_matrix,
        rot_x,
        rot_y,
        rot_z,
    )

    rng = np.random.default_rng(0)
    for _ in range(20):
        pose = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-np.pi / 2 + 0.1, np.pi / 2 - 0.1, 3)])
        T = matrix_from_pose(pose)
        assert np.allclose(T[:3, :3], rot_z(pose[5]) @ rot_y(pose[4]) @ rot_x(pose[3]))
        assert np.allclose(pose_from_matrix(T), pose)
        assert np.allclose(matrix_from_pose7(pose7_from_matrix(T)), T)
