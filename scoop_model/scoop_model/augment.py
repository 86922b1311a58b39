"""Data augmentation of the paper: vertical flip (mean and kernel), hue jitter and depth noise (mean).

Patches are yaw-aligned with the drag direction along the patch's width (columns), so a
vertical flip (reversing the rows) mirrors the terrain across the drag line and leaves the
scooped volume unchanged.
"""

from __future__ import annotations

import math

import torch


def vertical_flip(patches: torch.Tensor, generator: torch.Generator, p: float = 0.5) -> torch.Tensor:
    """Flip each (B, C, H, W) patch's rows with probability ``p``."""
    flip = torch.rand(patches.shape[0], generator=generator) < p
    out = patches.clone()
    out[flip] = torch.flip(patches[flip], dims=[-2])
    return out


def hue_jitter(patches: torch.Tensor, generator: torch.Generator, max_shift: float = 0.05) -> torch.Tensor:
    """Rotate each patch's RGB about the grey axis by a random hue angle.

    max_shift is a fraction of a full turn (0.05 = +-18 deg). Brightness (the projection on
    the grey axis) is kept; values are clipped to [0, 1]. (B, C, H, W) -> same.
    """
    b = patches.shape[0]
    theta = (torch.rand(b, generator=generator) * 2 - 1) * max_shift * 2 * math.pi
    cos, sin = torch.cos(theta), torch.sin(theta)
    third = 1.0 / 3.0
    root = math.sqrt(third)
    # Rodrigues rotation about the unit grey axis (1, 1, 1)/sqrt(3).
    rot = torch.empty(b, 3, 3)
    rot[:, 0, 0] = cos + third * (1 - cos)
    rot[:, 0, 1] = third * (1 - cos) - root * sin
    rot[:, 0, 2] = third * (1 - cos) + root * sin
    rot[:, 1, 0] = third * (1 - cos) + root * sin
    rot[:, 1, 1] = cos + third * (1 - cos)
    rot[:, 1, 2] = third * (1 - cos) - root * sin
    rot[:, 2, 0] = third * (1 - cos) - root * sin
    rot[:, 2, 1] = third * (1 - cos) + root * sin
    rot[:, 2, 2] = cos + third * (1 - cos)
    rgb = torch.einsum("bij,bjhw->bihw", rot, patches[:, :3]).clamp(0.0, 1.0)
    return torch.cat([rgb, patches[:, 3:]], dim=1)


def depth_noise(patches: torch.Tensor, generator: torch.Generator, sigma_m: float = 0.002) -> torch.Tensor:
    """Add Gaussian noise (sigma_m metres) to the depth channel of (B, C, H, W) patches."""
    noise = torch.randn(patches[:, 3:].shape, generator=generator) * sigma_m
    return torch.cat([patches[:, :3], patches[:, 3:] + noise], dim=1)


def augment_mean(
    patches: torch.Tensor, generator: torch.Generator, max_hue_shift: float = 0.05
) -> torch.Tensor:
    """All three augmentations used when training the deep mean (``max_hue_shift``: hue_jitter's)."""
    return depth_noise(hue_jitter(vertical_flip(patches, generator), generator, max_hue_shift), generator)
