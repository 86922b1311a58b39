"""The decision maker: acquisition values of the grid's actions and their ranking.

Policies (RSS 2023, Sec. VI):
- ``codega-ucb``: upper confidence bound ``mean + gamma * std`` of the adaptive posterior
  (support set = this terrain's earlier scoops), gamma = 2 by default.
- ``greedy``: the Non-adaptive baseline, the deep mean alone (no support set), greedy on it.
- ``vol-max``: greedy on the swept-volume intersection with the current height map.
- ``random``: the referee: a uniformly random order of the actions on known terrain (the
  mission takes the first that plans), drawn from the mission's own seeded generator.

The ranking is the full list, best first, so the mission can take the next best action
when planning fails for the best one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scoop_planner.errors import PlannerError

DEFAULT_GAMMA = 2.0


@dataclass(frozen=True)
class PolicySpec:
    """What a policy needs: a model posterior (and whether it is adaptive), or the height map."""

    name: str
    uses_model: bool  # scores actions with the model's posterior
    adaptive: bool  # sends the support set of earlier scoops to the model
    acquisition: str  # "ucb", "mean", "swept-volume" or "random"


POLICIES: dict[str, PolicySpec] = {
    "codega-ucb": PolicySpec("codega-ucb", uses_model=True, adaptive=True, acquisition="ucb"),
    "greedy": PolicySpec("greedy", uses_model=True, adaptive=False, acquisition="mean"),
    "vol-max": PolicySpec("vol-max", uses_model=False, adaptive=False, acquisition="swept-volume"),
    "random": PolicySpec("random", uses_model=False, adaptive=False, acquisition="random"),
}
DEFAULT_POLICY = "codega-ucb"


def policy_spec(name: str) -> PolicySpec:
    """The spec of policy ``name`` (empty = codega-ucb); PlannerError listing the valid ones."""
    key = name.strip().lower() if name else DEFAULT_POLICY
    if key not in POLICIES:
        raise PlannerError(f"unknown policy {name!r}: valid policies are {', '.join(POLICIES)}")
    return POLICIES[key]


def resolve_gamma(gamma: float) -> float:
    """The UCB weight: negative means the paper's 2.0; NaN or infinite is an error."""
    if not math.isfinite(gamma):
        raise PlannerError(f"gamma {gamma}: give a finite value >= 0, or a negative one for the default 2.0")
    return DEFAULT_GAMMA if gamma < 0 else float(gamma)


def ucb(mean: np.ndarray, std: np.ndarray, gamma: float = DEFAULT_GAMMA) -> np.ndarray:
    """Upper confidence bound ``mean + gamma * std``: (N,) float64 from (N,) mean and std (m^3)."""
    return np.asarray(mean, dtype=np.float64) + gamma * np.asarray(std, dtype=np.float64)


@dataclass(frozen=True)
class Ranking:
    """Actions ordered best first.

    Attributes:
        order: (K,) int64, indices of the eligible actions, best first (K <= N).
        acquisition: (N,) float64, acquisition value of every action (NaN where ineligible).
        mean, std: (N,) float64 posterior (m^3), zeros for vol-max.
    """

    policy: str
    order: np.ndarray
    acquisition: np.ndarray
    mean: np.ndarray
    std: np.ndarray

    def best(self, rank: int = 0) -> int:
        """Index of the action of the given rank (0 = best)."""
        if not 0 <= rank < self.order.size:
            raise PlannerError(f"rank {rank}: {self.order.size} eligible actions are ranked")
        return int(self.order[rank])


def _checked(name: str, values: np.ndarray | None, n: int | None) -> np.ndarray:
    if values is None:
        raise PlannerError(f"{name} is required by this policy")
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
        raise PlannerError(f"{name} of shape {arr.shape}: expected ({n if n is not None else 'N'},)")
    return arr


def rank_actions(
    policy: str,
    *,
    mean: np.ndarray | None = None,
    std: np.ndarray | None = None,
    gamma: float = DEFAULT_GAMMA,
    swept_volume: np.ndarray | None = None,
    eligible: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
) -> Ranking:
    """Rank actions by the policy's acquisition, best first; ties keep the lower index first.

    Args:
        policy: codega-ucb | greedy | vol-max.
        mean, std: (N,) model posterior (m^3), required by codega-ucb (both) and greedy (mean).
        gamma: UCB weight (>= 0).
        swept_volume: (N,) swept-volume intersections (m^3), required by vol-max; NaN = ineligible.
        eligible: optional (N,) bool mask; False actions are left out of ``order``; random needs it.
        rng: the generator of random's uniform acquisition values (required by random).
    """
    spec = policy_spec(policy)
    if spec.acquisition == "random":
        if eligible is None or rng is None:
            raise PlannerError("the random policy needs the eligible mask and a random generator")
        n = np.shape(eligible)[0]
        acq = rng.random(n)
        mean_arr, std_arr = np.zeros(n), np.zeros(n)
        finite = np.ones(n, dtype=bool)
    elif spec.acquisition == "swept-volume":
        acq = _checked("swept_volume", swept_volume, None).copy()
        n = acq.shape[0]
        mean_arr = np.zeros(n)
        std_arr = np.zeros(n)
        finite = np.isfinite(acq)
    else:
        mean_arr = _checked("mean", mean, None)
        n = mean_arr.shape[0]
        std_arr = np.zeros(n) if std is None and spec.acquisition == "mean" else _checked("std", std, n)
        if not (np.all(np.isfinite(mean_arr)) and np.all(np.isfinite(std_arr))):
            raise PlannerError("the model returned NaN or infinite mean/std: no action can be ranked")
        if np.any(std_arr < 0):
            raise PlannerError("the model returned a negative standard deviation")
        if spec.acquisition == "ucb":
            if not (math.isfinite(gamma) and gamma >= 0):
                raise PlannerError(f"gamma {gamma}: UCB needs a finite gamma >= 0")
            acq = ucb(mean_arr, std_arr, gamma)
        else:
            acq = mean_arr.copy()
        finite = np.ones(n, dtype=bool)
    if eligible is not None:
        mask = np.asarray(eligible, dtype=bool)
        if mask.shape != (n,):
            raise PlannerError(f"eligible mask of shape {mask.shape}: expected ({n},)")
        finite &= mask
    acq[~finite] = np.nan
    candidates = np.flatnonzero(finite)
    # Stable sort on -acq: the lower index wins a tie.
    order = candidates[np.argsort(-acq[candidates], kind="stable")]
    return Ranking(
        policy=spec.name, order=order.astype(np.int64), acquisition=acq, mean=mean_arr, std=std_arr
    )
