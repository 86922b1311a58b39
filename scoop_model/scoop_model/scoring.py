"""Scoring core: mean and std of the scooped volume for candidate actions, given a support set.

The CNN runs once per distinct patch (distinct (x, y, yaw)); every candidate refers to its
patch by index, so the 8 (depth, stiffness) variants of a patch reuse its features. Features
are cached per (model, observation id). No rclpy here: ``scoring_node`` converts messages
(``conversions``) and calls ``Scorer.score``.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
import torch

from scoop_model.errors import ModelError
from scoop_model.model_io import LoadedModel

DEPTH_LIMITS_M = (0.0, 0.2)


class ScoreStatus(IntEnum):
    """Error codes; the same values as scoop_msgs/srv/ScoreActions.srv."""

    SUCCESS = 0
    UNKNOWN_MODEL = 1
    INVALID_REQUEST = 2
    EMPTY_REQUEST = 3
    TOO_LARGE = 4
    UNKNOWN_OBSERVATION = 5
    MODEL_ERROR = 6
    BUSY = 7


class ScoringError(ModelError):
    """A request that cannot be scored; ``code`` is its ``ScoreStatus``."""

    def __init__(self, code: ScoreStatus, message: str) -> None:
        super().__init__(message)
        self.code = code


def _empty_patches() -> np.ndarray:
    return np.zeros((0, 0, 0, 0), dtype=np.float32)


@dataclass
class ScoreRequest:
    """One scoring request in numpy form.

    patches: (P, C, H, W) float32 distinct patches (P may be 0 when the observation is cached);
    patch_index: (N,) index into patches; scoop_depth: (N,) m; stiffness: (N,) 0 soft / 1 hard;
    support_*: S earlier scoops on this terrain (patches (S, C, H, W), depth m, stiffness,
    volume m^3).
    """

    patch_index: np.ndarray
    scoop_depth: np.ndarray
    stiffness: np.ndarray
    patches: np.ndarray = field(default_factory=_empty_patches)
    model: str = ""
    observation_id: str = ""
    support_patches: np.ndarray = field(default_factory=_empty_patches)
    support_depth: np.ndarray = field(default_factory=lambda: np.zeros(0))
    support_stiffness: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.uint8))
    support_volume: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass
class ScoreResult:
    model: str
    mean: np.ndarray
    std: np.ndarray


def patches_from_flat(flat: np.ndarray, channels: int, height: int, width: int, name: str) -> np.ndarray:
    """(K*C*H*W,) -> (K, C, H, W) float32, or INVALID_REQUEST when the sizes do not fit."""
    flat = np.asarray(flat, dtype=np.float32).reshape(-1)
    size = int(channels) * int(height) * int(width)
    if flat.size == 0:
        return np.zeros((0, int(channels), int(height), int(width)), dtype=np.float32)
    if size == 0 or flat.size % size:
        raise ScoringError(
            ScoreStatus.INVALID_REQUEST,
            f"{name} has {flat.size} values, not a multiple of channels*height*width = "
            f"{channels}*{height}*{width} = {size}",
        )
    return flat.reshape(-1, int(channels), int(height), int(width))


class Scorer:
    """Holds the loaded models and the per-observation feature cache."""

    def __init__(
        self, models: dict[str, LoadedModel], default: str, max_candidates: int = 20000, cache_size: int = 8
    ) -> None:
        if default not in models:
            raise ModelError(
                f"default model {default!r} is not among the loaded models: {', '.join(models) or 'none'}"
            )
        self.models = dict(models)
        self.default = default
        self.max_candidates = int(max_candidates)
        self.cache_size = int(cache_size)
        self._cache: OrderedDict[tuple[str, str], torch.Tensor] = OrderedDict()

    def clear_cache(self) -> None:
        self._cache.clear()

    def _invalid(self, message: str) -> ScoringError:
        return ScoringError(ScoreStatus.INVALID_REQUEST, message)

    def _check_patches(self, model: LoadedModel, patches: np.ndarray, name: str) -> None:
        if len(patches) and tuple(patches.shape[1:]) != model.patch_shape:
            raise self._invalid(
                f"{name} are {tuple(patches.shape[1:])} (C, H, W); model {model.name} takes {model.patch_shape}"
            )
        if not np.all(np.isfinite(patches)):
            raise self._invalid(f"{name} contain NaN or infinite values")

    def _check_actions(self, depth: np.ndarray, stiffness: np.ndarray, n: int, name: str) -> None:
        if len(depth) != n or len(stiffness) != n:
            raise self._invalid(
                f"{name}: {n} entries expected, got scoop_depth {len(depth)} and stiffness {len(stiffness)}"
            )
        if not np.all(np.isfinite(depth)):
            raise self._invalid(f"{name} scoop_depth contains NaN or infinite values")
        if np.any((depth < DEPTH_LIMITS_M[0]) | (depth > DEPTH_LIMITS_M[1])):
            raise self._invalid(
                f"{name} scoop_depth must lie in [{DEPTH_LIMITS_M[0]}, {DEPTH_LIMITS_M[1]}] m"
            )
        bad = ~np.isin(stiffness, (0, 1))
        if np.any(bad):
            raise self._invalid(
                f"{name} stiffness {int(stiffness[bad][0])} is invalid; valid: 0 (STIFFNESS_SOFT), 1 (STIFFNESS_HARD)"
            )

    def features(self, model: LoadedModel, observation_id: str, patches: np.ndarray) -> torch.Tensor:
        """CNN features of the distinct patches, from the cache or computed (and cached)."""
        key = (model.name, observation_id)
        if len(patches) == 0:
            if not observation_id:
                raise self._invalid("patches is empty and observation_id is empty: nothing to score")
            if key not in self._cache:
                raise ScoringError(
                    ScoreStatus.UNKNOWN_OBSERVATION,
                    f"observation {observation_id!r} has no cached features for model {model.name}; send its patches",
                )
            self._cache.move_to_end(key)
            return self._cache[key]
        feats = model.encode(patches)
        if observation_id:
            self._cache[key] = feats
            self._cache.move_to_end(key)
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        return feats

    def score(self, req: ScoreRequest) -> ScoreResult:
        """Validate and score a request; raises ScoringError with the status code."""
        name = req.model or self.default
        if name not in self.models:
            raise ScoringError(
                ScoreStatus.UNKNOWN_MODEL,
                f"no model named {name!r} is loaded; loaded: {', '.join(sorted(self.models))}",
            )
        model = self.models[name]
        index = np.asarray(req.patch_index).reshape(-1)
        n = len(index)
        if n == 0:
            raise ScoringError(ScoreStatus.EMPTY_REQUEST, "no candidate actions (patch_index is empty)")
        if n > self.max_candidates:
            raise ScoringError(
                ScoreStatus.TOO_LARGE, f"{n} candidates exceed max_candidates = {self.max_candidates}"
            )
        depth = np.asarray(req.scoop_depth, dtype=np.float64).reshape(-1)
        stiff = np.asarray(req.stiffness).reshape(-1)
        self._check_actions(depth, stiff, n, "candidates")
        self._check_patches(model, req.patches, "patches")
        s_patches = req.support_patches
        s_depth = np.asarray(req.support_depth, dtype=np.float64).reshape(-1)
        s_stiff = np.asarray(req.support_stiffness).reshape(-1)
        s_vol = np.asarray(req.support_volume, dtype=np.float64).reshape(-1)
        n_s = len(s_vol)
        if len(s_patches) != n_s:
            raise self._invalid(
                f"support_patches holds {len(s_patches)} patches but support_volume {n_s} volumes"
            )
        self._check_actions(s_depth, s_stiff, n_s, "support")
        self._check_patches(model, s_patches, "support_patches")
        if not np.all(np.isfinite(s_vol)):
            raise self._invalid("support_volume contains NaN or infinite values")
        feats = self.features(model, req.observation_id, req.patches)
        if index.min() < 0 or index.max() >= len(feats):
            raise self._invalid(
                f"patch_index must lie in [0, {len(feats) - 1}], got values in [{index.min()}, {index.max()}]"
            )
        try:
            s_feats = model.encode(s_patches) if n_s else feats[:0]
            mean, std = model.predict(feats, depth, stiff, s_feats, s_depth, s_stiff, s_vol, index_q=index)
        except ScoringError:
            raise
        except ModelError as exc:
            raise ScoringError(ScoreStatus.MODEL_ERROR, f"model {name} failed: {exc}") from exc
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(std))):
            raise ScoringError(ScoreStatus.MODEL_ERROR, f"model {name} produced non-finite scores")
        return ScoreResult(name, mean, std)
