"""Issue 4 must-show: the volume measured from the simulator's depth image at the measuring
pose matches the simulator's ground truth (ScoopResult.volume) within 10 % over many scoops of
different materials.

The opening is perception's default ScoopOpening with its back end at the simulator bowl's
back wall: the simulated bowl is 0.11 m long (scoop_sim.bowl.L), the default opening 0.10 m.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scoop_perception.volume import EmptyScoopReference, ScoopOpening, measure_volume
from scoop_planner.scoop_motion import execute_action
from scoop_sim import bowl
from scoop_sim import materials as sim_materials
from scoop_sim import sim as sim_module

pytestmark = pytest.mark.slow

# every material but Cardboard Sheet (it yields nothing; checked separately below)
MATERIALS = tuple(m for m in sim_materials.MATERIAL_NAMES if m != "Cardboard Sheet")
SCOOPS_PER_MATERIAL = 3
MIN_SCOOPS = 20
MIN_VOLUME = 5e-6  # m^3: below this a 10 % tolerance is under the depth image's resolution


@pytest.fixture(scope="module")
def sim():
    s = sim_module.ScoopSim(width=640, height=480, seed=0)
    yield s
    s.close()


def _measure(sim, reference) -> float:
    _, depth = sim.render_measurement()
    return measure_volume(depth, sim.intrinsics, sim.T_tray_camera, reference).volume


def test_measured_volume_matches_the_simulators_ground_truth(sim) -> None:
    opening = ScoopOpening(x_min=-bowl.L)
    _, empty = sim.render_measurement()
    reference = EmptyScoopReference.from_frames(
        [empty], sim.intrinsics, sim.T_tray_camera, sim.measure_pose(), opening
    )
    rng = np.random.default_rng(4)
    pairs = []
    for i, material in enumerate(MATERIALS):
        sim.reset(100 + i, {"composition": "single", "materials": [material]})
        for _ in range(SCOOPS_PER_MATERIAL):
            yaw = int(rng.integers(8)) * math.pi / 4
            x, y = rng.uniform(-0.15, 0.15), rng.uniform(-0.08, 0.08)
            res = execute_action(sim, x, y, yaw, float(rng.uniform(0.03, 0.08)), int(rng.integers(2)))
            pairs.append((material, res.volume, _measure(sim, reference)))
    counted = [(m, t, v) for m, t, v in pairs if t > MIN_VOLUME]
    report = ", ".join(f"{m}: {t * 1e6:.1f} vs {v * 1e6:.1f}" for m, t, v in pairs)
    assert len(counted) >= MIN_SCOOPS, f"too few scoops held material (true vs measured cm^3): {report}"
    assert len({m for m, _, _ in counted}) >= 8, report
    for material, truth, measured in counted:
        assert measured == pytest.approx(truth, rel=0.10), f"{material}: {report}"
    for _, truth, measured in pairs:  # nearly empty scoops read nearly empty
        assert abs(measured - truth) < max(0.10 * truth, 1.0e-6)


def test_an_empty_scoop_reads_zero(sim) -> None:
    sim.reset(
        7, {"composition": "single", "materials": ["Cardboard Sheet"], "features": [], "base_height": 0.08}
    )
    opening = ScoopOpening(x_min=-bowl.L)
    _, empty = sim.render_measurement()
    reference = EmptyScoopReference.from_frames(
        [empty], sim.intrinsics, sim.T_tray_camera, sim.measure_pose(), opening
    )
    res = execute_action(sim, 0.0, 0.0, 0.0, 0.06, "hard")
    assert res.volume < 1e-6
    assert _measure(sim, reference) < 1e-6
