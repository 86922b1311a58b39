"""scoop_collect's arguments: a bad value exits 2 with one sentence, before any simulation."""

from __future__ import annotations

import pytest

from scoop_model import collect


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--scoops", "0"], "outside [1, 100000]"),
        (["--workers", "x"], "not a whole number"),
        (["--seed", "-3"], "outside"),
        (["--terrains", "1-a"], "plan indices such as 0-9,12"),
    ],
)
def test_bad_arguments_exit_2_with_a_sentence(tmp_path, argv, says, capsys):
    with pytest.raises(SystemExit) as exc:
        collect.main(["--db", "test", "--out", str(tmp_path / "db"), *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err
    assert not (tmp_path / "db").exists()


def test_scoop_material_prefers_what_the_bowl_held():
    class Result:
        materials = ("Sand", "Rock")
        material_volumes = (1e-6, 5e-6)

    assert collect.scoop_material(Result(), "Sand") == "Rock"
    Result.materials, Result.material_volumes = (), ()
    assert collect.scoop_material(Result(), "Sand") == "Sand"  # empty: the exposed material


def test_exposed_material_reads_the_simulated_terrain():
    from scoop_sim.sim import ScoopSim

    sim = ScoopSim(width=64, height=48, seed=0)
    sim.reset(3, {"composition": "single", "materials": ["Gravel"]})
    assert collect.exposed_material(sim, 0.1, -0.05) == "Gravel"
    sim.reset(3, {"composition": "layers", "materials": ["Sand", "Rock", "Corn"]})
    found = {collect.exposed_material(sim, x, 0.0) for x in (-0.3, -0.2, 0.2, 0.3)}
    assert found <= {"Sand", "Rock", "Corn"} and "Rock" not in found  # the bottom layer is buried
