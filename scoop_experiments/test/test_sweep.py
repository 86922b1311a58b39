"""scoop_sweep in this process on a small synthetic database: the same models as scoop_train, the
tables written, a rerun trains nothing, a grid names its models, a failed training is listed."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors import safe_open

from scoop_experiments import sweep
from scoop_model import evaluate, synthetic, train
from scoop_model.dataset import file_metadata, spec_to_json, write_table
from scoop_model.terrain_plans import TerrainPlan, offline_plans

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def databases(tmp_path_factory):
    root = tmp_path_factory.mktemp("db")
    meta = file_metadata(None, None, yaw_frame="image")
    plans = offline_plans(list(synthetic.TRAINING), seed=0, n_single=2, n_partition=3, n_mixture=1)
    for p in plans:
        rows = synthetic.synth_rows([p], n=40, seed=0)
        write_table(rows, root / "offline" / f"terrain_{p.terrain_id:04d}.parquet", meta)
    test = [
        TerrainPlan(1001, "Single", ("Packing Peanuts",)),
        TerrainPlan(1002, "Partition", ("Rock", "Sand")),
    ]
    write_table(synthetic.synth_rows(test, n=100, seed=1), root / "test.parquet", meta)
    return root


def _quick() -> list[str]:
    return ["--patch-spec", json.dumps(spec_to_json(synthetic.SPEC)), "--max-epochs-mean", "2"]


def test_sweep_trains_like_scoop_train_evaluates_and_reruns_nothing(databases, tmp_path) -> None:
    models, out = tmp_path / "models", tmp_path / "results"
    argv = ["--data", str(databases / "offline"), "--test", str(databases / "test.parquet")]
    argv += ["--models", str(models), "--out", str(out), "--methods", "mean", "--seeds", "0", "1"]
    argv += ["--grid", "lr-mean=5e-3,1e-2", "--workers", "1", "--draws", "2", "--", *_quick()]
    assert sweep.main(argv) == 0
    stems = sorted(p.stem for p in models.glob("*.json"))
    assert stems == [f"mean_s{s}_lr-mean-{lr}" for s in (0, 1) for lr in ("1e-2", "5e-3")]
    assert not list(models.glob(".*"))  # no training folder left
    assert (out / "table2.csv").is_file() and (out / "table1.csv").is_file()

    # Evaluated model by model, the tables are scoop_evaluate's over the same models, bit for bit.
    alone_out = tmp_path / "evaluated_alone"
    order = [f"mean_s{s}_lr-mean-{lr}" for s in (0, 1) for lr in ("5e-3", "1e-2")]  # the sweep's task order
    ev = ["--data", str(databases / "test.parquet"), "--models", *(str(models / f"{s}.json") for s in order)]
    assert (
        evaluate.main([*ev, "--out", str(alone_out), "--threads", "1", "--draws", "2", "--no-progress"]) == 0
    )
    ours_json, alone_json = (json.loads((d / "results.json").read_text()) for d in (out, alone_out))
    assert ours_json.pop("command").startswith("scoop_sweep ") and alone_json.pop("command")
    assert ours_json == alone_json
    assert (out / "table1.csv").read_bytes() == (alone_out / "table1.csv").read_bytes()
    assert sorted(p.stem for p in (out / "per_model").glob("*.json")) == stems

    # The sweep's model is scoop_train's with the same flags, bit for bit, and names its command.
    alone = tmp_path / "alone" / "mean_s1_lr-mean-5e-3"
    flags = ["--method", "mean", "--data", str(databases / "offline"), "--seed", "1", "--threads", "1"]
    flags += ["--no-progress", *_quick(), "--lr-mean", "5e-3"]
    assert train.main([*flags, "--out", str(alone)]) == 0
    ours = models / "mean_s1_lr-mean-5e-3"
    a, b = (safe_open(str(m.with_suffix(".safetensors")), "pt") for m in (ours, alone))
    assert a.metadata() == b.metadata() and sorted(a.keys()) == sorted(b.keys())
    assert all(torch.equal(a.get_tensor(k), b.get_tensor(k)) for k in a.keys())
    header = json.loads(ours.with_suffix(".json").read_text())
    assert header["name"] == ours.name and f"--out {ours}" in header["training"]["command"]

    # A rerun trains and evaluates nothing: every model and row file untouched.
    files = [*models.iterdir(), *(out / "per_model").iterdir()]
    stamps = {p: p.stat().st_mtime_ns for p in files}
    assert sweep.main(argv) == 0
    assert {p: p.stat().st_mtime_ns for p in files} == stamps


def test_a_failed_training_is_listed_and_nothing_is_evaluated(databases, tmp_path, capsys) -> None:
    argv = ["--data", str(tmp_path / "missing"), "--test", str(databases / "test.parquet")]
    argv += ["--models", str(tmp_path / "m"), "--out", str(tmp_path / "r"), "--methods", "mean"]
    argv += ["--seeds", "0", "--workers", "1"]
    assert sweep.main(argv) == 1
    captured = capsys.readouterr()
    assert "FAILED mean_s0: SweepError: scoop_train exited 2 for mean_s0" in captured.out
    assert "not evaluating" in captured.err and not (tmp_path / "r").exists()


@pytest.mark.parametrize("grid", ["lr-mean", "lr-mean=", "=1,2", "lr-mean=1,,2"])
def test_a_bad_grid_exits_2(grid, tmp_path) -> None:
    with pytest.raises(SystemExit) as exc:
        sweep.main(["--data", "d", "--test", "t", "--models", "m", "--out", "o", "--grid", grid])
    assert exc.value.code == 2
