"""Neural building blocks: the shared CNN feature extractor and the fully connected heads.

The extractor sees only the patch; (depth, stiffness) are joined after it, so the CNN runs
once per distinct (x, y, yaw) and every (depth, stiffness) variant reuses its features.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import nn

from scoop_model.errors import ModelError

VOLUME_TRANSFORMS = ("none", "sqrt")


@dataclass(frozen=True)
class Architecture:
    """Sizes of the networks (saved in every model header).

    ``kernel_folds``: fold extractors a DeepGP keeps for its kernel (CoDeGa's fold-average
    design), 0 when the kernel reads the mean's extractor.
    """

    channels: int = 4
    patch_size: int = 32
    conv_channels: tuple[int, ...] = (16, 32, 32, 64)
    feature_dim: int = 64
    head_hidden: tuple[int, ...] = (64, 32)
    kernel_dim: int = 16
    cnp_representation: int = 64
    action_dim: int = 2
    kernel_folds: int = 0

    def to_json(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_json(data: dict) -> Architecture:
        fields = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
        return Architecture(**fields)


@dataclass(frozen=True)
class InputScaling:
    """Fixed input normalisation (saved in every model header).

    Patch RGB in [0, 1] is centred at 0.5; the depth channel (m, relative to the start
    surface) is divided by ``patch_depth_scale``. Scoop depth (m) is centred and scaled;
    stiffness 0/1 becomes -1/+1. Volumes (m^3) are mapped by ``volume_transform`` (``none``:
    the volume; ``sqrt``: its square root, m^1.5) and standardised with ``volume_mean`` and
    ``volume_std`` (of the transformed training volumes): the model's target. Its Gaussian
    predictions are turned back into a mean and std in m^3 by ``from_target``.
    """

    patch_depth_scale: float = 0.05
    depth_center: float = 0.055
    depth_scale: float = 0.0144
    volume_mean: float = 0.0
    volume_std: float = 1.0e-5
    extra: dict = field(default_factory=dict)
    volume_transform: str = "none"

    def __post_init__(self) -> None:
        if self.volume_transform not in VOLUME_TRANSFORMS:
            raise ModelError(
                f"volume_transform must be one of {' | '.join(VOLUME_TRANSFORMS)}, got {self.volume_transform!r}"
            )

    def transformed(self, volume_m3: np.ndarray) -> np.ndarray:
        """(N,) m^3 -> (N,) float64 transformed volume (before standardising)."""
        v = np.asarray(volume_m3, dtype=np.float64)
        return np.sqrt(np.maximum(v, 0.0)) if self.volume_transform == "sqrt" else v

    def to_target(self, volume_m3: np.ndarray) -> np.ndarray:
        """(N,) m^3 -> (N,) float64 standardised model target."""
        return (self.transformed(volume_m3) - self.volume_mean) / self.volume_std

    def from_target(self, mean: np.ndarray, var: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gaussian N(mean, var) on the standardised target, (N,) each -> (mean, std) in m^3.

        ``sqrt``: u = sqrt(volume) ~ N(m, s^2) gives E[u^2] = m^2 + s^2 and
        Var[u^2] = 4 m^2 s^2 + 2 s^4 (moment matching: a std that grows with the volume).
        """
        m = np.asarray(mean, dtype=np.float64) * self.volume_std + self.volume_mean
        s2 = np.asarray(var, dtype=np.float64) * self.volume_std**2
        if self.volume_transform == "sqrt":
            return m * m + s2, np.sqrt(4.0 * m * m * s2 + 2.0 * s2 * s2)
        return m, np.sqrt(s2)

    def to_json(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_json(data: dict) -> InputScaling:
        return InputScaling(**data)


def action_inputs(depth_m: torch.Tensor, stiffness: torch.Tensor, scaling: InputScaling) -> torch.Tensor:
    """Normalised action inputs.

    depth_m: (N,) metres; stiffness: (N,) 0 = soft, 1 = hard. Returns (N, 2) float32.
    """
    d = (depth_m.to(torch.float32) - scaling.depth_center) / scaling.depth_scale
    s = stiffness.to(torch.float32) * 2.0 - 1.0
    return torch.stack([d, s], dim=-1)


def mlp(sizes: list[int]) -> nn.Sequential:
    """Fully connected layers with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class FeatureExtractor(nn.Module):
    """Stride-2 CNN on the RGB-D patch.

    Input (B, C, H, W) float32: RGB in [0, 1] and depth in m relative to the start
    surface. Output (B, feature_dim).
    """

    def __init__(self, arch: Architecture, scaling: InputScaling) -> None:
        super().__init__()
        self.arch = arch
        self.patch_depth_scale = float(scaling.patch_depth_scale)
        convs: list[nn.Module] = []
        c_in = arch.channels
        size = arch.patch_size
        for c_out in arch.conv_channels:
            convs += [nn.Conv2d(c_in, c_out, kernel_size=3, stride=2, padding=1), nn.ReLU()]
            c_in = c_out
            size = (size + 1) // 2
        self.convs = nn.Sequential(*convs)
        self.fc = nn.Sequential(nn.Flatten(), nn.Linear(c_in * size * size, arch.feature_dim), nn.ReLU())

    def normalise(self, patches: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) raw patch -> network input: RGB - 0.5, depth / scale, NaN -> 0."""
        x = torch.nan_to_num(patches.to(torch.float32), nan=0.0)
        rgb = x[:, :3] - 0.5
        depth = x[:, 3:] / self.patch_depth_scale
        return torch.cat([rgb, depth], dim=1)

    def forward(self, patches: torch.Tensor) -> torch.Tensor:
        return self.fc(self.convs(self.normalise(patches)))


class Head(nn.Module):
    """Fully connected head on [CNN features, action inputs]: (B, F), (B, 2) -> (B, out)."""

    def __init__(self, in_dim: int, hidden: tuple[int, ...], out_dim: int) -> None:
        super().__init__()
        self.net = mlp([in_dim, *hidden, out_dim])

    def forward(self, features: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([features, actions], dim=-1))

    def forward_indexed(
        self, features: torch.Tensor, index: torch.Tensor, actions: torch.Tensor
    ) -> torch.Tensor:
        """Same as ``forward(features[index], actions)`` with the first layer's feature part
        computed once per distinct row: (P, F), (N,) long, (N, 2) -> (N, out)."""
        first = self.net[0]
        f_dim = features.shape[-1]
        h = (features @ first.weight[:, :f_dim].T)[index] + actions @ first.weight[:, f_dim:].T + first.bias
        return self.net[1:](h)
