"""Damaged and foreign model files: the scorer's loader names the file and the reason in one line."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from scoop_model import synthetic
from scoop_model.dataset import spec_to_json
from scoop_model.deep_gp import DeepGP
from scoop_model.errors import ModelError
from scoop_model.features import Architecture, InputScaling
from scoop_model.model_files import load_one_model
from scoop_model.model_io import model_paths, save_model
from scoop_model.scoring_node import load_models


def save_tiny(path, arch: Architecture | None = None):
    torch.manual_seed(3)
    m = DeepGP(arch or Architecture(), InputScaling(volume_mean=3e-5, volume_std=2e-5)).eval()
    return save_model(m, "codega", path, {"spec": spec_to_json(synthetic.SPEC)}, {"command": "test"})


def damage(kind: str, tmp_path):
    """A model file damaged as ``kind``; returns the path to load and the file the error must name."""
    header = save_tiny(tmp_path / kind)
    header_path, weights = model_paths(header)
    data = weights.read_bytes()
    rng = np.random.default_rng(0)
    if kind == "truncated":
        weights.write_bytes(data[: len(data) // 2])
    elif kind == "random":
        weights.write_bytes(rng.bytes(len(data)))
    elif kind == "empty":
        weights.write_bytes(b"")
    elif kind == "missing":
        weights.unlink()
    elif kind == "wrong-architecture":  # weights of a wider network under this header
        other = save_tiny(tmp_path / "wide", Architecture(feature_dim=32))
        weights.write_bytes(model_paths(other)[1].read_bytes())
    elif kind == "header-not-json":
        header_path.write_bytes(rng.bytes(200))
        return header, header_path
    elif kind == "header-without-architecture":
        h = json.loads(header_path.read_text())
        del h["architecture"]
        header_path.write_text(json.dumps(h))
        return header, header_path
    return header, weights


KINDS = [
    "truncated",
    "random",
    "empty",
    "missing",
    "wrong-architecture",
    "header-not-json",
    "header-without-architecture",
]


@pytest.mark.parametrize("kind", KINDS)
def test_a_bad_model_is_one_model_error_naming_the_file(kind, tmp_path):
    path, named = damage(kind, tmp_path)
    with pytest.raises(ModelError) as err:
        load_one_model(str(path))
    message = str(err.value)
    assert "\n" not in message and (str(named) in message or named.name in message), message
    with pytest.raises(ModelError):  # the default model too, and an extra model by name
        load_models(str(path), [])
    good = save_tiny(tmp_path / "good")
    with pytest.raises(ModelError, match=kind):
        load_models(str(good), [f"x={path}"])


def test_a_good_model_loads(tmp_path):
    models, default = load_models(str(save_tiny(tmp_path / "good")), [""])
    assert default == "good" and list(models) == ["good"]


def test_scoop_evaluate_names_a_bad_model_in_one_line(tmp_path, capsys):
    from scoop_model.evaluate import main

    path, named = damage("truncated", tmp_path)
    assert main(["--data", str(tmp_path / "none"), "--models", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named.name in err[0] and not (tmp_path / "o").exists(), err


@pytest.mark.parametrize("flags", [["--draws", "0"], ["--threads", "0"], ["--seed", "-1"], ["--draws", "x"]])
def test_scoop_evaluate_refuses_bad_values(flags, tmp_path, capsys):
    from scoop_model.evaluate import main

    with pytest.raises(SystemExit) as exit_:
        main(["--data", "d", "--models", "m", "--out", str(tmp_path / "o"), *flags])
    assert exit_.value.code == 2 and "argument " + flags[0] in capsys.readouterr().err


def test_a_model_stem_with_a_dot_of_its_own_keeps_it(tmp_path):
    """scoop_sweep names a grid point's model ``codega_s0_hue-jitter-0.5``: its files keep the 0.5."""
    stem = tmp_path / "codega_s0_hue-jitter-0.5"
    header = save_tiny(stem)
    assert model_paths(stem) == (
        tmp_path / "codega_s0_hue-jitter-0.5.json",
        tmp_path / "codega_s0_hue-jitter-0.5.safetensors",
    )
    assert model_paths(header) == model_paths(stem) and header.is_file() and model_paths(stem)[1].is_file()
    assert load_one_model(str(stem)) is not None
