"""Benchmark: observation to scores for the full 11,520-action grid, against the naive pipeline.

Usage: python -m scoop_experiments.bench_scoring [--model PATH] [--threads 2] [--repeats 5]

Both pipelines start from the same 640x480 RGB-D observation and a 5-scoop support set:
- ours: extract the 1,440 distinct (x, y, yaw) patches, CNN once per patch, heads + GP on
  the 11,520 actions (``Scorer.score`` with patch_index); and the same with the observation's
  features already cached (a later request on the same observation);
- naive: one patch per action (11,520 extractions), the CNN on every one, then heads + GP;
- naive one-by-one: every action through extraction + model alone (measured on a subset,
  scaled to the grid).
The target is < 0.3 s for ours on 2 cores. Prints medians over --repeats runs.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from scoop_model.deep_gp import DeepGP
from scoop_model.features import Architecture, InputScaling
from scoop_model.model_io import LoadedModel, load_model
from scoop_model.scoring import Scorer, ScoreRequest
from scoop_model.scoring_node import default_model_path
from scoop_perception import cell
from scoop_perception.patches import PatchSpec, extract_patches
from scoop_perception.tray_geometry import tray_to_pixel, yaw_tray_to_image


def scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.mgrid[0:480, 0:640].astype(np.float64)
    height = 0.05 * np.sin(u / 70.0) * np.cos(v / 55.0) + 0.02 * rng.standard_normal((480, 640))
    depth = (0.8 - height).astype(np.float32)
    rgb = (np.stack([np.sin(u / 13), np.cos(v / 17), np.sin((u + v) / 23)], -1) * 100 + 128).astype(np.uint8)
    return rgb, depth


def action_grid() -> dict[str, np.ndarray]:
    """The paper's grid: 15 x (3 cm) x 12 y (2 cm) x 8 yaw x 4 depth x 2 stiffness."""
    xs = (np.arange(15) - 7) * 0.03
    ys = (np.arange(12) - 5.5) * 0.02
    yaws = np.arange(8) * np.pi / 4
    X, Y, W = np.meshgrid(xs, ys, yaws, indexing="ij")
    return {
        "x": X.ravel(),
        "y": Y.ravel(),
        "yaw": W.ravel(),
        "depths": np.linspace(0.03, 0.08, 4),
        "stiff": np.array([0, 1]),
    }


def pixels(g: dict[str, np.ndarray], z: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    K, T = cell.K_cell(), cell.T_tray_camera_cell()
    uv, _ = tray_to_pixel(np.column_stack([g["x"], g["y"], np.full(len(g["x"]), z)]), K, T)
    return uv, yaw_tray_to_image(g["yaw"], T)


def median_time(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    default = Path(default_model_path())  # scoop_model's committed default model
    if args.model or default.is_file():
        model = load_model(args.model or default)
    else:
        torch.manual_seed(0)
        model = LoadedModel(
            "untrained", "codega", {}, DeepGP(Architecture(), InputScaling(volume_std=3e-5)).eval()
        )
    spec = PatchSpec()
    rng = np.random.default_rng(0)
    rgb, depth = scene(rng)
    g = action_grid()
    uv, yaw_img = pixels(g)
    n_dist = len(uv)
    # Candidate i: distinct patch i // 8, depth and stiffness from the inner loops.
    index = np.repeat(np.arange(n_dist), 8)
    cand_depth = np.tile(np.repeat(g["depths"], 2), n_dist)
    cand_stiff = np.tile(g["stiff"], 4 * n_dist)
    sup_uv, sup_yaw = uv[:5], yaw_img[:5]
    sup_depth, sup_stiff, sup_vol = (
        np.full(5, 0.05),
        np.array([0, 1, 0, 1, 0]),
        np.array([1e-5, 3e-5, 0.0, 5e-5, 2e-5]),
    )
    scorer = Scorer({model.name: model}, model.name, max_candidates=20000)

    def ours(obs_id: str, with_patches: bool = True):
        patches = (
            extract_patches(rgb, depth, uv, yaw_img, spec)
            if with_patches
            else np.zeros((0, 4, 32, 32), np.float32)
        )
        sup = extract_patches(rgb, depth, sup_uv, sup_yaw, spec)
        return scorer.score(
            ScoreRequest(
                index, cand_depth, cand_stiff, patches, "", obs_id, sup, sup_depth, sup_stiff, sup_vol
            )
        )

    counter = iter(range(10**6))
    t_ours, res = median_time(lambda: ours(f"obs{next(counter)}"), args.repeats)
    ours("cached")
    t_cached, _ = median_time(lambda: ours("cached", with_patches=False), args.repeats)

    def naive():
        patches = extract_patches(rgb, depth, uv[index], yaw_img[index], spec)
        sup = extract_patches(rgb, depth, sup_uv, sup_yaw, spec)
        f = model.encode(patches)
        return model.predict(f, cand_depth, cand_stiff, model.encode(sup), sup_depth, sup_stiff, sup_vol)

    t_naive, (m_naive, _) = median_time(naive, max(1, args.repeats // 2))
    subset = 200
    t0 = time.perf_counter()
    sup_feats = model.encode(extract_patches(rgb, depth, sup_uv, sup_yaw, spec))
    for i in range(subset):
        j = index[i]
        p = extract_patches(rgb, depth, uv[j : j + 1], yaw_img[j : j + 1], spec)
        model.predict(
            model.encode(p),
            cand_depth[i : i + 1],
            cand_stiff[i : i + 1],
            sup_feats,
            sup_depth,
            sup_stiff,
            sup_vol,
        )
    t_one = (time.perf_counter() - t0) / subset * len(index)
    assert np.allclose(res.mean, m_naive, rtol=1e-4, atol=1e-10), "ours and naive disagree"
    print(
        f"model {model.name} ({model.method}), {len(index)} actions, {n_dist} distinct patches, {args.threads} threads"
    )
    print("| pipeline | observation -> scores (s) | vs ours |")
    print("| --- | --- | --- |")
    print(f"| ours: 1,440 patches, CNN once per patch | {t_ours:.3f} | 1.00 |")
    print(f"| ours, observation features cached | {t_cached:.3f} | {t_cached / t_ours:.2f} |")
    print(f"| naive: 11,520 patches, CNN per action (batched) | {t_naive:.3f} | {t_naive / t_ours:.2f} |")
    print(f"| naive one-by-one (from {subset} actions) | {t_one:.3f} | {t_one / t_ours:.2f} |")
    print(f"target < 0.3 s: {'met' if t_ours < 0.3 else 'NOT met'} ({t_ours:.3f} s)")


if __name__ == "__main__":
    main()
