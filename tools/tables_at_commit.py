"""Tables I and II of CoDeGa, DKMT, CNP and the deep mean, trained and evaluated on seeded
synthetic databases (scoop_model.synthetic) by the scoop_model code first on PYTHONPATH: run by
tools/tables_at_commit.sh COMMIT to compare a refactor's before and after (identical code paths
print the same sha256). Prints the tables as JSON and their hash. Works on commits whose
scoop_model.evaluate has evaluate(models, tasks, draws, seed, progress) (up to the 2026-12-22
split into evaluate_model / tables).
"""

import hashlib
import json
import sys

import torch

import scoop_model
from scoop_model import synthetic
from scoop_model.config import TrainConfig
from scoop_model.evaluate import evaluate
from scoop_model.model_io import LoadedModel
from scoop_model.terrain_plans import held_out_plans, offline_plans
from scoop_model.train import train

torch.set_num_threads(1)
print("code:", scoop_model.__file__, file=sys.stderr)
train_plans = offline_plans(list(synthetic.TRAINING), seed=0, n_single=4, n_partition=8, n_mixture=4)
novel = held_out_plans(list(synthetic.NOVEL), list(synthetic.TRAINING), seed=0, per_composition=2)
tt = synthetic.synth_tasks(train_plans, n=100, seed=0)
nt = synthetic.synth_tasks(novel, n=100, seed=1)
cfg = TrainConfig(
    seed=0,
    progress=False,
    max_epochs_mean=6,
    max_epochs_kernel=6,
    max_epochs_cnp=4,
    folds=4,
    volume_transform="none",  # explicit: the default changed on 2026-12-21
)
models = []
for method in ["codega", "dkmt", "cnp", "mean"]:
    module, _ = train(method, tt, cfg)
    models.append(LoadedModel(method, method, {}, module))
r = evaluate(models, nt, draws=10, seed=0, progress=False)
text = json.dumps({"table1": r["table1"], "table2": r["table2"]}, sort_keys=True)
print(text)
print("sha256", hashlib.sha256(text.encode()).hexdigest()[:16])
