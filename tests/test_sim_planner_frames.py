"""The simulator's UR5e and the planner's kinematics are the same robot in the same frames.

The planner plans ``scoop_tip`` poses in ``base_link`` with its analytic UR5e model; the
simulator executes them on its MuJoCo UR5e. If the two disagree (a different DH table, a
base_link that is not ur_description's, a scoop mounted differently, the base somewhere else
in the tray), every scoop lands somewhere else than planned and nothing fails loudly. So:

- for random joint configurations, the pose of the MuJoCo site ``scoop_tip`` relative to the
  MuJoCo body ``base_link`` equals ``UR5eKinematics(T_flange_tool=cell.T_flange_tip).fk(q)``
  within 1e-6 m and 1e-6 rad;
- the MuJoCo ``base_link`` sits at ``cell.T_tray_base`` in the simulator's world (the tray frame);
- both sides agree with numbers derived by hand from Universal Robots' published UR5e DH
  table and ur_description's ``base_link`` (the DH base turned by pi about z): at q = 0 the
  flange is at (0.8172, 0.2329, 0.0628) m, and in the upright configuration
  q = (0, -pi/2, 0, -pi/2, 0, 0) at (0, 0.2329, 1.0794) m, so a shared mistake cannot hide.
"""

from __future__ import annotations

import math
import pathlib

import mujoco
import numpy as np
import pytest
import yaml

from scoop_description.transforms import rotation_angle
from scoop_planner.cell_geometry import CellGeometry
from scoop_planner.ur5e_kinematics import DEFAULT_LOWER, DEFAULT_UPPER, JOINT_NAMES, UR5eKinematics

CELL_YAML = pathlib.Path(__file__).resolve().parents[1] / "scoop_description" / "config" / "cell.yaml"
PARAMS = yaml.safe_load(CELL_YAML.read_text())["/**"]["ros__parameters"]
TOL_M = 1e-6
TOL_RAD = 1e-6


@pytest.fixture(scope="module")
def cell() -> CellGeometry:
    return CellGeometry.from_pose_vectors(
        PARAMS["cell.T_tray_base"],
        PARAMS["cell.T_flange_tip"],
        PARAMS["cell.T_tray_measure"],
        PARAMS["tray.size"],
        PARAMS["scoop.width"],
    )


@pytest.fixture(scope="module")
def sim():
    from scoop_sim.sim import ScoopSim

    s = ScoopSim(width=64, height=48, seed=0)
    yield s
    s.close()


def _body_pose(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    i = model.body(name).id
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = data.xmat[i].reshape(3, 3), data.xpos[i]
    return T


def _site_pose(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    i = model.site(name).id
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = data.site_xmat[i].reshape(3, 3), data.site_xpos[i]
    return T


def _sim_poses(sim, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T_world_baselink, T_baselink_tool0, T_baselink_scoop_tip) (4, 4) of the MuJoCo model at q (6,)."""
    data = mujoco.MjData(sim.model)  # scratch: the simulator's own state stays untouched
    data.qpos[:6] = q
    mujoco.mj_kinematics(sim.model, data)
    T_w_base = _body_pose(sim.model, data, "base_link")
    T_base_w = np.linalg.inv(T_w_base)
    return (
        T_w_base,
        T_base_w @ _body_pose(sim.model, data, "tool0"),
        T_base_w @ _site_pose(sim.model, data, "scoop_tip"),
    )


def _assert_same_pose(T_a: np.ndarray, T_b: np.ndarray, what: str) -> None:
    dp = float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]))
    dr = rotation_angle(T_a[:3, :3], T_b[:3, :3])
    assert dp <= TOL_M and dr <= TOL_RAD, f"{what}: position differs by {dp:.3g} m, rotation by {dr:.3g} rad"


def test_sim_joints_are_the_planners(sim) -> None:
    model = sim.model
    names = tuple(model.joint(i).name for i in range(6))
    assert names == JOINT_NAMES == tuple(sim.joint_names)
    assert all(model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE for i in range(6))
    # the MJCF writes the limits with 6 significant digits (2 pi -> 6.28319)
    np.testing.assert_allclose(model.jnt_range[:6, 0], DEFAULT_LOWER, atol=1e-5)
    np.testing.assert_allclose(model.jnt_range[:6, 1], DEFAULT_UPPER, atol=1e-5)


def test_sim_base_link_sits_at_cell_T_tray_base(sim, cell) -> None:
    rng = np.random.default_rng(1)
    for q in [np.zeros(6), *rng.uniform(-math.pi, math.pi, (5, 6))]:
        T_w_base, _, _ = _sim_poses(sim, q)
        _assert_same_pose(T_w_base, cell.T_tray_base, f"MuJoCo base_link vs cell.T_tray_base at q={q}")
    _assert_same_pose(sim.T_tray_base, cell.T_tray_base, "ScoopSim.T_tray_base vs cell.T_tray_base")


def test_sim_scoop_tip_matches_planner_fk(sim, cell) -> None:
    planner_k = UR5eKinematics(T_flange_tool=cell.T_flange_tip)
    rng = np.random.default_rng(0)
    qs = np.vstack(
        [rng.uniform(DEFAULT_LOWER, DEFAULT_UPPER, (150, 6)), rng.uniform(-math.pi, math.pi, (50, 6))]
    )
    for q in qs:
        _, T_flange, T_tip = _sim_poses(sim, q)
        _assert_same_pose(T_flange, planner_k.fk_flange(q), f"tool0 at q={np.round(q, 4).tolist()}")
        _assert_same_pose(T_tip, planner_k.fk(q), f"scoop_tip at q={np.round(q, 4).tolist()}")
    # ScoopSim's own accessor (world = tray frame) agrees with cell.T_tray_base @ fk.
    q = qs[0]
    sim.data.qpos[:6] = q
    mujoco.mj_kinematics(sim.model, sim.data)
    _assert_same_pose(sim.tool_pose(), cell.T_tray_base @ planner_k.fk(q), "ScoopSim.tool_pose()")


@pytest.mark.parametrize(
    ("q", "p_flange"),
    [
        # UR DH base at q = 0: (a2 + a3, -(d4 + d6), d1 - d5); base_link = Rz(pi) of that.
        ((0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (0.8172, 0.2329, 0.0628)),
        # upright: z = d1 - a2 - a3 + d5, y = d4 + d6 in base_link.
        ((0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0), (0.0, 0.2329, 1.0794)),
    ],
)
def test_both_follow_ur_published_dh_and_ur_description(sim, cell, q, p_flange) -> None:
    q = np.asarray(q)
    planner_k = UR5eKinematics(T_flange_tool=cell.T_flange_tip)
    _, T_flange_sim, _ = _sim_poses(sim, q)
    np.testing.assert_allclose(planner_k.fk_flange(q)[:3, 3], p_flange, atol=1e-9)
    np.testing.assert_allclose(T_flange_sim[:3, 3], p_flange, atol=1e-9)
