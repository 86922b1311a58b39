"""Cartesian impedance control of the UR5e's scoop_tip in the physics loop.

tau = J^T (K e - D (v - v_d)) + bias, with e the pose error (position and rotation vector) of
the target in the base frame, v the tool twist and v_d the target's twist, D = 2 sqrt(K Lambda_ii) per axis (critical damping
of each axis with its operational-space inertia Lambda = (J M^-1 J^T)^-1), and bias MuJoCo's
gravity and Coriolis forces (gravity compensation). Torques are clipped to the joint limits.

The joints' viscous gearbox friction (the model's dof_damping) is compensated, as the UR's own
joint servos do under a compliance controller on hardware (the FZI controller commands the
servoed joints; friction does not show in the tool's compliance). Without it a moving target
lags by friction / stiffness (about 1 cm at 0.1 m/s with the soft stiffness).

Branch guard (``branch_guard``, on in the live simulator, sim_node): a J^T controller has no
notion of the arm's IK branch, and the UR5e has no null space for a 6-D pose task. A target out
of reach, or a hard push, carries the elbow through its stretched (q3 = 0) or folded (q3 = +-pi)
posture or wrist 2 through sin q5 = 0, and the arm then settles on the target on another branch
(measured: a target 0.6 m off along tray +y, or 400 N on the scoop for 0.2 s). A Cartesian
controller on the cell can never undo that, and the planner plans on one branch only. Within
``GUARD_ZONE`` of those singular angles the guard fades out the task torque that drives the
joint further in, and adds a spring (``GUARD_STIFFNESS``) and an inward-only damper back out:
the joint then behaves like a soft joint limit, at the cost of exact compliance inside the zone.
It is off offline (ScoopSim's default): the fast path teleports the arm to every scoop's start,
so no branch outlives a scoop, and the committed databases were collected without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from scoop_sim.errors import InvalidActionError

SOFT = (250.0, 6.0)  # N/m, Nm/rad
HARD = (750.0, 20.0)
LAMBDA_MIN = np.array([0.5, 0.5, 0.5, 0.01, 0.01, 0.01])  # kg, kg m^2
LAMBDA_MAX = np.array([20.0, 20.0, 20.0, 0.5, 0.5, 0.5])
GUARD_JOINTS = (2, 4)  # elbow (q3: stretched at 0, folded at +-pi), wrist 2 (q5: singular at 0, +-pi)
# rad, half-width of the guarded zone round each singular angle. The planner keeps |sin q3| and
# |sin q5| >= 0.1 on its paths (singularity_margin): planned scoops keep q3 0.46 rad or more from
# 0 and -pi, so the elbow's zone is never entered by one; tracking a plan at the wrist's margin
# reaches |sin q5| = 0.02, so the wrist's zone is the margin itself (of 15 planned scoops
# streamed offline, one entered it).
GUARD_ZONE = np.array([0.25, 0.1])
GUARD_STIFFNESS = np.array([600.0, 150.0])  # Nm/rad: 150 / 15 Nm of spring at the singular angle
GUARD_DAMPING = np.array([40.0, 8.0])  # Nms/rad, on velocity towards the singular angle


@dataclass
class Stiffness:
    """Translational (N/m) and rotational (Nm/rad) stiffness per base_link axis."""

    trans: np.ndarray
    rot: np.ndarray

    @classmethod
    def preset(cls, stiffness: int | str) -> Stiffness:
        """0 / 'soft' -> 250 N/m, 6 Nm/rad; 1 / 'hard' -> 750 N/m, 20 Nm/rad."""
        key = str(stiffness).lower()
        if key in ("0", "soft"):
            t, r = SOFT
        elif key in ("1", "hard"):
            t, r = HARD
        else:
            raise InvalidActionError(f"unknown stiffness {stiffness!r}; valid: 'soft' (0), 'hard' (1)")
        return cls(np.full(3, t), np.full(3, r))


def rotation_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) of R_target R^T (world frame), via MuJoCo's quaternion routines."""
    qa, qb, out = np.empty(4), np.empty(4), np.empty(3)
    mujoco.mju_mat2Quat(qa, np.ascontiguousarray(R_target).ravel())
    mujoco.mju_mat2Quat(qb, np.ascontiguousarray(R).ravel())
    # mju_subQuat gives the rotation from qb to qa in qb's frame; rotate it into the world
    mujoco.mju_subQuat(out, qa, qb)
    return R @ out


class ImpedanceController:
    """Joint torques that make the tool site behave like a damped spring to its target pose."""

    def __init__(
        self, model: mujoco.MjModel, site: str, R_world_base: np.ndarray, branch_guard: bool = False
    ) -> None:
        self.model = model
        self.branch_guard = bool(branch_guard)
        self.site = model.site(site).id
        self.R_wb = np.asarray(R_world_base, dtype=float)
        self.nv = model.nv
        self._jp = np.zeros((3, model.nv))
        self._jr = np.zeros((3, model.nv))
        self._jminv = np.zeros((6, model.nv))
        lim = model.jnt_actfrcrange
        self.tau_max = np.where(model.jnt_actfrclimited, lim[:, 1], np.inf)
        self.target_pos = np.zeros(3)
        self.target_rot = np.eye(3)
        self.target_twist = np.zeros(6)  # feed-forward velocity of the target (lin, ang), world
        self.stiffness = Stiffness.preset("hard")
        self.friction = np.array(model.dof_damping, dtype=float)  # Nms/rad, compensated per joint

    def set_target(
        self, pos_world: np.ndarray, rot_world: np.ndarray, twist_world: np.ndarray | None = None
    ) -> None:
        """Target pose of the site in the world (tray) frame, with its velocity (6,) if known."""
        self.target_pos = np.asarray(pos_world, dtype=float).copy()
        self.target_rot = np.asarray(rot_world, dtype=float).copy()
        self.target_twist = (
            np.zeros(6) if twist_world is None else np.asarray(twist_world, dtype=float).copy()
        )

    def _gains(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stiffness matrices (3, 3) in the world and their diagonal (6,), recomputed when the
        stiffness changes. Stiffness is per base axis: errors are rotated into base, scaled and
        rotated back."""
        key = (tuple(self.stiffness.trans), tuple(self.stiffness.rot))
        if getattr(self, "_gain_key", None) != key:
            R = self.R_wb
            k_t = R @ np.diag(self.stiffness.trans) @ R.T
            k_r = R @ np.diag(self.stiffness.rot) @ R.T
            self._gain_cache = (k_t, k_r, np.concatenate([np.diag(k_t), np.diag(k_r)]))
            self._gain_key = key
        return self._gain_cache

    def torques(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Joint torques (nv,) and the commanded wrench (6,) in the world frame."""
        m = self.model
        mujoco.mj_jacSite(m, data, self._jp, self._jr, self.site)
        J = np.vstack([self._jp, self._jr])
        pos = data.site_xpos[self.site]
        rot = data.site_xmat[self.site].reshape(3, 3)
        e_p = self.target_pos - pos
        e_r = rotation_error(self.target_rot, rot)
        twist = J @ data.qvel
        # operational-space inertia (diagonal terms) for critical damping
        mujoco.mj_solveM(m, data, self._jminv, J)  # rows of J M^-1
        lam_inv = J @ self._jminv.T
        try:
            lam_diag = np.diag(np.linalg.inv(lam_inv))
        except np.linalg.LinAlgError:
            lam_diag = 1.0 / np.maximum(np.diag(lam_inv), 1e-6)
        # bounded so the (explicit) damping stays stable at the physics step near singularities
        lam_diag = np.clip(lam_diag, LAMBDA_MIN, LAMBDA_MAX)
        k_t, k_r, kd = self._gains()
        damping = 2.0 * np.sqrt(np.abs(kd) * lam_diag)
        wrench = np.concatenate([k_t @ e_p, k_r @ e_r]) - damping * (twist - self.target_twist)
        tau_task = J.T @ wrench
        if self.branch_guard:
            tau_task = tau_task + self.guard(data.qpos, data.qvel, tau_task)
        tau = tau_task + data.qfrc_bias + self.friction * data.qvel
        return np.clip(tau, -self.tau_max, self.tau_max), wrench

    @staticmethod
    def guard(q: np.ndarray, qd: np.ndarray, tau_task: np.ndarray) -> np.ndarray:
        """Torque (nv,) added to ``tau_task`` (nv,) that keeps the elbow and wrist 2 on their side
        of their singular angles (see the module docstring); zero outside the zones.

        q, qd: (nv,) joint positions (rad) and velocities (rad/s); only GUARD_JOINTS are used.
        """
        out = np.zeros_like(tau_task)
        for i, j in enumerate(GUARD_JOINTS):
            delta = float(q[j] - math.pi * round(float(q[j]) / math.pi))  # rad, to the nearest singular angle
            zone = float(GUARD_ZONE[i])
            if abs(delta) >= zone or delta == 0.0:
                continue
            side = math.copysign(1.0, delta)
            depth = 1.0 - abs(delta) / zone  # 0 at the zone's edge, 1 at the singular angle
            inward = side * float(tau_task[j]) < 0.0
            out[j] = (
                -(depth * float(tau_task[j]) if inward else 0.0)
                + side * float(GUARD_STIFFNESS[i]) * (zone - abs(delta))
                - (float(GUARD_DAMPING[i]) * float(qd[j]) if side * float(qd[j]) < 0.0 else 0.0)
            )
        return out
