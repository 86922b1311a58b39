"""``scoop_train``: train one model (codega | dkmt | cnp | mean) on a scooping database.

Example: ``scoop_train --method codega --data runs/offline --seed 0 --out runs/models/codega_s0``
writes ``codega_s0.json`` + ``codega_s0.safetensors`` and prints the wall time of every stage.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shlex
import sys
import time
from dataclasses import replace
from pathlib import Path

import torch

from scoop_model.cnp import train_cnp
from scoop_model.codega import train_codega
from scoop_model.config import CHOICES, TrainConfig, valid_range
from scoop_model.dataset import load_tasks, spec_from_json, spec_to_json
from scoop_model.dkmt import train_dkmt
from scoop_model.errors import ModelError
from scoop_model.features import Architecture, InputScaling
from scoop_model.model_io import METHODS, save_model
from scoop_model.nonadaptive import train_mean_only
from scoop_model.tasks import Task, concat
from scoop_perception.errors import PerceptionError
from scoop_perception.patches import PatchSpec

TRAINERS = {"codega": train_codega, "dkmt": train_dkmt, "cnp": train_cnp, "mean": train_mean_only}


# TrainConfig fields set from the command line: (type, help text).
HYPER_PARAMETERS = {
    "seed": (int, "training seed (initialisation, folds, splits, batches)"),
    "folds": (int, "CoDeGa material folds K"),
    "lr_mean": (float, "Adam lr of the feature extractor + deep mean (paper 5e-3)"),
    "lr_kernel": (float, "Adam lr of CoDeGa's deep kernel (paper 1e-2)"),
    "lr_dkmt": (float, "Adam lr of DKMT's joint training (paper 1e-2, diverges here; see README)"),
    "lr_cnp": (float, "Adam lr of the CNP"),
    "patience": (int, "early-stopping patience in epochs of DKMT and the CNP (paper 5, for the kernel too)"),
    "patience_mean": (int, "early-stopping patience in epochs of every deep-mean fit (paper 5)"),
    "patience_kernel": (
        int,
        "early-stopping patience in epochs of CoDeGa's kernel head (ours 15, paper 5; see README)",
    ),
    "val_fraction": (float, "share of samples held out to early-stop the deep mean (paper 0.1)"),
    "val_split": (
        str,
        "how the deep mean's validation share is drawn: 'scoops' (the paper's random samples) or "
        "'terrains' (whole terrains, at least one: the fit on terrains it never saw)",
    ),
    "hue_jitter": (
        float,
        "largest hue rotation of the deep mean's colour augmentation, a fraction of a turn (0.05 = +-18 deg)",
    ),
    "feature_dropout": (
        float,
        "dropout on the CNN features before the deep mean's head while it trains (0 = none, ours)",
    ),
    "max_epochs_mean": (int, "epoch cap of each deep mean fit"),
    "max_epochs_kernel": (int, "epoch cap of the kernel (CoDeGa) or of DKMT"),
    "max_epochs_cnp": (int, "epoch cap of the CNP"),
    "batch_size": (int, "deep mean minibatch size"),
    "kernel_design": (
        str,
        "CoDeGa kernel: 'final' = head trained on the final extractor's frozen features with the fold "
        "means' residuals (one CNN pass); 'fold-average' = the K fold extractors kept, the average of "
        "the K fold kernels (K + 1 CNN passes a patch)",
    ),
    "volume_transform": (
        str,
        "model target: 'none' = the volume, 'sqrt' = its square root (a predicted std in m^3 that "
        "grows with the volume)",
    ),
    "calibration_fraction": (
        float,
        "CoDeGa: share of training terrains held out of kernel-head training, on whose residuals the "
        "outputscale and noise are fitted by marginal likelihood (0 = no such step)",
    ),
    "spread_fit": (
        str,
        "CoDeGa: after that fit, 'z2' scales outputscale and noise by one factor so the held-out query "
        "residuals' mean z^2 is 1 on average over 0 and 10 shots (on the model's target); 'z2-volume' "
        "the same in m^3; 'nlml' keeps the marginal fit",
    ),
}


def scaling_for(tasks: list[Task], volume_transform: str = "none") -> InputScaling:
    """Input scaling with the standardisation of the training data's transformed volumes."""
    plain = InputScaling(volume_transform=volume_transform)
    vol = plain.transformed(concat(tasks)[3])
    return replace(plain, volume_mean=float(vol.mean()), volume_std=float(max(vol.std(), 1e-9)))


def data_fingerprint(path: str) -> str:
    p = Path(path)
    files = sorted(p.rglob("*.parquet")) if p.is_dir() else [p]
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode())
        h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


def train(
    method: str, tasks: list[Task], cfg: TrainConfig, arch: Architecture | None = None
) -> tuple[torch.nn.Module, dict]:
    """Train ``method`` on ``tasks``; returns the module and its report (with wall time)."""
    if method not in TRAINERS:
        raise ModelError(f"unknown method {method!r}; valid: {', '.join(TRAINERS)}")
    arch = arch or Architecture(
        channels=int(tasks[0].patches.shape[1]), patch_size=int(tasks[0].patches.shape[2])
    )
    torch.manual_seed(cfg.seed)
    t0 = time.perf_counter()
    module, report = TRAINERS[method](tasks, cfg, arch, scaling_for(tasks, cfg.volume_transform))
    report["wall_time_s"] = time.perf_counter() - t0
    return module, report


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="scoop_train", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--method", required=True, choices=sorted(METHODS))
    ap.add_argument(
        "--data", required=True, help="offline database: Parquet file/directory or Arrow directory"
    )
    ap.add_argument("--out", required=True, help="output model path (without suffix)")
    for name, (kind, text) in HYPER_PARAMETERS.items():
        ap.add_argument(
            "--" + name.replace("_", "-"),
            type=kind,
            default=getattr(TrainConfig, name),
            choices=CHOICES.get(name),
            help=f"{text}; {valid_range(name)}; default %(default)s",
        )
    ap.add_argument(
        "--patch-spec", default="", help="JSON of scoop_perception PatchSpec fields (default: PatchSpec())"
    )
    ap.add_argument(
        "--volume-unit", default=None, help="volume unit of the data if not in its metadata: m3 | cm3"
    )
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    ap.add_argument("--no-progress", action="store_true")
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    if args.threads < 1:
        ap.error(f"--threads must be at least 1, got {args.threads}")
    torch.set_num_threads(args.threads)
    try:
        spec = spec_from_json(json.loads(args.patch_spec)) if args.patch_spec else PatchSpec()
    except (ValueError, TypeError, AttributeError, PerceptionError) as exc:
        print(f"scoop_train: --patch-spec must be a JSON object of PatchSpec fields: {exc}", file=sys.stderr)
        return 2
    try:
        cfg = TrainConfig(
            **{name: getattr(args, name) for name in HYPER_PARAMETERS}, progress=not args.no_progress
        )
        t0 = time.perf_counter()
        tasks = load_tasks(args.data, spec, volume_unit=args.volume_unit, progress=cfg.progress)
        t_load = time.perf_counter() - t0
        module, report = train(args.method, tasks, cfg)
    except ModelError as exc:
        print(f"scoop_train: {exc}", file=sys.stderr)
        return 2
    command = "scoop_train " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    training = {
        "command": command,
        "config": cfg.to_json(),
        "data": {
            "path": str(args.data),
            "sha256": data_fingerprint(args.data),
            "terrains": len(tasks),
            "samples": int(sum(len(t) for t in tasks)),
            "materials": sorted({m for t in tasks for m in t.materials}),
        },
        "report": {k: v for k, v in report.items() if k != "history"},
        "load_time_s": t_load,
    }
    header = save_model(
        module,
        args.method,
        args.out,
        {"spec": spec_to_json(spec)},
        json.loads(json.dumps(training, default=float)),
    )
    print(
        f"scoop_train: {args.method} seed {args.seed} on {len(tasks)} terrains / {training['data']['samples']} scoops: "
        f"load {t_load:.1f} s, train {report['wall_time_s']:.1f} s ({torch.get_num_threads()} threads) -> {header}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
