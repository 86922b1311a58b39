"""Benchmark: full CoDeGa training on a 51 x 100 database on the CPU (target < 30 min, 2 cores).

Usage: python -m scoop_experiments.bench_training [--data DB] [--threads 2] [--seed 0]
Without --data it trains on the synthetic family at the paper's size (51 terrains: 8 Single,
25 Partition, 18 Mixture, 100 scoops each, 4x32x32 patches): the same tensor sizes as the
simulated database, so the same cost per epoch. Prints the wall time of every stage.
"""

from __future__ import annotations

import argparse
import time

import torch

from scoop_model import synthetic
from scoop_model.codega import train_codega
from scoop_model.config import TrainConfig
from scoop_model.dataset import load_tasks
from scoop_model.features import Architecture
from scoop_model.terrain_plans import offline_plans
from scoop_model.train import scaling_for


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    if args.data:
        tasks = load_tasks(args.data, progress=True)
    else:
        tasks = synthetic.synth_tasks(
            offline_plans(list(synthetic.TRAINING), seed=args.seed), n=100, seed=args.seed
        )
    t_data = time.perf_counter() - t0
    cfg = TrainConfig(seed=args.seed, progress=True)
    t0 = time.perf_counter()
    _, report = train_codega(tasks, cfg, Architecture(), scaling_for(tasks))
    total = time.perf_counter() - t0
    n = sum(len(t) for t in tasks)
    print(f"data: {len(tasks)} terrains, {n} scoops ({t_data:.1f} s to prepare)")
    for k, f in enumerate(report["folds"]):
        print(
            f"fold {k} {f['materials']}: mean set {len(f['mean_terrains'])} terrains, kernel set {len(f['kernel_terrains'])}, {f['mean_epochs']} epochs"
        )
    print(
        f"kernel: {report['residual_tasks']} residual tasks, {report['kernel']['epochs']} epochs; final mean {report['final_mean']['epochs']} epochs"
    )
    print(
        f"CoDeGa total: {total:.0f} s = {total / 60:.1f} min on {args.threads} threads (target < 30 min): ratio {total / 1800:.2f} of the budget"
    )


if __name__ == "__main__":
    main()
