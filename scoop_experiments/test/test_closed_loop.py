"""The closed-loop benchmark end to end on one small terrain: results written, a rerun resumes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from scoop_experiments import closed_loop

pytestmark = pytest.mark.slow


def test_closed_loop_writes_results_and_resumes(tmp_path) -> None:
    out = tmp_path / "cl"
    argv = ["--terrains", "1", "--trials", "1", "--budget", "2", "--b-samples", "3", "--workers", "1"]
    argv += ["--policies", "vol-max", "--out", str(out)]
    assert closed_loop.main(argv) == 0
    first = json.loads(out.with_suffix(".json").read_text())
    (trial,) = first["trials"]
    assert trial["policy"] == "vol-max" and 1 <= trial["attempts"] <= 2
    assert trial["success"] == (trial["best_volume"] >= trial["threshold"])
    # every attempt is kept: its action, what the policy scored it and the volume it gave
    assert [s["attempt"] for s in trial["scoops"]] == list(range(1, trial["attempts"] + 1))
    assert max(s["volume"] for s in trial["scoops"]) == pytest.approx(trial["best_volume"])
    for s in trial["scoops"]:
        assert s["stiffness"] in (0, 1) and s["depth"] > 0 and s["code"] == "SUCCESS"
        assert isinstance(s["acquisition"], float) and -0.3 < s["x"] < 0.3
    summary = first["summary"]["vol-max"]
    assert summary["trials"] == 1 and summary["avg_attempts"] == (
        trial["attempts"] if trial["success"] else 2
    )
    assert "| vol-max | 1 |" in out.with_suffix(".md").read_text()
    folder = out.parent / "cl.trials" / "terrain_00"
    assert sorted(f.name for f in folder.iterdir()) == ["b.json", "trial_0_vol-max.json"]
    files = {f: (f.read_bytes(), f.stat().st_mtime_ns) for f in folder.iterdir()}

    # A rerun finds every task's file and runs no scoop: the same trial, the files untouched.
    assert closed_loop.main(argv) == 0
    assert json.loads(out.with_suffix(".json").read_text())["trials"] == [trial]
    assert {f: (f.read_bytes(), f.stat().st_mtime_ns) for f in folder.iterdir()} == files

    # A trial lost in a crash (its file missing, a killed attempt's temporary file left) is run
    # again from its own seeds; the leftover is cleared.
    (folder / "trial_0_vol-max.json").unlink()
    (folder / ".trial_0_vol-max.json.dead.tmp").write_text("{")
    assert closed_loop.main(argv) == 0
    assert json.loads(out.with_suffix(".json").read_text())["trials"][0]["attempts"] == trial["attempts"]
    assert sorted(f.name for f in folder.iterdir()) == ["b.json", "trial_0_vol-max.json"]
    # Another B definition is refused with a sentence.
    with pytest.raises(SystemExit, match="--b-samples"):
        closed_loop.main([*argv[:6], "--b-samples", "4", *argv[8:]])


def test_a_log_of_the_former_pool_is_imported_and_resumed(tmp_path) -> None:
    out = tmp_path / "cl"
    argv = ["--terrains", "1", "--trials", "1", "--budget", "2", "--b-samples", "3", "--workers", "1"]
    argv += ["--policies", "vol-max", "--out", str(out)]
    assert closed_loop.main(argv) == 0
    folder = out.parent / "cl.trials" / "terrain_00"
    b, trial = (json.loads((folder / n).read_text()) for n in ("b.json", "trial_0_vol-max.json"))
    # The same run as the process pool logged it (a torn last line is ignored) ...
    log = out.parent / "cl.trials" / "terrain_00.jsonl"
    for f in folder.iterdir():
        f.unlink()
    trial["attempts"] = 99  # ... with a mark: resuming must take it from the log, not rerun it
    log.write_text(json.dumps(b) + "\n" + json.dumps(trial) + "\n" + json.dumps(trial)[:25])
    assert closed_loop.main(argv) == 0
    assert json.loads(out.with_suffix(".json").read_text())["trials"][0]["attempts"] == 99
    assert closed_loop._load_log(log, 3, {"plan_seed": 0, "trial_seed": 0})[1][0].attempts == 99


def test_unscoopable_terrain_is_left_out_and_named(tmp_path, monkeypatch) -> None:
    sheet = {"composition": "single", "materials": ["Cardboard Sheet"]}
    monkeypatch.setattr(closed_loop, "closed_loop_terrains", lambda seed=0: [sheet])
    out = tmp_path / "cl"
    argv = ["--terrains", "1", "--trials", "1", "--budget", "1", "--b-samples", "3", "--workers", "1"]
    assert closed_loop.main([*argv, "--policies", "vol-max", "--out", str(out)]) == 0
    result = json.loads(out.with_suffix(".json").read_text())
    assert result["trials"] == [] and result["left_out_not_scoopable"] == ["0 single:Cardboard Sheet"]
    assert "not scoopable" in out.with_suffix(".md").read_text()


def test_task_seeds_are_pure_functions_of_every_key_entry() -> None:
    base = closed_loop.task_seed(0, 0, 3, 1, closed_loop.SEED_TRIAL_TERRAIN)
    assert base == closed_loop.task_seed(0, 0, 3, 1, closed_loop.SEED_TRIAL_TERRAIN)
    for key in ((1, 0, 3, 1, 0), (0, 1, 3, 1, 0), (0, 0, 4, 1, 0), (0, 0, 3, 2, 0), (0, 0, 3, 1, 1)):
        assert closed_loop.task_seed(*key) != base
    assert 0 <= base < 2**32


def test_single_terrains_change_with_the_plan_seed() -> None:
    from scoop_sim.terrain import Terrain, TerrainSpec

    a, b = closed_loop.closed_loop_terrains(0), closed_loop.closed_loop_terrains(1)
    singles = [i for i, s in enumerate(a) if s["composition"] == "single"]
    assert len(singles) == 3 and all(a[i] == b[i] for i in singles)  # one per novel material
    i = singles[0]
    heights = []
    for plan_seed in (0, 1):
        t = Terrain()
        seed = closed_loop.task_seed(plan_seed, 0, i, 0, closed_loop.SEED_TRIAL_TERRAIN)
        t.generate(TerrainSpec.from_dict(a[i]), seed)
        heights.append(t.height.copy())
    assert not np.array_equal(heights[0], heights[1])


def _trial(terrain, trial, policy, success, attempts):
    return closed_loop.Trial(terrain, "p", trial, policy, 1e-5, success, attempts, 0.0, "X", 0.0)


def test_bootstrap_intervals_are_seeded_and_bracket_the_estimate() -> None:
    trials = [
        _trial(ti, k, p, ok, n)
        for ti in range(6)
        for k in range(3)
        for p, ok, n in (("a", True, 1 + (ti * k) % 5), ("b", ti % 2 == 0, 3 + k))
    ]
    first = closed_loop.bootstrap_intervals(trials, budget=20, resamples=500, seed=4)
    assert first == closed_loop.bootstrap_intervals(trials, budget=20, resamples=500, seed=4)
    assert first != closed_loop.bootstrap_intervals(trials, budget=20, resamples=500, seed=5)
    summary = closed_loop.summarise(trials, budget=20)
    assert first["a"]["success_rate"] == [1.0, 1.0]
    for p in ("a", "b"):
        for f in closed_loop.FIGURES:
            lo, hi = summary[p][f"{f}_ci95"]
            assert lo <= summary[p][f] <= hi
    lo, hi = summary["b"]["success_rate_ci95"]
    assert 0.0 < lo < 0.5 < hi < 1.0


@pytest.mark.parametrize(
    "bad",
    [["--terrains", "0"], ["--terrains", "16"], ["--workers", "0"], ["--plan-seed", "-1"], ["--trials", "x"]],
)
def test_bad_arguments_exit_2(bad, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        closed_loop.main(bad)
    assert exc.value.code == 2 and "Traceback" not in capsys.readouterr().err
