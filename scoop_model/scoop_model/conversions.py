"""The one place where scoop_model converts ROS messages to numpy and back."""

from __future__ import annotations

import numpy as np

from scoop_model.scoring import ScoreRequest, ScoreResult, ScoreStatus, ScoringError, patches_from_flat
from scoop_msgs.srv import ScoreActions
from scoop_perception.errors import InvalidInputError
from scoop_perception.patches import pack_patches, packed_from_flat, unpack_patches


def _array(values, dtype) -> np.ndarray:
    return np.asarray(values, dtype=dtype).reshape(-1)


def _patches(msg: ScoreActions.Request, c: int, h: int, w: int) -> np.ndarray:
    """The request's distinct patches (P, C, H, W) float32, from ``patches`` or packed."""
    if not (len(msg.patch_rgb) or len(msg.patch_depth)):
        return patches_from_flat(_array(msg.patches, np.float32), c, h, w, "patches")
    if len(msg.patches):
        raise ScoringError(
            ScoreStatus.INVALID_REQUEST,
            "send the patches either as patches or packed (patch_rgb + patch_depth), not both",
        )
    if c != 4 or h * w == 0:
        raise ScoringError(
            ScoreStatus.INVALID_REQUEST, f"packed patches have 4 channels of H x W > 0; got {c} x {h} x {w}"
        )
    try:
        return unpack_patches(*packed_from_flat(msg.patch_rgb, msg.patch_depth, h, w))
    except InvalidInputError as err:
        raise ScoringError(ScoreStatus.INVALID_REQUEST, f"packed patches: {err}") from err


def request_from_msg(msg: ScoreActions.Request) -> ScoreRequest:
    """ScoreActions.Request -> ScoreRequest (raises ScoringError on inconsistent sizes)."""
    c, h, w = int(msg.channels), int(msg.height), int(msg.width)
    return ScoreRequest(
        model=msg.model,
        observation_id=msg.observation_id,
        patches=_patches(msg, c, h, w),
        patch_index=_array(msg.patch_index, np.int64),
        scoop_depth=_array(msg.scoop_depth, np.float64),
        stiffness=_array(msg.stiffness, np.int64),
        support_patches=patches_from_flat(
            _array(msg.support_patches, np.float32), c, h, w, "support_patches"
        ),
        support_depth=_array(msg.support_depth, np.float64),
        support_stiffness=_array(msg.support_stiffness, np.int64),
        support_volume=_array(msg.support_volume, np.float64),
    )


def fill_response(response: ScoreActions.Response, result: ScoreResult) -> ScoreActions.Response:
    response.error_code = int(ScoreStatus.SUCCESS)
    response.error_msg = ""
    response.model = result.model
    response.mean = np.ascontiguousarray(result.mean, dtype=np.float64)
    response.std = np.ascontiguousarray(result.std, dtype=np.float64)
    return response


def fill_error(
    response: ScoreActions.Response, code: int, message: str, model: str = ""
) -> ScoreActions.Response:
    response.error_code = int(code)
    response.error_msg = message
    response.model = model
    return response


def request_to_msg(req: ScoreRequest, packed: bool = False) -> ScoreActions.Request:
    """ScoreRequest -> ScoreActions.Request (for clients and tests); ``packed``: the patches
    as patch_rgb + patch_depth (they must be extracted patches, see ``pack_patches``)."""
    msg = ScoreActions.Request()
    shape = req.patches.shape[1:] if len(req.patches) else req.support_patches.shape[1:]
    c, h, w = (int(v) for v in shape) if len(shape) == 3 else (0, 0, 0)
    msg.model = req.model
    msg.observation_id = req.observation_id
    msg.channels, msg.height, msg.width = c, h, w
    if packed and len(req.patches):
        rgb, depth = pack_patches(req.patches)
        msg.patch_rgb, msg.patch_depth = rgb.tobytes(), depth.reshape(-1)
    else:
        msg.patches = np.ascontiguousarray(req.patches, dtype=np.float32).reshape(-1)
    msg.patch_index = np.ascontiguousarray(req.patch_index, dtype=np.uint32).reshape(-1)
    msg.scoop_depth = np.ascontiguousarray(req.scoop_depth, dtype=np.float64).reshape(-1)
    msg.stiffness = np.ascontiguousarray(req.stiffness, dtype=np.uint8).reshape(-1)
    msg.support_patches = np.ascontiguousarray(req.support_patches, dtype=np.float32).reshape(-1)
    msg.support_depth = np.ascontiguousarray(req.support_depth, dtype=np.float64).reshape(-1)
    msg.support_stiffness = np.ascontiguousarray(req.support_stiffness, dtype=np.uint8).reshape(-1)
    msg.support_volume = np.ascontiguousarray(req.support_volume, dtype=np.float64).reshape(-1)
    return msg
