"""Early stopping: stops after `patience` epochs without improvement and restores the best."""

import math

from scoop_model.early_stopping import EarlyStopping


def test_stops_after_patience_epochs_and_restores_the_best_state() -> None:
    weights = {"w": 0.0}
    stopper = EarlyStopping(2, 1e-3, lambda: weights, lambda kept: weights.update(kept))
    stops = []
    for epoch, loss in enumerate([1.0, 0.5, 0.4995, 0.7, 0.3]):
        weights["w"] = float(epoch)
        stops.append(stopper.step(loss))
        if stops[-1]:
            break
    # epoch 2 improves by less than min_delta, epoch 3 is worse: the second stale epoch stops
    assert stops == [False, False, False, True]
    stopper.restore()
    assert weights == {"w": 1.0} and stopper.best == 0.5


def test_nan_losses_never_count_as_best_and_restore_leaves_the_weights() -> None:
    weights = {"w": 7.0}
    stopper = EarlyStopping(1, 0.0, lambda: weights, lambda kept: weights.update(kept))
    assert stopper.step(math.nan)
    stopper.restore()
    assert weights == {"w": 7.0} and stopper.best == math.inf
