"""Scooping datasets: the published dataset's schema, stored as Parquet.

One row per executed scoop, with the RGB-D image of the terrain BEFORE that scoop:

| column | type | meaning |
| --- | --- | --- |
| terrain_id | int32 | terrain |
| composition | string | Single, Partition, Mixture or Layers |
| material_1..3 | string | materials (material_2/3 null when absent) |
| sample_index | int32 | scoop index on the terrain |
| rgb_image | struct<bytes: binary, path: string> | PNG, 8-bit RGB |
| depth_image | struct<bytes: binary, path: string> | PNG, 16-bit: depth_min + v / 65535 (depth_max - depth_min), 0 = no data |
| depth_min, depth_max | float32 | m |
| ft_csv_path | string | force/torque file (null for simulation) |
| pixel_x, pixel_y | float32 | scoop start pixel (u, v) |
| yaw | float32 | rad; drag direction (frame in the file metadata, see below) |
| scoop_depth | float32 | m |
| stiffness | float32 | 0 soft, 1 hard (250 / 750 N/m also accepted) |
| scooped_volume | float32 | volume (unit in the file metadata, m^3 for ours) |

Optional columns (our collection writes them; the published dataset lacks them, and the loader
reads them when present): ``tray_x``, ``tray_y`` (float32, m: the scoop start in the tray frame)
and ``scoop_material`` (string: the material the bowl held most of, or the exposed material at
the start cell when the scoop came back empty). ``scoop_diagnose``'s oracle kernels need them.

File metadata (Parquet key-value, our additions; absent in the published dataset):
``scoop.yaw_frame`` ("tray" or "image"), ``scoop.volume_unit`` ("m3", "cm3"),
``scoop.K`` and ``scoop.T_tray_camera`` (JSON 3x3 / 4x4). Without them the loader assumes
image-frame yaw and guesses the volume unit from its magnitude.

The loader reads a Parquet file, a directory of Parquet files (our collection writes one per
terrain), or the published dataset's Arrow directory (Hugging Face ``save_to_disk``), validates
every row, reports bad rows by index with the reason, and turns the table into per-terrain
``Task``s with patches from ``scoop_perception.patches.extract_patches``.
"""

from __future__ import annotations

import hashlib
import json
import os
import uuid
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.ipc as ipc
import pyarrow.parquet as pq
from tqdm import tqdm

from scoop_model.errors import ModelError
from scoop_model.tasks import Task
from scoop_perception.errors import PerceptionError
from scoop_perception.patches import PatchSpec, extract_patches
from scoop_perception.tray_geometry import yaw_tray_to_image

COMPOSITIONS = ("Single", "Partition", "Mixture", "Layers")
IMAGE_TYPE = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
SCHEMA = pa.schema(
    [
        ("terrain_id", pa.int32()),
        ("composition", pa.string()),
        ("material_1", pa.string()),
        ("material_2", pa.string()),
        ("material_3", pa.string()),
        ("sample_index", pa.int32()),
        ("rgb_image", IMAGE_TYPE),
        ("depth_image", IMAGE_TYPE),
        ("depth_min", pa.float32()),
        ("depth_max", pa.float32()),
        ("ft_csv_path", pa.string()),
        ("pixel_x", pa.float32()),
        ("pixel_y", pa.float32()),
        ("yaw", pa.float32()),
        ("scoop_depth", pa.float32()),
        ("stiffness", pa.float32()),
        ("scooped_volume", pa.float32()),
    ]
)
EXTRA_FIELDS = (
    pa.field("tray_x", pa.float32()),
    pa.field("tray_y", pa.float32()),
    pa.field("scoop_material", pa.string()),
)
REQUIRED = [f.name for f in SCHEMA if f.name not in ("material_2", "material_3", "ft_csv_path")]
VOLUME_UNITS = {"m3": 1.0, "cm3": 1e-6, "ml": 1e-6}
YAW_FRAMES = ("tray", "image")
DEPTH_RANGE_M = (0.005, 0.2)


class DatasetError(ModelError):
    """A table that cannot be used; ``bad_rows`` lists (row, reason) of malformed rows."""

    def __init__(self, message: str, bad_rows: list[tuple[int, str]] | None = None) -> None:
        super().__init__(message)
        self.bad_rows = bad_rows or []


# ----------------------------------------------------------------------------- images


def encode_rgb(rgb: np.ndarray) -> bytes:
    """(H, W, 3) uint8 RGB -> PNG bytes."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    if not ok:
        raise ModelError("could not encode the RGB image as PNG")
    return buf.tobytes()


def encode_depth(depth_m: np.ndarray) -> tuple[bytes, float, float]:
    """(H, W) metres -> (16-bit PNG bytes, depth_min, depth_max); 0/NaN pixels -> 0 (no data)."""
    d = np.asarray(depth_m, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    if not valid.any():
        raise ModelError("depth image has no valid pixel (all 0 or NaN)")
    lo = float(d[valid].min()) - 1e-3
    hi = float(d[valid].max()) + 1e-3
    q = np.zeros(d.shape, dtype=np.uint16)
    q[valid] = np.clip(np.rint((d[valid] - lo) / (hi - lo) * 65535.0), 1, 65535).astype(np.uint16)
    ok, buf = cv2.imencode(".png", q)
    if not ok:
        raise ModelError("could not encode the depth image as PNG")
    return buf.tobytes(), lo, hi


def decode_rgb(data: bytes) -> np.ndarray:
    """PNG/JPEG bytes -> (H, W, 3) uint8 RGB."""
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError("rgb_image is not a decodable image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def decode_depth(data: bytes, depth_min: float, depth_max: float) -> np.ndarray:
    """16-bit PNG bytes -> (H, W) float32 metres; 0 -> 0 (no data)."""
    q = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if q is None:
        raise ValueError("depth_image is not a decodable image")
    if q.ndim != 2 or q.dtype != np.uint16:
        raise ValueError(f"depth_image must be a single-channel 16-bit PNG, got {q.dtype} {q.shape}")
    d = depth_min + q.astype(np.float32) / 65535.0 * (depth_max - depth_min)
    d[q == 0] = 0.0
    return d.astype(np.float32)


# ----------------------------------------------------------------------------- writing


def make_row(
    terrain_id: int,
    composition: str,
    materials: tuple[str, ...],
    sample_index: int,
    rgb: np.ndarray | bytes,
    depth: np.ndarray | tuple[bytes, float, float],
    pixel_xy: tuple[float, float],
    yaw: float,
    scoop_depth: float,
    stiffness: int,
    volume_m3: float,
    tray_xy: tuple[float, float] | None = None,
    scoop_material: str | None = None,
) -> dict:
    """One row of the schema from arrays (or already encoded images).

    ``tray_xy`` (m) and ``scoop_material`` fill the optional columns (see the module docstring).
    """
    rgb_png = rgb if isinstance(rgb, bytes) else encode_rgb(rgb)
    depth_png, lo, hi = depth if isinstance(depth, tuple) else encode_depth(depth)
    mats = list(materials) + [None] * (3 - len(materials))
    return {
        "terrain_id": int(terrain_id),
        "composition": composition,
        "material_1": mats[0],
        "material_2": mats[1],
        "material_3": mats[2],
        "sample_index": int(sample_index),
        "rgb_image": {"bytes": rgb_png, "path": None},
        "depth_image": {"bytes": depth_png, "path": None},
        "depth_min": lo,
        "depth_max": hi,
        "ft_csv_path": None,
        "pixel_x": float(pixel_xy[0]),
        "pixel_y": float(pixel_xy[1]),
        "yaw": float(yaw),
        "scoop_depth": float(scoop_depth),
        "stiffness": float(stiffness),
        "scooped_volume": float(volume_m3),
        **({} if tray_xy is None else {"tray_x": float(tray_xy[0]), "tray_y": float(tray_xy[1])}),
        **({} if scoop_material is None else {"scoop_material": str(scoop_material)}),
    }


def file_metadata(
    K: np.ndarray | None, T_tray_camera: np.ndarray | None, yaw_frame: str = "tray"
) -> dict[bytes, bytes]:
    meta = {b"scoop.yaw_frame": yaw_frame.encode(), b"scoop.volume_unit": b"m3"}
    if K is not None:
        meta[b"scoop.K"] = json.dumps(np.asarray(K).tolist()).encode()
    if T_tray_camera is not None:
        meta[b"scoop.T_tray_camera"] = json.dumps(np.asarray(T_tray_camera).tolist()).encode()
    return meta


def write_table(rows: list[dict], path: str | os.PathLike, metadata: dict[bytes, bytes]) -> Path:
    """Write rows to ``path`` (Parquet) atomically (temporary file + rename).

    The optional columns (``EXTRA_FIELDS``) are written when any row has them.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    extra = [f for f in EXTRA_FIELDS if any(f.name in r for r in rows)]
    schema = pa.schema([*SCHEMA, *extra]).with_metadata(metadata)
    table = pa.Table.from_pylist(rows, schema=schema)
    tmp = path.with_suffix(path.suffix + ".tmp")
    pq.write_table(table, tmp, compression="zstd")
    os.replace(tmp, path)
    return path


# ----------------------------------------------------------------------------- reading


def _read_arrow_file(path: Path) -> pa.Table:
    with open(path, "rb") as f:
        try:
            return ipc.open_stream(f).read_all()
        except pa.ArrowInvalid:
            f.seek(0)
            return ipc.open_file(f).read_all()


def read_table(path: str | os.PathLike) -> pa.Table:
    """A Parquet file, a directory of Parquet files, or an Arrow directory / file, as one table."""
    p = Path(path)
    if not p.exists():
        raise DatasetError(f"dataset {p} does not exist")
    if p.is_file():
        files = [p]
    else:
        files = sorted(p.rglob("*.parquet")) or sorted(p.rglob("*.arrow"))
        if not files:
            raise DatasetError(f"dataset directory {p} holds no .parquet or .arrow file")
    tables, metadata = [], {}
    for f in files:
        try:
            t = pq.read_table(f) if f.suffix == ".parquet" else _read_arrow_file(f)
        except (pa.ArrowInvalid, OSError) as exc:
            raise DatasetError(f"{f} is not a readable Parquet/Arrow file: {exc}") from exc
        metadata.update(t.schema.metadata or {})
        tables.append(t.replace_schema_metadata(None))
    try:
        table = pa.concat_tables(tables, promote_options="permissive")
    except pa.ArrowInvalid as exc:
        raise DatasetError(f"the files of {p} have incompatible schemas: {exc}") from exc
    return table.replace_schema_metadata(metadata)


def _image_bytes(value) -> bytes | None:
    if value is None:
        return None
    if isinstance(value, dict):
        return value.get("bytes")
    if isinstance(value, (bytes, bytearray)):
        return bytes(value)
    return None


def _stiffness_code(value: float) -> int | None:
    if value in (0.0, 1.0):
        return int(value)
    if 200.0 <= value <= 300.0:
        return 0
    if 700.0 <= value <= 800.0:
        return 1
    return None


@dataclass
class Rows:
    """Validated columns of a table (one entry per good row)."""

    row: np.ndarray
    terrain_id: np.ndarray
    composition: list[str]
    materials: list[tuple[str, ...]]
    sample_index: np.ndarray
    rgb: list[bytes]
    depth_png: list[bytes]
    depth_min: np.ndarray
    depth_max: np.ndarray
    pixel_xy: np.ndarray
    yaw: np.ndarray
    scoop_depth: np.ndarray
    stiffness: np.ndarray
    volume_m3: np.ndarray
    tray_xy: np.ndarray | None = None  # (N, 2) m, NaN where null; None without the columns
    scoop_material: list[str | None] | None = None


def validate(table: pa.Table, volume_unit: str | None = None) -> tuple[Rows, list[tuple[int, str]]]:
    """Check every row; returns the good rows and (row, reason) for each bad one.

    Raises DatasetError when required columns are missing.
    """
    missing = [c for c in REQUIRED if c not in table.column_names]
    if missing:
        raise DatasetError(
            f"table lacks required column(s) {', '.join(missing)}; required: {', '.join(REQUIRED)}"
        )
    meta = table.schema.metadata or {}
    unit = volume_unit or (meta.get(b"scoop.volume_unit", b"").decode() or None)
    cols = {
        c: table.column(c).to_pylist() for c in table.column_names if c not in ("rgb_image", "depth_image")
    }
    if unit is None:
        vols = np.array(
            [v for v in cols["scooped_volume"] if v is not None and np.isfinite(v)], dtype=np.float64
        )
        unit = "cm3" if len(vols) and np.median(np.abs(vols)) > 1e-2 else "m3"
    if unit not in VOLUME_UNITS:
        raise DatasetError(f"unknown volume unit {unit!r}; valid: {', '.join(VOLUME_UNITS)}")
    scale = VOLUME_UNITS[unit]
    rgb_col = table.column("rgb_image").to_pylist()
    depth_col = table.column("depth_image").to_pylist()
    good: dict[str, list] = {k: [] for k in Rows.__dataclass_fields__}
    bad: list[tuple[int, str]] = []
    seen: set[tuple[int, int]] = set()
    comp_lookup = {c.lower(): c for c in COMPOSITIONS}
    for i in range(table.num_rows):
        reasons = []
        tid, idx = cols["terrain_id"][i], cols["sample_index"][i]
        if tid is None:
            reasons.append("terrain_id is null")
        if idx is None:
            reasons.append("sample_index is null")
        if tid is not None and idx is not None:
            if (tid, idx) in seen:
                reasons.append(f"duplicate (terrain_id {tid}, sample_index {idx})")
            seen.add((tid, idx))
        comp = comp_lookup.get(str(cols["composition"][i] or "").strip().lower())
        if comp is None:
            reasons.append(f"composition {cols['composition'][i]!r} not one of {', '.join(COMPOSITIONS)}")
        mats = tuple(
            str(cols[c][i]).strip()
            for c in ("material_1", "material_2", "material_3")
            if c in cols and cols[c][i] not in (None, "", "None")
        )
        if not mats or "material_1" not in cols or not cols["material_1"][i]:
            reasons.append("material_1 is empty")
        rgb, dep = _image_bytes(rgb_col[i]), _image_bytes(depth_col[i])
        if not rgb:
            reasons.append("rgb_image has no bytes")
        if not dep:
            reasons.append("depth_image has no bytes")
        numeric = {}
        for c in (
            "depth_min",
            "depth_max",
            "pixel_x",
            "pixel_y",
            "yaw",
            "scoop_depth",
            "stiffness",
            "scooped_volume",
        ):
            v = cols[c][i]
            if v is None or not np.isfinite(v):
                reasons.append(f"{c} is {v!r} (must be a finite number)")
            numeric[c] = v
        if not reasons:
            if not numeric["depth_min"] < numeric["depth_max"]:
                reasons.append(
                    f"depth_min {numeric['depth_min']} must be below depth_max {numeric['depth_max']}"
                )
            if not DEPTH_RANGE_M[0] <= numeric["scoop_depth"] <= DEPTH_RANGE_M[1]:
                reasons.append(
                    f"scoop_depth {numeric['scoop_depth']} m outside [{DEPTH_RANGE_M[0]}, {DEPTH_RANGE_M[1]}] m"
                )
            if _stiffness_code(numeric["stiffness"]) is None:
                reasons.append(f"stiffness {numeric['stiffness']} is not 0/1 (soft/hard) or 250/750 N/m")
            if numeric["scooped_volume"] * scale < -1e-5:
                reasons.append(f"scooped_volume {numeric['scooped_volume']} {unit} is negative")
        if reasons:
            bad.append((i, f"row {i} (terrain {tid}, sample {idx}): " + "; ".join(reasons)))
            continue
        good["row"].append(i)
        good["terrain_id"].append(int(tid))
        good["composition"].append(comp)
        good["materials"].append(mats)
        good["sample_index"].append(int(idx))
        good["rgb"].append(rgb)
        good["depth_png"].append(dep)
        good["depth_min"].append(numeric["depth_min"])
        good["depth_max"].append(numeric["depth_max"])
        good["pixel_xy"].append((numeric["pixel_x"], numeric["pixel_y"]))
        good["yaw"].append(numeric["yaw"])
        good["scoop_depth"].append(numeric["scoop_depth"])
        good["stiffness"].append(_stiffness_code(numeric["stiffness"]))
        good["volume_m3"].append(max(0.0, numeric["scooped_volume"] * scale))
        good["tray_xy"].append(tuple(_optional_float(cols, c, i) for c in ("tray_x", "tray_y")))
        mat = cols["scoop_material"][i] if "scoop_material" in cols else None
        good["scoop_material"].append(str(mat).strip() if mat not in (None, "") else None)
    rows = Rows(
        row=np.asarray(good["row"], dtype=np.int64),
        terrain_id=np.asarray(good["terrain_id"], dtype=np.int64),
        composition=good["composition"],
        materials=good["materials"],
        sample_index=np.asarray(good["sample_index"], dtype=np.int64),
        rgb=good["rgb"],
        depth_png=good["depth_png"],
        depth_min=np.asarray(good["depth_min"], dtype=np.float64),
        depth_max=np.asarray(good["depth_max"], dtype=np.float64),
        pixel_xy=np.asarray(good["pixel_xy"], dtype=np.float64).reshape(-1, 2),
        yaw=np.asarray(good["yaw"], dtype=np.float64),
        scoop_depth=np.asarray(good["scoop_depth"], dtype=np.float64),
        stiffness=np.asarray(good["stiffness"], dtype=np.uint8),
        volume_m3=np.asarray(good["volume_m3"], dtype=np.float64),
        tray_xy=np.asarray(good["tray_xy"], dtype=np.float64).reshape(-1, 2)
        if "tray_x" in cols and "tray_y" in cols
        else None,
        scoop_material=good["scoop_material"] if "scoop_material" in cols else None,
    )
    return rows, bad


def _optional_float(cols: dict[str, list], name: str, i: int) -> float:
    """Row i of an optional numeric column; NaN when the column or the value is missing."""
    v = cols[name][i] if name in cols else None
    return float(v) if v is not None else float("nan")


def spec_to_json(spec: PatchSpec) -> dict:
    return {
        "extent_px": spec.extent_px,
        "width_px": spec.width_px,
        "back_px": spec.back_px,
        "out_px": spec.out_px,
        "surface_window_px": spec.surface_window_px,
        "min_valid_fraction": spec.min_valid_fraction,
        "channels": spec.channels,
    }


def spec_from_json(data: dict) -> PatchSpec:
    return PatchSpec(**{k: v for k, v in data.items() if k != "channels"})


def load_tasks(
    path: str | os.PathLike,
    spec: PatchSpec | None = None,
    on_bad: str = "raise",
    volume_unit: str | None = None,
    yaw_frame: str | None = None,
    cache: bool = True,
    progress: bool = False,
) -> list[Task]:
    """Per-terrain tasks from a dataset (see the module docstring).

    on_bad: "raise" (DatasetError listing every bad row) or "skip" (drop them). Patches are
    cached next to a dataset file/directory (``.patches-<hash>.npz``) when ``cache``.
    """
    if on_bad not in ("raise", "skip"):
        raise ModelError(f"on_bad must be 'raise' or 'skip', got {on_bad!r}")
    spec = spec or PatchSpec()
    table = read_table(path)
    rows, bad = validate(table, volume_unit)
    if bad and on_bad == "raise":
        shown = "\n  ".join(r for _, r in bad[:20])
        more = f"\n  ... and {len(bad) - 20} more" if len(bad) > 20 else ""
        raise DatasetError(f"{len(bad)} malformed row(s) in {path}:\n  {shown}{more}", bad)
    if len(rows.row) == 0:
        raise DatasetError(f"dataset {path} has no valid row")
    meta = table.schema.metadata or {}
    frame = yaw_frame or (meta.get(b"scoop.yaw_frame", b"image").decode())
    if frame not in YAW_FRAMES:
        raise DatasetError(f"unknown yaw frame {frame!r}; valid: {', '.join(YAW_FRAMES)}")
    if frame == "tray":
        if b"scoop.T_tray_camera" not in meta:
            raise DatasetError("yaw is in the tray frame but the file metadata has no scoop.T_tray_camera")
        T = np.asarray(json.loads(meta[b"scoop.T_tray_camera"]))
        # The camera rotation alone (exact for an image plane parallel to the tray, fx = fy).
        yaw_image = yaw_tray_to_image(rows.yaw, T)
    else:
        yaw_image = rows.yaw
    patches = _patches(path, rows, yaw_image, spec, cache, progress)
    tasks = []
    for tid in sorted(set(rows.terrain_id.tolist())):
        sel = np.flatnonzero(rows.terrain_id == tid)
        sel = sel[np.argsort(rows.sample_index[sel], kind="stable")]
        first = sel[0]
        tasks.append(
            Task(
                terrain_id=int(tid),
                composition=rows.composition[first],
                materials=rows.materials[first],
                patches=patches[sel],
                depth=rows.scoop_depth[sel],
                stiffness=rows.stiffness[sel],
                volume=rows.volume_m3[sel],
                tray_xy=None if rows.tray_xy is None else rows.tray_xy[sel],
                tray_yaw=rows.yaw[sel] if frame == "tray" else None,
                scoop_material=None
                if rows.scoop_material is None
                else tuple(rows.scoop_material[i] for i in sel),
            )
        )
    return tasks


def _patches(
    path, rows: Rows, yaw_image: np.ndarray, spec: PatchSpec, cache: bool, progress: bool
) -> np.ndarray:
    key = hashlib.sha256()
    key.update(json.dumps(spec_to_json(spec), sort_keys=True).encode())
    key.update(rows.pixel_xy.tobytes() + yaw_image.tobytes())
    for b in rows.rgb:
        key.update(hashlib.sha256(b).digest())
    for b in rows.depth_png:
        key.update(hashlib.sha256(b).digest())
    p = Path(path)
    cache_file = (p if p.is_dir() else p.parent) / f".patches-{key.hexdigest()[:16]}.npz"
    if cache and cache_file.is_file():
        with np.load(cache_file) as data:
            return data["patches"]
    n = spec.out_px
    out = np.empty((len(rows.row), spec.channels, n, n), dtype=np.float32)
    groups: dict[tuple[bytes, bytes], list[int]] = {}
    for i, (rb, db) in enumerate(zip(rows.rgb, rows.depth_png, strict=True)):
        groups.setdefault((hashlib.sha256(rb).digest(), hashlib.sha256(db).digest()), []).append(i)
    for members in tqdm(groups.values(), desc="patches", disable=not progress, leave=False):
        i0 = members[0]
        try:
            rgb = decode_rgb(rows.rgb[i0])
            depth = decode_depth(rows.depth_png[i0], rows.depth_min[i0], rows.depth_max[i0])
            if rgb.shape[:2] != depth.shape:
                raise ValueError(f"rgb {rgb.shape[:2]} and depth {depth.shape} differ in size")
            idx = np.asarray(members)
            out[idx] = extract_patches(rgb, depth, rows.pixel_xy[idx], yaw_image[idx], spec)
        except (ValueError, PerceptionError) as exc:
            bad = ", ".join(f"row {rows.row[m]}" for m in members[:5])
            raise DatasetError(
                f"cannot make patches for {bad}: {exc}", [(int(rows.row[m]), str(exc)) for m in members]
            ) from exc
    if cache:
        # one temporary file per writer: trainings started together on one database each write
        # the same cache, and the last rename wins with identical content
        tmp = cache_file.with_name(f"{cache_file.stem}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp.npz")
        try:
            np.savez(tmp, patches=out)
            os.replace(tmp, cache_file)
        finally:
            tmp.unlink(missing_ok=True)
    return out
