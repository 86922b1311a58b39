"""Supervised training of a feature extractor + deep mean head (MSE, early stopping)."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from scoop_model.augment import augment_mean
from scoop_model.config import TrainConfig
from scoop_model.early_stopping import EarlyStopping
from scoop_model.features import InputScaling, action_inputs
from scoop_model.tasks import Task, concat


def normalise_volume(volume_m3: np.ndarray, scaling: InputScaling) -> torch.Tensor:
    """(N,) m^3 -> (N,) float32 standardised model target (``InputScaling.to_target``)."""
    return torch.as_tensor(scaling.to_target(volume_m3), dtype=torch.float32)


def predict_mean(model: nn.Module, task: Task, batch: int = 512) -> np.ndarray:
    """The model's deep mean on every sample of ``task``: (N,) normalised volume, float64."""
    model.eval()
    out = []
    with torch.no_grad():
        for i in range(0, len(task), batch):
            p = torch.as_tensor(task.patches[i : i + batch])
            a = action_inputs(
                torch.as_tensor(task.depth[i : i + batch]),
                torch.as_tensor(task.stiffness[i : i + batch]),
                model.scaling,
            )
            out.append(model.mean(model.encode(p), a).to(torch.float64))
    return torch.cat(out).numpy()


def validation_rows(
    sizes: list[int], cfg: TrainConfig, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(validation rows, training rows) of tasks of ``sizes`` stacked in order (``concat``):
    a random ``cfg.val_fraction`` of the rows (``val_split`` ``scoops``), or every row of a
    random ``cfg.val_fraction`` of the tasks, at least one and never all (``terrains``)."""
    n = int(sum(sizes))
    if cfg.val_split == "terrains" and len(sizes) > 1:
        n_tasks = min(len(sizes) - 1, max(1, round(cfg.val_fraction * len(sizes))))
        held = np.zeros(len(sizes), dtype=bool)
        held[rng.permutation(len(sizes))[:n_tasks]] = True
        rows = np.repeat(held, sizes)
        val_idx, tr_idx = np.flatnonzero(rows), np.flatnonzero(~rows)
        return val_idx, tr_idx[rng.permutation(len(tr_idx))]
    perm = rng.permutation(n)
    n_val = max(1, round(cfg.val_fraction * n))
    return perm[:n_val], perm[n_val:]


def fit_mean(model: nn.Module, tasks: list[Task], cfg: TrainConfig, desc: str = "mean") -> dict:
    """Train ``model.extractor`` and ``model.mean_head`` by MSE on all samples of ``tasks``.

    10 % of the samples (cfg.val_fraction) are held out, drawn as scoops or as whole terrains
    (cfg.val_split, ``validation_rows``); training stops when the validation MSE has not
    improved for cfg.patience_mean epochs and the best weights are restored.
    Augmentation: vertical flip, hue jitter, depth noise; cfg.feature_dropout on the CNN features
    (training only). Returns the history and the best
    validation MSE (normalised units).
    """
    gen = torch.Generator().manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    patches, depth, stiff, vol = concat(tasks)
    val_idx, tr_idx = validation_rows([len(t) for t in tasks], cfg, rng)
    x = torch.as_tensor(patches)
    a = action_inputs(torch.as_tensor(depth), torch.as_tensor(stiff), model.scaling)
    y = normalise_volume(vol, model.scaling)
    params = list(model.extractor.parameters()) + list(model.mean_head.parameters())
    opt = torch.optim.Adam(params, lr=cfg.lr_mean)
    stopper = EarlyStopping(cfg.patience_mean, 1e-6, model.state_dict, model.load_state_dict)
    history: list[dict] = []
    bar = tqdm(range(cfg.max_epochs_mean), desc=desc, disable=not cfg.progress, leave=False)
    for epoch in bar:
        model.train()
        order = tr_idx[rng.permutation(len(tr_idx))]
        total = 0.0
        for i in range(0, len(order), cfg.batch_size):
            idx = torch.as_tensor(order[i : i + cfg.batch_size])
            xb = augment_mean(x[idx], gen, cfg.hue_jitter)
            feats = model.encode(xb)
            if cfg.feature_dropout > 0.0:
                feats = nn.functional.dropout(feats, cfg.feature_dropout, training=True)
            pred = model.mean(feats, a[idx])
            loss = torch.mean((pred - y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        model.eval()
        with torch.no_grad():
            vi = torch.as_tensor(val_idx)
            val = float(torch.mean((model.mean(model.encode(x[vi]), a[vi]) - y[vi]) ** 2))
        history.append({"epoch": epoch, "train_mse": total / len(order), "val_mse": val})
        bar.set_postfix(train=f"{total / len(order):.3f}", val=f"{val:.3f}")
        if stopper.step(val):
            break
    stopper.restore()
    model.eval()
    return {"history": history, "best_val_mse": stopper.best, "epochs": len(history)}
