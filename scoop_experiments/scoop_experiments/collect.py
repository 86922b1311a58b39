"""``scoop_collect``: write the offline or test database by driving scoop_sim's pure API.

Each terrain of the plan (``terrain_plans``: offline 51 = 8 Single / 25 Partition / 18 Mixture
over the training materials; test 16 = 4 each of Single / Partition / Mixture / Layers with
novel materials) gets ``--scoops`` random scoops (uniform x, y in the tray, one of 8 yaws
45 deg apart, depth in [0.03, 0.08] m, soft or hard); a scoop the arm cannot reach is
discarded and another drawn, as in the paper. Every row carries the overhead RGB-D image
rendered just BEFORE its scoop (the terrain changes as it is scooped) and, in optional columns
the published dataset lacks, the scoop start in the tray frame (``tray_x``, ``tray_y``) and the
material it met (``scoop_material``, see ``scoop_material``). Terrains are tasks of
``scoop_experiments.ray_exec``: in this process with ``--workers 1``, on an embedded Ray with
``--workers N``, on a running cluster with ``--address``; each worker keeps one simulator for
all its terrains. Each finished terrain is written atomically to ``OUT/terrain_XXXX.parquet``,
so an interrupted run resumes where it stopped; the rows depend only on ``--seed`` and the
terrain, never on the workers. At the end it prints the database's digest (SHA-256 of every
terrain's rows and metadata, not of the file bytes) and writes it, per terrain too, to
``OUT/digest.json``: two collections with the same seeds compare by it.

Example: ``nice scoop_collect --db offline --out runs/db/offline --workers 2 --seed 0``
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from scoop_experiments.ray_exec import (
    ExecError,
    RunnerSpec,
    Task,
    add_arguments,
    cluster_of,
    run_tasks,
)
from scoop_model.cli_args import int_in
from scoop_model.dataset import file_metadata, make_row, write_table
from scoop_model.terrain_plans import TerrainPlan, held_out_plans, offline_plans
from scoop_perception.tray_geometry import tray_to_pixel
from scoop_planner.scoop_motion import InvalidScoopActionError, execute_action
from scoop_sim import numeric_profile
from scoop_sim.errors import InvalidActionError, InvalidSoilParamsError, UnreachableError
from scoop_sim.materials import MATERIAL_NAMES, NOVEL_MATERIALS, TRAINING_MATERIALS
from scoop_sim.sim import ScoopSim
from scoop_sim.soil_params import SOIL_PARAMS

X_RANGE = (-0.35, 0.35)  # m, scoop starts kept clear of the tray walls
Y_RANGE = (-0.20, 0.20)
DEPTH_RANGE = (0.03, 0.08)
YAWS = np.arange(8) * (np.pi / 4)
MAX_DRAWS_PER_SCOOP = 20


def plans_for(db: str, seed: int) -> list[TerrainPlan]:
    if db == "offline":
        return offline_plans(list(TRAINING_MATERIALS), seed)
    if db == "test":
        return held_out_plans(list(NOVEL_MATERIALS), list(TRAINING_MATERIALS), seed)
    raise ValueError(f"unknown database {db!r}; valid: offline, test")


def part_path(out: Path, plan: TerrainPlan) -> Path:
    return out / f"terrain_{plan.terrain_id:04d}.parquet"


def exposed_material(sim, x: float, y: float) -> str | None:
    """The material exposed at the grid cell under tray point (x, y) (the larger share of a mix)."""

    iy, ix = sim.terrain.index_of(x, y)
    win = (slice(int(iy), int(iy) + 1), slice(int(ix), int(ix) + 1))
    a, b, frac = sim.terrain.surface_material(win)
    return MATERIAL_NAMES[int(a[0, 0] if frac[0, 0] >= 0.5 else b[0, 0])]


def scoop_material(result, exposed: str | None) -> str | None:
    """What a scoop met: the material its bowl held most of, else ``exposed`` (the start cell's)."""
    if result.material_volumes and max(result.material_volumes) > 0:
        return result.materials[int(np.argmax(result.material_volumes))]
    return exposed


def collect_rows(sim: ScoopSim, plan: TerrainPlan, scoops: int, seed: int) -> tuple[list[dict], dict]:
    """The rows of one terrain (``scoops`` reachable random scoops) and its file metadata.

    The terrain's seed and the scoop sampler come from (``seed``, terrain id) alone, and
    ``sim.reset`` rebuilds everything, so the rows do not depend on what ``sim`` ran before.
    """

    terrain_seed = seed * 100_000 + plan.terrain_id
    spec = {"composition": plan.composition.lower(), "materials": list(plan.materials)}
    sim.reset(terrain_seed, spec)
    K, T = np.asarray(sim.intrinsics), np.asarray(sim.T_tray_camera)
    rng = np.random.default_rng([seed, plan.terrain_id, 17])
    rows: list[dict] = []
    image = None
    while len(rows) < scoops:
        if image is None:
            image = sim.render()
        for _ in range(MAX_DRAWS_PER_SCOOP):
            x, y = rng.uniform(*X_RANGE), rng.uniform(*Y_RANGE)
            yaw, depth, stiffness = float(rng.choice(YAWS)), rng.uniform(*DEPTH_RANGE), int(rng.integers(2))
            z = float(sim.surface_height(x, y))
            exposed = exposed_material(sim, x, y)
            try:
                result = execute_action(sim, x, y, yaw, depth, stiffness)
            except (UnreachableError, InvalidActionError, InvalidScoopActionError):
                continue
            break
        else:
            raise RuntimeError(
                f"terrain {plan.terrain_id}: {MAX_DRAWS_PER_SCOOP} scoops in a row were unreachable"
            )
        uv, _ = tray_to_pixel(np.array([[x, y, z]]), K, T)
        rgb, depth_img = image
        rows.append(
            make_row(
                plan.terrain_id,
                plan.composition,
                plan.materials,
                len(rows),
                rgb,
                depth_img,
                uv[0],
                yaw,
                depth,
                stiffness,
                result.volume,
                tray_xy=(x, y),
                scoop_material=scoop_material(result, exposed),
            )
        )
        image = None  # the scoop changed the terrain: render again before the next one
    meta = file_metadata(K, T, yaw_frame="tray")
    meta[b"scoop.sim_terrain_seed"] = str(terrain_seed).encode()
    return rows, meta


@dataclass(frozen=True)
class TerrainJob:
    """The payload of one collection task: ``scoops`` scoops on ``plan`` with sampling ``seed``."""

    plan: TerrainPlan
    scoops: int
    seed: int


class CollectRunner:
    """One simulator (its MuJoCo model and renderer, ``width`` x ``height`` px), kept for every
    terrain a worker collects."""

    def __init__(self, width: int, height: int, soil: dict[str, str] | None = None) -> None:
        params = SOIL_PARAMS.with_overrides(soil or {})
        self.sim = ScoopSim(width=width, height=height, seed=0, soil_params=params)

    def run(self, job: TerrainJob, tmp: Path) -> int:
        """Collect one terrain into the Parquet file ``tmp``; returns its number of scoops."""
        rows, meta = collect_rows(self.sim, job.plan, job.scoops, job.seed)
        write_table(rows, tmp, meta)
        return len(rows)


def _feed(h, value) -> None:
    """Hash one cell of a row: encoded images as their bytes, the rest by repr."""
    if isinstance(value, dict):
        for key in sorted(value):
            h.update(key.encode())
            _feed(h, value[key])
    elif isinstance(value, bytes):
        h.update(len(value).to_bytes(8, "little"))
        h.update(value)
    else:
        h.update(repr(value).encode())


def terrain_digest(path: Path) -> str:
    """SHA-256 (16 hex) of one terrain file's rows and its file metadata (camera, terrain seed).

    It depends on what was collected, not on how the Parquet file happens to be laid out, so
    the same seeds give the same digest on any machine and with any ``--workers``.
    """
    h = hashlib.sha256()
    table = pq.read_table(path)
    for key, value in sorted((table.schema.metadata or {}).items()):
        h.update(key + b"=" + value + b";")
    for row in table.to_pylist():
        for name in sorted(row):
            h.update(name.encode())
            _feed(h, row[name])
    return h.hexdigest()[:16]


def database_digest(out: Path) -> tuple[str, dict[str, str]]:
    """The digest of every terrain file under ``out`` (by file name) and of them all together."""
    per_terrain = {p.name: terrain_digest(p) for p in sorted(Path(out).glob("terrain_*.parquet"))}
    whole = hashlib.sha256(json.dumps(per_terrain, sort_keys=True).encode()).hexdigest()[:16]
    return whole, per_terrain


def terrain_done(task: Task) -> bool:
    """A collection task is done when its file holds the task's number of scoops."""
    try:
        return task.output.is_file() and pq.read_metadata(task.output).num_rows == task.payload.scoops
    except OSError:
        return False


def collection_tasks(plans: list[TerrainPlan], scoops: int, seed: int, out: Path) -> list[Task]:
    """One task per terrain (key ``terrain_XXXX``, weight: its scoops)."""
    return [
        Task(f"terrain_{p.terrain_id:04d}", TerrainJob(p, scoops, seed), part_path(out, p), weight=scoops)
        for p in plans
    ]


IMAGE_SIZE = {"width": (64, 1920), "height": (48, 1080)}  # px, as scoop_sim's sim_node camera parameters


def terrain_indices(text: str) -> list[int]:
    """argparse type of ``--terrains``: "0-9,12" -> [0, ..., 9, 12] (ranges inclusive, low-high)."""
    keep: set[int] = set()
    for part in text.split(","):
        lo, dash, hi = part.strip().partition("-")
        if not (lo.isdigit() and (hi.isdigit() if dash else True)):
            raise argparse.ArgumentTypeError(
                f"{part!r} is not a plan index or range; give e.g. 0-9,12 (indices from 0)"
            )
        first, last = int(lo), int(hi) if dash else int(lo)
        if last < first:
            raise argparse.ArgumentTypeError(f"range {part!r} is empty; write it low-high")
        keep.update(range(first, last + 1))
    return sorted(keep)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="scoop_collect", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--db", required=True, choices=["offline", "test"])
    ap.add_argument("--out", required=True, help="output directory (one Parquet file per terrain)")
    ap.add_argument("--scoops", type=int_in(1, 100_000), default=100, help="scoops per terrain (paper: 100)")
    add_arguments(ap, "the terrains")
    ap.add_argument("--seed", type=int_in(0, 2**31 - 1), default=0, help="plan and sampling seed")
    ap.add_argument(
        "--terrains",
        type=terrain_indices,
        default=None,
        help="only these plan indices, e.g. 0-9,12 (default: all)",
    )
    for name, (lo, hi) in IMAGE_SIZE.items():
        ap.add_argument(
            f"--{name}", type=int_in(lo, hi), default={"width": 640, "height": 480}[name], help="px"
        )
    ap.add_argument(
        "--soil",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a soil model constant other than its default (scoop_sim.soil_params.SoilParams), "
        "e.g. grain_entry=clear; repeatable; recorded in OUT/plan.json",
    )
    return ap


def soil_overrides(items: list[str]) -> dict[str, str]:
    """NAME -> VALUE of ``--soil NAME=VALUE`` items, checked against SoilParams (raises
    InvalidSoilParamsError naming the valid fields or values; ValueError for an item without =)."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"--soil wants NAME=VALUE, got {item!r}")
        out[name.strip()] = value.strip()
    SOIL_PARAMS.with_overrides(out)  # raises on an unknown name or a bad value
    return out


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    try:
        soil = soil_overrides(args.soil)
    except (InvalidSoilParamsError, ValueError) as exc:
        ap.error(f"argument --soil: {exc}")
    plans = plans_for(args.db, args.seed)
    if args.terrains is not None:
        outside = [i for i in args.terrains if i >= len(plans)]
        if outside:
            ap.error(
                f"argument --terrains: plan {outside[0]} does not exist; the {args.db} database has "
                f"plans 0-{len(plans) - 1}"
            )
        plans = [plans[i] for i in args.terrains]
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        ap.error(f"argument --out: cannot create {out} ({exc.strerror})")
    (out / "plan.json").write_text(
        json.dumps(
            {
                "db": args.db,
                "seed": args.seed,
                "scoops": args.scoops,
                "soil": soil,
                "command": "scoop_collect " + " ".join(argv or sys.argv[1:]),
                "terrains": [p.__dict__ for p in plans_for(args.db, args.seed)],
            },
            indent=1,
        )
    )
    cluster = cluster_of(args)
    tasks = collection_tasks(plans, args.scoops, args.seed, out)
    print(
        f"scoop_collect: {args.db} database, {len(plans)} terrains x {args.scoops} scoops "
        f"({cluster.describe()})",
        flush=True,
    )
    warning = numeric_profile.warning_text()
    if warning:
        print(f"scoop_collect: warning: {warning}", file=sys.stderr, flush=True)
    try:
        report = run_tasks(
            tasks,
            RunnerSpec(CollectRunner, (args.width, args.height, soil)),
            cluster,
            done=terrain_done,
            unit="scoop",
            desc="scoops",
        )
    except ExecError as exc:
        print(f"scoop_collect: {exc}", file=sys.stderr)
        return 1
    print(report.summary())
    scoops = sum(report.results.values())
    wall = report.elapsed_s
    print(
        f"scoop_collect: {scoops} scoops in {wall:.0f} s ({scoops / max(wall, 1e-9):.2f} scoops/s, "
        f"{cluster.describe()}) -> {out}"
    )
    whole, per_terrain = database_digest(out)
    record = {"digest": whole, "terrains": per_terrain, "numeric_profile": numeric_profile.profile()}
    (out / "digest.json").write_text(json.dumps(record, indent=1) + "\n")
    print(f"scoop_collect: digest {whole} over {len(per_terrain)} terrain files ({out / 'digest.json'})")
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
