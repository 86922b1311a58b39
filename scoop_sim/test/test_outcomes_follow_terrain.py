"""Outcomes follow from the terrain's state: no per-scoop dice, nothing shared across scoops.

- the same terrain seed and actions give bit-identical volumes and terrains in another process,
  and under the reference numeric profile the very outcomes recorded on another host;
- an action's outcome does not change when a scoop elsewhere came first;
- a Rock scoop holds exactly the stones its bowl met, stones that lay visible where they are
  painted in the image and raised in the height field;
- the hidden fields are smooth (nearby scoops see nearly the same soil).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
import sys

import numpy as np
import pytest

from scoop_planner.scoop_motion import execute_action
from scoop_sim import bowl, numeric_profile
from scoop_sim.grains import bulk_volume
from scoop_sim.materials import MATERIALS
from scoop_sim.terrain import Terrain, TerrainSpec

pytestmark = pytest.mark.slow

PARTITION = {"composition": "partition", "materials": ["Gravel", "Paper Balls"], "partition_angle": 0.0}
ACTIONS = [
    (0.1, 0.05, 0.0, 0.06, "hard"),
    (-0.12, -0.04, 2.356, 0.05, "soft"),
    (0.1, 0.05, 0.0, 0.06, "hard"),
]
ROCK = {"composition": "single", "materials": ["Rock"], "features": [], "base_height": 0.08}

_SCRIPT = """
import hashlib, json, sys
from scoop_planner.scoop_motion import execute_action
from scoop_sim.sim import ScoopSim
sim = ScoopSim(width=64, height=48)
sim.reset(7, json.loads(sys.argv[1]))
vols = [execute_action(sim, *a).volume.hex() for a in json.loads(sys.argv[2])]
print(json.dumps([vols, hashlib.sha256(sim.height_map().tobytes()).hexdigest()]))
"""


def _run_here(sim) -> list:
    sim.reset(7, PARTITION)
    vols = [execute_action(sim, *a).volume.hex() for a in ACTIONS]
    return [vols, hashlib.sha256(sim.height_map().tobytes()).hexdigest()]


def _run_in_another_process(spec: dict, env: dict[str, str] | None = None) -> list:
    """[volumes (hex), height map SHA-256] of ACTIONS after reset(7, spec) in a new Python."""
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT, json.dumps(spec), json.dumps(ACTIONS)],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
        env=env,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_another_process_gives_bit_identical_volumes_and_terrain(sim):
    here = _run_here(sim)
    there = _run_in_another_process(PARTITION)
    assert there == here
    assert any(float.fromhex(v) > 1e-6 for v in here[0])  # something was scooped


# The outcomes of ACTIONS after reset(7, spec) under the reference numeric profile
# (scoop_sim.numeric_profile), recorded on an AVX-512 host with it in effect: volumes (hex) and
# the height map's SHA-256. Without the profile that host gets other last bits in both.
REFERENCE_OUTCOMES = {
    "gravel-paper": (
        ["0x1.65a07f87e69fbp-12", "0x1.d011676a35eafp-16", "0x1.66720bdf566edp-12"],
        "22825e603ba5a16969e8f10a83c880ac886066369fd9911eacbe0bddf5e8dd76",
    ),
    "rock": (
        ["0x1.6ceba5bb9c4a7p-12", "0x0.0p+0", "0x1.6ceba5bb9c4a7p-12"],
        "3ad789129b3b39422eba53cbaa41e0d20965d4badb7e2a90396d13fee0822c61",
    ),
}


def _host_runs_the_reference_profile() -> bool:
    from numpy._core._multiarray_umath import __cpu_features__

    return platform.machine() == "x86_64" and bool(__cpu_features__.get("X86_V3"))


@pytest.mark.skipif(
    not _host_runs_the_reference_profile(),
    reason="the reference numeric profile needs an x86-64 host with AVX2",
)
@pytest.mark.parametrize(
    "name, spec", [("gravel-paper", PARTITION), ("rock", ROCK)], ids=["gravel-paper", "rock"]
)
def test_the_reference_profile_gives_the_recorded_outcomes_on_this_host(name, spec):
    vols, height = _run_in_another_process(spec, {**os.environ, **numeric_profile.REFERENCE_ENV})
    assert (vols, height) == tuple(REFERENCE_OUTCOMES[name])


@pytest.mark.parametrize("spec", [PARTITION, ROCK], ids=["gravel-paper", "rock"])
def test_a_scoop_elsewhere_first_does_not_change_an_actions_outcome(sim, spec):
    target, elsewhere = (0.12, 0.06, 0.0, 0.06, "hard"), (-0.2, -0.1, 3.14159, 0.07, "soft")
    sim.reset(4, spec)
    alone = execute_action(sim, *target)
    sim.reset(4, spec)
    first = execute_action(sim, *elsewhere)
    after = execute_action(sim, *target)
    assert first.reached_depth > 0.01  # the first scoop really dug
    assert after.volume == alone.volume
    assert after.material_volumes == alone.material_volumes


def _stone_pixel(sim, x: float, y: float, z: float) -> tuple[tuple[int, int], float]:
    """(row, column) of the tray point in the overhead image and its depth (m) along the optical axis."""
    T = np.linalg.inv(sim.T_tray_camera)
    p = T[:3, :3] @ np.array([x, y, z]) + T[:3, 3]
    u, v, _ = sim.intrinsics @ (p / p[2])
    return (round(v), round(u)), float(p[2])


def test_a_rock_scoop_holds_the_visible_stones_its_bowl_met(sim):
    sim.reset(3, ROCK)
    g = sim.terrain.grains
    visible = g.surface(sim.terrain.height)
    central = [int(i) for i in visible if abs(g.x[i]) < 0.25 and abs(g.y[i]) < 0.15]
    assert len(central) >= 5
    # each visible stone stands out of the height field and is painted where it lies
    tex = sim._painter.paint()
    tx = np.searchsorted(sim._painter._tx, g.x[central])
    ty = np.searchsorted(sim._painter._ty, g.y[central])
    rock = np.array(MATERIALS["Rock"].rgb) * 255
    rock_alt = np.array(MATERIALS["Rock"].rgb_alt) * 255
    top = g.z + 0.5 * g.d
    relief = sim.terrain.grain_relief[g.iy[central], g.ix[central]]
    assert (relief > 0.0).mean() > 0.9 and np.median(relief) > 0.005 and relief.max() > 0.02
    for k, i in enumerate(central):
        over = [
            j
            for j in visible
            if j != i and top[j] > top[i] and np.hypot(g.x[j] - g.x[i], g.y[j] - g.y[i]) < g.d[j]
        ]
        if over:
            continue  # partly under a higher stone: painted under it
        base = rock_alt if g.alt[i] else rock
        assert np.allclose(tex[ty[k], tx[k]].astype(float), np.clip(base * g.shade[i], 0, 255), atol=3.0), i
    _, depth = sim.render()
    h, bare = sim.terrain.height, sim.terrain.height - sim.terrain.grain_relief
    for i in central:  # the camera sees the stone's top, not the fill it lies in
        if sim.terrain.grain_relief[g.iy[i], g.ix[i]] < 0.01:
            continue
        (r, c), z_top = _stone_pixel(sim, g.x[i], g.y[i], h[g.iy[i], g.ix[i]])
        _, z_bare = _stone_pixel(sim, g.x[i], g.y[i], bare[g.iy[i], g.ix[i]])
        assert abs(depth[r, c] - z_top) < abs(depth[r, c] - z_bare), i
    caught, aimed, with_visible = [], 0, 0
    for i in central[:6]:
        for behind in (0.0, 0.02):
            sim.reset(3, ROCK)
            g = sim.terrain.grains
            res = execute_action(sim, float(g.x[i] - behind), float(g.y[i]), 0.0, 0.06, "hard")
            held_before_measure = float(sim.last_event().material_volumes.sum())
            gone = np.nonzero(~g.present)[0]
            # what the bowl held when it left the soil is exactly whole stones it took away
            stones = float(bulk_volume(g.d[gone]).sum()) if gone.size else 0.0
            assert held_before_measure == pytest.approx(min(stones, bowl.VOLUME))
            if gone.size:
                # taken from under the opening's path (yaw 0: along +x at the stone's y)
                assert np.all(np.abs(g.y[gone] - g.y[i]) <= bowl.W / 2 + 1e-9), (i, gone)
                with_visible += int(np.isin(gone, visible).any())
                aimed += int(behind > 0.0 and i in gone)
                caught.append(res.volume)
    # a catch holds a stone that lay visible (buried ones may come too; the blade, 6 cm deep,
    # can take a buried stone alone: 1 of the 9 catches here), and a scoop that starts 2 cm
    # behind a visible stone mostly catches that stone (5 of 6; one started on its centre
    # mostly takes the next one ahead)
    assert len(caught) >= 4 and with_visible >= len(caught) - 1, (len(caught), with_visible)
    assert aimed >= 4, aimed


def test_hidden_fields_are_smooth_and_seeded_by_the_terrain():
    t = Terrain()
    spec = TerrainSpec("single", ("Gravel",), features=(), base_height=0.08)
    t.generate(spec, 0)
    fields = {"jamming": t.jamming.copy(), "heap": t.heap.copy(), "inflow": t.inflow.copy()}
    for name, f in fields.items():
        # neighbours one action-grid step (3 cm = 6 cells) apart are strongly correlated,
        # cells 25 cm apart are not
        near = np.corrcoef(f[:, :-6].ravel(), f[:, 6:].ravel())[0, 1]
        far = np.corrcoef(f[:, :-50].ravel(), f[:, 50:].ravel())[0, 1]
        assert near > 0.7 and abs(far) < 0.5, (name, near, far)
    assert 0.5 <= t.heap.min() and t.heap.max() <= 1.0
    assert 0.85 <= t.inflow.min() and t.inflow.max() <= 1.15
    t2 = Terrain()
    t2.generate(spec, 0)
    assert all(np.array_equal(getattr(t2, k), v) for k, v in fields.items())
    t2.generate(spec, 1)
    assert not np.allclose(t2.jamming, fields["jamming"])
