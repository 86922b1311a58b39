"""B by the paper's rule for scoop_mission: computed once per terrain and simulator, then cached."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from scoop_experiments import mission_cli, threshold
from scoop_experiments.terrains import FIG7_TERRAINS, TERRAIN_CHOICES, mission_terrain


@pytest.fixture
def counted(monkeypatch):
    """threshold_for replaced by a fake that counts its calls and reads its generator."""
    calls = []

    def fake(sim, spec, seed, grid, samples, rng, progress=None):
        calls.append((spec, seed, samples))
        for _ in range(samples):
            progress(1)
        return float(rng.uniform(1e-5, 1e-4))

    monkeypatch.setattr(threshold, "threshold_for", fake)
    monkeypatch.setattr("scoop_sim.sim.ScoopSim", lambda: None)
    return calls


def test_b_is_computed_once_then_read_from_the_cache(tmp_path, counted):
    spec = mission_terrain("gravel-cardboard", 3)
    b, cached = threshold.cached_threshold(spec, 3, 20, tmp_path, show_progress=False)
    assert not cached and len(counted) == 1
    again, cached = threshold.cached_threshold(spec, 3, 20, tmp_path, show_progress=False)
    assert cached and again == b and len(counted) == 1
    # another seed, another sample count: another B
    threshold.cached_threshold(spec, 4, 20, tmp_path, show_progress=False)
    threshold.cached_threshold(spec, 3, 40, tmp_path, show_progress=False)
    assert len(counted) == 3


def test_a_changed_simulator_recomputes_b(tmp_path, counted, monkeypatch):
    spec = mission_terrain("peanuts-slate-shredded", 0)
    threshold.cached_threshold(spec, 0, 20, tmp_path, show_progress=False)
    monkeypatch.setattr(threshold, "sim_fingerprint", lambda: "another-simulator")
    _b, cached = threshold.cached_threshold(spec, 0, 20, tmp_path, show_progress=False)
    assert not cached and len(counted) == 2


def test_a_damaged_cache_is_ignored_and_rewritten(tmp_path, counted):
    (tmp_path / threshold.CACHE_FILE).write_text("{not json")
    spec = mission_terrain("gravel-cardboard", 1)
    b, cached = threshold.cached_threshold(spec, 1, 20, tmp_path, show_progress=False)
    assert not cached
    assert threshold.cached_threshold(spec, 1, 20, tmp_path, show_progress=False) == (b, True)


def test_the_fingerprint_follows_the_simulator_source():
    a = threshold.sim_fingerprint()
    assert a == threshold.sim_fingerprint() and len(a) == 16


def test_mission_terrains():
    assert set(FIG7_TERRAINS) < set(TERRAIN_CHOICES)
    assert mission_terrain("gravel-cardboard", 9)["materials"] == ["Gravel", "Cardboard Sheet"]
    assert mission_terrain("test", 3) == mission_terrain("test", 18)  # 15 test terrains
    with pytest.raises(ValueError, match="gravel-cardboard"):
        mission_terrain("moon", 0)


def _args(**kw) -> argparse.Namespace:
    base = {
        "threshold": None,
        "keep_terrain": False,
        "terrain": "gravel-cardboard",
        "seed": 0,
        "b_samples": 100,
    }
    return argparse.Namespace(**{**base, **kw})


def test_the_mission_takes_b_by_the_rule_unless_given(monkeypatch, capsys):
    monkeypatch.setattr(threshold, "cached_threshold", lambda spec, seed, samples: (4.2e-5, True))
    assert mission_cli.mission_threshold(_args()) == 4.2e-5
    assert "B = 42.0 cm^3: the 5th largest of 100 random scoops" in capsys.readouterr().out
    assert mission_cli.mission_threshold(_args(threshold=3e-5)) == 3e-5
    assert mission_cli.mission_threshold(_args(keep_terrain=True)) == mission_cli.DEFAULT_THRESHOLD


def test_an_unscoopable_terrain_is_refused_with_a_sentence(monkeypatch, capsys):
    monkeypatch.setattr(threshold, "cached_threshold", lambda spec, seed, samples: (0.0, False))
    assert mission_cli.mission_threshold(_args()) is None
    assert "nothing to collect; give --threshold or another --seed" in capsys.readouterr().out


def test_the_rule_is_the_5th_largest_of_100():
    # threshold_for's rule on known volumes, through a fake simulator and grid
    class Grid:
        def __len__(self):
            return 100

        def action(self, i):
            return (0.0, 0.0, 0.0, 0.05, i)

    class Sim:
        def reset(self, seed, spec):
            pass

    import scoop_planner.scoop_motion as motion

    def fake_execute(sim, x, y, yaw, depth, stiffness):
        return argparse.Namespace(volume=float(stiffness) * 1e-6)  # volume = the action's index

    mp = pytest.MonkeyPatch()
    mp.setattr(motion, "execute_action", fake_execute)
    try:
        b = threshold.threshold_for(Sim(), {}, 0, Grid(), 100, np.random.default_rng(0))
    finally:
        mp.undo()
    assert b == pytest.approx(95e-6)  # volumes 0..99: the 5th largest is 95
