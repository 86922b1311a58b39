"""scoop_collect's command line: bad values exit 2 with one sentence before any file is written."""

from __future__ import annotations

import pytest

from scoop_experiments import collect
from scoop_experiments.collect import main, parser


@pytest.mark.parametrize(
    "flags",
    [
        ["--terrains", "abc"],
        ["--terrains", "99-3"],
        ["--terrains", "500"],
        ["--terrains", "1,,2"],
        ["--width", "-10"],
        ["--width", "0", "--height", "0"],
        ["--height", "5000"],
        ["--scoops", "-5"],
        ["--scoops", "0"],
        ["--workers", "0"],
        ["--workers", "-1"],
        ["--seed", "-1"],
        ["--soil", "grain_entry=sideways"],
        ["--soil", "no_such_constant=1"],
        ["--soil", "capture_efficiency=abc"],
        ["--soil", "grain_entry"],
    ],
)
def test_bad_values_exit_2_and_write_nothing(flags, tmp_path, capsys):
    out = tmp_path / "db"
    with pytest.raises(SystemExit) as exit_:
        main(["--db", "test", "--out", str(out), *flags])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("scoop_collect: error: argument " + flags[0]), err
    assert not out.exists()


def test_an_output_folder_that_cannot_be_made(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--db", "test", "--out", "/dev/null/x", "--scoops", "1"])
    assert exit_.value.code == 2 and "--out: cannot create /dev/null/x" in capsys.readouterr().err


def test_terrain_ranges_parse():
    args = parser().parse_args(["--db", "offline", "--out", "x", "--terrains", "0-2,7,2"])
    assert args.terrains == [0, 1, 2, 7]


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


def test_the_digest_follows_the_rows_not_the_file_layout(tmp_path):
    import numpy as np
    import pyarrow.parquet as pq

    from scoop_model.dataset import file_metadata, make_row, write_table

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (12, 16, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 0.7, (12, 16)).astype(np.float32)
    rows = [
        make_row(
            3, "Single", ("Sand",), i, rgb, depth, (4.0, 5.0), 0.0, 0.05, 1, 1e-5 * i, tray_xy=(0.1, 0.0)
        )
        for i in range(6)
    ]
    meta = file_metadata(np.eye(3), np.eye(4))
    write_table(rows, tmp_path / "a" / "terrain_0003.parquet", meta)
    reference, per_terrain = collect.database_digest(tmp_path / "a")
    assert list(per_terrain) == ["terrain_0003.parquet"]
    # the same rows in another layout (row groups of 2, no compression): the same digest
    table = pq.read_table(tmp_path / "a" / "terrain_0003.parquet")
    (tmp_path / "b").mkdir()
    pq.write_table(table, tmp_path / "b" / "terrain_0003.parquet", row_group_size=2, compression="none")
    assert collect.database_digest(tmp_path / "b")[0] == reference
    # one scoop's volume, or the camera, differs: another digest
    rows[4]["scooped_volume"] += 1e-9
    write_table(rows, tmp_path / "c" / "terrain_0003.parquet", meta)
    assert collect.database_digest(tmp_path / "c")[0] != reference
    write_table(
        rows[:4] + rows[4:], tmp_path / "d" / "terrain_0003.parquet", file_metadata(2 * np.eye(3), np.eye(4))
    )
    assert collect.database_digest(tmp_path / "d")[0] != collect.database_digest(tmp_path / "c")[0]


def test_a_soil_constant_reaches_the_simulator_and_the_plan_record(tmp_path):
    runner = collect.CollectRunner(
        64, 48, collect.soil_overrides(["grain_entry=clear", "capture_efficiency=0.5"])
    )
    assert runner.sim.soil_params.grain_entry == "clear"
    assert runner.sim.soil_params.capture_efficiency == 0.5
    assert collect.CollectRunner(64, 48).sim.soil_params.grain_entry == "centre"  # the default
