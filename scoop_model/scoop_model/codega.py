"""CoDeGa: deep meta-learning with controlled deployment gaps (Zhu et al., RSS 2023, Sec. V-B).

1. Split the training materials A into K folds A_1..A_K.
2. For each fold k: the kernel set is every terrain that contains any material of A_k (whatever
   its other materials); the mean set is the rest. Train a feature extractor + deep mean on the
   mean set (MSE); its residuals on every kernel-set terrain form one residual task each.
3. Train the final feature extractor + deep mean on all data.
4. Train one deep kernel head (+ RBF hyper-parameters) on all residual tasks by per-task NLML,
   one task per step, on frozen features. Which features is the kernel design
   (``TrainConfig.kernel_design``); in both the deployed kernel reads features computed by the
   very weights its training read:
   - ``final``: the final extractor's (step 3), the same at training and at deployment;
   - ``fold-average``: task k's fold extractor's; the model keeps the K fold extractors and the
     deployed kernel is the average of the K fold kernels, fold kernel k on fold extractor k.
5. Calibration: the terrains of ``TrainConfig.calibration_fraction`` are left out of step 4;
   the GP's outputscale and noise are then fitted by NLML on their residual tasks, the head and
   lengthscale fixed (held-out residuals, as the deployment's are); with
   ``TrainConfig.spread_fit`` = ``z2`` both are then scaled by one factor so that the held-out
   query residuals' mean z^2 is 1 on average over 0 and 10 shots (``match_spread``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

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
    actions: (n, 2); residual: (n,) normalised volume minus the fold mean; prior: (n,) the fold
    mean itself (normalised), None where unknown (then the spread is matched on the residual's scale
    only).
    """

    name: str
    fold: int
    features: torch.Tensor
    features_flipped: torch.Tensor
    actions: torch.Tensor
    residual: torch.Tensor
    prior: torch.Tensor | None = None


def residual_tasks(
    mean_model: DeepGP, encode: Callable[[torch.Tensor], torch.Tensor], tasks: list[Task], fold: int
) -> list[ResidualTask]:
    """``mean_model``'s residuals on every task, with the frozen features ``encode`` gives
    (of the patches and of their vertical flips)."""
    out = []
    mean_model.eval()
    with torch.no_grad():
        for t in tasks:
            p = torch.as_tensor(t.patches)
            a = action_inputs(torch.as_tensor(t.depth), torch.as_tensor(t.stiffness), mean_model.scaling)
            prior = torch.as_tensor(predict_mean(mean_model, t)).to(torch.float64)
            r = normalise_volume(t.volume, mean_model.scaling).to(torch.float64) - prior
            out.append(ResidualTask(t.name, fold, encode(p), encode(torch.flip(p, dims=[-2])), a, r, prior))
    return out


def fit_kernel(model: DeepGP, residuals: list[ResidualTask], cfg: TrainConfig, desc: str = "kernel") -> dict:
    """Train ``model.kernel_head`` and ``model.gp`` by per-task NLML on residual tasks.

    One task per optimiser step; features are the tasks' frozen features, each sample's flip
    drawn at random (vertical-flip augmentation). Stops when the epoch's mean training loss
    has not improved for cfg.patience_kernel epochs; the best weights are restored.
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

    stopper = EarlyStopping(cfg.patience_kernel, 1e-4, state, load)
    history = []
    bar = tqdm(range(cfg.max_epochs_kernel), desc=desc, disable=not cfg.progress, leave=False)
    for epoch in bar:
        model.train()
        total = 0.0
        for i in rng.permutation(len(residuals)):
            rt = residuals[i]
            flip = (torch.rand(len(rt.residual), generator=gen) < 0.5).unsqueeze(-1)
            feats = torch.where(flip, rt.features_flipped, rt.features)
            loss = model.gp.neg_log_marginal_likelihood(model.kernel_head(feats, rt.actions), rt.residual)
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


def calibrate_gp(model: DeepGP, residuals: list[ResidualTask], steps: int = 300, lr: float = 0.05) -> dict:
    """Fit ``model.gp``'s outputscale and noise by the mean per-task NLML on held-out residual
    tasks (unflipped features), the kernel head and lengthscale fixed. Returns both before/after."""
    if not residuals:
        raise ModelError(
            "no held-out residual tasks to calibrate on: raise calibration_fraction or set it to 0"
        )
    gp = model.gp
    with torch.no_grad():
        latents = [model.kernel_head(rt.features, rt.actions) for rt in residuals]

    def nll() -> torch.Tensor:
        return sum(
            gp.neg_log_marginal_likelihood(z, rt.residual) for z, rt in zip(latents, residuals, strict=True)
        ) / len(residuals)

    before = {"outputscale": float(gp.outputscale.detach()), "noise": float(gp.noise.detach())}
    with torch.no_grad():
        nll_before = float(nll())
    opt = torch.optim.Adam([gp.covar.raw_outputscale, gp.likelihood.noise_covar.raw_noise], lr=lr)
    for _ in range(steps):
        loss = nll()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        nll_after = float(nll())
    return {
        "tasks": len(residuals),
        "before": {**before, "nll": nll_before},
        "after": {
            "outputscale": float(gp.outputscale.detach()),
            "noise": float(gp.noise.detach()),
            "nll": nll_after,
        },
    }


SPREAD_SPACES = {"z2": "target", "z2-volume": "volume"}  # TrainConfig.spread_fit -> match_spread's space
SPREAD_SHOTS = (0, 10)  # shot counts whose held-out z^2 match_spread brings to 1 (Table I's 0 and 10)


def split_posteriors(
    corr: np.ndarray, r: np.ndarray, outputscale: float, noise: float, task_splits: list
) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
    """One task's predictive residual at its queries, per split: [(shots, query index (m,),
    mean (m,), variance of a new observation (m,))]. corr: (n, n) kernel correlation (unit
    diagonal); r: (n,) residuals; task_splits: [(shots, support index (k,), query index (m,))]."""
    out = []
    for k, s, q in task_splits:
        if k == 0:
            out.append((k, q, np.zeros(len(q)), np.full(len(q), outputscale + noise)))
            continue
        k_ss = outputscale * corr[np.ix_(s, s)] + (noise + 1e-9) * np.eye(len(s))
        k_qs = outputscale * corr[np.ix_(q, s)]
        chol = np.linalg.cholesky(k_ss)
        v = np.linalg.solve(chol, k_qs.T)
        w = np.linalg.solve(chol, r[s])
        out.append((k, q, v.T @ w, np.maximum(outputscale - (v * v).sum(axis=0), 1e-12) + noise))
    return out


def held_out_z2(
    corr: list[np.ndarray], residuals: list[np.ndarray], outputscale: float, noise: float, splits: list[list]
) -> dict[int, float]:
    """Mean z^2 of the query residuals per shot count, over tasks and their splits.

    corr: per task (n, n) kernel correlation (unit diagonal); residuals: per task (n,);
    splits: per task a list of (shots, support index (k,), query index (m,)).
    z = (r_q - posterior mean) / sqrt(posterior variance + noise).
    """
    sums: dict[int, list[float]] = {}
    for c, r, task_splits in zip(corr, residuals, splits, strict=True):
        for k, q, mean, var in split_posteriors(c, r, outputscale, noise, task_splits):
            rq = r[q]
            z2 = (
                float(np.mean(rq * rq)) / (outputscale + noise)
                if k == 0
                else float(np.mean((rq - mean) ** 2 / var))
            )
            sums.setdefault(k, []).append(z2)
    return {k: float(np.mean(v)) for k, v in sums.items()}


SPREAD_FACTORS = np.exp(np.linspace(math.log(1 / 16), math.log(16), 81))  # the factors volume z^2 tries


def volume_z2(
    posteriors: list[list],
    priors: list[np.ndarray],
    targets: list[np.ndarray],
    scaling: InputScaling,
    c: float,
) -> dict[int, float]:
    """Mean z^2 in m^3 per shot count with every predictive variance scaled by ``c``.

    posteriors: per task ``split_posteriors``' output at c = 1; priors, targets: per task (n,)
    the fold mean and the observation, normalised. The Gaussian on the target is turned into a
    mean and std in m^3 as deployment turns it (``InputScaling.from_target``)."""
    sums: dict[int, list[float]] = {}
    for task_post, prior, y in zip(posteriors, priors, targets, strict=True):
        for k, q, mean, var in task_post:
            m3, std = scaling.from_target(prior[q] + mean, c * var)
            truth, _ = scaling.from_target(y[q], np.zeros(len(q)))
            sums.setdefault(k, []).append(float(np.mean((truth - m3) ** 2 / np.maximum(std * std, 1e-30))))
    return {k: float(np.mean(v)) for k, v in sums.items()}


def match_spread(
    model: DeepGP,
    residuals: list[ResidualTask],
    draws: int = 4,
    seed: int = 0,
    shots: tuple = SPREAD_SHOTS,
    space: str = "target",
) -> dict:
    """Scale ``model.gp``'s outputscale and noise by one factor c so that on the held-out residual
    tasks the query residuals' mean z^2 is 1 on geometric average over the shot counts ``shots``
    (support drawn from the task, the rest queried, ``draws`` splits per task). The posterior mean,
    and with it the adaptation, is unchanged (scaling the two apart was tried: on held-out
    materials it bought z^2 with a noise so large that support hardly moved the mean).

    ``space`` ``target``: z^2 of the model's own Gaussian (on the transformed volume); every
    predictive variance scales by c and z^2 by 1 / c, so c = exp(mean log z^2) closes it.
    ``volume``: z^2 in m^3 of the mean and std deployment reports (``InputScaling.from_target``;
    for a sqrt target not a plain scaling), c the closest of ``SPREAD_FACTORS``; needs the tasks'
    fold means (``ResidualTask.prior``). Returns the z^2 and parameters before and after."""
    if not residuals:
        raise ModelError("no held-out residual tasks to match the spread on: raise calibration_fraction")
    gp = model.gp
    with torch.no_grad():
        corr = []
        for rt in residuals:
            z = model.kernel_head(rt.features, rt.actions)
            corr.append((gp.kernel(z, z) / gp.outputscale).numpy())
    rs = [rt.residual.numpy().astype(np.float64) for rt in residuals]
    rng = np.random.default_rng(seed + 3)
    splits = []
    for r in rs:
        task_splits = []
        for _ in range(draws):
            perm = rng.permutation(len(r))
            for k in shots:
                if len(r) > k + 1:
                    task_splits.append((k, perm[:k], perm[k:]))
        splits.append(task_splits)
    os0, noise0 = float(gp.outputscale.detach()), float(gp.noise.detach())
    if space == "target":
        before = held_out_z2(corr, rs, os0, noise0, splits)
        c = math.exp(float(np.mean([math.log(v) for v in before.values()])))
        after = {k: v / c for k, v in before.items()}  # every variance scaled by c: z^2 by 1 / c
    elif space == "volume":
        if any(rt.prior is None for rt in residuals):
            raise ModelError("spread_fit z2-volume needs the residual tasks' fold means (ResidualTask.prior)")
        posteriors = [
            split_posteriors(cr, r, os0, noise0, sp) for cr, r, sp in zip(corr, rs, splits, strict=True)
        ]
        priors = [rt.prior.numpy().astype(np.float64) for rt in residuals]
        targets = [p + r for p, r in zip(priors, rs, strict=True)]

        def z2_at(factor: float) -> dict[int, float]:
            return volume_z2(posteriors, priors, targets, model.scaling, factor)

        def log_gap(factor: float) -> float:
            return abs(float(np.mean([math.log(v) for v in z2_at(factor).values()])))

        before = z2_at(1.0)
        c = float(min(SPREAD_FACTORS, key=log_gap))
        after = z2_at(c)
    else:
        raise ModelError(f"match_spread space must be target | volume, got {space!r}")
    with torch.no_grad():
        gp.covar.outputscale = os0 * c
        gp.likelihood.noise = noise0 * c
    return {
        "tasks": len(residuals),
        "space": space,
        "factor": c,
        "before": {"outputscale": os0, "noise": noise0, "z2": {str(k): v for k, v in before.items()}},
        "after": {
            "outputscale": float(gp.outputscale.detach()),
            "noise": float(gp.noise.detach()),
            "z2": {str(k): v for k, v in after.items()},
        },
    }


def new_model(arch: Architecture, scaling: InputScaling, seed: int) -> DeepGP:
    """A DeepGP with the seeded initialisation shared by every CoDeGa stage."""
    torch.manual_seed(seed)
    return DeepGP(arch, scaling)


def calibration_terrains(tasks: list[Task], fraction: float, seed: int) -> set[int]:
    """Terrain ids held out of kernel-head training for calibration: round(fraction * T) of the
    T terrains, drawn by ``seed``."""
    ids = sorted({t.terrain_id for t in tasks})
    n = round(fraction * len(ids))
    return {ids[i] for i in np.random.default_rng(seed + 2).permutation(len(ids))[:n]}


def train_codega(
    tasks: list[Task], cfg: TrainConfig, arch: Architecture, scaling: InputScaling
) -> tuple[DeepGP, dict]:
    """Run the whole CoDeGa procedure; returns the deployed model and a report."""
    materials = training_materials(tasks)
    folds = material_folds(materials, cfg.folds, cfg.seed)
    held_out = calibration_terrains(tasks, cfg.calibration_fraction, cfg.seed)
    report: dict = {
        "folds": [],
        "materials": materials,
        "kernel_design": cfg.kernel_design,
        "calibration_terrains": sorted(held_out),
    }
    fold_models: list[tuple[DeepGP, list[Task]]] = []
    for k, fold in enumerate(folds):
        kernel_set, mean_set = split_fold(tasks, fold)
        if not mean_set:
            raise ModelError(
                f"fold {k} {fold}: every terrain contains a fold material, the mean set is empty"
            )
        fold_model = new_model(arch, scaling, cfg.seed)
        fit = fit_mean(fold_model, mean_set, cfg, desc=f"fold {k + 1}/{len(folds)} mean")
        fold_models.append((fold_model, kernel_set))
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
    report["final_mean"] = fit_mean(final, tasks, cfg, desc="final mean")
    if cfg.kernel_design == "final":
        model = final
        encoders = [final.encode] * len(folds)
    else:
        model = new_model(replace(arch, kernel_folds=len(folds)), scaling, cfg.seed)
        model.load_state_dict(final.state_dict(), strict=False)
        for extractor, (fold_model, _) in zip(model.kernel_extractors, fold_models, strict=True):
            extractor.load_state_dict(fold_model.extractor.state_dict())
        encoders = [fold_model.encode for fold_model, _ in fold_models]
    train_res: list[ResidualTask] = []
    calib_res: list[ResidualTask] = []
    for k, ((fold_model, kernel_set), encode) in enumerate(zip(fold_models, encoders, strict=True)):
        train_res += residual_tasks(
            fold_model, encode, [t for t in kernel_set if t.terrain_id not in held_out], k
        )
        calib_res += residual_tasks(
            fold_model, encode, [t for t in kernel_set if t.terrain_id in held_out], k
        )
    report["kernel"] = fit_kernel(model, train_res, cfg)
    if held_out:
        report["calibration"] = calibrate_gp(model, calib_res)
        if cfg.spread_fit in SPREAD_SPACES:
            report["spread"] = match_spread(
                model, calib_res, seed=cfg.seed, space=SPREAD_SPACES[cfg.spread_fit]
            )
    report["residual_tasks"] = len(train_res) + len(calib_res)
    model.eval()
    return model, report
