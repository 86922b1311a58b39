"""CNP baseline (Garnelo et al. 2018): a task representation from the support set.

The same CNN features feed an encoder on (features, action, volume) whose outputs are
averaged into the task representation r; a decoder on (features, action, r) gives the
mean and standard deviation of the volume. Training: each epoch splits every task into a
support set of 5 and a query set of 95 and minimises the query NLL; early stopping with
patience 5 on the loss of 6 held-out validation tasks. At 0-shot r = 0.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from scoop_model.augment import vertical_flip
from scoop_model.config import TrainConfig
from scoop_model.early_stopping import EarlyStopping
from scoop_model.errors import ModelError
from scoop_model.features import Architecture, FeatureExtractor, InputScaling, action_inputs, mlp
from scoop_model.mean_fit import normalise_volume
from scoop_model.tasks import Task

MIN_STD = 0.01


class CNP(nn.Module):
    """Conditional neural process on CNN features; ``predict`` as ``DeepGP.predict``."""

    method = "cnp"

    def __init__(self, arch: Architecture, scaling: InputScaling) -> None:
        super().__init__()
        self.arch = arch
        self.scaling = scaling
        in_dim = arch.feature_dim + arch.action_dim
        r = arch.cnp_representation
        self.extractor = FeatureExtractor(arch, scaling)
        self.encoder = mlp([in_dim + 1, *arch.head_hidden, r])
        self.decoder = mlp([in_dim + r, *arch.head_hidden, 2])

    def encode(self, patches: torch.Tensor) -> torch.Tensor:
        return self.extractor(patches)

    def representation(
        self, features_s: torch.Tensor, actions_s: torch.Tensor, y_s: torch.Tensor
    ) -> torch.Tensor:
        """(S, F), (S, 2), (S,) -> (R,); the zero vector when S = 0."""
        if features_s.shape[0] == 0:
            return torch.zeros(self.arch.cnp_representation)
        h = self.encoder(torch.cat([features_s, actions_s, y_s.to(torch.float32).unsqueeze(-1)], dim=-1))
        return h.mean(dim=0)

    def decode(
        self, features_q: torch.Tensor, actions_q: torch.Tensor, r: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(N, F), (N, 2), (R,) -> mean (N,), std (N,)."""
        out = self.decoder(torch.cat([features_q, actions_q, r.expand(features_q.shape[0], -1)], dim=-1))
        return out[:, 0], MIN_STD + nn.functional.softplus(out[:, 1])

    def predict(
        self,
        features_q: torch.Tensor,
        actions_q: torch.Tensor,
        features_s: torch.Tensor,
        actions_s: torch.Tensor,
        y_s: torch.Tensor,
        index_q: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Predictive mean and variance (normalised units, float64); ``index_q`` as in DeepGP."""
        if index_q is not None:
            features_q = features_q[index_q]
        mean, std = self.decode(features_q, actions_q, self.representation(features_s, actions_s, y_s))
        return mean.to(torch.float64), (std**2).to(torch.float64)


def gaussian_nll(mean: torch.Tensor, std: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Mean negative log density of y under N(mean, std^2)."""
    return torch.mean(0.5 * ((y - mean) / std) ** 2 + torch.log(std) + 0.5 * math.log(2 * math.pi))


def _episode(model: CNP, p, a, y, support_idx, query_idx) -> torch.Tensor:
    feats = model.encode(p)
    r = model.representation(feats[support_idx], a[support_idx], y[support_idx])
    mean, std = model.decode(feats[query_idx], a[query_idx], r)
    return gaussian_nll(mean, std, y[query_idx])


def train_cnp(
    tasks: list[Task], cfg: TrainConfig, arch: Architecture, scaling: InputScaling
) -> tuple[CNP, dict]:
    """Meta-train the CNP; returns the model and a report."""
    if len(tasks) <= cfg.cnp_val_tasks:
        raise ModelError(
            f"CNP needs more than {cfg.cnp_val_tasks} tasks (validation tasks), got {len(tasks)}"
        )
    torch.manual_seed(cfg.seed)
    model = CNP(arch, scaling)
    gen = torch.Generator().manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    data = [
        (
            torch.as_tensor(t.patches),
            action_inputs(torch.as_tensor(t.depth), torch.as_tensor(t.stiffness), scaling),
            normalise_volume(t.volume, scaling),
        )
        for t in tasks
    ]
    order = rng.permutation(len(data))
    val = [data[i] for i in order[: cfg.cnp_val_tasks]]
    train = [data[i] for i in order[cfg.cnp_val_tasks :]]
    val_splits = [rng.permutation(len(v[2])) for v in val]
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr_cnp)
    stopper = EarlyStopping(cfg.patience, 1e-4, model.state_dict, model.load_state_dict)
    history = []
    k = cfg.cnp_support
    bar = tqdm(range(cfg.max_epochs_cnp), desc="cnp", disable=not cfg.progress, leave=False)
    for epoch in bar:
        model.train()
        total = 0.0
        for i in rng.permutation(len(train)):
            p, a, y = train[i]
            perm = torch.as_tensor(rng.permutation(len(y)))
            loss = _episode(model, vertical_flip(p, gen), a, y, perm[:k], perm[k:])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach())
        model.eval()
        with torch.no_grad():
            v_loss = float(
                np.mean(
                    [
                        float(_episode(model, p, a, y, torch.as_tensor(s[:k]), torch.as_tensor(s[k:])))
                        for (p, a, y), s in zip(val, val_splits, strict=True)
                    ]
                )
            )
        history.append({"epoch": epoch, "train_nll": total / len(train), "val_nll": v_loss})
        bar.set_postfix(train=f"{total / len(train):.3f}", val=f"{v_loss:.3f}")
        if stopper.step(v_loss):
            break
    stopper.restore()
    model.eval()
    return model, {"history": history, "best_val_nll": stopper.best, "epochs": len(history)}
