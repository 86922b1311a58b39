"""Training hyper-parameters (the paper's values as defaults)."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass
class TrainConfig:
    """Hyper-parameters shared by every method.

    Paper values: Adam, lr 5e-3 for the mean and 1e-2 for the kernel, 10 % validation and
    patience 5 for the mean, patience 5 on the training loss for the kernel, CNP support 5 /
    query 95 with 6 validation tasks. The epoch caps, batch size, fold count and CNP learning
    rate are not given in the paper and are ours. DKMT's lr (the paper: 1e-2, as the kernel) is
    ours too: at 1e-2 its joint training diverges on the simulated databases (the training NLL
    rises after 3 epochs and early stopping ends at 1.30-1.36, the posterior stays at the prior:
    no adaptation), at 1e-3 it reaches 0.90 in 60 epochs (seed 2, sim 8c22542 database).
    """

    seed: int = 0
    lr_mean: float = 5e-3
    lr_kernel: float = 1e-2
    lr_dkmt: float = 1e-3
    lr_cnp: float = 1e-3
    patience: int = 5
    val_fraction: float = 0.1
    max_epochs_mean: int = 60
    max_epochs_kernel: int = 60
    max_epochs_cnp: int = 100
    batch_size: int = 64
    folds: int = 4
    cnp_support: int = 5
    cnp_val_tasks: int = 6
    progress: bool = True

    def to_json(self) -> dict:
        return asdict(self)
