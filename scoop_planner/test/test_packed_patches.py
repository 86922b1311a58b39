"""The mission reads /scoop_patches' packed answer back to the extracted patches, or says why not."""

from __future__ import annotations

import numpy as np
import pytest

from scoop_msgs.srv import ExtractPatches
from scoop_perception.errors import PerceptionError
from scoop_perception.patches import extract_packed_patches, unpack_patches
from scoop_planner.conversions import packed_patches_from_response
from scoop_planner.errors import PlannerError


def _response() -> tuple[ExtractPatches.Response, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    depth = rng.uniform(0.8, 0.9, (120, 160)).astype(np.float32)
    xy = np.column_stack([rng.uniform(30, 130, 7), rng.uniform(30, 90, 7)])
    colour, rel = extract_packed_patches(rgb, depth, xy, rng.uniform(-3, 3, 7))
    res = ExtractPatches.Response(count=7, channels=4, height=32, width=32)
    res.patch_rgb, res.patch_depth = colour.tobytes(), rel.reshape(-1)
    return res, colour, rel


def test_a_packed_answer_gives_the_patches_and_keeps_the_packed_pair_to_pass_on():
    res, colour, rel = _response()
    patches, (rgb, depth) = packed_patches_from_response(res)
    assert np.array_equal(patches.view(np.uint32), unpack_patches(colour, rel).view(np.uint32))
    assert np.array_equal(rgb, colour) and np.array_equal(depth, rel)


def test_a_packed_answer_that_does_not_fit_is_refused_with_its_sizes():
    res, _, _ = _response()
    res.count = 6
    with pytest.raises(PlannerError, match="7 packed patches for count 6"):
        packed_patches_from_response(res)
    res.count, res.patch_depth = 7, res.patch_depth[:-1]
    with pytest.raises(PerceptionError, match="patch_depth 7167"):
        packed_patches_from_response(res)
    res, _, _ = _response()
    res.channels = 3
    with pytest.raises(PlannerError, match="3 channels, not 4"):
        packed_patches_from_response(res)
