"""A small synthetic scooping family with a designed material gap (for tests and CI).

Each terrain is a rendered RGB-D image (a height field seen from above) of one or more
materials; a scoop's volume follows a material law of the scoop depth, stiffness and the
slope along the drag direction (visible in the depth patch), times a hidden per-terrain
factor and noise. Novel materials look like training ones but behave differently (Packing
Peanuts look like Paper Balls but fill the scoop; Rock looks like Gravel but jams; Cardboard
Sheet gives nothing), so a mean trained on the training materials is wrong on them in a way
that a few scoops reveal. Patches come from ``scoop_perception.patches.extract_patches``
exactly as for real data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scoop_model.dataset import encode_depth, encode_rgb, make_row
from scoop_model.tasks import Task
from scoop_model.terrain_plans import TerrainPlan
from scoop_perception.patches import PatchSpec, extract_patches

PIXEL_M = 0.005
CAMERA_HEIGHT = 0.9
V0 = 1.0e-4
LAYER_M = 0.03
SPEC = PatchSpec(extent_px=32, width_px=32, back_px=4, out_px=32)


@dataclass(frozen=True)
class SynthMaterial:
    color: tuple[float, float, float]
    texture: float
    capacity: float
    slope_gain: float
    soft_loss: float


TRAINING = {
    "Sand": SynthMaterial((0.85, 0.75, 0.55), 0.02, 1.0, 1.5, 0.0),
    "Pebbles": SynthMaterial((0.55, 0.55, 0.55), 0.10, 0.8, 0.5, 0.2),
    "Slate": SynthMaterial((0.30, 0.32, 0.35), 0.08, 0.3, -1.0, 0.5),
    "Gravel": SynthMaterial((0.50, 0.45, 0.40), 0.15, 0.5, -1.5, 0.4),
    "Paper Balls": SynthMaterial((0.92, 0.92, 0.90), 0.05, 0.6, 0.3, 0.0),
    "Corn": SynthMaterial((0.95, 0.80, 0.20), 0.06, 0.9, 1.0, 0.1),
    "Shredded Cardboard": SynthMaterial((0.60, 0.45, 0.30), 0.12, 0.5, 0.5, 0.0),
    "Mulch": SynthMaterial((0.55, 0.25, 0.15), 0.10, 0.7, 0.8, 0.1),
}
NOVEL = {
    "Rock": SynthMaterial((0.48, 0.46, 0.44), 0.20, 0.1, -2.0, 0.7),
    "Packing Peanuts": SynthMaterial((0.95, 0.93, 0.95), 0.04, 1.6, 0.5, 0.0),
    "Cardboard Sheet": SynthMaterial((0.70, 0.55, 0.38), 0.01, 0.0, 0.0, 0.0),
    "Bedding": SynthMaterial((0.90, 0.82, 0.60), 0.08, 1.3, -0.5, 0.0),
}
MATERIALS = {**TRAINING, **NOVEL}


def _height_field(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    h, w = shape
    v, u = np.mgrid[0:h, 0:w] * PIXEL_M
    z = np.full(shape, 0.08)
    for _ in range(4):
        cu, cv = rng.uniform(0, w * PIXEL_M), rng.uniform(0, h * PIXEL_M)
        sigma = rng.uniform(0.04, 0.12)
        z += rng.uniform(-0.04, 0.05) * np.exp(-((u - cu) ** 2 + (v - cv) ** 2) / (2 * sigma**2))
    z += rng.uniform(-0.15, 0.15) * (u - u.mean())
    return z


def render_terrain(plan: TerrainPlan, seed: int, shape: tuple[int, int] = (96, 128)) -> dict:
    """Image, height field and per-pixel material map of one terrain.

    Returns rgb (H, W, 3) uint8, depth (H, W) float32 m, height (H, W) m, and
    ``law``: (H, W) int index into ``plan.materials`` of the surface material.
    """
    rng = np.random.default_rng(seed)
    h, w = shape
    height = _height_field(rng, shape)
    law = np.zeros(shape, dtype=np.int64)
    if plan.composition in ("Partition", "Layers"):
        split = int(rng.uniform(0.35, 0.65) * w)
        law[:, split:] = len(plan.materials) - 1
    elif plan.composition == "Mixture":
        law = (rng.random(shape) < 0.5).astype(np.int64)
    mats = [MATERIALS[m] for m in plan.materials]
    rgb = np.zeros((h, w, 3))
    for k, m in enumerate(mats):
        if plan.composition == "Layers" and k == 1:
            continue  # the bottom layer is hidden
        sel = law == k
        noise = rng.normal(0.0, m.texture, size=(h, w, 1))
        rgb[sel] = (np.asarray(m.color)[None, None, :] + noise)[sel]
    shade = 1.0 + 2.0 * np.gradient(height, axis=1)[..., None]
    rgb = np.clip(rgb * shade, 0, 1)
    depth = (CAMERA_HEIGHT - height).astype(np.float32)
    return {"rgb": (rgb * 255).astype(np.uint8), "depth": depth, "height": height, "law": law}


def scoop_volume(
    plan: TerrainPlan,
    terrain: dict,
    uv: np.ndarray,
    yaw: np.ndarray,
    depth: np.ndarray,
    stiffness: np.ndarray,
    factor: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """(N,) volumes (m^3) of scoops at pixels uv (N, 2) along image yaw (N,)."""
    height, law = terrain["height"], terrain["law"]
    h, w = height.shape
    drag_px = 0.06 / PIXEL_M
    u0 = np.clip(np.rint(uv[:, 0]).astype(int), 0, w - 1)
    v0 = np.clip(np.rint(uv[:, 1]).astype(int), 0, h - 1)
    u1 = np.clip(np.rint(uv[:, 0] + np.cos(yaw) * drag_px).astype(int), 0, w - 1)
    v1 = np.clip(np.rint(uv[:, 1] + np.sin(yaw) * drag_px).astype(int), 0, h - 1)
    slope = (height[v1, u1] - height[v0, u0]) / 0.06
    out = np.zeros(len(uv))
    for i in range(len(uv)):
        k = law[v0[i], u0[i]]
        if plan.composition == "Mixture":
            parts = [(MATERIALS[plan.materials[0]], 0.5), (MATERIALS[plan.materials[1]], 0.5)]
        elif plan.composition == "Layers" and k == 0:
            top = min(depth[i], LAYER_M) / depth[i]
            parts = [(MATERIALS[plan.materials[0]], top), (MATERIALS[plan.materials[1]], 1 - top)]
        else:
            parts = [(MATERIALS[plan.materials[k]], 1.0)]
        v = 0.0
        for m, wgt in parts:
            gain = np.clip(1.0 + m.slope_gain * slope[i], 0.1, 2.5)
            v += wgt * m.capacity * gain * (1.0 - m.soft_loss * (stiffness[i] == 0))
        out[i] = V0 * v * (depth[i] / 0.08) * factor * np.exp(rng.normal(0.0, 0.1))
    return out


def scoop_materials(plan: TerrainPlan, terrain: dict, uv: np.ndarray, depth: np.ndarray) -> tuple[str, ...]:
    """(N,) the material each scoop meets most: the one at its start pixel (Layers: the top
    layer when it is at least half the depth, else the bottom one)."""
    law = terrain["law"]
    h, w = law.shape
    u0 = np.clip(np.rint(uv[:, 0]).astype(int), 0, w - 1)
    v0 = np.clip(np.rint(uv[:, 1]).astype(int), 0, h - 1)
    out = []
    for i in range(len(uv)):
        k = int(law[v0[i], u0[i]])
        if plan.composition == "Layers" and k == 0 and min(depth[i], LAYER_M) / depth[i] < 0.5:
            k = 1
        out.append(plan.materials[k])
    return tuple(out)


def sample_terrain(plan: TerrainPlan, n: int, seed: int) -> dict:
    """Render a terrain and draw n random scoops (paper ranges); all arrays per scoop.

    ``tray_xy`` (n, 2) is the start in a tray-like frame (pixel * PIXEL_M, m) and
    ``scoop_material`` (n,) the material each scoop meets (``scoop_materials``).
    """
    rng = np.random.default_rng(seed + 7919 * plan.terrain_id)
    terrain = render_terrain(plan, int(rng.integers(1 << 31)))
    h, w = terrain["height"].shape
    margin = 8
    uv = np.column_stack([rng.uniform(margin, w - margin, n), rng.uniform(margin, h - margin, n)])
    yaw = rng.integers(0, 8, n) * (np.pi / 4)
    depth = rng.uniform(0.03, 0.08, n)
    stiffness = rng.integers(0, 2, n).astype(np.uint8)
    factor = float(np.exp(rng.normal(0.0, 0.2)))
    volume = scoop_volume(plan, terrain, uv, yaw, depth, stiffness, factor, rng)
    return {
        **terrain,
        "uv": uv,
        "yaw": yaw,
        "scoop_depth": depth,
        "stiffness": stiffness,
        "volume": volume,
        "tray_xy": uv * PIXEL_M,
        "scoop_material": scoop_materials(plan, terrain, uv, depth),
    }


def synth_tasks(plans: list[TerrainPlan], n: int = 100, seed: int = 0, spec: PatchSpec = SPEC) -> list[Task]:
    """Tasks straight from the renderer (no file round trip)."""
    tasks = []
    for p in plans:
        s = sample_terrain(p, n, seed)
        patches = extract_patches(s["rgb"], s["depth"], s["uv"], s["yaw"], spec)
        tasks.append(
            Task(
                p.terrain_id,
                p.composition,
                p.materials,
                patches,
                s["scoop_depth"],
                s["stiffness"],
                s["volume"],
                tray_xy=s["tray_xy"],
                scoop_material=s["scoop_material"],
            )
        )
    return tasks


def synth_rows(plans: list[TerrainPlan], n: int = 100, seed: int = 0) -> list[dict]:
    """Dataset rows (the Parquet schema, image-frame yaw) of the same terrains."""
    rows = []
    for p in plans:
        s = sample_terrain(p, n, seed)
        rgb_png, depth_enc = encode_rgb(s["rgb"]), encode_depth(s["depth"])
        for j in range(n):
            rows.append(
                make_row(
                    p.terrain_id,
                    p.composition,
                    p.materials,
                    j,
                    rgb_png,
                    depth_enc,
                    s["uv"][j],
                    s["yaw"][j],
                    s["scoop_depth"][j],
                    int(s["stiffness"][j]),
                    s["volume"][j],
                    tray_xy=tuple(s["tray_xy"][j]),
                    scoop_material=s["scoop_material"][j],
                )
            )
    return rows
