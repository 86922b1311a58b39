"""Training configuration: bad hyper-parameters are refused with the field and its range."""

import math
import re

import pytest

from scoop_model import train
from scoop_model.config import TrainConfig
from scoop_model.errors import ModelError


def test_the_defaults_are_the_papers_and_valid() -> None:
    cfg = TrainConfig()
    assert (cfg.lr_mean, cfg.lr_kernel, cfg.patience, cfg.val_fraction) == (5e-3, 1e-2, 5, 0.1)
    assert cfg.patience_kernel == 15  # ours: the paper's 5 stops CoDeGa's kernel on its plateau


@pytest.mark.parametrize(
    ("field", "value", "range_text"),
    [
        ("lr_mean", 0.0, "(0, 1]"),
        ("lr_kernel", -1e-3, "(0, 1]"),
        ("lr_dkmt", math.nan, "(0, 1]"),
        ("lr_cnp", 2.0, "(0, 1]"),
        ("val_fraction", 0.9, "(0, 0.5]"),
        ("patience", 0, "1..1000"),
        ("patience", 2.5, "1..1000"),
        ("patience_kernel", 0, "1..1000"),
        ("max_epochs_mean", 0, "1..100000"),
        ("batch_size", True, "1..1048576"),
        ("folds", -2, "1..100"),
        ("cnp_val_tasks", 0, "1..1000"),
        ("seed", -1, "0..4294967295"),
    ],
)
def test_an_out_of_range_field_is_named_with_its_range(field, value, range_text) -> None:
    with pytest.raises(ModelError, match=rf"{field} must be .* in {re.escape(range_text)}, got"):
        TrainConfig(**{field: value})


def test_every_bad_field_is_listed_at_once() -> None:
    with pytest.raises(ModelError) as info:
        TrainConfig(lr_mean=-1.0, patience=0)
    assert "lr_mean" in str(info.value) and "patience" in str(info.value)


def test_scoop_train_refuses_a_bad_learning_rate_before_loading_data(tmp_path, capsys) -> None:
    argv = ["--method", "codega", "--data", str(tmp_path / "missing"), "--out", str(tmp_path / "m")]
    assert train.main([*argv, "--lr-mean", "-0.01", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "lr_mean must be a number in (0, 1], got -0.01" in err
    assert not list(tmp_path.iterdir())  # nothing written


def test_scoop_train_refuses_a_patch_spec_that_is_not_json(tmp_path, capsys) -> None:
    argv = ["--method", "mean", "--data", str(tmp_path), "--out", str(tmp_path / "m")]
    assert train.main([*argv, "--patch-spec", "{size: 3", "--no-progress"]) == 2
    assert "--patch-spec must be a JSON object" in capsys.readouterr().err


def test_the_deep_means_validation_is_drawn_as_scoops_or_as_whole_terrains() -> None:
    import numpy as np

    from scoop_model.mean_fit import validation_rows

    sizes = [100] * 20
    val, tr = validation_rows(sizes, TrainConfig(seed=3), np.random.default_rng(3))
    perm = np.random.default_rng(3).permutation(2000)  # the paper's split, as it always was drawn
    assert np.array_equal(val, perm[:200]) and np.array_equal(tr, perm[200:])
    val, tr = validation_rows(sizes, TrainConfig(val_split="terrains"), np.random.default_rng(0))
    held = set(val // 100)
    assert len(held) == 2 and len(val) == 200  # 10 % of 20 terrains, each with all its rows
    assert not held & set(tr // 100) and len(tr) == 1800
    one, _ = validation_rows([50, 60], TrainConfig(val_split="terrains"), np.random.default_rng(0))
    assert len(one) in (50, 60)  # at least one terrain, never all
    with pytest.raises(ModelError, match=r"val_split must be one of scoops \| terrains"):
        TrainConfig(val_split="rows")
