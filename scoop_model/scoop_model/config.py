"""Training hyper-parameters (the paper's values as defaults), validated on construction."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from scoop_model.errors import ModelError
from scoop_model.features import VOLUME_TRANSFORMS

# Valid ranges (low, high). Learning rates and the validation fraction are floats in
# (low, high]; everything else is a whole number in low..high.
FLOAT_RANGES = {
    "lr_mean": (0.0, 1.0),
    "lr_kernel": (0.0, 1.0),
    "lr_dkmt": (0.0, 1.0),
    "lr_cnp": (0.0, 1.0),
    "val_fraction": (0.0, 0.5),
    "hue_jitter": (0.0, 0.5),
}
# Fractions in [low, high) (0 switches the step off).
FRACTION_RANGES = {
    "calibration_fraction": (0.0, 0.5),
    "feature_dropout": (0.0, 0.95),
}
INT_RANGES = {
    "seed": (0, 2**32 - 1),
    "patience": (1, 1000),
    "patience_mean": (1, 1000),
    "patience_kernel": (1, 1000),
    "max_epochs_mean": (1, 100000),
    "max_epochs_kernel": (1, 100000),
    "max_epochs_cnp": (1, 100000),
    "batch_size": (1, 1 << 20),
    "folds": (1, 100),
    "cnp_support": (1, 1000),
    "cnp_val_tasks": (1, 1000),
}
# Named choices: the first is the default.
CHOICES = {
    "kernel_design": ("final", "fold-average"),
    "volume_transform": VOLUME_TRANSFORMS,
    "spread_fit": ("z2", "z2-volume", "nlml"),
    "val_split": ("scoops", "terrains"),
}


def valid_range(name: str) -> str:
    """The valid range of a field as text, e.g. ``(0, 1]``, ``[0, 0.5)``, ``1..1000`` or ``a | b``."""
    if name in FLOAT_RANGES:
        low, high = FLOAT_RANGES[name]
        return f"({low:g}, {high:g}]"
    if name in FRACTION_RANGES:
        low, high = FRACTION_RANGES[name]
        return f"[{low:g}, {high:g})"
    if name in CHOICES:
        return " | ".join(CHOICES[name])
    low, high = INT_RANGES[name]
    return f"{low}..{high}"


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

    CoDeGa's kernel design (``kernel_design``, ours; the paper does not say which features the
    deployed kernel sees, see the README): ``final`` trains the final extractor + mean on all
    data first and the kernel head on its frozen features with the fold means' residuals;
    ``fold-average`` keeps the K fold extractors in the model and deploys the average of the K
    fold kernels, each on its own fold extractor's features. ``calibration_fraction`` of the
    training terrains (ours) is held out of kernel-head training, and the GP's outputscale and
    noise are then fitted by marginal likelihood on their residual tasks (0: no such step);
    ``spread_fit`` ``z2`` (ours) then scales both by one factor so that the held-out query
    residuals' mean z^2 is 1 on average over 0 and 10 shots (``codega.match_spread``; the
    posterior mean is unchanged) on the model's own target, ``z2-volume`` the same in m^3 (the mean
    and std deployment reports), ``nlml`` keeps the marginal fit.
    ``patience_mean`` (ours; the paper's 5 is ``patience``) early-stops every deep-mean fit.
    ``patience_kernel`` (ours, 15; the paper's 5 is ``patience``, which DKMT and the CNP keep)
    early-stops CoDeGa's kernel head on its training NLL: that loss sits on a plateau near 1.30
    for several epochs before it falls, and patience 5 ended 5 of 12 kernels trained on the
    simulated databases there (after 10-34 epochs, NLL 1.26-1.30), leaving a kernel that hardly
    adapts (scoop_model/results/README.md, "CoDeGa's kernel patience").
    ``val_split`` (ours): the deep mean's validation share ``val_fraction`` is drawn as scoops
    (the paper's 10 % of the samples) or as whole terrains (``terrains``: early stopping then
    measures the fit on terrains it never saw, as deployment meets them).
    ``hue_jitter`` (ours; the paper names the augmentation, not its size): the largest hue
    rotation of the deep mean's colour augmentation, a fraction of a full turn (0.05 = +-18 deg,
    0.5 = any hue).
    ``feature_dropout`` (ours): dropout on the CNN features before the deep mean's head while it
    trains (0: none), so that the head learns to predict from the action with part of what the
    patch shows missing.
    ``volume_transform`` (ours; the paper models the volume): ``sqrt`` trains every method on the
    square root of the volume (``features.InputScaling``).

    Raises ModelError naming the field and its valid range (``FLOAT_RANGES``,
    ``FRACTION_RANGES``, ``INT_RANGES``, ``CHOICES``) when a value is out of range or of the
    wrong kind.
    """

    seed: int = 0
    lr_mean: float = 5e-3
    lr_kernel: float = 1e-2
    lr_dkmt: float = 1e-3
    lr_cnp: float = 1e-3
    patience: int = 5
    patience_mean: int = 5
    patience_kernel: int = 15
    val_fraction: float = 0.1
    max_epochs_mean: int = 60
    max_epochs_kernel: int = 60
    max_epochs_cnp: int = 100
    batch_size: int = 64
    folds: int = 4
    cnp_support: int = 5
    cnp_val_tasks: int = 6
    kernel_design: str = CHOICES["kernel_design"][0]
    volume_transform: str = "sqrt"  # measured on the simulator databases: scoop_model README
    calibration_fraction: float = 0.2
    spread_fit: str = CHOICES["spread_fit"][0]
    val_split: str = CHOICES["val_split"][0]
    hue_jitter: float = 0.05
    feature_dropout: float = 0.0
    progress: bool = True

    def __post_init__(self) -> None:
        problems = []
        for ranges, inside in (
            (FLOAT_RANGES, lambda v, low, high: low < v <= high),
            (FRACTION_RANGES, lambda v, low, high: low <= v < high),
        ):
            for name, (low, high) in ranges.items():
                value = getattr(self, name)
                ok = (
                    isinstance(value, (int, float))
                    and not isinstance(value, bool)
                    and math.isfinite(value)
                    and inside(value, low, high)
                )
                if not ok:
                    problems.append(f"{name} must be a number in {valid_range(name)}, got {value!r}")
        for name, options in CHOICES.items():
            if getattr(self, name) not in options:
                problems.append(f"{name} must be one of {valid_range(name)}, got {getattr(self, name)!r}")
        for name, (low, high) in INT_RANGES.items():
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and low <= value <= high):
                problems.append(f"{name} must be a whole number in {valid_range(name)}, got {value!r}")
        if not isinstance(self.progress, bool):
            problems.append(f"progress must be True or False, got {self.progress!r}")
        if problems:
            raise ModelError("invalid training configuration: " + "; ".join(problems))

    def to_json(self) -> dict:
        return asdict(self)
