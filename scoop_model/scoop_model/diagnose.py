"""``scoop_diagnose``: what a model's kernel knows, how calibrated it is, and what adaptation could gain.

On a database (normally the test database) and one model it measures:

- **kernel**: the model's kernel correlation k(a, b) / sqrt(k(a, a) k(b, b)) between scoops that
  met the same material vs different ones (within a terrain and across terrains), and the
  residual co-movement r_a r_b (r = recorded volume - deep mean, in the model's normalised
  units) of scoop pairs of one terrain binned by that correlation: a useful kernel has
  co-movement that grows with similarity;
- **calibration** at 0/1/3/5/10 shots (the Table I split: up to 80 query scoops, support from
  the rest): mean z^2 of the standardised query residuals z = (v - mean) / std (1 when
  calibrated) and the fraction of the 5 largest query scoops inside mean +- 2 std; the same on
  the model's own Gaussian target (the square root of the volume for a sqrt model), over all
  query scoops and the 5 largest (and their mean z); and the reference of each terrain's own
  volume distribution (the 5 largest of 100 lie high for any distribution: a model covers them
  only by ranking them high);
- **rank** of the best B-reaching action (the highest-ranked remaining action whose recorded
  volume reaches B) after k scoops of the Table II trial; null where the trial ended sooner;
- **deep mean fit**: MSE / MAE / bias of the deep mean (no support) per material, and per terrain
  what moves it more, the scoop depth or the patch (``depth_vs_patch``);
- **headroom**: Table II attempts (``scoop_evaluate``'s protocol) of greedy on the deep mean,
  of the model, of a *material oracle* (a GP on the deep mean's residuals whose kernel is
  sigma^2 times an ARD RBF over the scoop's depth and stiffness when two scoops met the same
  material, 0 otherwise: what knowing the material buys, that scoops of one material with
  similar actions move together; the two sides of a Partition / Layers terrain hold different
  materials in every plan, so the material names the side too; lengthscales, sigma^2 and noise
  fitted by marginal likelihood on the terrain's own scoops) and of a *spatial oracle* (an ARD RBF over
  where the scoop digs, its depth and stiffness, whose hyper-parameters are fitted on the
  terrain's own scoops; "where" is the patch's centre, ahead of the start along the drag, when
  the database gives the yaw in the tray frame, else the start). The oracles see facts no model has, so their attempts bound what any
  adaptation of this deep mean could gain on this database. Two referees that use no model
  stand beside them: *deepest-first* (the recorded scoops deepest first, hard before soft at
  equal depth, as Vol-Max prefers the stiff controller) and *random* (its expected attempts,
  (n + 1) / (b + 1) for b of the n scoops reaching B, drawn without replacement).

The oracles need the optional per-scoop columns ``scoop_material`` and ``tray_x`` / ``tray_y``
(written by this repository's ``scoop_collect``; the published dataset lacks them); without them
the report says so and leaves them out. Materials of scoops are the ``scoop_material`` column
where present, else the terrain's material for Single terrains (other scoops unlabelled).

Example: ``scoop_diagnose scoop_model/models/default.json --data runs/db/test --out runs/diag.json``
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.stats import spearmanr

from scoop_model.cli_args import int_in
from scoop_model.dataset import load_tasks, spec_from_json
from scoop_model.errors import ModelError
from scoop_model.evaluate import (
    GAMMA,
    QUERY,
    TOP,
    deployment_excluded,
    deployment_steps,
    deployment_threshold,
)
from scoop_model.model_io import LoadedModel, load_model
from scoop_model.tasks import Task

CALIBRATION_SHOTS = (0, 1, 3, 5, 10)
BOOTSTRAP_RESAMPLES = 2000  # resamples of the terrains for the headroom's vs-greedy 95 % intervals
ORACLE_POLICIES = ("material-oracle", "material-oracle (mean)", "spatial-oracle", "spatial-oracle (mean)")
REFEREE_POLICIES = ("deepest-first", "random (expected)")  # no model: what a learned policy must beat
RANK_SHOTS = (0, 1, 3, 5, 10)
SIMILARITY_BINS = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0 + 1e-9)
MAX_PAIR_SCOOPS = 2000  # scoops used for the across-terrain kernel pairs (memory ~ n^2)
CM3 = 1e6
JITTER = 1e-8


# ----------------------------------------------------------------------------- per-scoop facts


def scoop_labels(task: Task) -> list[str | None]:
    """(N,) the material each scoop met: ``scoop_material`` where known, else the terrain's
    material on a Single terrain, else None."""
    single = task.composition == "Single" and len(task.materials) == 1
    known = task.scoop_material or (None,) * len(task)
    return [m if m is not None else (task.materials[0] if single else None) for m in known]


def oracle_facts_missing(tasks: list[Task]) -> list[str]:
    """The optional columns the oracle kernels need that some task lacks (empty = all there)."""
    missing = []
    if any(t.scoop_material is None or any(m is None for m in t.scoop_material) for t in tasks):
        missing.append("scoop_material")
    if any(t.tray_xy is None or not np.all(np.isfinite(t.tray_xy)) for t in tasks):
        missing.append("tray_x/tray_y")
    return missing


# ----------------------------------------------------------------------------- reference posteriors


@dataclass
class TaskGP:
    """A GP over one task's recorded scoops, usable by ``evaluate.deployment_steps``.

    ``encode`` maps the task's patches to row indices, so queries and support are scoops of
    this task. Prior mean ``prior`` (N,) m^3; ``kernel`` (N, N) and ``noise`` in units of
    ``scale`` (m^3); ``adaptive`` False ignores the support set (greedy on the prior).
    """

    task: Task
    prior: np.ndarray
    kernel: np.ndarray
    noise: float
    scale: float
    adaptive: bool = True

    def encode(self, patches: np.ndarray) -> np.ndarray:
        if len(patches) != len(self.task):
            raise ModelError(f"a reference GP of terrain {self.task.name} only scores that terrain's scoops")
        return np.arange(len(self.task))

    def predict(
        self,
        features_q: np.ndarray,
        depth_q: np.ndarray,
        stiffness_q: np.ndarray,
        features_s: np.ndarray,
        depth_s: np.ndarray,
        stiffness_s: np.ndarray,
        volume_s: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Mean and std (m^3) of the scoops ``features_q`` given the recorded ``features_s``."""
        q, s = np.asarray(features_q, dtype=np.int64), np.asarray(features_s, dtype=np.int64)
        mean = self.prior[q].copy()
        var = np.diag(self.kernel)[q] + self.noise
        if self.adaptive and len(s):
            r = (np.asarray(volume_s, dtype=np.float64) - self.prior[s]) / self.scale
            k_ss = self.kernel[np.ix_(s, s)] + (self.noise + JITTER) * np.eye(len(s))
            k_qs = self.kernel[np.ix_(q, s)]
            chol = np.linalg.cholesky(k_ss)
            alpha = np.linalg.solve(chol.T, np.linalg.solve(chol, r))
            v = np.linalg.solve(chol, k_qs.T)
            mean += self.scale * (k_qs @ alpha)
            var = np.maximum(var - (v * v).sum(axis=0), self.noise)
        return mean, self.scale * np.sqrt(var)


def same_material_kernel(labels: list[str | None]) -> np.ndarray:
    """(N, N) 1 where two scoops met the same (known) material, 0 otherwise; 1 on the diagonal."""
    codes = {m: i for i, m in enumerate(sorted({m for m in labels if m is not None}))}
    c = np.array([codes[m] if m is not None else -1 - i for i, m in enumerate(labels)])
    return (c[:, None] == c[None, :]).astype(np.float64)


def action_inputs_of(task: Task) -> np.ndarray:
    """(N, 2) the material oracle's action inputs: scoop depth (m) and stiffness (0/1)."""
    return np.column_stack([task.depth, task.stiffness.astype(np.float64)])


def material_oracle_kernel(
    labels: list[str | None], x: np.ndarray, lengthscales: np.ndarray, outputscale: float
) -> np.ndarray:
    """(N, N) outputscale * [same material] * RBF over the action inputs x (N, 2)."""
    k = rbf(torch.as_tensor(x, dtype=torch.float64), torch.as_tensor(lengthscales), torch.tensor(outputscale))
    return same_material_kernel(labels) * k.numpy()


def fit_material_oracle(
    inputs: list[np.ndarray], labels: list[list[str | None]], residuals: list[np.ndarray], steps: int = 200
) -> tuple[np.ndarray, float, float]:
    """(lengthscales (2,), outputscale, noise) of the material oracle's kernel, one set for every
    terrain, maximising the summed marginal likelihood of the terrains' residuals (Adam on log
    parameters, float64). inputs: per terrain (N, 2) action inputs; labels: per terrain the
    material each scoop met; residuals: per terrain (N,)."""
    xs = [torch.as_tensor(x, dtype=torch.float64) for x in inputs]
    rs = [torch.as_tensor(r, dtype=torch.float64) for r in residuals]
    same = [torch.as_tensor(same_material_kernel(lab)) for lab in labels]
    var = max(float(torch.cat(rs).var()), 1e-6)
    spread = np.maximum(np.concatenate(inputs).std(axis=0), 1e-3)
    log_ls = torch.tensor(np.log(spread), dtype=torch.float64, requires_grad=True)
    log_os = torch.tensor(math.log(0.5 * var), dtype=torch.float64, requires_grad=True)
    log_noise = torch.tensor(math.log(0.5 * var), dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([log_ls, log_os, log_noise], lr=0.05)
    for _ in range(steps):
        opt.zero_grad()
        nll = torch.zeros((), dtype=torch.float64)
        for x, r, m in zip(xs, rs, same, strict=True):
            k = m * rbf(x, torch.exp(log_ls), torch.exp(log_os))
            k = k + (torch.exp(log_noise) + 1e-6) * torch.eye(len(r), dtype=torch.float64)
            chol = torch.linalg.cholesky(k)
            alpha = torch.cholesky_solve(r.unsqueeze(-1), chol).squeeze(-1)
            nll = nll + 0.5 * r @ alpha + torch.log(torch.diagonal(chol)).sum()
        (nll / sum(len(r) for r in rs)).backward()
        opt.step()
        with torch.no_grad():
            log_noise.clamp_(math.log(1e-4 * var), math.log(10 * var))
            log_ls.clamp_(math.log(1e-3), math.log(1e3))
    with torch.no_grad():
        return torch.exp(log_ls).numpy(), float(torch.exp(log_os)), float(torch.exp(log_noise))


def spatial_location(task: Task, ahead: float) -> np.ndarray:
    """(N, 2) where each scoop digs, tray frame (m): the patch's centre, ``ahead`` m from the start
    along the drag (``PatchSpec.centre_ahead_m``), where the task has its yaw in the tray frame;
    the start otherwise. Two scoops from one start in opposite directions dig different ground,
    and one start tells a sweep into one side of a partition from a sweep into the other."""
    xy = np.asarray(task.tray_xy, dtype=np.float64)
    if task.tray_yaw is None:
        return xy
    yaw = np.asarray(task.tray_yaw, dtype=np.float64)
    return xy + ahead * np.column_stack([np.cos(yaw), np.sin(yaw)])


def spatial_inputs(task: Task, ahead: float = 0.0) -> np.ndarray:
    """(N, 4) spatial oracle inputs: :func:`spatial_location` x, y (m), scoop depth (m), stiffness (0/1)."""
    return np.column_stack([spatial_location(task, ahead), task.depth, task.stiffness.astype(np.float64)])


def fit_spatial_oracle(x: np.ndarray, r: np.ndarray, steps: int = 150) -> tuple[np.ndarray, float, float]:
    """ARD RBF (lengthscales (D,), outputscale, noise) fitted to residuals r (N,) at inputs x (N, D)
    by maximising the marginal likelihood (Adam on log parameters, float64)."""
    xt = torch.as_tensor(x, dtype=torch.float64)
    rt = torch.as_tensor(r, dtype=torch.float64)
    var = max(float(rt.var()), 1e-6)
    spread = np.maximum(x.std(axis=0), 1e-3)
    log_ls = torch.tensor(np.log(spread), dtype=torch.float64, requires_grad=True)
    log_os = torch.tensor(math.log(0.5 * var), dtype=torch.float64, requires_grad=True)
    log_noise = torch.tensor(math.log(0.5 * var), dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([log_ls, log_os, log_noise], lr=0.05)
    eye = torch.eye(len(r), dtype=torch.float64)
    for _ in range(steps):
        opt.zero_grad()
        k = rbf(xt, torch.exp(log_ls), torch.exp(log_os)) + (torch.exp(log_noise) + 1e-6) * eye
        chol = torch.linalg.cholesky(k)
        alpha = torch.cholesky_solve(rt.unsqueeze(-1), chol).squeeze(-1)
        nll = 0.5 * rt @ alpha + torch.log(torch.diagonal(chol)).sum()
        nll.backward()
        opt.step()
        with torch.no_grad():
            log_noise.clamp_(math.log(1e-4 * var), math.log(10 * var))
    with torch.no_grad():
        return torch.exp(log_ls).numpy(), float(torch.exp(log_os)), float(torch.exp(log_noise))


def rbf(x: torch.Tensor, lengthscale: torch.Tensor, outputscale: torch.Tensor) -> torch.Tensor:
    """(N, D) inputs -> (N, N) outputscale * exp(-|a - b|^2_ls / 2)."""
    z = x / lengthscale
    d2 = ((z[:, None, :] - z[None, :, :]) ** 2).sum(-1)
    return outputscale * torch.exp(-0.5 * d2)


# ----------------------------------------------------------------------------- model quantities


def deep_mean(
    model: LoadedModel,
    task: Task,
    feats: torch.Tensor,
    depth: np.ndarray | None = None,
    stiffness: np.ndarray | None = None,
) -> np.ndarray:
    """(N,) the model's prediction with no support (the deep mean for the deep GP), m^3, at the
    task's recorded actions or at ``depth`` (N,) m / ``stiffness`` (N,) 0 / 1 in their place."""
    empty = np.zeros(0, dtype=np.int64)
    depth = task.depth if depth is None else depth
    stiffness = task.stiffness if stiffness is None else stiffness
    mean, _ = model.predict(
        feats, depth, stiffness, feats[:0], task.depth[empty], task.stiffness[empty], np.zeros(0)
    )
    return mean


def kernel_latent(model: LoadedModel, task: Task, feats: torch.Tensor) -> np.ndarray | None:
    """(G, N, L) the deep kernel's inputs scaled by its lengthscale, one group per fold kernel (G = 1
    but for a fold-average model, whose kernel is the mean of its G fold kernels); None for a
    model without a kernel."""
    module = model.module
    if not hasattr(module, "latent") or not hasattr(module, "gp"):
        return None
    with torch.inference_mode():
        z = module.latent(feats, model.actions(task.depth, task.stiffness)).to(torch.float64)
        z = z / module.gp.covar.base_kernel.lengthscale.reshape(())
    return z.numpy()


def correlation(za: np.ndarray, zb: np.ndarray) -> np.ndarray:
    """RBF correlation exp(-|a - b|^2 / 2) of (G, A, L) and (G, B, L) lengthscale-scaled inputs,
    averaged over the G fold kernels: (A, B)."""
    d2 = (za * za).sum(-1)[:, :, None] - 2.0 * za @ np.swapaxes(zb, -1, -2) + (zb * zb).sum(-1)[:, None, :]
    return np.exp(-0.5 * np.clip(d2, 0.0, None)).mean(axis=0)


def _mean_or_none(values: np.ndarray) -> float | None:
    return float(np.mean(values)) if len(values) else None


def kernel_report(
    latents: list[np.ndarray], residuals: list[np.ndarray], labels: list[list[str | None]], seed: int
) -> dict:
    """Same- vs different-material correlation and binned residual co-movement (see the module doc)."""
    within = {"same": [], "different": []}
    sim_all, co_all = [], []
    for z, r, lab in zip(latents, residuals, labels, strict=True):
        c = correlation(z, z)
        iu = np.triu_indices(len(r), 1)
        sim_all.append(c[iu])
        co_all.append((r[:, None] * r[None, :])[iu])
        lab_arr = np.array([m if m is not None else "" for m in lab], dtype=object)
        known = (lab_arr[:, None] != "") & (lab_arr[None, :] != "")
        same = lab_arr[:, None] == lab_arr[None, :]
        within["same"].append(c[iu][(known & same)[iu]])
        within["different"].append(c[iu][(known & ~same)[iu]])
    # Across terrains: a seeded sample of labelled scoops (the kernel is only used within a
    # terrain at deployment, but this shows whether it separates materials at all).
    rng = np.random.default_rng(seed)
    owner = np.concatenate([np.full(z.shape[1], i) for i, z in enumerate(latents)])
    z_all = np.concatenate(latents, axis=1)
    lab_all = np.array([m if m is not None else "" for lab in labels for m in lab], dtype=object)
    keep = np.flatnonzero(lab_all != "")
    if len(keep) > MAX_PAIR_SCOOPS:
        keep = np.sort(rng.choice(keep, MAX_PAIR_SCOOPS, replace=False))
    c = correlation(z_all[:, keep], z_all[:, keep])
    other = owner[keep][:, None] != owner[keep][None, :]
    same = lab_all[keep][:, None] == lab_all[keep][None, :]
    sims, cos = np.concatenate(sim_all), np.concatenate(co_all)
    bins = []
    for lo, hi in itertools.pairwise(SIMILARITY_BINS):
        sel = (sims >= lo) & (sims < hi)
        bins.append(
            {
                "from": lo,
                "to": min(hi, 1.0),
                "pairs": int(sel.sum()),
                "mean_similarity": _mean_or_none(sims[sel]),
                "mean_co_movement": _mean_or_none(cos[sel]),
            }
        )
    w_same, w_diff = np.concatenate(within["same"]), np.concatenate(within["different"])
    return {
        "within_terrain": {
            "same_material": _mean_or_none(w_same),
            "different_material": _mean_or_none(w_diff),
            "pairs_same": len(w_same),
            "pairs_different": len(w_diff),
        },
        "across_terrains": {
            "same_material": _mean_or_none(c[other & same]),
            "different_material": _mean_or_none(c[other & ~same]),
            "pairs_same": int((other & same).sum()),
            "pairs_different": int((other & ~same).sum()),
        },
        "residual_variance": float(np.mean(np.concatenate(residuals) ** 2)),
        "co_movement_vs_similarity": bins,
        "similarity_co_movement_correlation": float(np.corrcoef(sims, cos)[0, 1]) if len(sims) > 2 else None,
    }


def calibration(
    model: LoadedModel, tasks: list[Task], feats: list[torch.Tensor], draws: int, seed: int
) -> dict:
    """Per shot count, on held-out query scoops: in m^3 the mean z^2 and the share of the 5
    largest within +- 2 std (Table I's figures); on the model's own Gaussian target (the
    square root for a sqrt model) the same z^2 and shares, over every query scoop and over the
    5 largest, and the 5 largest's mean z. Also ``terrain_marginal``: the share of each
    terrain's 5 largest scoops within its own volumes' mean +- 2 std, what a predictor that
    knows the terrain's volume distribution exactly, but not which scoop is which, would score.
    The 5 largest of 100 are selected for lying high, so that share is far below 95 % for
    any distribution; a model reaches high top-5 coverage only by ranking them high."""
    keys = ("z2", "top", "target_z2", "target_all", "target_top", "target_top_z")
    acc: dict[int, dict[str, list[np.ndarray]]] = {k: {name: [] for name in keys} for k in CALIBRATION_SHOTS}
    pool_size = max(CALIBRATION_SHOTS)
    marginal = []
    for t, f in zip(tasks, feats, strict=True):
        n = len(t)
        n_query = min(QUERY, n - pool_size)
        if n_query < TOP:
            raise ModelError(f"terrain {t.name} has {n} scoops; calibration needs at least {pool_size + TOP}")
        sd = float(np.std(t.volume))
        if sd > 0.0:
            marginal.append(np.abs(np.sort(t.volume)[-TOP:] - np.mean(t.volume)) <= 2.0 * sd)
        y = model.module.scaling.to_target(t.volume)
        rng = np.random.default_rng(seed + 104729 * t.terrain_id)
        for _ in range(draws):
            perm = rng.permutation(n)
            query, pool = perm[:n_query], perm[n_query:]
            top = np.argsort(t.volume[query])[-TOP:]
            for k in CALIBRATION_SHOTS:
                s = pool[:k]
                args = (
                    f[query],
                    t.depth[query],
                    t.stiffness[query],
                    f[s],
                    t.depth[s],
                    t.stiffness[s],
                    t.volume[s],
                )
                m_t, v_t = model.predict_target(*args)
                mean, std = model.module.scaling.from_target(m_t, v_t)
                z = (t.volume[query] - mean) / np.maximum(std, 1e-12)
                zt = (y[query] - m_t) / np.sqrt(np.maximum(v_t, 1e-24))
                a = acc[k]
                a["z2"].append(z * z)
                a["top"].append(np.abs(z[top]) <= 2.0)
                a["target_z2"].append(zt * zt)
                a["target_all"].append(np.abs(zt) <= 2.0)
                a["target_top"].append(np.abs(zt[top]) <= 2.0)
                a["target_top_z"].append(zt[top])
    out: dict = {}
    for k in CALIBRATION_SHOTS:
        a = {name: float(np.mean(np.concatenate(v))) for name, v in acc[k].items()}
        out[str(k)] = {
            "mean_z2": a["z2"],
            "top5_within_2std": a["top"],
            "target_mean_z2": a["target_z2"],
            "target_within_2std": a["target_all"],
            "target_top5_within_2std": a["target_top"],
            "target_top5_mean_z": a["target_top_z"],
        }
    out["terrain_marginal"] = {
        "top5_within_2std": float(np.mean(np.concatenate(marginal))) if marginal else None,
        "terrains": len(marginal),
    }
    return out


def fit_report(
    tasks: list[Task], means: list[np.ndarray], labels: list[list[str | None]], scale: float
) -> dict:
    """Deep mean fit per material and overall: MSE (normalised), MAE and bias (cm^3, + = under-predicts)."""
    groups: dict[str, list[np.ndarray]] = {}
    for t, m, lab in zip(tasks, means, labels, strict=True):
        err = t.volume - m
        for i, name in enumerate(lab):
            groups.setdefault(name if name is not None else f"({t.composition} unlabelled)", []).append(
                err[i : i + 1]
            )
    groups["all"] = [t.volume - m for t, m in zip(tasks, means, strict=True)]
    out = {}
    for name, errs in sorted(groups.items()):
        e = np.concatenate(errs)
        out[name] = {
            "scoops": len(e),
            "mse_normalised": float(np.mean((e / scale) ** 2)),
            "mae_cm3": CM3 * float(np.mean(np.abs(e))),
            "bias_cm3": CM3 * float(np.mean(e)),
        }
    return out


def depth_vs_patch(model: LoadedModel, tasks: list[Task], feats: list[torch.Tensor]) -> dict:
    """Per terrain, what moves the deep mean more: the action or the patch (cm^3).

    ``depth_effect``: the mean over the terrain's patches of the prediction for the database's
    deepest minus its shallowest scoop depth (hard); ``patch_spread``: at the middle depth (hard)
    the 90th minus the 10th percentile of the predictions across the terrain's patches; and the
    within-terrain Spearman correlations with the recorded volume of the deep mean and of the
    scoop depth alone. A patch spread above the depth effect on a terrain where depth ranks
    better than the mean is a deep mean led by how the patch looks."""
    depths = np.concatenate([t.depth for t in tasks])
    shallow, deep = float(depths.min()), float(depths.max())
    out = {}
    for t, f in zip(tasks, feats, strict=True):
        hard = np.ones(len(t), dtype=np.uint8)

        def at(depth: float, t=t, f=f, hard=hard) -> np.ndarray:
            return CM3 * np.asarray(deep_mean(model, t, f, np.full(len(t), depth), hard), dtype=np.float64)

        mid = at(0.5 * (shallow + deep))
        mean = deep_mean(model, t, f)

        def rho(x: np.ndarray, volume: np.ndarray = t.volume) -> float | None:
            if np.ptp(x) == 0 or np.ptp(volume) == 0:
                return None
            return float(spearmanr(x, volume).statistic)

        out[t.name] = {
            "depth_effect_cm3": float(np.mean(at(deep) - at(shallow))),
            "patch_spread_cm3": float(np.percentile(mid, 90) - np.percentile(mid, 10)),
            "rank_correlation_mean": rho(mean),
            "rank_correlation_depth": rho(np.asarray(t.depth, dtype=np.float64)),
        }
    return out


def trial(predictor, task: Task, gamma: float = GAMMA) -> tuple[int, dict[str, int | None]]:
    """Table II attempts of one predictor on one task (UCB weight ``gamma``) and the rank (1 = best)
    of the best B-reaching action before each of the ``RANK_SHOTS`` scoops (None where the trial ended)."""
    threshold = deployment_threshold(task)
    ranks: dict[str, int | None] = {str(k): None for k in RANK_SHOTS}
    steps = 0
    for step, (cand, acq, _pick) in enumerate(deployment_steps(predictor, task, gamma)):
        steps += 1
        if str(step) in ranks:
            order = cand[np.argsort(-acq, kind="stable")]
            ranks[str(step)] = int(np.flatnonzero(task.volume[order] >= threshold)[0]) + 1
    return steps, ranks


class _ModelOnTask:
    """A LoadedModel restricted to one task with its features precomputed (encode is free)."""

    def __init__(self, model: LoadedModel, feats: torch.Tensor) -> None:
        self.model, self.feats, self.adaptive = model, feats, model.adaptive

    def encode(self, patches: np.ndarray) -> torch.Tensor:
        return self.feats

    def predict(self, *args) -> tuple[np.ndarray, np.ndarray]:
        return self.model.predict(*args)


def residual_scale(model: LoadedModel, tasks: list[Task]) -> float:
    """The m^3 unit residuals are reported in: the model's volume std where its target is the
    volume; for a sqrt-target model (whose std is in m^1.5) the std of the database's volumes."""
    scaling = model.module.scaling
    if scaling.volume_transform == "none":
        return float(scaling.volume_std)
    return max(float(np.std(np.concatenate([t.volume for t in tasks]))), 1e-12)


def diagnose(model: LoadedModel, tasks: list[Task], draws: int = 10, seed: int = 0) -> dict:
    """Every figure of the report (see the module docstring) as a JSON-ready dict."""
    if not tasks:
        raise ModelError("the database holds no terrain")
    scale = residual_scale(model, tasks)
    feats = [model.encode(t.patches) for t in tasks]
    means = [deep_mean(model, t, f) for t, f in zip(tasks, feats, strict=True)]
    labels = [scoop_labels(t) for t in tasks]
    residuals = [(t.volume - m) / scale for t, m in zip(tasks, means, strict=True)]
    latents = [kernel_latent(model, t, f) for t, f in zip(tasks, feats, strict=True)]
    report: dict = {
        "model": model.name,
        "method": model.method,
        "terrains": len(tasks),
        "scoops": int(sum(len(t) for t in tasks)),
        "volume_scale_cm3": CM3 * scale,
    }
    report["kernel"] = (
        kernel_report(latents, residuals, labels, seed)
        if all(z is not None for z in latents)
        else {"unavailable": f"a {model.method} model has no kernel"}
    )
    report["calibration"] = calibration(model, tasks, feats, draws, seed)
    report["deep_mean_fit"] = fit_report(tasks, means, labels, scale)
    report["depth_vs_patch"] = depth_vs_patch(model, tasks, feats)
    report["headroom"] = headroom(model, tasks, feats, means, residuals, labels, scale)
    return report


def headroom(
    model: LoadedModel,
    tasks: list[Task],
    feats: list[torch.Tensor],
    means: list[np.ndarray],
    residuals: list[np.ndarray],
    labels: list[list[str | None]],
    scale: float,
) -> dict:
    """Table II attempts and ranks of greedy, the model, the two oracle kernels and the two
    model-free referees (``REFEREE_POLICIES``)."""
    missing = oracle_facts_missing(tasks)
    deploy = [i for i, t in enumerate(tasks) if not deployment_excluded(t)]
    out: dict = {"terrains": [tasks[i].name for i in deploy], "policies": {}}
    if missing:
        out["oracles_unavailable"] = (
            f"the database lacks {', '.join(missing)} (optional columns written by scoop_collect; "
            "the published dataset has none): the oracle kernels need them"
        )
    else:
        out["material_oracle_fit"] = {}
        out["spatial_oracle_fit"] = {}
        ahead = spec_from_json(model.header["patch"]["spec"]).centre_ahead_m
        out["spatial_oracle_location"] = (
            f"the patch centre, {ahead:.3f} m from the start along the drag"
            if all(t.tray_yaw is not None for t in tasks)
            else "the scoop start (the database gives no tray-frame yaw)"
        )
    policies: dict[str, list] = {"greedy": [], "model": []}
    if not missing:
        policies.update({name: [] for name in ORACLE_POLICIES})
    policies.update({name: [] for name in REFEREE_POLICIES})
    for i in deploy:
        t, f, m = tasks[i], feats[i], means[i]
        n = len(t)
        runs = {
            "greedy": TaskGP(t, m, np.zeros((n, n)), 1.0, scale, adaptive=False),
            "model": _ModelOnTask(model, f),
            "deepest-first": TaskGP(t, deepest_first_score(t), np.zeros((n, n)), 1.0, scale, adaptive=False),
        }
        reaching = int(np.sum(t.volume >= deployment_threshold(t)))
        expected = (n + 1) / (reaching + 1)
        policies["random (expected)"].append(
            {"terrain": t.name, "attempts": expected, "ranks": dict.fromkeys(map(str, RANK_SHOTS))}
        )
        if not missing:
            xa = action_inputs_of(t)
            m_ls, sigma2, noise = fit_material_oracle([xa], [labels[i]], [residuals[i]])
            out["material_oracle_fit"][t.name] = {
                "lengthscales": m_ls.tolist(),
                "outputscale": sigma2,
                "noise": noise,
            }
            runs["material-oracle"] = TaskGP(
                t, m, material_oracle_kernel(labels[i], xa, m_ls, sigma2), noise, scale
            )
            x = spatial_inputs(t, ahead)
            ls, os_, nz = fit_spatial_oracle(x, residuals[i])
            out["spatial_oracle_fit"][t.name] = {"lengthscales": ls.tolist(), "outputscale": os_, "noise": nz}
            k = rbf(torch.as_tensor(x), torch.as_tensor(ls), torch.tensor(os_)).numpy()
            runs["spatial-oracle"] = TaskGP(t, m, k, nz, scale)
        for name, predictor in runs.items():
            attempts, ranks = trial(predictor, t)
            policies[name].append({"terrain": t.name, "attempts": attempts, "ranks": ranks})
            if name.endswith("-oracle"):  # the same posterior, picked greedily on its mean
                attempts, ranks = trial(predictor, t, gamma=0.0)
                policies[f"{name} (mean)"].append({"terrain": t.name, "attempts": attempts, "ranks": ranks})
    greedy_att = np.array([r["attempts"] for r in policies["greedy"]], dtype=np.float64)
    greedy_avg = float(np.mean(greedy_att)) if deploy else float("nan")
    # bootstrap over terrains, the same resamples for every policy: (B, T) terrain indices
    boot = np.random.default_rng(0).integers(0, max(len(deploy), 1), size=(BOOTSTRAP_RESAMPLES, len(deploy)))
    for name, rows in policies.items():
        att = [r["attempts"] for r in rows]
        interval = None
        if att and greedy_avg > 0:
            ratios = np.asarray(att, dtype=np.float64)[boot].mean(1) / np.maximum(
                greedy_att[boot].mean(1), 1e-12
            )
            interval = [float(v) for v in np.percentile(ratios, [2.5, 97.5])]
        out["policies"][name] = {
            "avg_attempts": float(np.mean(att)) if att else None,
            "max_attempts": max(att) if att else None,
            "vs_greedy": float(np.mean(att)) / greedy_avg if att and greedy_avg > 0 else None,
            "vs_greedy_interval": interval,
            "median_rank": {str(k): _median([r["ranks"][str(k)] for r in rows]) for k in RANK_SHOTS},
            "per_terrain": rows,
        }
    return out


def deepest_first_score(task: Task) -> np.ndarray:
    """(N,) a score that ranks the task's scoops deepest first, hard before soft at one depth."""
    return np.asarray(task.depth, dtype=np.float64) + 1e-9 * np.asarray(task.stiffness, dtype=np.float64)


def _median(values: list[int | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.median(vals)) if vals else None


# ----------------------------------------------------------------------------- output


def _fmt(v: float | None, spec: str = ".2f") -> str:
    return "-" if v is None else format(v, spec)


def text_report(report: dict) -> str:
    """The printed tables of a report."""
    lines = [
        f"scoop_diagnose: model {report['model']} ({report['method']}), {report['terrains']} terrains, "
        f"{report['scoops']} scoops; residuals in units of {report['volume_scale_cm3']:.1f} cm^3",
        "",
        "Kernel correlation (model's kernel between scoops)",
    ]
    k = report["kernel"]
    if "unavailable" in k:
        lines.append(f"  {k['unavailable']}")
    else:
        for where in ("within_terrain", "across_terrains"):
            w = k[where]
            lines.append(
                f"  {where.replace('_', ' '):16s} same material {_fmt(w['same_material'], '.3f')} "
                f"({w['pairs_same']} pairs), different {_fmt(w['different_material'], '.3f')} "
                f"({w['pairs_different']} pairs)"
            )
        lines.append(
            f"  residual co-movement r_a r_b by kernel similarity (residual variance {k['residual_variance']:.3f}; "
            f"correlation {_fmt(k['similarity_co_movement_correlation'], '.3f')}):"
        )
        for b in k["co_movement_vs_similarity"]:
            lines.append(
                f"    [{b['from']:.1f}, {b['to']:.1f})  pairs {b['pairs']:7d}  co-movement {_fmt(b['mean_co_movement'], '.3f')}"
            )
    lines += [
        "",
        "Calibration (held-out query scoops; m^3, then on the model's Gaussian target)",
        "  shots  mean z^2  top-5 in 2 std | target z^2  all in 2 std  top-5 in 2 std  top-5 mean z",
    ]
    cal = dict(report["calibration"])
    marginal = cal.pop("terrain_marginal")
    for shots, c in cal.items():
        lines.append(
            f"  {shots:>5}  {c['mean_z2']:8.3f}  {100 * c['top5_within_2std']:12.1f} % | "
            f"{c['target_mean_z2']:10.3f}  {100 * c['target_within_2std']:10.1f} %  "
            f"{100 * c['target_top5_within_2std']:12.1f} %  {c['target_top5_mean_z']:12.2f}"
        )
    lines.append(
        f"  each terrain's own volume mean +- 2 std holds {_fmt(marginal['top5_within_2std'], '.1%')} of its 5 largest "
        f"({marginal['terrains']} terrains): the reference of a predictor that cannot tell scoops apart"
    )
    lines += [
        "",
        "Deep mean fit (no support)",
        "  material                       scoops  MSE(norm)  MAE cm^3  bias cm^3",
    ]
    for name, f in report["deep_mean_fit"].items():
        lines.append(
            f"  {name:30s} {f['scoops']:6d}  {f['mse_normalised']:9.3f}  {f['mae_cm3']:8.1f}  {f['bias_cm3']:9.1f}"
        )
    lines += [
        "",
        "What moves the deep mean (cm^3; hard scoops): the depth, or the patch",
        "  terrain                                      depth effect  patch spread  rank corr. mean / depth",
    ]
    for name, d in report["depth_vs_patch"].items():
        lines.append(
            f"  {name[:44]:44s} {d['depth_effect_cm3']:12.1f}  {d['patch_spread_cm3']:12.1f}  "
            f"{_fmt(d['rank_correlation_mean'], '+.2f')} / {_fmt(d['rank_correlation_depth'], '+.2f')}"
        )
    h = report["headroom"]
    lines += [
        "",
        f"Headroom: Table II attempts on {len(h['terrains'])} terrains (UCB gamma {GAMMA:g}; greedy on the deep mean; "
        "(mean): the oracle's posterior mean, gamma 0; deepest-first and random use no model)",
        "  policy            avg   max  vs greedy [95 % over terrains]  median rank of best B-reaching action after "
        + "/".join(str(k) for k in RANK_SHOTS)
        + " scoops",
    ]
    for name, p in h["policies"].items():
        ranks = "/".join(_fmt(p["median_rank"][str(k)], ".0f") for k in RANK_SHOTS)
        lo, hi = p.get("vs_greedy_interval") or (None, None)
        lines.append(
            f"  {name:16s} {_fmt(p['avg_attempts'], '5.1f')} {_fmt(p['max_attempts'], '5.0f')}  "
            f"{_fmt(p['vs_greedy'], '9.2f')} [{_fmt(lo)}, {_fmt(hi)}]  {ranks}"
        )
    for name in ("material_oracle_fit", "spatial_oracle_fit"):
        fits = list(h.get(name, {}).values())
        if fits:
            share = np.median([f["outputscale"] / (f["outputscale"] + f["noise"]) for f in fits])
            lines.append(
                f"  {name.split('_')[0]} oracle: median share of the residual variance its kernel explains "
                f"{share:.2f} over {len(fits)} terrains (fitted on each terrain's own scoops)"
            )
    if "spatial_oracle_location" in h:
        lines.append(f"  spatial oracle: where a scoop digs is {h['spatial_oracle_location']}")
    if "oracles_unavailable" in h:
        lines.append(f"  oracles left out: {h['oracles_unavailable']}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="scoop_diagnose", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("model", help="model path (header .json or stem)")
    ap.add_argument("--data", required=True, help="database (Parquet file/directory or Arrow directory)")
    ap.add_argument("--out", default="", help="write the report as JSON to this file")
    ap.add_argument("--draws", type=int_in(1, 1000), default=10, help="calibration draws per terrain")
    ap.add_argument("--seed", type=int_in(0, 2**31 - 1), default=0)
    ap.add_argument("--threads", type=int_in(1, 64), default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        model = load_model(args.model)
        tasks = load_tasks(args.data, spec_from_json(model.header["patch"]["spec"]))
        report = diagnose(model, tasks, args.draws, args.seed)
    except ModelError as exc:
        print(f"scoop_diagnose: {exc}", file=sys.stderr)
        return 2
    report["command"] = "scoop_diagnose " + " ".join(argv if argv is not None else sys.argv[1:])
    print(text_report(report), end="")
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(report, indent=1))
        print(f"report: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
