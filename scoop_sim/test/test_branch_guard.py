"""The live simulator's arm stays on its IK branch when a target is out of reach.

A J^T impedance controller follows a target it cannot reach by stretching the arm, and carries
the elbow through its stretched posture (or wrist 2 through sin q5 = 0): the arm then settles on
another IK branch, where a Cartesian controller can never bring it back (CI of 2026-12-25: a
resumed mission found the elbow at q3 = +1.26 rad and no free move to the measuring pose).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scoop_sim.impedance import GUARD_JOINTS, GUARD_ZONE, ImpedanceController, Stiffness
from scoop_sim.sim import ScoopSim

# rad, the measuring pose on the planner's preferred branch (scoop_planner's BRANCH_REFERENCE):
# elbow q3 < 0, sin q5 > 0, as every scoop of a mission starts
Q_MEASURE_PREFERRED = np.array([-1.15, -1.96, -2.32, -2.0, 0.42, -1.57])
# m, target offsets from the measuring pose in the tray frame, each out of the arm's reach: without
# the guard the first stretches the elbow through q3 = 0 (measured q3 up to +1.10), the second also
# flips wrist 2, the third folds the elbow onto its -pi limit and flips the wrist
OUT_OF_REACH = {
    "far +y": (0.0, 0.6, 0.0),
    "far +x+y, up": (0.5, 0.5, 0.5),
    "far -y": (0.0, -0.6, 0.0),
}


def _branch_extremes(sim: ScoopSim, offset: tuple[float, float, float], seconds: float = 1.5) -> dict:
    """Hold a target ``offset`` from the measuring pose (hard stiffness) and return the elbow's
    largest q3, its smallest distance to -pi and wrist 2's smallest sin q5 along the way."""
    sim._teleport(Q_MEASURE_PREFERRED)
    sim.controller.stiffness = Stiffness.preset("hard")
    T = sim.tool_pose()
    sim.controller.set_target(T[:3, 3] + np.asarray(offset), T[:3, :3])
    q3_max, fold, s5_min = -math.inf, math.inf, math.inf
    for _ in range(int(seconds / sim.dt)):
        sim.step()
        q = sim.joint_positions()
        q3_max, fold, s5_min = max(q3_max, q[2]), min(fold, q[2] + math.pi), min(s5_min, math.sin(q[4]))
    return {"q3_max": q3_max, "fold": fold, "s5_min": s5_min}


@pytest.fixture(scope="module")
def sims():
    pair = {guard: ScoopSim(width=64, height=48, seed=0, branch_guard=guard) for guard in (False, True)}
    yield pair
    for s in pair.values():
        s.close()


def test_out_of_reach_targets_flip_an_unguarded_arm_and_not_a_guarded_one(sims):
    unguarded = {k: _branch_extremes(sims[False], v) for k, v in OUT_OF_REACH.items()}
    # the scenarios are real: without the guard each one leaves the branch or folds the elbow
    assert unguarded["far +y"]["q3_max"] > 0.0, unguarded
    assert unguarded["far +x+y, up"]["s5_min"] < 0.0, unguarded
    assert unguarded["far -y"]["fold"] < 0.05 and unguarded["far -y"]["s5_min"] < 0.0, unguarded
    for name, offset in OUT_OF_REACH.items():
        got = _branch_extremes(sims[True], offset)
        # the elbow stays bent (q3 < 0, off its folded limit) and wrist 2 on its side
        assert got["q3_max"] < -0.1 and got["fold"] > 0.1, (name, got)
        assert got["s5_min"] > 0.0, (name, got)


def test_the_guard_is_zero_outside_its_zones_and_pushes_out_within():
    tau_task = np.array([5.0, -3.0, 20.0, 1.0, -2.0, 0.5])
    qd = np.zeros(6)
    q_far = np.array([-1.15, -1.96, -2.32, -2.0, 0.42, -1.57])  # a planned posture: no guard
    np.testing.assert_array_equal(ImpedanceController.guard(q_far, qd, tau_task), np.zeros(6))
    for i, j in enumerate(GUARD_JOINTS):
        q = q_far.copy()
        q[j] = -0.5 * float(GUARD_ZONE[i])  # inside the zone, on the negative side of 0
        tau_in = np.zeros(6)
        tau_in[j] = 10.0  # the task drives the joint towards 0
        out = ImpedanceController.guard(q, qd, tau_in)
        assert out[j] < -5.0  # half the inward task torque removed, plus a spring outwards
        assert np.count_nonzero(out) == 1
        # moving inwards is damped; moving out is not
        qd_in, qd_out = np.zeros(6), np.zeros(6)
        qd_in[j], qd_out[j] = 1.0, -1.0
        zero = np.zeros(6)
        assert ImpedanceController.guard(q, qd_in, zero)[j] < ImpedanceController.guard(q, qd_out, zero)[j]
