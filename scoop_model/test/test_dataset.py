"""Dataset schema: round trip through Parquet and Arrow, and clear rejection of bad rows."""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from scoop_model import synthetic
from scoop_model.dataset import (
    EXTRA_FIELDS,
    SCHEMA,
    DatasetError,
    decode_depth,
    encode_depth,
    file_metadata,
    load_tasks,
    validate,
    write_table,
)


@pytest.fixture(scope="module")
def plans(train_plans):
    return train_plans[:3]


@pytest.fixture(scope="module")
def rows(plans):
    return synthetic.synth_rows(plans, n=30, seed=3)


def test_depth_png_round_trip():
    d = np.random.default_rng(0).uniform(0.7, 0.9, (20, 30)).astype(np.float32)
    d[0, 0] = 0.0
    d[1, 1] = np.nan
    png, lo, hi = encode_depth(d)
    back = decode_depth(png, lo, hi)
    assert back[0, 0] == 0 and back[1, 1] == 0
    ok = np.isfinite(d) & (d > 0)
    assert np.max(np.abs(back[ok] - d[ok])) < (hi - lo) / 65535 + 1e-6


def test_parquet_round_trip_gives_the_same_tasks(tmp_path, plans, rows):
    path = write_table(rows, tmp_path / "db.parquet", file_metadata(None, None, yaw_frame="image"))
    # The published schema, then our optional per-scoop columns.
    assert pq.read_schema(path).remove_metadata().equals(pa.schema([*SCHEMA, *EXTRA_FIELDS]))
    tasks = load_tasks(path, synthetic.SPEC)
    direct = synthetic.synth_tasks(plans, n=30, seed=3)
    assert [t.terrain_id for t in tasks] == [t.terrain_id for t in direct]
    for a, b in zip(tasks, direct, strict=True):
        assert a.composition == b.composition and a.materials == b.materials
        np.testing.assert_allclose(a.volume, b.volume, rtol=1e-6)
        np.testing.assert_allclose(a.depth, b.depth, rtol=1e-6)
        np.testing.assert_array_equal(a.stiffness, b.stiffness)
        # float32 yaw / pixel columns move bilinear samples by < 1e-5 px; 16-bit depth.
        diff = np.abs(a.patches - b.patches)
        assert diff[:, :3].mean() < 1e-3 and diff[:, :3].max() < 0.05
        assert diff[:, 3].mean() < 2e-5 and diff[:, 3].max() < 2e-3
    # The patch cache gives identical tasks on the second load.
    again = load_tasks(path, synthetic.SPEC)
    np.testing.assert_array_equal(again[0].patches, tasks[0].patches)


def test_directory_of_parts_and_arrow_directory(tmp_path, rows):
    meta = file_metadata(None, None, yaw_frame="image")
    write_table(rows[:30], tmp_path / "parts" / "terrain_0.parquet", meta)
    write_table(rows[30:], tmp_path / "parts" / "terrain_1.parquet", meta)
    assert len(load_tasks(tmp_path / "parts", synthetic.SPEC)) == 3
    # The published dataset as Hugging Face save_to_disk writes it: Arrow stream files, no metadata.
    arrow_dir = tmp_path / "hf"
    arrow_dir.mkdir()
    table = pa.Table.from_pylist(rows, schema=SCHEMA)
    for col in ("scooped_volume",):  # published volumes in cm^3
        table = table.set_column(
            table.schema.get_field_index(col), col, pa.array(np.asarray(table[col]) * 1e6, pa.float32())
        )
    with (
        pa.OSFile(str(arrow_dir / "data-00000-of-00001.arrow"), "wb") as sink,
        pa.ipc.new_stream(sink, table.schema) as w,
    ):
        w.write_table(table)
    (arrow_dir / "dataset_info.json").write_text(json.dumps({"features": {}}))
    tasks = load_tasks(arrow_dir, synthetic.SPEC)
    assert len(tasks) == 3
    assert abs(tasks[0].volume.mean() - np.mean([r["scooped_volume"] for r in rows[:30]])) < 1e-9


def test_malformed_rows_are_reported_by_row_and_reason(tmp_path, rows):
    bad = [dict(r) for r in rows]
    bad[2]["scooped_volume"] = float("nan")
    bad[5]["composition"] = "Heap"
    bad[7]["rgb_image"] = {"bytes": None, "path": None}
    bad[9]["stiffness"] = 3.0
    bad[11]["sample_index"] = bad[10]["sample_index"]
    bad[12]["scoop_depth"] = 0.5
    path = write_table(bad, tmp_path / "bad.parquet", file_metadata(None, None, yaw_frame="image"))
    with pytest.raises(DatasetError) as info:
        load_tasks(path, synthetic.SPEC)
    message = str(info.value)
    assert "6 malformed row(s)" in message
    for needle in (
        "row 2 ",
        "scooped_volume is nan",
        "row 5 ",
        "'Heap' not one of Single",
        "row 7 ",
        "rgb_image has no bytes",
        "row 9 ",
        "stiffness 3.0",
        "row 11 ",
        "duplicate",
        "row 12 ",
        "scoop_depth 0.5",
    ):
        assert needle in message
    assert sorted(i for i, _ in info.value.bad_rows) == [2, 5, 7, 9, 11, 12]
    tasks = load_tasks(path, synthetic.SPEC, on_bad="skip")
    assert sum(len(t) for t in tasks) == len(rows) - 6


def test_missing_columns_and_undecodable_images(tmp_path, rows):
    table = pa.Table.from_pylist(rows, schema=SCHEMA).drop_columns(["yaw", "pixel_x"])
    with pytest.raises(DatasetError, match="lacks required column"):
        validate(table)
    broken = [dict(r) for r in rows]
    broken[0]["depth_image"] = {"bytes": b"not a png", "path": None}
    path = write_table(broken, tmp_path / "broken.parquet", file_metadata(None, None, yaw_frame="image"))
    with pytest.raises(DatasetError, match="cannot make patches for row 0"):
        load_tasks(path, synthetic.SPEC, cache=False)


def test_trainings_started_together_share_the_patch_cache(tmp_path, rows):
    """Loads of one database at once (parallel trainings) all get their tasks and leave one cache
    file; before, one renamed the other's temporary file away and died."""
    path = write_table(rows, tmp_path / "db.parquet", file_metadata(None, None, yaw_frame="image"))
    with ThreadPoolExecutor(8) as pool:
        loaded = list(pool.map(lambda _: load_tasks(path, synthetic.SPEC, progress=False), range(8)))
    for tasks in loaded[1:]:
        np.testing.assert_array_equal(tasks[0].patches, loaded[0][0].patches)
    assert len(list(tmp_path.glob(".patches-*.npz"))) == 1
    assert not list(tmp_path.glob("*.tmp.npz"))
