"""Yaw-aligned local RGB-D patches at scoop starts: the model's visual input.

The same function serves the dataset loader (training), the scoring path (deployment)
and the ``/scoop_patches`` node, so training and deployment see identical patches. A
patch is defined in SOURCE-IMAGE PIXELS only, because the published dataset carries just
the image, ``pixel_x``, ``pixel_y`` and the yaw.

Patch layout
------------
Patch ``i`` is an oriented rectangle of the source image: ``extent_px`` pixels along the
drag direction, starting ``back_px`` behind the start pixel, and ``width_px`` pixels
across it, centred on the start. It is resampled (bilinear) to ``out_px x out_px``.
In the output the drag direction always points along +column (left to right) and the
start lies on the centre row, so a vertical flip (rows reversed) mirrors the scoop about
its drag line: the flip augmentation of the paper. At image yaw 0 a patch is a plain
crop of the image (rows along +v). Samples outside the image replicate the border.

Channels (float32): 0-2 R, G, B in [0, 1]; 3 depth relative to the surface at the start
point in metres, positive = above it (``depth_at_start - depth``; for the cell's overhead
camera exactly the height above the start). The start depth is the median of the valid
depth in a ``surface_window_px`` square around the start pixel. Invalid depth (0 or NaN)
is filled from the nearest valid pixel; an image with fewer than
``min_valid_fraction`` valid pixels is rejected.

Public API (stable; scoop_model imports it)
-------------------------------------------
- ``PatchSpec(extent_px=64, width_px=64, back_px=8, out_px=32, surface_window_px=5,
  min_valid_fraction=0.05)``; ``PatchSpec.channels == 4``.
- ``extract_patches(rgb, depth_m, pixel_xy, yaw_image, spec=PatchSpec()) ->
  float32 (N, 4, out_px, out_px)``; ``extract_packed_patches`` (same arguments) gives them
  packed (below) without the float32 copy.
- ``start_depth(depth_m, pixel_xy, spec) -> float32 (N,)``, the reference depth of each patch.
- ``fill_invalid_depth(depth_m, spec) -> float32 (H, W)``, the hole filling used.
- ``patch_sample_points(pixel_xy, yaw_image, spec) -> float32 (N, out, out, 2)``, the
  source (u, v) of every output pixel.
- ``pack_patches(patches) -> (uint8 (N, 3, H, W), float32 (N, 1, H, W))`` and
  ``unpack_patches(rgb, depth) -> float32 (N, 4, H, W)``: the compact form the graph sends
  (colour as its uint8 levels: 2.3x fewer bytes), exact both ways for extracted patches;
  ``packed_from_flat(rgb, depth, height, width)`` reads them from a message's flat fields.
- ``pack_patches(patches) -> (uint8 (N, 3, H, W), float32 (N, 1, H, W))`` and
  ``unpack_patches(rgb, depth) -> float32 (N, 4, H, W)``: the compact form the graph sends
  (colour as its uint8 levels, 2.3x fewer bytes), exact both ways for extracted patches.
Image yaw is measured from +u (right) towards +v (down); for the cell camera it is the
negative of the tray yaw (see ``tray_geometry.yaw_tray_to_image``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from scoop_perception.errors import InvalidDepthError, InvalidImageError, InvalidInputError, OutsideError
from scoop_perception.tray_geometry import fill_nearest, valid_depth_mask

_MAX_MAP_SIDE = 32000
# The camera PatchSpec's pixel sizes refer to: the simulated cell camera every database is
# collected with (cell.yaml camera.fx, T_tray_camera z; a test keeps them equal). A patch of
# 64 px there covers 0.125 m of the tray floor.
REFERENCE_FX_PX = 460.0
REFERENCE_DISTANCE_M = 0.9
_COLOUR_SCALE = np.float32(1.0 / 255.0)  # extraction and unpacking share it: bit-exact round trips


@dataclass(frozen=True)
class PatchSpec:
    """Size and resolution of a patch, in source-image pixels.

    Attributes:
        extent_px: length along the drag direction, source px of the reference camera (64 px
            ~ 0.125 m on the tray floor for the cell's 640x480 camera, fx 460, at 0.9 m;
            :meth:`for_camera` scales the sizes to another camera).
        width_px: width across the drag direction, source px.
        back_px: how far behind the start pixel the patch begins, source px.
        out_px: output patch side, px (the patch is out_px x out_px).
        surface_window_px: side of the square whose median depth is the start's surface.
        min_valid_fraction: least fraction of valid depth pixels an image must have.
    """

    extent_px: float = 64.0
    width_px: float = 64.0
    back_px: float = 8.0
    out_px: int = 32
    surface_window_px: int = 5
    min_valid_fraction: float = 0.05

    channels = 4

    @property
    def centre_ahead_m(self) -> float:
        """m on the tray floor from the start to the patch's centre along the drag direction
        (``extent_px / 2 - back_px`` source px of the reference camera): where the patch, and the
        first part of the sweep it covers, lie."""
        return (self.extent_px / 2.0 - self.back_px) * REFERENCE_DISTANCE_M / REFERENCE_FX_PX

    def for_camera(self, fx: float, distance_m: float) -> PatchSpec:
        """This spec for a camera of focal length ``fx`` (px) at ``distance_m`` above the tray
        floor, so a patch covers the same tray area as at the reference camera
        (REFERENCE_FX_PX at REFERENCE_DISTANCE_M): source-pixel sizes scaled by the ratio of
        pixels per metre; out_px unchanged. The reference camera gets this very spec.

        Raises:
            InvalidInputError: fx or distance not positive and finite.
        """
        if not (np.isfinite(fx) and np.isfinite(distance_m) and fx > 0 and distance_m > 0):
            raise InvalidInputError(f"camera fx and distance must be > 0; got {fx}, {distance_m}")
        scale = (float(fx) * REFERENCE_DISTANCE_M) / (REFERENCE_FX_PX * float(distance_m))
        if scale == 1.0:
            return self
        window = max(1, round(self.surface_window_px * scale) | 1)  # odd: centred on the start
        return PatchSpec(
            extent_px=self.extent_px * scale,
            width_px=self.width_px * scale,
            back_px=self.back_px * scale,
            out_px=self.out_px,
            surface_window_px=min(window, 63),
            min_valid_fraction=self.min_valid_fraction,
        )

    def __post_init__(self) -> None:
        if not (self.extent_px > 0 and self.width_px > 0 and np.isfinite(self.extent_px + self.width_px)):
            raise InvalidInputError(
                f"extent_px and width_px must be > 0; got {self.extent_px}, {self.width_px}"
            )
        if not 0 <= self.back_px <= self.extent_px:
            raise InvalidInputError(
                f"back_px must lie in [0, extent_px={self.extent_px}]; got {self.back_px}"
            )
        if int(self.out_px) != self.out_px or not 1 <= self.out_px <= 128:
            raise InvalidInputError(f"out_px must be an integer in [1, 128]; got {self.out_px}")
        if int(self.surface_window_px) != self.surface_window_px or not 1 <= self.surface_window_px <= 63:
            raise InvalidInputError(
                f"surface_window_px must be an integer in [1, 63]; got {self.surface_window_px}"
            )
        if not 0.0 < self.min_valid_fraction <= 1.0:
            raise InvalidInputError(f"min_valid_fraction must lie in (0, 1]; got {self.min_valid_fraction}")


def _check_images(rgb: np.ndarray, depth_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rgb = np.asarray(rgb)
    depth_m = np.asarray(depth_m)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise InvalidImageError(f"rgb must be uint8 (H, W, 3); got {rgb.dtype} {rgb.shape}")
    if depth_m.ndim != 2 or depth_m.dtype.kind != "f":
        raise InvalidImageError(f"depth_m must be float (H, W) metres; got {depth_m.dtype} {depth_m.shape}")
    if depth_m.shape != rgb.shape[:2]:
        raise InvalidImageError(f"depth {depth_m.shape} and rgb {rgb.shape[:2]} must have the same size")
    return rgb, depth_m.astype(np.float32, copy=False)


def _check_starts(
    pixel_xy: np.ndarray, yaw_image: np.ndarray, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    pixel_xy = np.asarray(pixel_xy, dtype=np.float64)
    if pixel_xy.ndim == 1 and pixel_xy.shape == (2,):
        pixel_xy = pixel_xy[None]
    yaw_image = np.asarray(yaw_image, dtype=np.float64).reshape(-1)
    if pixel_xy.ndim != 2 or pixel_xy.shape[1] != 2:
        raise InvalidInputError(f"pixel_xy must have shape (N, 2); got {pixel_xy.shape}")
    if len(yaw_image) != len(pixel_xy):
        raise InvalidInputError(f"pixel_xy has {len(pixel_xy)} rows but yaw_image {len(yaw_image)} values")
    if not (np.all(np.isfinite(pixel_xy)) and np.all(np.isfinite(yaw_image))):
        raise InvalidInputError("pixel_xy and yaw_image must be finite (no NaN or inf)")
    height, width = shape
    outside = (
        (pixel_xy[:, 0] < -0.5)
        | (pixel_xy[:, 0] > width - 0.5)
        | (pixel_xy[:, 1] < -0.5)
        | (pixel_xy[:, 1] > height - 0.5)
    )
    if np.any(outside):
        first = int(np.flatnonzero(outside)[0])
        raise OutsideError(
            f"{int(outside.sum())} start pixel(s) lie outside the {width}x{height} image, first #{first} at "
            f"{pixel_xy[first].tolist()}; valid u in [-0.5, {width - 0.5}], v in [-0.5, {height - 0.5}]"
        )
    return pixel_xy, yaw_image


def patch_sample_points(pixel_xy: np.ndarray, yaw_image: np.ndarray, spec: PatchSpec) -> np.ndarray:
    """Source-image (u, v) of every output pixel of every patch.

    Args:
        pixel_xy: (N, 2) start pixels (u, v).
        yaw_image: (N,) image yaw of the drag direction, rad.

    Returns:
        (N, out, out, 2) float32; [i, r, c] is the source of patch i's row r, column c.
    """
    map_u, map_v = _sample_maps(pixel_xy, yaw_image, spec)
    n = int(spec.out_px)
    return np.stack([map_u, map_v], axis=-1).reshape(len(map_u), n, n, 2)


def _sample_maps(
    pixel_xy: np.ndarray, yaw_image: np.ndarray, spec: PatchSpec
) -> tuple[np.ndarray, np.ndarray]:
    """(N, out*out) float32 source u and v of every patch sample, row-major per patch."""
    pixel_xy = np.asarray(pixel_xy, dtype=np.float64).reshape(-1, 2)
    yaw_image = np.asarray(yaw_image, dtype=np.float64).reshape(-1)
    n = int(spec.out_px)
    along = (-spec.back_px + (np.arange(n) + 0.5) * (spec.extent_px / n)).astype(np.float32)  # columns
    across = ((np.arange(n) + 0.5) * (spec.width_px / n) - spec.width_px / 2).astype(np.float32)  # rows
    c = np.cos(yaw_image).astype(np.float32)[:, None, None]
    s = np.sin(yaw_image).astype(np.float32)[:, None, None]
    u0 = pixel_xy[:, 0].astype(np.float32)[:, None, None]
    v0 = pixel_xy[:, 1].astype(np.float32)[:, None, None]
    # Drag direction (c, s) in (u, v); the across direction (-s, c) is +v at yaw 0.
    map_u = (u0 + c * along[None, None, :]) - s * across[None, :, None]
    map_v = (v0 + s * along[None, None, :]) + c * across[None, :, None]
    return map_u.reshape(len(pixel_xy), n * n), map_v.reshape(len(pixel_xy), n * n)


def fill_invalid_depth(depth_m: np.ndarray, spec: PatchSpec) -> np.ndarray:
    """(H, W) float32 depth whose invalid pixels (0/NaN) take the nearest valid pixel's depth.

    Raises:
        InvalidDepthError: fewer than ``spec.min_valid_fraction`` of the pixels are valid.
    """
    valid = valid_depth_mask(depth_m)
    fraction = float(valid.mean())
    if fraction < spec.min_valid_fraction:
        raise InvalidDepthError(
            f"only {fraction:.1%} of the depth pixels are valid (> 0 and finite); "
            f"at least {spec.min_valid_fraction:.1%} are needed"
        )
    if fraction == 1.0:
        return depth_m
    return fill_nearest(depth_m, valid)


def start_depth(
    depth_m: np.ndarray, pixel_xy: np.ndarray, spec: PatchSpec, depth_filled: np.ndarray | None = None
) -> np.ndarray:
    """(N,) float32 reference depth: median of the valid depth around each start pixel.

    Args:
        depth_m: (H, W) metres; invalid pixels (0/NaN) are ignored, and a window without
            any valid pixel takes the nearest valid pixel's depth.
        pixel_xy: (N, 2) start pixels.
        depth_filled: optional (H, W) hole-filled depth_m, to skip filling again.
    """
    height, width = depth_m.shape
    half = int(spec.surface_window_px) // 2
    offsets = np.arange(-half, int(spec.surface_window_px) - half)
    centre_u = np.clip(np.rint(pixel_xy[:, 0]).astype(np.int64), 0, width - 1)
    centre_v = np.clip(np.rint(pixel_xy[:, 1]).astype(np.int64), 0, height - 1)
    uu = np.clip(centre_u[:, None, None] + offsets[None, None, :], 0, width - 1)
    vv = np.clip(centre_v[:, None, None] + offsets[None, :, None], 0, height - 1)
    window = depth_m[vv, uu].reshape(len(pixel_xy), -1).astype(np.float32)
    window[~(np.isfinite(window) & (window > 0))] = np.nan
    empty = np.all(np.isnan(window), axis=1)
    result = np.empty(len(pixel_xy), dtype=np.float32)
    if np.any(~empty):
        result[~empty] = np.nanmedian(window[~empty], axis=1)
    if np.any(empty):
        if depth_filled is None:
            depth_filled = fill_invalid_depth(depth_m.astype(np.float32), PatchSpec(min_valid_fraction=1e-9))
        result[empty] = depth_filled[centre_v[empty], centre_u[empty]]
    return result


def extract_patches(
    rgb: np.ndarray,
    depth_m: np.ndarray,
    pixel_xy: np.ndarray,
    yaw_image: np.ndarray,
    spec: PatchSpec | None = None,
) -> np.ndarray:
    """Yaw-aligned RGB-D patches at N scoop starts (see the module docstring for layout).

    Args:
        rgb: (H, W, 3) uint8, RGB order.
        depth_m: (H, W) float, metres along the optical axis, aligned with rgb; 0/NaN = none.
        pixel_xy: (N, 2) start pixels (u, v), each inside the image.
        yaw_image: (N,) image yaw of the drag direction, rad (from +u towards +v).
        spec: patch size and resolution (default ``PatchSpec()``).

    Returns:
        (N, 4, out_px, out_px) float32: R, G, B in [0, 1], depth relative to the start
        surface in metres (positive = above).

    Raises:
        InvalidImageError: wrong dtype/shape or mismatched sizes.
        InvalidDepthError: too few valid depth pixels.
        InvalidInputError: malformed pixel_xy / yaw_image.
        OutsideError: a start pixel outside the image.
    """
    return unpack_patches(*extract_packed_patches(rgb, depth_m, pixel_xy, yaw_image, spec))


def extract_packed_patches(
    rgb: np.ndarray,
    depth_m: np.ndarray,
    pixel_xy: np.ndarray,
    yaw_image: np.ndarray,
    spec: PatchSpec | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`extract_patches` in packed form: (uint8 (N, 3, out, out) colour levels, float32
    (N, 1, out, out) relative depth, m); ``unpack_patches`` of it is ``extract_patches``'
    result bit for bit. Same arguments and errors."""
    spec = spec or PatchSpec()
    rgb, depth_m = _check_images(rgb, depth_m)
    pixel_xy, yaw_image = _check_starts(pixel_xy, yaw_image, depth_m.shape)
    n_patches, n = len(pixel_xy), int(spec.out_px)
    colour_out = np.empty((n_patches, 3, n, n), dtype=np.uint8)
    depth_out = np.empty((n_patches, 1, n, n), dtype=np.float32)
    if n_patches == 0:
        return colour_out, depth_out
    depth_filled = fill_invalid_depth(depth_m, spec)
    reference = start_depth(depth_m, pixel_xy, spec, depth_filled)
    # One remap of the uint8 colour and one of the depth, over maps whose row i holds every
    # sample of patch i (remap treats map entries independently; OpenCV caps map sides at
    # 32767, hence blocks). Colour is resampled in uint8: rounding costs at most 0.5 / 255.
    map_u, map_v = _sample_maps(pixel_xy, yaw_image, spec)
    for first in range(0, n_patches, _MAX_MAP_SIDE):
        block = slice(first, min(first + _MAX_MAP_SIDE, n_patches))
        count = block.stop - block.start
        colour = cv2.remap(rgb, map_u[block], map_v[block], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        height = cv2.remap(
            depth_filled, map_u[block], map_v[block], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        colour_out[block] = colour.reshape(count, n, n, 3).transpose(0, 3, 1, 2)
        np.subtract(reference[block, None, None], height.reshape(count, n, n), out=depth_out[block, 0])
    return colour_out, depth_out


def pack_patches(patches: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4, H, W) float32 patches -> (uint8 (N, 3, H, W) colour levels, float32 (N, 1, H, W) depth).

    Exact for patches from :func:`extract_patches` (their colour is a uint8 level times 1/255):
    ``unpack_patches(*pack_patches(p))`` equals ``p`` bit for bit.

    Raises:
        InvalidInputError: not (N, 4, H, W), or a colour value off the 1/255 levels by more
            than rounding (not an extracted patch: packing would change it).
    """
    p = np.asarray(patches, dtype=np.float32)
    if p.ndim != 4 or p.shape[1] != 4:
        raise InvalidInputError(f"patches must be (N, 4, H, W); got shape {p.shape}")
    scaled = p[:, :3] * np.float32(255.0)
    levels = np.rint(scaled)
    if levels.size and not (
        np.all(np.abs(scaled - levels) <= 1e-3) and levels.min() >= 0.0 and levels.max() <= 255.0
    ):
        raise InvalidInputError("patch colour is not on the 1/255 levels of an extracted patch")
    return levels.astype(np.uint8), np.ascontiguousarray(p[:, 3:4])


def packed_from_flat(
    rgb: bytes | np.ndarray, depth, height: int, width: int
) -> tuple[np.ndarray, np.ndarray]:
    """Packed patches from the flat fields of a message: ``rgb`` P*3*H*W uint8 levels (bytes or
    array) and ``depth`` P*H*W float32 -> (uint8 (P, 3, H, W), float32 (P, 1, H, W)).

    Raises:
        InvalidInputError: H x W empty, or sizes that are not P x 3 x H x W and P x 1 x H x W.
    """
    h, w = int(height), int(width)
    levels = np.frombuffer(memoryview(rgb), dtype=np.uint8) if len(rgb) else np.zeros(0, np.uint8)
    metres = np.asarray(depth, dtype=np.float32).reshape(-1)
    if h * w <= 0 or levels.size % (3 * h * w) or metres.size != levels.size // 3:
        raise InvalidInputError(
            f"patch_rgb has {levels.size} values and patch_depth {metres.size}: expected P x 3 x {h} x {w} "
            f"and P x 1 x {h} x {w}"
        )
    p = levels.size // (3 * h * w)
    return levels.reshape(p, 3, h, w), metres.reshape(p, 1, h, w)


def unpack_patches(rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """uint8 (N, 3, H, W) colour levels and float32 (N, 1, H, W) depth -> (N, 4, H, W) float32.

    Raises:
        InvalidInputError: the shapes do not fit together.
    """
    rgb, depth = np.asarray(rgb), np.asarray(depth, dtype=np.float32)
    if rgb.dtype != np.uint8 or rgb.ndim != 4 or rgb.shape[1] != 3:
        raise InvalidInputError(f"colour must be uint8 (N, 3, H, W); got {rgb.dtype} {rgb.shape}")
    if depth.shape != (rgb.shape[0], 1, *rgb.shape[2:]):
        raise InvalidInputError(f"depth must be {(rgb.shape[0], 1, *rgb.shape[2:])}; got {depth.shape}")
    out = np.empty((rgb.shape[0], 4, *rgb.shape[2:]), dtype=np.float32)
    np.multiply(rgb, _COLOUR_SCALE, out=out[:, :3])
    out[:, 3:] = depth
    return out
