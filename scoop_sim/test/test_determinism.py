"""Same seed, same terrain and outcome; different seeds, different outcomes."""

from __future__ import annotations

import numpy as np
import pytest

from scoop_planner.scoop_motion import execute_action

pytestmark = pytest.mark.slow
ACTIONS = [(0.05, 0.0, 0.0, 0.05, "hard"), (-0.1, 0.05, 2.356, 0.04, "soft")]


def outcomes(sim, seed):
    info = sim.reset(seed)
    res = [execute_action(sim, *a) for a in ACTIONS]
    return info, [r.volume for r in res], sim.height_map(), res[0].T_tray_tool


def test_same_seed_same_terrain_and_outcomes(sim):
    a = outcomes(sim, 11)
    b = outcomes(sim, 11)
    assert a[0] == b[0]
    assert a[1] == b[1]
    assert np.array_equal(a[2], b[2]) and np.array_equal(a[3], b[3])


def test_different_seeds_differ(sim):
    a = outcomes(sim, 11)
    c = outcomes(sim, 12)
    assert a[0].terrain_id != c[0].terrain_id
    assert a[1] != c[1]
    assert not np.allclose(a[2], c[2])


def test_same_terrain_different_hidden_packing_gives_outcome_variance(sim):
    spec = {"composition": "single", "materials": ["Gravel"], "features": [], "base_height": 0.08}
    vols = []
    for s in range(3):
        sim.reset(s, spec)
        vols.append(execute_action(sim, 0.0, 0.0, 0.0, 0.05, "hard").volume)
    assert np.std(vols) > 2e-6
