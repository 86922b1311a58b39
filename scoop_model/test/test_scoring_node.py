"""The /scoop_scorer node as a process: serves ~/score_actions, answers bad requests with codes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from scoop_bringup.testing import call, wait_for_service, wait_future
from scoop_model import synthetic
from scoop_model.conversions import request_to_msg
from scoop_model.dataset import spec_to_json
from scoop_model.deep_gp import DeepGP
from scoop_model.features import Architecture, InputScaling
from scoop_model.model_io import load_model, model_paths, save_model
from scoop_model.scoring import Scorer, ScoreRequest
from scoop_msgs.srv import ScoreActions

pytestmark = pytest.mark.graph


@pytest.fixture
def model_file(tmp_path):
    torch.manual_seed(3)
    m = DeepGP(Architecture(), InputScaling(volume_mean=3e-5, volume_std=2e-5)).eval()
    return save_model(
        m, "codega", tmp_path / "tiny", {"spec": spec_to_json(synthetic.SPEC)}, {"command": "test"}
    )


def test_scoring_node_serves_and_rejects(graph, ros_node, model_file, tmp_path):
    g = graph.start(
        [
            {
                "package": "scoop_model",
                "executable": "scoring_node",
                "name": "scoop_scorer",
                "parameters": [
                    {
                        "model_path": str(model_file),
                        "extra_models": [f"other={model_file}"],
                        "max_candidates": 500,
                        "num_threads": 1,
                    }
                ],
            }
        ]
    )
    client = wait_for_service(ros_node, ScoreActions, "/scoop_scorer/score_actions", timeout=60)
    rng = np.random.default_rng(0)
    patches = rng.uniform(0, 1, (10, 4, 32, 32)).astype(np.float32)
    req = ScoreRequest(
        np.repeat(np.arange(10), 8),
        np.tile(np.repeat([0.03, 0.05, 0.065, 0.08], 2), 10),
        np.tile([0, 1], 40),
        patches,
        "",
        "obs-1",
        patches[:2],
        np.array([0.05, 0.07]),
        np.array([0, 1]),
        np.array([2e-5, 6e-5]),
    )
    res = call(client, request_to_msg(req), timeout=30)
    assert res.error_code == ScoreActions.Response.SUCCESS, res.error_msg
    assert res.model == "tiny" and len(res.mean) == 80 and len(res.std) == 80
    expected = Scorer({"tiny": load_model(model_file)}, "tiny").score(req)
    np.testing.assert_allclose(res.mean, expected.mean, rtol=1e-6)
    np.testing.assert_allclose(res.std, expected.std, rtol=1e-6)
    # The observation's features are cached: no patches needed now; another model by name.
    cached = request_to_msg(
        ScoreRequest(req.patch_index, req.scoop_depth, req.stiffness, model="tiny", observation_id="obs-1")
    )
    cached.channels, cached.height, cached.width = 4, 32, 32
    assert call(client, cached).error_code == ScoreActions.Response.SUCCESS
    assert (
        call(
            client,
            request_to_msg(
                ScoreRequest(req.patch_index, req.scoop_depth, req.stiffness, patches, model="other")
            ),
        ).model
        == "other"
    )
    bad = {
        ScoreActions.Response.UNKNOWN_MODEL: ScoreRequest(
            req.patch_index, req.scoop_depth, req.stiffness, patches, model="nope"
        ),
        ScoreActions.Response.EMPTY_REQUEST: ScoreRequest(
            req.patch_index[:0], req.scoop_depth[:0], req.stiffness[:0], patches
        ),
        ScoreActions.Response.TOO_LARGE: ScoreRequest(
            np.zeros(501, int), np.full(501, 0.05), np.zeros(501, int), patches
        ),
        ScoreActions.Response.INVALID_REQUEST: ScoreRequest(
            req.patch_index, np.full(80, np.nan), req.stiffness, patches
        ),
    }
    for code, r in bad.items():
        out = call(client, request_to_msg(r))
        assert out.error_code == code and out.error_msg, (code, out.error_msg)
    shape = request_to_msg(req)
    shape.patches = shape.patches[:-1]
    assert call(client, shape).error_code == ScoreActions.Response.INVALID_REQUEST
    unknown = request_to_msg(
        ScoreRequest(req.patch_index, req.scoop_depth, req.stiffness, observation_id="never")
    )
    unknown.channels, unknown.height, unknown.width = 4, 32, 32
    assert call(client, unknown).error_code == ScoreActions.Response.UNKNOWN_OBSERVATION
    # Parameters are validated on set: a model path that does not load is refused.
    params = wait_for_service(ros_node, SetParameters, "/scoop_scorer/set_parameters")
    bad_path = Parameter(
        name="model_path",
        value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(tmp_path / "none")),
    )
    out = call(params, SetParameters.Request(parameters=[bad_path]))
    assert not out.results[0].successful and "need both" in out.results[0].reason
    # A truncated weights file is refused with its reason; the node keeps the old model.
    truncated = tmp_path / "truncated"
    header = save_model(
        DeepGP(Architecture(), InputScaling()),
        "codega",
        truncated,
        {"spec": spec_to_json(synthetic.SPEC)},
        {},
    )
    weights = model_paths(header)[1]
    weights.write_bytes(weights.read_bytes()[:1000])
    bad_path.value.string_value = str(header)
    out = call(params, SetParameters.Request(parameters=[bad_path]))
    assert not out.results[0].successful and weights.name in out.results[0].reason, out.results[0].reason
    assert call(client, request_to_msg(req)).model == "tiny"
    too_big = Parameter(
        name="max_candidates", value=ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=10**7)
    )
    assert not call(params, SetParameters.Request(parameters=[too_big])).results[0].successful
    assert call(client, request_to_msg(req)).error_code == ScoreActions.Response.SUCCESS
    assert g.alive("scoop_scorer")


def test_scoring_node_answers_busy_beyond_max_pending(graph, ros_node, model_file):
    """With max_pending 1, a burst of requests gets answers (scores or BUSY), none is dropped."""
    graph.start(
        [
            {
                "package": "scoop_model",
                "executable": "scoring_node",
                "parameters": [{"model_path": str(model_file), "max_pending": 1, "num_threads": 1}],
            }
        ]
    )
    client = wait_for_service(ros_node, ScoreActions, "/scoop_scorer/score_actions", timeout=60)
    rng = np.random.default_rng(1)
    n = 1440  # a full grid's distinct patches: ~0.5 s of CNN each, so the burst overlaps
    patches = rng.uniform(0, 1, (n, 4, 32, 32)).astype(np.float32)
    msg = request_to_msg(ScoreRequest(np.arange(n), np.full(n, 0.05), np.zeros(n, int), patches))
    futures = [client.call_async(msg) for _ in range(8)]
    codes = [wait_future(f, 120, "score").error_code for f in futures]
    ok, busy = ScoreActions.Response.SUCCESS, ScoreActions.Response.BUSY
    assert set(codes) <= {ok, busy} and codes.count(ok) >= 2 and codes.count(busy) >= 1, codes
    assert call(client, msg, timeout=60).error_code == ok  # idle again: served


def test_scoring_node_exits_2_naming_a_bad_model(graph, model_file):
    weights = model_paths(model_file)[1]
    weights.write_bytes(weights.read_bytes()[:100])
    g = graph.start(
        [
            {
                "package": "scoop_model",
                "executable": "scoring_node",
                "name": "scoop_scorer",
                "parameters": [{"model_path": str(model_file)}],
            }
        ]
    )
    assert g.wait_exit("scoop_scorer", timeout=60) == 2
    lines = [line for line in g.output("scoop_scorer").splitlines() if line.strip()]
    assert len(lines) == 1 and weights.name in lines[0] and "Traceback" not in lines[0], lines
