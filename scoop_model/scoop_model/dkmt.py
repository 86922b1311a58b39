"""DKMT baseline (Fortuin et al. 2019; Rothfuss et al. 2021): the whole deep GP trained jointly.

Feature extractor, deep mean, deep kernel and GP hyper-parameters minimise the aggregate
per-task negative log marginal likelihood, one task per optimiser step (Adam, ``TrainConfig.lr_dkmt``),
with early stopping (patience 5) on the training loss and vertical-flip augmentation.
"""

from __future__ import annotations

import numpy as np
import torch
from tqdm import tqdm

from scoop_model.augment import vertical_flip
from scoop_model.config import TrainConfig
from scoop_model.deep_gp import DeepGP
from scoop_model.early_stopping import EarlyStopping
from scoop_model.errors import ModelError
from scoop_model.features import Architecture, InputScaling, action_inputs
from scoop_model.mean_fit import normalise_volume
from scoop_model.tasks import Task


def train_dkmt(
    tasks: list[Task], cfg: TrainConfig, arch: Architecture, scaling: InputScaling
) -> tuple[DeepGP, dict]:
    """Joint per-task NLML training; returns the model and a report."""
    if not tasks:
        raise ModelError("no tasks to train DKMT on")
    torch.manual_seed(cfg.seed)
    model = DeepGP(arch, scaling)
    gen = torch.Generator().manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    data = [
        (
            torch.as_tensor(t.patches),
            action_inputs(torch.as_tensor(t.depth), torch.as_tensor(t.stiffness), scaling),
            normalise_volume(t.volume, scaling).to(torch.float64),
        )
        for t in tasks
    ]
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr_dkmt)
    stopper = EarlyStopping(cfg.patience, 1e-4, model.state_dict, model.load_state_dict)
    history = []
    bar = tqdm(range(cfg.max_epochs_kernel), desc="dkmt", disable=not cfg.progress, leave=False)
    for epoch in bar:
        model.train()
        total = 0.0
        for i in rng.permutation(len(data)):
            p, a, y = data[i]
            feats = model.encode(vertical_flip(p, gen))
            residual = y - model.mean(feats, a).to(torch.float64)
            loss = model.gp.neg_log_marginal_likelihood(model.latent(feats, a), residual)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach())
        mean_loss = total / len(data)
        history.append({"epoch": epoch, "train_nll": mean_loss})
        bar.set_postfix(nll=f"{mean_loss:.3f}")
        if stopper.step(mean_loss):
            break
    stopper.restore()
    model.eval()
    return model, {"history": history, "best_train_nll": stopper.best, "epochs": len(history)}
