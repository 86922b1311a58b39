"""The capture, patch and volume nodes as processes, fed synthetic camera topics."""

from __future__ import annotations

import pathlib
import threading
import time

import numpy as np
import pytest
from geometry_msgs.msg import TransformStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from scoop_bringup.testing import call, wait_for_service, wait_future
from scoop_msgs.msg import RGBDObservation
from scoop_msgs.srv import CalibrateEmpty, CaptureObservation, ExtractPatches, MeasureVolume
from scoop_perception import cell
from scoop_perception.conversions import (
    camera_info_from_intrinsics,
    depth_from_image,
    depth_to_image,
    depth_to_image_mm,
    rgb_from_image,
    rgb_to_image,
)
from scoop_perception.patches import unpack_patches
from scoop_perception.synthetic_scene import SyntheticScoop, heightfield_points, render
from scoop_perception.tray_geometry import GridSpec
from tf2_msgs.msg import TFMessage

pytestmark = [pytest.mark.graph, pytest.mark.slow]
GRAPH = pathlib.Path(__file__).resolve().parents[1] / "config" / "perception_graph.yaml"
SLOPE = 0.1  # terrain z = 0.05 + SLOPE * x


def _terrain_scene() -> tuple[np.ndarray, np.ndarray]:
    grid = GridSpec(-0.45, 0.45, -0.3, 0.3, 0.0012)
    x, _ = grid.cell_centres()
    rng = np.random.default_rng(0)
    colours = rng.integers(60, 200, (*grid.shape, 3), dtype=np.uint8)
    return render(heightfield_points(0.05 + SLOPE * x, grid, np.eye(4), colours), floor_z=0.0)


class FakeCamera:
    """Publishes the RealSense topics from a test node at 10 Hz; the scene can be swapped."""

    def __init__(self, node) -> None:
        self.node = node
        self.color = node.create_publisher(Image, "/camera/camera/color/image_raw", 5)
        self.depth = node.create_publisher(Image, "/camera/camera/aligned_depth_to_color/image_raw", 5)
        self.info = node.create_publisher(CameraInfo, "/camera/camera/color/camera_info", 5)
        self.lock = threading.Lock()
        self.scene: tuple[np.ndarray, np.ndarray, str] | None = None
        self.distortion: tuple[str, list[float]] = ("plumb_bob", [0.0] * 5)  # (model, D) of camera_info
        self.timer = node.create_timer(0.1, self.publish)

    def show(self, rgb: np.ndarray, depth: np.ndarray, depth_encoding: str = "32FC1") -> None:
        with self.lock:
            self.scene = (rgb, depth, depth_encoding)

    def wait_subscribed(self, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if min(p.get_subscription_count() for p in (self.color, self.depth)) > 0:
                return
            time.sleep(0.05)
        raise TimeoutError("the capture node did not subscribe to the camera topics")

    def publish(self) -> None:
        with self.lock:
            if self.scene is None:
                return
            rgb, depth, encoding = self.scene
        header = Header(stamp=self.node.get_clock().now().to_msg(), frame_id="camera_color_optical_frame")
        self.color.publish(rgb_to_image(rgb, header))
        self.depth.publish(
            depth_to_image_mm(depth, header) if encoding == "16UC1" else depth_to_image(depth, header)
        )
        info = camera_info_from_intrinsics(cell.K_cell(), rgb.shape[1], rgb.shape[0], header)
        info.distortion_model, info.d = self.distortion[0], list(self.distortion[1])
        self.info.publish(info)


def test_perception_graph_answers_end_to_end(graph, ros_node) -> None:
    terrain_rgb, terrain_depth = _terrain_scene()
    T_measure = cell.T_tray_measure_cell()
    _, empty_depth = render(SyntheticScoop().cloud(T_measure), floor_z=0.05)
    full = SyntheticScoop(layer=0.012, mound=0.01)
    full_rgb, full_depth = render(full.cloud(T_measure), floor_z=0.05)
    camera = FakeCamera(ros_node)

    running = graph.start(str(GRAPH))
    capture = wait_for_service(ros_node, CaptureObservation, "/scoop_capture/capture", 60)
    patches = wait_for_service(ros_node, ExtractPatches, "/scoop_patches/extract_patches", 60)
    calibrate = wait_for_service(ros_node, CalibrateEmpty, "/scoop_volume/calibrate_empty", 60)
    measure = wait_for_service(ros_node, MeasureVolume, "/scoop_volume/measure", 60)

    # No images yet: a capture times out with a sentence.
    reply = call(capture, CaptureObservation.Request(timeout=0.3))
    assert reply.error_code == CaptureObservation.Response.TIMEOUT and "no synchronised" in reply.error_msg
    # A timeout outside (0, 600] s is refused at once, not replaced by the default.
    for bad in (float("nan"), -1.0, float("inf"), 601.0):
        reply = call(capture, CaptureObservation.Request(timeout=bad), timeout=5)
        assert (
            reply.error_code == CaptureObservation.Response.INVALID_REQUEST and "(0, 600]" in reply.error_msg
        )
    reply = call(calibrate, CalibrateEmpty.Request(frames=101), timeout=5)
    assert reply.error_code == CalibrateEmpty.Response.INVALID_REQUEST and "at most 100" in reply.error_msg

    # Terrain, depth in millimetres: one observation, metric 32FC1.
    camera.show(terrain_rgb, terrain_depth, "16UC1")
    camera.wait_subscribed()
    reply = call(capture, CaptureObservation.Request(timeout=10.0))
    assert reply.error_code == CaptureObservation.Response.SUCCESS, reply.error_msg
    observation = reply.observation
    assert observation.id and observation.depth.encoding == "32FC1" and observation.rgb.encoding == "rgb8"
    assert np.allclose(depth_from_image(observation.depth), terrain_depth, atol=6e-4)
    assert observation.t_tray_camera.position.z == pytest.approx(0.9)
    second = call(capture, CaptureObservation.Request(timeout=5.0)).observation
    assert second.id != observation.id

    # Patches of the deployment grid's 1,440 distinct starts, by id.
    xs, ys, yaws = np.meshgrid(
        (np.arange(15) - 7) * 0.03, (np.arange(12) - 5.5) * 0.02, np.arange(8) * np.pi / 4
    )
    request = ExtractPatches.Request(
        observation_id=observation.id, x=xs.ravel().tolist(), y=ys.ravel().tolist(), yaw=yaws.ravel().tolist()
    )
    reply = call(patches, request, timeout=60)
    assert reply.error_code == ExtractPatches.Response.SUCCESS, reply.error_msg
    assert (reply.count, reply.channels, reply.height, reply.width) == (1440, 4, 32, 32)
    flat = np.asarray(reply.patches, dtype=np.float32).reshape(1440, 4, 32, 32)
    assert np.allclose(np.asarray(reply.surface_z), 0.05 + SLOPE * xs.ravel(), atol=3e-3)

    # Load: with max_pending 0, a burst of full-grid requests is answered, each with patches or
    # BUSY (one extracts at a time), none dropped; max_pending back to 2, it is served again.
    setter = wait_for_service(ros_node, SetParameters, "/scoop_patches/set_parameters", 30)

    def max_pending(n: int) -> None:
        value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=n)
        result = call(setter, SetParameters.Request(parameters=[Parameter(name="max_pending", value=value)]))
        assert result.results[0].successful, result.results[0].reason

    max_pending(0)
    burst = [patches.call_async(request) for _ in range(6)]
    codes = [wait_future(f, 120, "extract_patches").error_code for f in burst]
    ok, busy = ExtractPatches.Response.SUCCESS, ExtractPatches.Response.BUSY
    assert set(codes) <= {ok, busy} and codes.count(ok) >= 1 and codes.count(busy) >= 1, codes
    max_pending(2)
    assert call(patches, request, timeout=60).error_code == ok
    assert 0.0 <= flat[:, :3].min() and flat[:, :3].max() <= 1.0
    # Yaw 0 drags towards +x, uphill: the depth channel rises along the patch (~1 mm per source px * slope).
    assert np.mean(flat[0, 3, :, -4:]) > np.mean(flat[0, 3, :, :4]) + 0.005
    # Packed (what the mission asks for): uint8 colour levels and float32 depth, no float32
    # patches, the same patches bit for bit in 2.3x fewer bytes.
    request.packed = True
    packed = call(patches, request, timeout=60)
    assert packed.error_code == ExtractPatches.Response.SUCCESS and len(packed.patches) == 0
    assert (packed.count, packed.channels, packed.height, packed.width) == (1440, 4, 32, 32)
    rgb = np.frombuffer(bytes(packed.patch_rgb), dtype=np.uint8).reshape(1440, 3, 32, 32)
    depth = np.asarray(packed.patch_depth, dtype=np.float32).reshape(1440, 1, 32, 32)
    assert np.array_equal(unpack_patches(rgb, depth).view(np.uint32), flat.view(np.uint32))
    assert (rgb.nbytes + depth.nbytes) * 2.25 < flat.nbytes  # 16 bytes a pixel -> 7

    # Bad requests get their codes; the node keeps serving.
    def extract(**fields):
        return call(patches, ExtractPatches.Request(**fields))

    assert extract(observation_id="no-such-id", x=[0.0], y=[0.0], yaw=[0.0]).error_code == 1
    assert extract(observation_id=observation.id, x=[0.0, 0.1], y=[0.0], yaw=[0.0]).error_code == 2
    assert extract(observation_id=observation.id, x=[float("nan")], y=[0.0], yaw=[0.0]).error_code == 2
    assert extract(observation_id=observation.id, x=[], y=[], yaw=[]).error_code == 2
    outside = extract(observation_id=observation.id, x=[0.6], y=[0.0], yaw=[0.0])
    assert (
        outside.error_code == ExtractPatches.Response.OUTSIDE_TRAY and "outside the tray" in outside.error_msg
    )
    bad = RGBDObservation()
    bad.rgb = observation.rgb
    bad.depth = observation.depth
    bad.depth.encoding = "mono8"
    reply = extract(observation=bad, x=[0.0], y=[0.0], yaw=[0.0])
    assert reply.error_code == ExtractPatches.Response.INVALID_OBSERVATION and "valid:" in reply.error_msg
    n = 20001
    assert extract(observation_id=observation.id, x=[0.0] * n, y=[0.0] * n, yaw=[0.0] * n).error_code == 5
    inline = extract(observation=second, x=[0.1], y=[-0.1], yaw=[1.0])
    assert inline.error_code == 0 and inline.count == 1

    # Volume: not calibrated, then the empty scoop, then a scoop of known contents.
    assert call(measure, MeasureVolume.Request()).error_code == MeasureVolume.Response.NOT_CALIBRATED
    camera.show(full_rgb, empty_depth)
    reply = call(calibrate, CalibrateEmpty.Request(frames=2), timeout=30)
    assert reply.error_code == CalibrateEmpty.Response.SUCCESS, reply.error_msg
    assert reply.valid_pixels > 1000
    camera.show(full_rgb, full_depth)
    reply = call(measure, MeasureVolume.Request(), timeout=30)
    assert reply.error_code == MeasureVolume.Response.SUCCESS, reply.error_msg
    assert reply.volume == pytest.approx(full.volume, rel=0.05)
    by_id = call(measure, MeasureVolume.Request(observation_id=reply.observation_id))
    assert by_id.error_code == 0 and by_id.volume == pytest.approx(reply.volume)
    unknown = call(measure, MeasureVolume.Request(observation_id="gone"))
    assert unknown.error_code == MeasureVolume.Response.UNKNOWN_OBSERVATION
    terrain_id = call(measure, MeasureVolume.Request(observation_id=observation.id))
    assert terrain_id.error_code == MeasureVolume.Response.INVALID_OBSERVATION  # no scoop in that view

    # Mismatched image sizes: INVALID_IMAGE, then it serves again.
    camera.show(full_rgb, full_depth[:-2])
    reply = call(capture, CaptureObservation.Request(timeout=5.0))
    assert (
        reply.error_code == CaptureObservation.Response.INVALID_IMAGE and "differ in size" in reply.error_msg
    )
    camera.show(full_rgb, np.zeros_like(full_depth))
    reply = call(capture, CaptureObservation.Request(timeout=5.0))
    assert (
        reply.error_code == CaptureObservation.Response.INVALID_IMAGE and "no valid pixel" in reply.error_msg
    )
    camera.show(full_rgb, full_depth)
    assert call(capture, CaptureObservation.Request(timeout=5.0)).error_code == 0
    # A lens with distortion: images are undistorted onto K's pinhole image (D then all zero in
    # the observation); a model the node cannot undo is refused with the valid ones.
    camera.distortion = ("plumb_bob", [-0.12, 0.05, 0.001, -0.002, 0.0])
    time.sleep(0.5)  # the next camera_info carries it
    reply = call(capture, CaptureObservation.Request(timeout=5.0))
    assert reply.error_code == 0, reply.error_msg
    assert not any(reply.observation.camera_info.d)
    assert not np.array_equal(rgb_from_image(reply.observation.rgb), full_rgb)  # remapped
    camera.distortion = ("fov_custom", [0.3])
    time.sleep(0.5)
    reply = call(capture, CaptureObservation.Request(timeout=5.0))
    assert (
        reply.error_code == CaptureObservation.Response.INVALID_IMAGE
        and "valid: plumb_bob" in reply.error_msg
    )
    camera.distortion = ("plumb_bob", [0.0] * 5)
    assert all(running.alive(name) for name in running.names)


def _capture_node(graph, ros_node, **parameters):
    """scoop_capture alone with ``parameters``, fed a synthetic scoop by a FakeCamera; its
    camera and capture client once the node subscribes the camera."""
    rgb, depth = render(SyntheticScoop().cloud(cell.T_tray_measure_cell()), floor_z=0.05)
    camera = FakeCamera(ros_node)
    camera.show(rgb, depth)
    graph.start(
        [
            {
                "package": "scoop_perception",
                "executable": "capture_node",
                "name": "scoop_capture",
                "parameters": [parameters],
            }
        ]
    )
    capture = wait_for_service(ros_node, CaptureObservation, "/scoop_capture/capture", 60)
    camera.wait_subscribed()
    return camera, capture


def test_capture_without_camera_info_says_so(graph, ros_node) -> None:
    _camera, capture = _capture_node(graph, ros_node, camera_info_topic="/nobody/camera_info")
    # The timeout covers the first image pair under load (CI runs two test workers); the
    # node then waits what is left of it for a camera_info that never comes.
    reply = call(capture, CaptureObservation.Request(timeout=10.0))
    assert reply.error_code == CaptureObservation.Response.MISSING_CAMERA_INFO, reply.error_msg
    assert "/nobody/camera_info" in reply.error_msg


def test_capture_takes_the_camera_pose_from_tf_when_told(graph, ros_node) -> None:
    """camera_pose_source tf: T_tray_camera is tray -> the image's frame on /tf_static (a
    hand-eye calibration's), not cell.yaml's; without that transform the capture says so."""
    _camera, capture = _capture_node(graph, ros_node, camera_pose_source="tf")
    reply = call(capture, CaptureObservation.Request(timeout=10.0))
    assert reply.error_code == CaptureObservation.Response.TRANSFORM_UNAVAILABLE, reply.error_msg
    assert "tray -> camera_color_optical_frame" in reply.error_msg

    latched = QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    static = ros_node.create_publisher(TFMessage, "/tf_static", latched)

    def edge(parent: str, child: str, xyz, quat) -> TransformStamped:
        t = TransformStamped()
        t.header.frame_id, t.child_frame_id = parent, child
        t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = xyz
        r = t.transform.rotation
        r.x, r.y, r.z, r.w = quat
        return t

    # a calibration 2 cm off cell.yaml's, through an intermediate frame: tray -> mount -> optical
    static.publish(
        TFMessage(
            transforms=[
                edge("tray", "camera_mount", (0.02, 0.0, 0.5), (0.0, 0.0, 0.0, 1.0)),
                edge("camera_mount", "camera_color_optical_frame", (0.0, 0.0, 0.4), (1.0, 0.0, 0.0, 0.0)),
            ]
        )
    )
    deadline = time.monotonic() + 30
    while True:
        reply = call(capture, CaptureObservation.Request(timeout=10.0))
        if (
            reply.error_code != CaptureObservation.Response.TRANSFORM_UNAVAILABLE
            or time.monotonic() > deadline
        ):
            break
        time.sleep(0.2)
    assert reply.error_code == CaptureObservation.Response.SUCCESS, reply.error_msg
    p, q = reply.observation.t_tray_camera.position, reply.observation.t_tray_camera.orientation
    assert (p.x, p.y, p.z) == pytest.approx((0.02, 0.0, 0.9))
    assert abs(q.x) == pytest.approx(1.0)  # camera z down, as cell.yaml's


def test_a_capture_waiting_for_a_camera_ends_when_the_node_is_stopped(graph, ros_node) -> None:
    """SIGINT while a capture waits for a pair that never comes (the simulator already gone, a
    60 s timeout): the wait ends, the node exits 0 well within the launcher's 3 s before SIGTERM.
    It used to hold the executor's shutdown for the request's whole timeout and was killed."""
    running = graph.start(
        [
            {
                "package": "scoop_perception",
                "executable": "capture_node",
                "name": "scoop_capture",
                "parameters": [{"color_topic": "/nobody/color", "depth_topic": "/nobody/depth"}],
            }
        ]
    )
    capture = wait_for_service(ros_node, CaptureObservation, "/scoop_capture/capture", 60)
    future = capture.call_async(CaptureObservation.Request(timeout=60.0))
    time.sleep(2.0)  # the request reached the node and waits there
    assert not future.done(), "the capture answered without a camera"
    code, took = running.interrupt("scoop_capture", timeout=30.0)
    assert code == 0 and took < 3.0, (code, took, running.output("scoop_capture")[-2000:])
