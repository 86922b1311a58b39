"""Saved models: safetensors weights + a JSON header; loading never executes code.

A model NAME is two files: ``NAME.json`` (format, method, architecture, input scaling,
patch spec, training record, versions) and ``NAME.safetensors`` (every tensor of the
module's state dict). ``LoadedModel`` wraps a loaded module in SI units.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import gpytorch
import numpy as np
import torch
from safetensors.torch import load_file, save_file
from torch import nn

from scoop_model.cnp import CNP
from scoop_model.deep_gp import DeepGP, MeanOnly
from scoop_model.errors import ModelError
from scoop_model.features import Architecture, InputScaling, action_inputs

FORMAT = "scoop_model/1"
METHODS = {"codega": DeepGP, "dkmt": DeepGP, "cnp": CNP, "mean": MeanOnly}


def model_paths(path: str | os.PathLike) -> tuple[Path, Path]:
    """(header, weights) for a path given with or without a .json/.safetensors suffix."""
    p = Path(path)
    if p.suffix in (".json", ".safetensors"):
        p = p.with_suffix("")
    # appended, not with_suffix: a stem may hold a dot of its own (scoop_sweep's hue-jitter-0.5)
    return p.with_name(p.name + ".json"), p.with_name(p.name + ".safetensors")


def versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    try:
        own = version("scoop_model")
    except PackageNotFoundError:
        own = "0.1.0"
    return {
        "torch": torch.__version__,
        "gpytorch": gpytorch.__version__,
        "numpy": np.__version__,
        "scoop_model": own,
    }


def save_model(module: nn.Module, method: str, path: str | os.PathLike, patch: dict, training: dict) -> Path:
    """Write ``path``.json and ``path``.safetensors; returns the header path."""
    if method not in METHODS:
        raise ModelError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")
    header_path, weights_path = model_paths(path)
    header_path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().contiguous().clone() for k, v in module.state_dict().items()}
    save_file(state, str(weights_path), metadata={"format": FORMAT, "method": method})
    header = {
        "format": FORMAT,
        "name": header_path.stem,
        "method": method,
        "architecture": module.arch.to_json(),
        "scaling": module.scaling.to_json(),
        "patch": patch,
        "training": training,
        "versions": versions(),
        "weights": weights_path.name,
    }
    header_path.write_text(json.dumps(header, indent=2, sort_keys=True) + "\n")
    return header_path


def load_model(path: str | os.PathLike, name: str | None = None) -> LoadedModel:
    """Load a saved model (weights only; no pickle)."""
    header_path, weights_path = model_paths(path)
    if not header_path.is_file() or not weights_path.is_file():
        raise ModelError(f"model {path}: need both {header_path} and {weights_path}")
    try:
        header = json.loads(header_path.read_text())
    except json.JSONDecodeError as exc:
        raise ModelError(f"model header {header_path} is not valid JSON: {exc}") from exc
    if header.get("format") != FORMAT:
        raise ModelError(f"model header {header_path}: format {header.get('format')!r}, expected {FORMAT!r}")
    method = header.get("method")
    if method not in METHODS:
        raise ModelError(
            f"model header {header_path}: unknown method {method!r}; valid: {', '.join(METHODS)}"
        )
    arch = Architecture.from_json(header["architecture"])
    scaling = InputScaling.from_json(header["scaling"])
    module = METHODS[method](arch, scaling)
    state = load_file(str(weights_path))
    missing, unexpected = module.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise ModelError(f"model {weights_path}: missing tensors {missing}, unexpected tensors {unexpected}")
    module.eval()
    return LoadedModel(name or header.get("name", header_path.stem), method, header, module)


@dataclass
class LoadedModel:
    """A trained model in SI units: patches in, volumes (m^3) out."""

    name: str
    method: str
    header: dict
    module: nn.Module

    @property
    def patch_shape(self) -> tuple[int, int, int]:
        a = self.module.arch
        return (a.channels, a.patch_size, a.patch_size)

    @property
    def adaptive(self) -> bool:
        return self.method != "mean"

    def check_patches(self, patches: np.ndarray) -> None:
        if patches.ndim != 4 or tuple(patches.shape[1:]) != self.patch_shape:
            raise ModelError(
                f"model {self.name} takes patches (P, {', '.join(map(str, self.patch_shape))}), got {patches.shape}"
            )

    def encode(self, patches: np.ndarray, batch: int = 1024) -> torch.Tensor:
        """(P, C, H, W) float32 patches -> (P, F) CNN features (no gradient)."""
        self.check_patches(patches)
        with torch.inference_mode():
            x = torch.as_tensor(np.ascontiguousarray(patches, dtype=np.float32))
            if len(x) == 0:
                return torch.zeros(0, getattr(self.module, "feature_width", self.module.arch.feature_dim))
            return torch.cat([self.module.encode(x[i : i + batch]) for i in range(0, len(x), batch)])

    def actions(self, depth_m: np.ndarray, stiffness: np.ndarray) -> torch.Tensor:
        return action_inputs(
            torch.as_tensor(np.asarray(depth_m, dtype=np.float64)),
            torch.as_tensor(np.asarray(stiffness)),
            self.module.scaling,
        )

    def predict(
        self,
        features_q: torch.Tensor,
        depth_q: np.ndarray,
        stiffness_q: np.ndarray,
        features_s: torch.Tensor,
        depth_s: np.ndarray,
        stiffness_s: np.ndarray,
        volume_s: np.ndarray,
        index_q: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Mean and std (m^3, float64, (N,)) of the volume at N queries given S support scoops.

        features_*: (N, F) / (S, F) from ``encode``; depth (m), stiffness (0/1), volume (m^3).
        With ``index_q`` (N,), features_q holds (P, F) distinct patches' features and query i
        uses row index_q[i] (the CNN-once-per-patch path).
        """
        mean, var = self.predict_target(
            features_q, depth_q, stiffness_q, features_s, depth_s, stiffness_s, volume_s, index_q
        )
        return self.module.scaling.from_target(mean, var)

    def predict_target(
        self,
        features_q: torch.Tensor,
        depth_q: np.ndarray,
        stiffness_q: np.ndarray,
        features_s: torch.Tensor,
        depth_s: np.ndarray,
        stiffness_s: np.ndarray,
        volume_s: np.ndarray,
        index_q: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The model's own Gaussian N(mean, var) on the standardised target (``InputScaling``:
        the square root of the volume for a sqrt-target model), (N,) float64 each; arguments as
        ``predict``, whose m^3 figures are this Gaussian's moments."""
        idx = None if index_q is None else torch.as_tensor(np.asarray(index_q), dtype=torch.long)
        y_s = torch.as_tensor(self.module.scaling.to_target(volume_s))
        with torch.inference_mode():
            mean, var = self.module.predict(
                features_q,
                self.actions(depth_q, stiffness_q),
                features_s,
                self.actions(depth_s, stiffness_s),
                y_s,
                idx,
            )
        return mean.numpy().astype(np.float64), var.numpy().astype(np.float64)
