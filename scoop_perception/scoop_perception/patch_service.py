"""The pure request handling behind ``/scoop_patches``: tray (x, y, yaw) of one
observation to yaw-aligned patches and surface heights.

Pure numpy; imports no rclpy (the node converts messages and maps errors to codes).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from scoop_perception import cell
from scoop_perception.errors import InvalidInputError, OutsideError
from scoop_perception.observation import Observation
from scoop_perception.patches import PatchSpec, extract_packed_patches, extract_patches
from scoop_perception.tray_geometry import (
    GridSpec,
    HeightMap,
    height_map,
    inside_tray,
    surface_height,
    tray_to_pixel,
    yaw_tray_to_image,
)


@dataclass(frozen=True)
class PatchResult:
    """patches (N, 4, out, out) float32 (None when extracted packed); surface_z (N,) m; pixel_xy
    (N, 2); yaw_image (N,); packed: (uint8 (N, 3, out, out), float32 (N, 1, out, out)) or None."""

    patches: np.ndarray | None
    surface_z: np.ndarray
    pixel_xy: np.ndarray
    yaw_image: np.ndarray
    packed: tuple[np.ndarray, np.ndarray] | None = None


def check_starts(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, max_patches: int) -> tuple[np.ndarray, ...]:
    """Validate the request arrays: same length, non-empty, finite, at most max_patches.

    Raises:
        InvalidInputError: the message says which rule failed.
    """
    x, y, yaw = (np.asarray(a, dtype=np.float64).reshape(-1) for a in (x, y, yaw))
    if not (len(x) == len(y) == len(yaw)):
        raise InvalidInputError(f"x, y and yaw must have the same length; got {len(x)}, {len(y)}, {len(yaw)}")
    if len(x) == 0:
        raise InvalidInputError("no scoop starts given: x, y and yaw are empty")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(np.isfinite(yaw))):
        raise InvalidInputError("x, y and yaw must be finite numbers (no NaN or inf)")
    if len(x) > max_patches:
        raise TooManyPatchesError(f"{len(x)} patches requested; max_patches is {max_patches}")
    return x, y, yaw


class TooManyPatchesError(InvalidInputError):
    """More starts than the node's max_patches."""


class PatchExtractor:
    """Patches at tray starts of observations, caching each observation's height map."""

    def __init__(
        self,
        spec: PatchSpec | None = None,
        grid: GridSpec | None = None,
        tray_size: tuple[float, float, float] = cell.TRAY_SIZE,
        height_maps_kept: int = 8,
        scale_to_camera: bool = False,
    ) -> None:
        self.spec = spec or PatchSpec()
        self.scale_to_camera = scale_to_camera
        self.grid = grid or GridSpec()
        self.tray_size = tray_size
        self._height_maps: OrderedDict[str, HeightMap] = OrderedDict()
        self._kept = height_maps_kept

    def spec_for(self, observation: Observation) -> PatchSpec:
        """The patch spec for this observation's camera: the same tray footprint as at the
        reference camera (``PatchSpec.for_camera`` with fx and the camera's height above the
        tray floor), or ``self.spec`` as it is when ``scale_to_camera`` is off (the default of
        in-process use: the databases' patches are cut in the recorded image's pixels, as the
        published dataset, which carries no intrinsics, requires; /scoop_patches turns it on)."""
        if not self.scale_to_camera:
            return self.spec
        return self.spec.for_camera(float(observation.K[0, 0]), float(observation.T_tray_camera[2, 3]))

    def height_map(self, observation: Observation) -> HeightMap:
        """The tray height map of an observation (computed once per id)."""
        key = observation.observation_id
        if key and key in self._height_maps:
            self._height_maps.move_to_end(key)
            return self._height_maps[key]
        result = height_map(observation.depth, observation.K, observation.T_tray_camera, self.grid)
        if key:
            self._height_maps[key] = result
            while len(self._height_maps) > self._kept:
                self._height_maps.popitem(last=False)
        return result

    def extract(
        self, observation: Observation, x: np.ndarray, y: np.ndarray, yaw: np.ndarray, packed: bool = False
    ) -> PatchResult:
        """Patches and surface heights at tray starts (x, y, yaw), each (N,); ``packed``: the
        patches in ``PatchResult.packed`` (``patches.extract_packed_patches``) instead.

        Raises:
            OutsideError: a start outside the tray or its pixel outside the image.
            InvalidDepthError: too little valid depth.
        """
        xy = np.column_stack([x, y])
        inside = inside_tray(xy, self.tray_size)
        if not inside.all():
            first = int(np.flatnonzero(~inside)[0])
            raise OutsideError(
                f"{int((~inside).sum())} start(s) outside the tray, first #{first} at ({x[first]:.3f}, "
                f"{y[first]:.3f}) m; valid |x| <= {self.tray_size[0] / 2}, |y| <= {self.tray_size[1] / 2}"
            )
        z = surface_height(self.height_map(observation), x, y)
        xyz = np.column_stack([x, y, z])
        uv, depth = tray_to_pixel(xyz, observation.K, observation.T_tray_camera)
        if np.any(depth <= 0):
            raise OutsideError("a start lies behind the camera")
        yaw_image = yaw_tray_to_image(yaw, observation.T_tray_camera, observation.K, xyz)
        spec = self.spec_for(observation)
        if packed:
            pair = extract_packed_patches(observation.rgb, observation.depth, uv, yaw_image, spec)
            return PatchResult(None, z, uv, yaw_image, packed=pair)
        patches = extract_patches(observation.rgb, observation.depth, uv, yaw_image, spec)
        return PatchResult(patches=patches, surface_z=z, pixel_xy=uv, yaw_image=yaw_image)
