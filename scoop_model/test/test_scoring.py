"""Scoring core: distinct-patch features equal the per-action pipeline; every error code."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from scoop_model.deep_gp import DeepGP
from scoop_model.features import Architecture, InputScaling
from scoop_model.model_io import LoadedModel
from scoop_model.scoring import Scorer, ScoreRequest, ScoreStatus, ScoringError, patches_from_flat


@pytest.fixture(scope="module")
def model() -> LoadedModel:
    torch.manual_seed(1)
    m = DeepGP(Architecture(), InputScaling(volume_mean=3e-5, volume_std=2e-5)).eval()
    return LoadedModel("m1", "codega", {}, m)


def grid(rng, p=12):
    patches = rng.uniform(0, 1, (p, 4, 32, 32)).astype(np.float32)
    patches[:, 3] = rng.normal(0, 0.01, (p, 32, 32))
    index = np.repeat(np.arange(p), 8)
    depth = np.tile(np.repeat([0.03, 0.05, 0.065, 0.08], 2), p)
    stiff = np.tile([0, 1], 4 * p).astype(np.uint8)
    return patches, index, depth, stiff


def test_grid_scores_equal_the_naive_per_action_pipeline(model):
    rng = np.random.default_rng(0)
    patches, index, depth, stiff = grid(rng)
    sup = rng.uniform(0, 1, (3, 4, 32, 32)).astype(np.float32)
    s_depth, s_stiff, s_vol = np.array([0.04, 0.06, 0.08]), np.array([0, 1, 1]), np.array([1e-5, 4e-5, 2e-5])
    scorer = Scorer({"m1": model}, "m1")
    req = ScoreRequest(index, depth, stiff, patches, "", "obs", sup, s_depth, s_stiff, s_vol)
    res = scorer.score(req)
    # Naive: every action's own patch through the CNN, one at a time.
    fs = model.encode(sup)
    for i in range(0, len(index), 7):
        f = model.encode(patches[index[i] : index[i] + 1])
        m, s = model.predict(f, depth[i : i + 1], stiff[i : i + 1], fs, s_depth, s_stiff, s_vol)
        assert res.mean[i] == pytest.approx(m[0], rel=1e-6, abs=1e-12)
        assert res.std[i] == pytest.approx(s[0], rel=1e-6)
    # Cached observation: no patches needed the second time, same answer.
    again = scorer.score(
        ScoreRequest(
            index,
            depth,
            stiff,
            model="m1",
            observation_id="obs",
            support_patches=sup,
            support_depth=s_depth,
            support_stiffness=s_stiff,
            support_volume=s_vol,
        )
    )
    np.testing.assert_array_equal(again.mean, res.mean)
    # Support lowers the std at the support's own action.
    zero = scorer.score(ScoreRequest(np.array([0]), np.array([0.04]), np.array([0]), sup[:1]))
    one = scorer.score(
        ScoreRequest(
            np.array([0]),
            np.array([0.04]),
            np.array([0]),
            sup[:1],
            support_patches=sup[:1],
            support_depth=s_depth[:1],
            support_stiffness=s_stiff[:1],
            support_volume=s_vol[:1],
        )
    )
    assert one.std[0] < zero.std[0]


def _code(scorer, **kw) -> ScoreStatus:
    with pytest.raises(ScoringError) as info:
        scorer.score(ScoreRequest(**kw))
    assert str(info.value)
    return info.value.code


def test_bad_requests_get_codes(model):
    rng = np.random.default_rng(1)
    patches, index, depth, stiff = grid(rng, 3)
    scorer = Scorer({"m1": model}, "m1", max_candidates=20, cache_size=1)
    ok = {"patch_index": index[:8], "scoop_depth": depth[:8], "stiffness": stiff[:8], "patches": patches}
    assert _code(scorer, **{**ok, "model": "nope"}) == ScoreStatus.UNKNOWN_MODEL
    assert (
        _code(scorer, **{**ok, "patch_index": index[:0], "scoop_depth": depth[:0], "stiffness": stiff[:0]})
        == ScoreStatus.EMPTY_REQUEST
    )
    assert (
        _code(scorer, patch_index=index, scoop_depth=depth, stiffness=stiff, patches=patches)
        == ScoreStatus.TOO_LARGE
    )
    assert _code(scorer, **{**ok, "scoop_depth": depth[:7]}) == ScoreStatus.INVALID_REQUEST
    nan = patches.copy()
    nan[0, 0, 0, 0] = np.nan
    assert _code(scorer, **{**ok, "patches": nan}) == ScoreStatus.INVALID_REQUEST
    assert _code(scorer, **{**ok, "scoop_depth": np.full(8, np.nan)}) == ScoreStatus.INVALID_REQUEST
    assert _code(scorer, **{**ok, "stiffness": np.full(8, 2)}) == ScoreStatus.INVALID_REQUEST
    assert _code(scorer, **{**ok, "patch_index": index[:8] + 5}) == ScoreStatus.INVALID_REQUEST
    assert _code(scorer, **{**ok, "patches": patches[:, :, :16, :16]}) == ScoreStatus.INVALID_REQUEST
    assert (
        _code(
            scorer,
            **{
                **ok,
                "support_patches": patches[:1],
                "support_depth": [0.05],
                "support_stiffness": [0],
                "support_volume": [np.nan],
            },
        )
        == ScoreStatus.INVALID_REQUEST
    )
    assert (
        _code(
            scorer,
            **{
                **ok,
                "support_patches": patches[:2],
                "support_depth": [0.05],
                "support_stiffness": [0],
                "support_volume": [1e-5],
            },
        )
        == ScoreStatus.INVALID_REQUEST
    )
    assert (
        _code(scorer, **{**ok, "patches": patches[:0], "observation_id": "never"})
        == ScoreStatus.UNKNOWN_OBSERVATION
    )
    assert _code(scorer, **{**ok, "patches": patches[:0]}) == ScoreStatus.INVALID_REQUEST
    # Cache of size 1: the older observation is evicted.
    scorer.score(ScoreRequest(**{**ok, "observation_id": "a"}))
    scorer.score(ScoreRequest(**{**ok, "observation_id": "b"}))
    assert (
        _code(scorer, **{**ok, "patches": patches[:0], "observation_id": "a"})
        == ScoreStatus.UNKNOWN_OBSERVATION
    )
    scorer.score(ScoreRequest(**{**ok, "patches": patches[:0], "observation_id": "b"}))
    with pytest.raises(ScoringError, match="not a multiple"):
        patches_from_flat(np.zeros(10), 4, 32, 32, "patches")


def test_numerical_failure_is_a_model_error(model):
    rng = np.random.default_rng(2)
    patches, index, depth, stiff = grid(rng, 2)
    broken = copy.deepcopy(model.module)
    with torch.no_grad():
        broken.kernel_head.net[-1].bias.fill_(float("nan"))  # NaN kernel inputs: covariance not PD
    scorer = Scorer({"b": LoadedModel("b", "codega", {}, broken)}, "b")
    code = _code(
        scorer,
        patch_index=index,
        scoop_depth=depth,
        stiffness=stiff,
        patches=patches,
        support_patches=patches,
        support_depth=np.array([0.05, 0.05]),
        support_stiffness=np.array([0, 0]),
        support_volume=np.array([1e-5, 2e-5]),
    )
    assert code == ScoreStatus.MODEL_ERROR


def test_status_codes_match_the_service_definition():
    from scoop_msgs.srv import ScoreActions

    for status in ScoreStatus:
        assert getattr(ScoreActions.Response, status.name) == status.value


def test_packed_request_patches_decode_to_the_float32_ones_and_bad_packing_gets_invalid_request():
    from scoop_model.conversions import request_from_msg, request_to_msg

    rng = np.random.default_rng(2)
    _, index, depth, stiff = grid(rng, p=6)
    patches = np.concatenate(  # extracted patches: colour on the 1/255 levels
        [
            rng.integers(0, 256, (6, 3, 32, 32)).astype(np.uint8) * np.float32(1 / 255),
            rng.normal(0, 0.01, (6, 1, 32, 32)),
        ],
        axis=1,
    ).astype(np.float32)
    req = ScoreRequest(index, depth, stiff, patches, "", "obs")
    plain, packed = request_to_msg(req), request_to_msg(req, packed=True)
    assert len(packed.patches) == 0 and len(packed.patch_rgb) == 6 * 3 * 32 * 32
    decoded = request_from_msg(packed).patches
    assert np.array_equal(decoded.view(np.uint32), request_from_msg(plain).patches.view(np.uint32))
    both = request_to_msg(req, packed=True)
    both.patches = plain.patches
    short = request_to_msg(req, packed=True)
    short.patch_depth = short.patch_depth[:-1]
    three = request_to_msg(req, packed=True)
    three.channels = 3
    for bad, words in ((both, "not both"), (short, "patch_depth"), (three, "4 channels")):
        with pytest.raises(ScoringError, match=words) as err:
            request_from_msg(bad)
        assert err.value.code == ScoreStatus.INVALID_REQUEST
