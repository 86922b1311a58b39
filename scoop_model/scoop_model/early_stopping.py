"""Early stopping shared by every trainer: keep the best weights, stop after ``patience`` epochs
without improvement, restore the best at the end."""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any


class EarlyStopping:
    """Tracks a loss that should fall, one value an epoch.

    ``state`` returns what to keep (it is deep-copied at every improvement) and ``load`` puts a
    kept state back. An epoch improves when its loss is below the best by more than
    ``min_delta``.
    """

    def __init__(
        self, patience: int, min_delta: float, state: Callable[[], Any], load: Callable[[Any], object]
    ) -> None:
        self.patience, self.min_delta = patience, min_delta
        self._state, self._load = state, load
        self.best = float("inf")
        self.best_state: Any = None
        self.stale = 0

    def step(self, loss: float) -> bool:
        """Record one epoch's loss; True when training should stop."""
        if loss < self.best - self.min_delta:
            self.best, self.stale = loss, 0
            self.best_state = copy.deepcopy(self._state())
            return False
        self.stale += 1
        return self.stale >= self.patience

    def restore(self) -> None:
        """Load the best state seen (nothing if no epoch improved, e.g. every loss was NaN)."""
        if self.best_state is not None:
            self._load(self.best_state)
