import numpy as np
import pytest

from scoop_planner.action_grid import deployment_grid
from scoop_planner.decision import POLICIES, policy_spec, rank_actions, resolve_gamma, ucb
from scoop_planner.errors import PlannerError


class MockPosterior:
    """A posterior with a known optimum: mean peaks at one action, std peaks at another."""

    def __init__(self, n, best_mean, best_std, seed=0):
        rng = np.random.default_rng(seed)
        self.mean = rng.uniform(0.0, 20e-6, n)
        self.std = rng.uniform(0.0, 5e-6, n)
        self.mean[best_mean] = 60e-6
        self.std[best_mean] = 1e-6
        self.mean[best_std] = 40e-6
        self.std[best_std] = 30e-6


def test_ucb_prefers_uncertain_action_and_greedy_the_mean():
    n = len(deployment_grid())
    post = MockPosterior(n, best_mean=17, best_std=9_000)
    ucb_rank = rank_actions("codega-ucb", mean=post.mean, std=post.std, gamma=2.0)
    greedy_rank = rank_actions("greedy", mean=post.mean, std=post.std)
    # UCB: 40 + 2 * 30 = 100 > 60 + 2 * 1 = 62 (x 1e-6); greedy: 60 > 40.
    assert ucb_rank.best() == 9_000 and ucb_rank.best(1) == 17
    assert greedy_rank.best() == 17 and greedy_rank.best(1) == 9_000
    assert ucb_rank.order.size == n and greedy_rank.order.size == n
    np.testing.assert_allclose(ucb_rank.acquisition, post.mean + 2.0 * post.std)
    # The full ranking is sorted by acquisition, best first.
    assert np.all(np.diff(ucb_rank.acquisition[ucb_rank.order]) <= 0)
    assert np.all(np.diff(post.mean[greedy_rank.order]) <= 0)


def test_gamma_zero_makes_ucb_greedy_and_large_gamma_follows_std():
    post = MockPosterior(500, best_mean=3, best_std=400)
    assert rank_actions("codega-ucb", mean=post.mean, std=post.std, gamma=0.0).best() == 3
    big = rank_actions("codega-ucb", mean=post.mean, std=post.std, gamma=1e3)
    assert big.best() == int(np.argmax(post.std))


def test_vol_max_ranks_by_swept_volume_and_skips_nan():
    vol = np.array([1.0, np.nan, 3.0, 2.0, 3.0])
    rank = rank_actions("vol-max", swept_volume=vol)
    assert rank.order.tolist() == [2, 4, 3, 0]  # ties keep the lower index first; NaN left out
    assert np.all(rank.mean == 0) and np.all(rank.std == 0)


def test_eligibility_mask_drops_actions():
    post = MockPosterior(100, best_mean=5, best_std=6)
    eligible = np.ones(100, dtype=bool)
    eligible[[5, 6]] = False
    rank = rank_actions("codega-ucb", mean=post.mean, std=post.std, eligible=eligible)
    assert 5 not in rank.order and 6 not in rank.order and rank.order.size == 98


def test_ucb_helper():
    np.testing.assert_allclose(ucb(np.array([1.0, 2.0]), np.array([0.5, 0.0]), 2.0), [2.0, 2.0])


@pytest.mark.parametrize("name", ["", "codega-ucb", "GREEDY", "vol-max", "random"])
def test_policy_names(name):
    assert policy_spec(name).name in POLICIES


def test_bad_inputs_say_what_is_valid():
    with pytest.raises(PlannerError, match="codega-ucb, greedy, vol-max, random"):
        policy_spec("thompson")
    with pytest.raises(PlannerError, match="NaN"):
        rank_actions("greedy", mean=np.array([1.0, np.nan]))
    with pytest.raises(PlannerError, match="std"):
        rank_actions("codega-ucb", mean=np.array([1.0, 2.0]), std=np.array([1.0]))
    with pytest.raises(PlannerError, match="swept_volume"):
        rank_actions("vol-max", mean=np.array([1.0]))
    with pytest.raises(PlannerError, match="gamma"):
        resolve_gamma(float("nan"))
    assert resolve_gamma(-1.0) == 2.0 and resolve_gamma(0.5) == 0.5
    with pytest.raises(PlannerError, match="eligible actions"):
        rank_actions("vol-max", swept_volume=np.array([np.nan])).best()


def test_random_ranking_is_a_seeded_permutation_of_the_eligible_actions():
    eligible = np.array([True, False, True, True, True, False, True])
    a = rank_actions("random", eligible=eligible, rng=np.random.default_rng(1))
    b = rank_actions("random", eligible=eligible, rng=np.random.default_rng(1))
    np.testing.assert_array_equal(a.order, b.order)
    assert sorted(a.order.tolist()) == np.flatnonzero(eligible).tolist()
    firsts = {
        rank_actions("random", eligible=eligible, rng=np.random.default_rng(s)).best() for s in range(40)
    }
    assert firsts == set(np.flatnonzero(eligible).tolist())  # every eligible action can come first
    with pytest.raises(PlannerError, match="random generator"):
        rank_actions("random", eligible=eligible)
