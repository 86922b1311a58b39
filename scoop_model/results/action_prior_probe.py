"""Probe: Table II when CoDeGa's deep kernel adapts a prior mean that knows only the action.

The prior is a least-squares fit of the model's target (sqrt volume, standardised) on the
scoop depth (quadratic) and stiffness over the offline database, with no patch; the kernel is
the CoDeGa model's own (its latents, outputscale and noise). Everything runs on the model's
target scale with ``scoop_model.diagnose.TaskGP`` and the Table II trial of ``diagnose.trial``
(UCB gamma 2, and gamma 0: greedy on the posterior mean). Beside it: the same kernel on the
model's own deep mean, and each prior greedily with no adaptation. Judged on the test
database, so a probe, not a fit.

    source tools/env.sh && python scoop_model/results/action_prior_probe.py runs/m_def runs/db/offline runs/db/test
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from scoop_model.dataset import load_tasks, spec_from_json
from scoop_model.diagnose import TaskGP, deep_mean, kernel_latent, trial
from scoop_model.evaluate import deployment_excluded
from scoop_model.model_io import load_model


def action_design(depth: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """(N, 6): 1, d, d^2 and the same times the stiffness (d: the depth, centred and scaled)."""
    d = (np.asarray(depth, dtype=np.float64) - 0.055) / 0.0144
    s = np.asarray(stiffness, dtype=np.float64)
    return np.stack([np.ones_like(d), d, d * d, s, s * d, s * d * d], axis=1)


def main(models: str, offline: str, test: str) -> None:
    torch.set_num_threads(2)
    columns = ["scoop_depth", "stiffness", "scooped_volume"]
    tables = [pq.read_table(f, columns=columns) for f in sorted(Path(offline).glob("terrain_*.parquet"))]
    depth, stiff, vol = (np.concatenate([t[c].to_numpy() for t in tables]) for c in columns)
    for seed in (0, 1, 2):
        m = load_model(f"{models}/codega_s{seed}")
        scaling = m.module.scaling
        y = scaling.to_target(vol)
        coef, *_ = np.linalg.lstsq(action_design(depth, stiff), y, rcond=None)
        r2 = 1.0 - np.mean((action_design(depth, stiff) @ coef - y) ** 2) / np.var(y)
        gp = m.module.gp
        outputscale, noise = float(gp.outputscale.detach()), float(gp.noise.detach())
        attempts: dict[str, list[int]] = {}
        for t in load_tasks(test, spec_from_json(m.header["patch"]["spec"])):
            if deployment_excluded(t):
                continue
            feats = m.encode(t.patches)
            z = kernel_latent(m, t, feats)  # (G, N, L), already divided by the lengthscale
            sq = (z * z).sum(-1)
            d2 = np.clip(sq[:, :, None] - 2 * z @ z.transpose(0, 2, 1) + sq[:, None, :], 0.0, None)
            kernel = outputscale * np.exp(-0.5 * d2).mean(0)
            target = replace(t, volume=scaling.to_target(t.volume))
            action_prior = action_design(t.depth, t.stiffness) @ coef
            deep = scaling.to_target(np.maximum(deep_mean(m, t, feats), 0.0))
            runs = {
                "action prior, greedy": (
                    TaskGP(target, action_prior, kernel, noise, 1.0, adaptive=False),
                    2.0,
                ),
                "action prior + kernel": (TaskGP(target, action_prior, kernel, noise, 1.0), 2.0),
                "action prior + kernel, gamma 0": (TaskGP(target, action_prior, kernel, noise, 1.0), 0.0),
                "deep mean, greedy": (TaskGP(target, deep, kernel, noise, 1.0, adaptive=False), 2.0),
                "deep mean + kernel": (TaskGP(target, deep, kernel, noise, 1.0), 2.0),
            }
            for name, (predictor, gamma) in runs.items():
                attempts.setdefault(name, []).append(trial(predictor, target, gamma)[0])
        print(f"seed {seed}: action-only fit R^2 {r2:.3f} on the offline database")
        for name, a in attempts.items():
            print(f"  {name:32s} {np.mean(a):5.2f} attempts (max {max(a)})", flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:4])
