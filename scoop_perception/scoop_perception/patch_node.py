"""``/scoop_patches``: ``~/extract_patches`` (scoop_msgs/srv/ExtractPatches).

Converts tray starts (x, y, yaw) of an observation (by id from the cache of
``/scoop_capture/observation``, or sent inline) into yaw-aligned RGB-D patches with
``patches.extract_patches`` and returns them flat (N x C x H x W) with the surface height
at each start. Patch size parameters ``patch.*`` are in source-image pixels of the reference
camera (fx 460 px at 0.9 m), scaled to each observation's camera (``patch.scale_to_camera``,
``PatchSpec.for_camera``) so a patch covers the same tray area at any resolution or lens.

Load: one request is extracted at a time; up to ``max_pending`` more wait (each may hold an
inline observation, ~1.5 MB, and its patches, ~10 MB packed), and one beyond that is answered
BUSY at once, never dropped: the service's request history (``REQUEST_QUEUE_DEPTH``) is deeper
than the executor's threads and ``max_pending`` allow to wait. The mission asks again after a
BUSY with backoff, as for the scorer.
"""

from __future__ import annotations

import array
import threading

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from scoop_msgs.srv import ExtractPatches
from scoop_node import Param, Parameters, run
from scoop_node.diagnostics import DIAGNOSTIC_PARAMETERS, Diagnostics
from scoop_perception.conversions import observation_from_msg
from scoop_perception.errors import (
    InvalidDepthError,
    InvalidImageError,
    InvalidInputError,
    OutsideError,
    PerceptionError,
    UnknownObservationError,
)
from scoop_perception.node_common import CELL_PARAMETERS
from scoop_perception.observation_cache import CACHE_PARAMETERS, ObservationCache
from scoop_perception.patch_service import PatchExtractor, TooManyPatchesError, check_starts
from scoop_perception.patches import PatchSpec
from scoop_perception.tray_geometry import GridSpec

Response = ExtractPatches.Response
_PATCH = PatchSpec()
THREADS = 4  # executor threads: one extracts, the others hold waiting requests
REQUEST_QUEUE_DEPTH = 100  # middleware history of ~/extract_patches: requests beyond the threads wait there


PARAMETERS = (
    *CELL_PARAMETERS,
    *CACHE_PARAMETERS,
    Param(
        "patch.extent_px",
        "float",
        _PATCH.extent_px,
        "patch length along the drag, source px",
        range=(1.0, 1024.0),
    ),
    Param(
        "patch.width_px",
        "float",
        _PATCH.width_px,
        "patch width across the drag, source px",
        range=(1.0, 1024.0),
    ),
    Param(
        "patch.back_px",
        "float",
        _PATCH.back_px,
        "patch start behind the scoop start, source px",
        range=(0.0, 1024.0),
    ),
    Param("patch.out_px", "int", _PATCH.out_px, "output patch side, px", range=(1, 128)),
    Param(
        "patch.scale_to_camera",
        "bool",
        True,
        "scale the patch.*_px sizes (given for the reference camera: fx 460 px at 0.9 m) by the "
        "observation camera's pixels per metre on the tray, so a patch covers the tray area the "
        "model was trained on at any resolution or lens",
    ),
    Param(
        "patch.surface_window_px",
        "int",
        _PATCH.surface_window_px,
        "side of the window whose median depth is the start surface, px",
        range=(1, 63),
    ),
    Param(
        "height_map.resolution",
        "float",
        0.005,
        "cell size of the tray height map for surface_z (m)",
        range=(0.001, 0.1),
    ),
    Param("max_patches", "int", 20000, "largest number of patches per request", range=(1, 100000)),
    Param(
        "max_pending",
        "int",
        2,
        "requests that may wait while one is extracted; more are answered BUSY",
        range=(0, THREADS - 1),
    ),
    *DIAGNOSTIC_PARAMETERS,
)


class PatchNode(Node):
    """Yaw-aligned patch extraction as a service."""

    def __init__(self) -> None:
        super().__init__("scoop_patches")
        self.params = Parameters(self, PARAMETERS)
        self.diagnostics = Diagnostics(self)
        self.cache = ObservationCache(self, self.diagnostics.health)
        self._lock = threading.Lock()  # one extraction at a time
        self._admit = threading.Lock()
        self._inside = 0  # requests extracting or waiting for the extraction lock
        self._extractor: PatchExtractor | None = None
        self._extractor_key: tuple | None = None
        self.create_service(
            ExtractPatches,
            "~/extract_patches",
            self.diagnostics.timed("~/extract_patches", self._on_request),
            qos_profile=QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=REQUEST_QUEUE_DEPTH,
                reliability=ReliabilityPolicy.RELIABLE,
            ),
            callback_group=ReentrantCallbackGroup(),
        )
        self.diagnostics.health.add_values(lambda: [("requests inside", self._inside)])
        self.get_logger().info("serving ~/extract_patches")

    def extractor(self) -> PatchExtractor:
        """The extractor for the current parameters (rebuilt when they change)."""
        p = {
            name: self.get_parameter(name).value
            for name in (
                "patch.extent_px",
                "patch.width_px",
                "patch.back_px",
                "patch.out_px",
                "patch.surface_window_px",
                "patch.scale_to_camera",
                "height_map.resolution",
            )
        }
        size = tuple(self.get_parameter("tray.size").value)
        key = (*p.values(), size)
        if key != self._extractor_key:
            spec = PatchSpec(
                extent_px=p["patch.extent_px"],
                width_px=p["patch.width_px"],
                back_px=p["patch.back_px"],
                out_px=p["patch.out_px"],
                surface_window_px=p["patch.surface_window_px"],
            )
            grid = GridSpec(-size[0] / 2, size[0] / 2, -size[1] / 2, size[1] / 2, p["height_map.resolution"])
            self._extractor = PatchExtractor(spec, grid, size, scale_to_camera=p["patch.scale_to_camera"])
            self._extractor_key = key
        return self._extractor

    def _on_request(self, request: ExtractPatches.Request, response: Response) -> Response:
        max_pending = int(self.get_parameter("max_pending").value)
        with self._admit:
            if self._inside > max_pending:  # one extracting and max_pending waiting
                return _fail(
                    response,
                    Response.BUSY,
                    f"{self._inside} requests are extracting or waiting (max_pending {max_pending}); retry later",
                )
            self._inside += 1
        try:
            return self._serve(request, response)
        finally:
            with self._admit:
                self._inside -= 1

    def _serve(self, request: ExtractPatches.Request, response: Response) -> Response:
        try:
            x, y, yaw = check_starts(
                request.x, request.y, request.yaw, self.get_parameter("max_patches").value
            )
        except TooManyPatchesError as error:
            return _fail(response, Response.TOO_LARGE, str(error))
        except InvalidInputError as error:
            return _fail(response, Response.INVALID_REQUEST, str(error))
        if request.observation_id:
            try:
                observation = self.cache.get(request.observation_id)
            except UnknownObservationError as error:
                return _fail(response, Response.UNKNOWN_OBSERVATION, str(error))
        else:
            try:
                observation = observation_from_msg(request.observation)
            except PerceptionError as error:
                return _fail(response, Response.INVALID_OBSERVATION, f"inline observation: {error}")
        try:
            with self._lock:
                result = self.extractor().extract(observation, x, y, yaw, packed=bool(request.packed))
        except OutsideError as error:
            return _fail(response, Response.OUTSIDE_TRAY, str(error))
        except (InvalidDepthError, InvalidImageError) as error:
            return _fail(response, Response.INVALID_OBSERVATION, str(error))
        except PerceptionError as error:
            return _fail(response, Response.INVALID_REQUEST, str(error))
        response.error_code = Response.SUCCESS
        response.observation_id = observation.observation_id
        if result.packed is not None:
            rgb, depth = result.packed
            n, _, h, w = rgb.shape
            response.count, response.channels, response.height, response.width = n, 4, h, w
            response.patch_rgb = rgb.tobytes()
            response.patch_depth = _float32_array(depth)
        else:
            n, c, h, w = result.patches.shape
            response.count, response.channels, response.height, response.width = n, c, h, w
            response.patches = _float32_array(result.patches)
        response.surface_z = array.array("d", result.surface_z.astype(float).tobytes())
        self.diagnostics.health.set("last request patches", n)
        return response


def _float32_array(values) -> array.array:
    flat = array.array("f")
    flat.frombytes(values.astype("<f4", copy=False).tobytes())
    return flat


def _fail(response: Response, code: int, message: str) -> Response:
    response.error_code = code
    response.error_msg = message
    return response


def main(args: list[str] | None = None) -> None:
    run(PatchNode, args=args, executor="multi", threads=THREADS)


if __name__ == "__main__":
    main()
