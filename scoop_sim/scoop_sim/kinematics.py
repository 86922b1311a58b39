"""A site's pose, and inverse kinematics of the scoop_tip site by damped least squares on
MuJoCo's Jacobians."""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from scoop_sim.errors import UnreachableError


def site_pose(data: mujoco.MjData, site: int) -> np.ndarray:
    """T_world_site (4x4) of site id ``site`` after mj_kinematics / mj_forward on ``data``."""
    T = np.eye(4)
    T[:3, :3] = data.site_xmat[site].reshape(3, 3)
    T[:3, 3] = data.site_xpos[site]
    return T


def solve_ik(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    site: int,
    pos: np.ndarray,
    rot: np.ndarray,
    q_seed: np.ndarray,
    iterations: int = 200,
    tol: float = 1e-4,
) -> np.ndarray:
    """Joint angles (nq,) that put `site` at pos (3,) / rot (3x3) in the world frame.

    Uses `data` as scratch (qpos is overwritten). Raises UnreachableError when the pose is
    not reached within tol (m; rad / 10) or a joint limit would be violated.
    """
    q = np.array(q_seed, dtype=float)
    jp = np.zeros((3, model.nv))
    jr = np.zeros((3, model.nv))
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    err = np.inf
    for _ in range(iterations):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)  # the Jacobian needs cdof
        e_p = pos - data.site_xpos[site]
        e_r = Rotation.from_matrix(rot @ data.site_xmat[site].reshape(3, 3).T).as_rotvec()
        e = np.concatenate([e_p, 0.1 * e_r])
        err = float(np.linalg.norm(e))
        if err < tol:
            return q
        mujoco.mj_jacSite(model, data, jp, jr, site)
        J = np.vstack([jp, 0.1 * jr])
        lam = 1e-4 + 0.01 * err
        dq = J.T @ np.linalg.solve(J @ J.T + lam * np.eye(6), e)
        q = np.clip(q + np.clip(dq, -0.3, 0.3), lo, hi)
    raise UnreachableError(
        f"the arm cannot reach the tool pose at {np.round(pos, 3).tolist()} (m, tray frame): "
        f"inverse kinematics stopped {err:.3g} away"
    )
