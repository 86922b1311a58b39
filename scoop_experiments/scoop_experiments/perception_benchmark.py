"""Benchmark: patches for the 1,440 distinct (x, y, yaw) of the deployment grid.

Prints the time of the vectorised ``extract_patches`` (one remap over stacked maps) and
of a naive loop (one ``cv2.warpAffine`` per patch on the same pre-filled image), measured
in the same run, their ratio, and the largest difference between the two results.

Usage: ``python -m scoop_experiments.perception_benchmark [--repeats 20]``
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from scoop_perception import cell
from scoop_perception.patches import PatchSpec, extract_patches, fill_invalid_depth, start_depth
from scoop_perception.tray_geometry import tray_to_pixel, yaw_tray_to_image


def deployment_starts() -> tuple[np.ndarray, np.ndarray]:
    """(1440, 3) tray starts (x, y, z = 0) and (1440,) tray yaws: 15 x at 3 cm, 12 y at 2 cm, 8 yaws."""
    xs = (np.arange(15) - 7) * 0.03
    ys = (np.arange(12) - 5.5) * 0.02
    yaws = np.arange(8) * np.pi / 4
    X, Y, YAW = np.meshgrid(xs, ys, yaws, indexing="ij")
    xyz = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    return xyz, YAW.ravel()


def synthetic_scene(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A 640x480 textured terrain: rgb uint8 (H, W, 3), depth float32 (H, W) m, 1 % holes."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0 : cell.CAMERA_HEIGHT, 0 : cell.CAMERA_WIDTH].astype(np.float32)
    rgb = rng.integers(0, 256, (cell.CAMERA_HEIGHT, cell.CAMERA_WIDTH, 3), dtype=np.uint8)
    rgb = cv2.GaussianBlur(rgb, (5, 5), 1.5)
    depth = 0.9 - 0.05 * np.sin(u / 60.0) * np.cos(v / 45.0)
    depth[rng.random(depth.shape) < 0.01] = 0.0
    return rgb, depth.astype(np.float32)


def naive_patches(
    rgb: np.ndarray, depth_m: np.ndarray, pixel_xy: np.ndarray, yaw_image: np.ndarray, spec: PatchSpec
) -> np.ndarray:
    """The baseline: one cv2.warpAffine per patch (same sampling as extract_patches)."""
    filled = fill_invalid_depth(depth_m, spec)
    reference = start_depth(depth_m, pixel_xy, spec, filled)
    source = np.dstack([rgb.astype(np.float32) / 255.0, filled])
    n = int(spec.out_px)
    step_along, step_across = spec.extent_px / n, spec.width_px / n
    out = np.empty((len(pixel_xy), 4, n, n), dtype=np.float32)
    for i, ((u0, v0), yaw) in enumerate(zip(pixel_xy, yaw_image, strict=True)):
        c, s = np.cos(yaw), np.sin(yaw)
        a0 = -spec.back_px + 0.5 * step_along
        b0 = 0.5 * step_across - spec.width_px / 2
        M = np.array(
            [
                [c * step_along, -s * step_across, u0 + c * a0 - s * b0],
                [s * step_along, c * step_across, v0 + s * a0 + c * b0],
            ]
        )
        warped = cv2.warpAffine(
            source, M, (n, n), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE
        )
        out[i] = warped.transpose(2, 0, 1)
        out[i, 3] = reference[i] - out[i, 3]
    return out


def _time_ms(functions: dict[str, object], repeats: int) -> dict[str, tuple[float, float]]:
    """Median and minimum wall time (ms) of each function, the methods interleaved per repeat
    so that load from other processes hits them alike."""
    times: dict[str, list[float]] = {name: [] for name in functions}
    for _ in range(repeats):
        for name, function in functions.items():
            start = time.perf_counter()
            function()
            times[name].append(time.perf_counter() - start)
    return {name: (1e3 * float(np.median(t)), 1e3 * float(np.min(t))) for name, t in times.items()}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20, help="timed repetitions of each method")
    args = parser.parse_args(argv)
    rgb, depth = synthetic_scene()
    xyz, yaw_tray = deployment_starts()
    K, T = cell.K_cell(), cell.T_tray_camera_cell()
    uv, _ = tray_to_pixel(xyz, K, T)
    yaw_image = yaw_tray_to_image(yaw_tray, T, K, xyz)
    spec = PatchSpec()
    vectorised = extract_patches(rgb, depth, uv, yaw_image, spec)
    naive = naive_patches(rgb, depth, uv, yaw_image, spec)
    timings = _time_ms(
        {
            "vectorised extract_patches": lambda: extract_patches(rgb, depth, uv, yaw_image, spec),
            "naive warpAffine loop": lambda: naive_patches(rgb, depth, uv, yaw_image, spec),
        },
        args.repeats,
    )
    print(f"patches: {len(uv)} x {tuple(vectorised.shape[1:])}, {spec}; {args.repeats} interleaved repeats")
    for name, (median, minimum) in timings.items():
        print(f"{name:28s} median {median:7.1f} ms   min {minimum:7.1f} ms")
    (vec_median, vec_min), (naive_median, naive_min) = timings.values()
    print(
        f"speed-up (naive / vectorised): median {naive_median / vec_median:.1f}x, min {naive_min / vec_min:.1f}x"
    )
    print(
        f"max |vectorised - naive|: rgb {np.abs(vectorised[:, :3] - naive[:, :3]).max():.1e}, "
        f"depth {np.abs(vectorised[:, 3] - naive[:, 3]).max():.1e} m"
    )


if __name__ == "__main__":
    main()
