"""Probe: how Table II and calibration answer to a wider spread, without retraining.

Scales each default-procedure CoDeGa model's outputscale and noise by a factor after training
(the posterior mean is unchanged; every predictive variance grows by the factor) and evaluates
it on the test database as scoop_evaluate does (4 draws). The factors are judged on the test
database itself, so this shows sensitivity, not a fit.

    source tools/env.sh && python scoop_model/results/spread_probe.py runs/m_def runs/db/test
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from scoop_model.dataset import load_tasks, spec_from_json
from scoop_model.evaluate import evaluate_model
from scoop_model.model_io import load_model

FACTORS = (0.5, 1.0, 2.0, 4.0)


def main(models: str, test: str) -> None:
    torch.set_num_threads(2)
    tasks = None
    for seed in (0, 1, 2):
        m = load_model(f"{models}/codega_s{seed}")
        if tasks is None:
            tasks = load_tasks(test, spec_from_json(m.header["patch"]["spec"]))
        gp = m.module.gp
        os0, noise0 = float(gp.outputscale), float(gp.noise)
        for c in FACTORS:
            with torch.no_grad():
                gp.covar.outputscale, gp.likelihood.noise = os0 * c, noise0 * c
            row = evaluate_model(m, tasks, draws=4)
            attempts = np.mean([t["attempts"] for t in row["terrains"] if t["attempts"] is not None])
            z2 = [np.mean([t["z2"][k] for t in row["terrains"]]) for k in (0, 10)]
            cover = [np.mean([t["cover"][k] for t in row["terrains"]]) for k in (0, 10)]
            print(
                f"seed {seed} factor {c:3.1f}: Table II {attempts:5.2f} attempts, m^3 z^2 {z2[0]:.2f} / {z2[1]:.2f}, "
                f"top-5 within 2 std {cover[0]:.0%} / {cover[1]:.0%} (0 / 10 shots)",
                flush=True,
            )


if __name__ == "__main__":
    main(*sys.argv[1:3])
