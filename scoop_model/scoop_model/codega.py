"""CoDeGa: deep meta-learning with controlled deployment gaps (Zhu et al., RSS 2023, Sec. V-B).

1. Split the training materials A into K folds A_1..A_K.
2. For each fold k: the kernel set is every terrain that contains any material of A_k (whatever
   its other materials); the mean set is the rest. Train a feature extractor + deep mean on the
   mean set (MSE); record its residuals on every kernel-set terrain as one residual task.
3. Train one deep kernel (head + RBF hyper-parameters) on all residual tasks by per-task NLML,
   one task per step, with that task's fold feature extractor loaded and frozen.
4. Retrain the feature extractor + deep mean from scratch on all data.

Every extractor (the K fold ones and the final one) starts from the same seeded
initialisation, so the kernel head, trained on the fold extractors' features, sees features of
the same kind at deployment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from scoop_model.config import TrainConfig
from scoop_model.deep_gp import DeepGP
from scoop_model.early_stopping import EarlyStopping
from scoop_model.errors import ModelError
from scoop_model.features import Architecture, InputScaling, action_inputs
from scoop_model.mean_fit import fit_mean, normalise_volume, predict_mean
from scoop_model.tasks import Task


def training_materials(tasks: list[Task]) -> list[str]:
    """Sorted set of every material on the given terrains."""
    return sorted({m for t in tasks for m in t.materials})


def material_folds(materials: list[str], k: int, seed: int) -> list[list[str]]:
    """Split ``materials`` into ``k`` folds of near-equal size, shuffled by ``seed``."""
    if not 1 <= k <= len(materials):
        raise ModelError(f"folds must be between 1 and the number of materials ({len(materials)}), got {k}")
    order = np.random.default_rng(seed).permutation(len(materials))
    return [sorted(materials[i] for i in order[j::k]) for j in range(k)]


def split_fold(tasks: list[Task], fold: list[str]) -> tuple[list[Task], list[Task]]:
    """(kernel set, mean set): terrains containing any material of ``fold``, and the rest."""
    fold_set = set(fold)
    kernel = [t for t in tasks if fold_set.intersection(t.materials)]
    mean = [t for t in tasks if not fold_set.intersection(t.materials)]
    return kernel, mean


@dataclass
class ResidualTask:
    """One kernel-training task: frozen features of its fold's extractor and mean residuals.

    features / features_flipped: (n, F) of the patches and of their vertical flips;
    actions: (n, 2); residual: (n,) normalised volume minus the fold mean.
    """

    name: str
    fold: int
    features: torch.Tensor
    features_flipped: torch.Tensor
    actions: torch.Tensor
    residual: torch.Tensor


def residual_tasks(model: DeepGP, tasks: list[Task], fold: int) -> list[ResidualTask]:
    """Residuals of ``model``'s mean and its frozen features on every task."""
    out = []
    model.eval()
    with torch.no_grad():
        for t in tasks:
            p = torch.as_tensor(t.patches)
            a = action_inputs(torch.as_tensor(t.depth), torch.as_tensor(t.stiffness), model.scaling)
            r = normalise_volume(t.volume, model.scaling).to(torch.float64) - torch.as_tensor(
                predict_mean(model, t)
            )
            out.append(
                ResidualTask(t.name, fold, model.encode(p), model.encode(torch.flip(p, dims=[-2])), a, r)
            )
    return out


def fit_kernel(model: DeepGP, residuals: list[ResidualTask], cfg: TrainConfig, desc: str = "kernel") -> dict:
    """Train ``model.kernel_head`` and ``model.gp`` by per-task NLML on residual tasks.

    One task per optimiser step; features are the frozen fold features, each sample's flip
    drawn at random (vertical-flip augmentation). Stops when the epoch's mean training loss
    has not improved for cfg.patience epochs; the best weights are restored.
    """
    if not residuals:
        raise ModelError("no residual tasks for kernel training: every fold's kernel set is empty")
    gen = torch.Generator().manual_seed(cfg.seed + 1)
    rng = np.random.default_rng(cfg.seed + 1)
    params = list(model.kernel_head.parameters()) + list(model.gp.parameters())
    opt = torch.optim.Adam(params, lr=cfg.lr_kernel)

    def state() -> dict:
        return {"head": model.kernel_head.state_dict(), "gp": model.gp.state_dict()}

    def load(kept: dict) -> None:
        model.kernel_head.load_state_dict(kept["head"])
        model.gp.load_state_dict(kept["gp"])

    stopper = EarlyStopping(cfg.patience, 1e-4, state, load)
    history = []
    bar = tqdm(range(cfg.max_epochs_kernel), desc=desc, disable=not cfg.progress, leave=False)
    for epoch in bar:
        model.train()
        total = 0.0
        for i in rng.permutation(len(residuals)):
            rt = residuals[i]
            flip = (torch.rand(len(rt.residual), generator=gen) < 0.5).unsqueeze(-1)
            feats = torch.where(flip, rt.features_flipped, rt.features)
            loss = model.gp.neg_log_marginal_likelihood(model.latent(feats, rt.actions), rt.residual)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach())
        mean_loss = total / len(residuals)
        history.append({"epoch": epoch, "train_nll": mean_loss})
        bar.set_postfix(nll=f"{mean_loss:.3f}")
        if stopper.step(mean_loss):
            break
    stopper.restore()
    model.eval()
    return {"history": history, "best_train_nll": stopper.best, "epochs": len(history)}


def new_model(arch: Architecture, scaling: InputScaling, seed: int) -> DeepGP:
    """A DeepGP with the seeded initialisation shared by every CoDeGa stage."""
    torch.manual_seed(seed)
    return DeepGP(arch, scaling)


def train_codega(
    tasks: list[Task], cfg: TrainConfig, arch: Architecture, scaling: InputScaling
) -> tuple[DeepGP, dict]:
    """Run the whole CoDeGa procedure; returns the final model and a report."""
    materials = training_materials(tasks)
    folds = material_folds(materials, cfg.folds, cfg.seed)
    residuals: list[ResidualTask] = []
    report: dict = {"folds": [], "materials": materials}
    for k, fold in enumerate(folds):
        kernel_set, mean_set = split_fold(tasks, fold)
        if not mean_set:
            raise ModelError(
                f"fold {k} {fold}: every terrain contains a fold material, the mean set is empty"
            )
        fold_model = new_model(arch, scaling, cfg.seed)
        fit = fit_mean(fold_model, mean_set, cfg, desc=f"fold {k + 1}/{len(folds)} mean")
        residuals += residual_tasks(fold_model, kernel_set, k)
        report["folds"].append(
            {
                "materials": fold,
                "kernel_terrains": [t.terrain_id for t in kernel_set],
                "mean_terrains": [t.terrain_id for t in mean_set],
                "mean_epochs": fit["epochs"],
                "mean_val_mse": fit["best_val_mse"],
            }
        )
    final = new_model(arch, scaling, cfg.seed)
    report["kernel"] = fit_kernel(final, residuals, cfg)
    # Step 4: the final extractor + mean start from the shared initialisation (untouched by
    # kernel training, which changes only the kernel head and the GP hyper-parameters).
    report["final_mean"] = fit_mean(final, tasks, cfg, desc="final mean")
    report["residual_tasks"] = len(residuals)
    final.eval()
    return final, report
