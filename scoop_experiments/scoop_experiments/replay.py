"""``scoop_replay RECORD [--out DIR]``: what a mission did, from its MCAP record alone.

Reads and verifies the record a mission node wrote (scoop_planner.mission_record: every
attempt's checksum; a record cut by a crash is read up to its last whole attempt), prints the
mission summary (id, goal and the node's recorded parameters, every attempt as scoop_mission
prints it, the volumes against B, how the mission ended) and saves under ``--out``:

- ``attempts.png``: the figure scoop_mission draws (``mission_cli.draw_attempts``: the attempts
  on the first recorded observation of the tray, beside predicted and measured volumes and B);
- ``strip.png``: one row per attempt: the observation it was decided on with its scoop drawn,
  the posterior's UCB image over the grid with the chosen start marked, the outcome, and the
  force the arm's sensor measured during the scoop when the record holds it.

The terrain is not in the record (the mission node never knows it); when the record lies in a
``scoop_mission`` run folder (``<run>/records/<id>.mcap`` beside ``<run>/result.json`` of the
same mission), the summary names it from there.

Exit codes: 0 summary and figures; 1 summary only: the record holds no observation to draw on
(written before records held them, or with ``record.observation`` false); 2 bad arguments or no
such file; 3 a damaged or unreadable record (the message names the attempt).
"""

from __future__ import annotations

import argparse
import ast
import json
import math
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from scoop_experiments.mission_cli import draw_attempts, format_attempt, format_belief
from scoop_msgs.msg import ScoopOutcome
from scoop_perception.conversions import matrix_from_pose_msg
from scoop_perception.tray_geometry import tray_to_pixel
from scoop_planner.codes import MissionCode, OutcomeCode
from scoop_planner.conversions import rgb_from_compressed
from scoop_planner.errors import PlannerError
from scoop_planner.mission_record import PARAMETER_PREFIX, RecordedMission, RecordedView, read_record
from scoop_planner.views import scoop_arrow

EXIT_OK, EXIT_NO_OBSERVATION, EXIT_USAGE, EXIT_DAMAGED = 0, 1, 2, 3
# view topics by their ends (the node's name prefixes the mission node's own)
RGB_TOPIC = "/observation/rgb/compressed"
CAMERA_INFO_TOPIC = "/observation/camera_info"
CAMERA_POSE_TOPIC = "/observation/camera_pose"
UCB_TOPIC = "/posterior/ucb"
WRENCH_TOPIC = "/force_torque_sensor_broadcaster/wrench"


@dataclass
class AttemptViews:
    """What one attempt's views give the figures (None / empty where the record lacks it).

    Attributes:
        rgb: (H, W, 3) uint8 observation; K: (3, 3) intrinsics; T_tray_camera: (4, 4).
        ucb: (h, w, 3) uint8 posterior UCB image (row 0 = largest y, column 0 = smallest x).
        force_t, force: (M,) s since the first wrench of the scoop and the force's norm, N.
    """

    rgb: np.ndarray | None = None
    K: np.ndarray | None = None
    T_tray_camera: np.ndarray | None = None
    ucb: np.ndarray | None = None
    force_t: np.ndarray | None = None
    force: np.ndarray | None = None


def _last(views: list[RecordedView], suffix: str) -> Any:
    found = [v for v in views if v.topic.endswith(suffix)]
    return found[-1].decode() if found else None


def attempt_views(views: list[RecordedView]) -> AttemptViews:
    """Decode the views of one attempt that the figures draw (PlannerError if one is unusable)."""
    out = AttemptViews()
    rgb = _last(views, RGB_TOPIC)
    if rgb is not None:
        out.rgb = rgb_from_compressed(bytes(rgb.data))
    info = _last(views, CAMERA_INFO_TOPIC)
    if info is not None:
        out.K = np.asarray(info.k, dtype=np.float64).reshape(3, 3)
    pose = _last(views, CAMERA_POSE_TOPIC)
    if pose is not None:
        out.T_tray_camera = matrix_from_pose_msg(pose.pose)
    ucb = _last(views, UCB_TOPIC)
    if ucb is not None and ucb.encoding == "rgb8":
        out.ucb = np.frombuffer(bytes(ucb.data), np.uint8).reshape(ucb.height, ucb.width, 3)
    wrenches = [v for v in views if v.topic == WRENCH_TOPIC]
    if wrenches:
        t = np.array([v.log_time_ns for v in wrenches], dtype=np.float64)
        forces = [v.decode().wrench.force for v in wrenches]
        out.force_t = (t - t[0]) * 1e-9
        out.force = np.array([math.sqrt(f.x**2 + f.y**2 + f.z**2) for f in forces])
    return out


def _decoded(path: Path, attempt: int, views: list[RecordedView]) -> AttemptViews:
    """:func:`attempt_views`, any failure a PlannerError naming the attempt."""
    try:
        return attempt_views(views)
    except Exception as exc:  # a verified record whose views do not decode: damaged or foreign
        raise PlannerError(f"{path}: the views of attempt {attempt} cannot be decoded: {exc}") from exc


def _parameter(rec: RecordedMission, name: str) -> Any:
    """A recorded node parameter's value (None if the record lacks it)."""
    text = rec.metadata.get(PARAMETER_PREFIX + name)
    if text is None:
        return None
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def _terrain(path: Path, mission_id: str) -> str:
    """The terrain line from a scoop_mission run's result.json beside the record, or ''."""
    result = path.resolve().parent.parent / "result.json"
    try:
        summary = json.loads(result.read_text())
        if summary["result"]["mission_id"] != mission_id:
            return ""
        t = summary["terrain"]
        return (
            f"{t['composition']} of {', '.join(t['materials'])} (terrain {t['id']}, seed {t['seed']}; "
            f"from {result})"
        )
    except (OSError, ValueError, KeyError, TypeError):
        return ""


def _result_line(rec: RecordedMission, budget: int | None) -> str:
    """How the mission ended: the recorded result, else what the outcomes say."""
    if rec.result:
        return f"{rec.result.get('code', '?')}: {rec.result.get('message', '')}"
    used = [o for o in rec.outcomes if o.error_code != OutcomeCode.PLANNING_FAILED]
    if any(o.reached_threshold for o in used):
        return "SUCCESS (no result recorded: the node stopped before it wrote one)"
    if budget is not None and len(used) >= budget:
        return f"{MissionCode.BUDGET_EXHAUSTED.name} (no result recorded)"
    cut = " (the file was cut by a crash)" if rec.truncated else ""
    return f"no result recorded{cut}: the mission was interrupted or is still running"


def summary_lines(rec: RecordedMission, path: Path) -> list[str]:
    """The mission summary, as printed."""
    meta = rec.metadata
    mission_id = meta.get("mission_id", path.stem)
    threshold = float(meta["threshold_volume"]) if "threshold_volume" in meta else math.nan
    budget = int(meta["max_attempts"]) if meta.get("max_attempts", "").isdigit() else None
    used = [o for o in rec.outcomes if o.error_code != OutcomeCode.PLANNING_FAILED]
    lines = [
        f"[replay] mission {mission_id}: {len(used)} attempts of a budget of {budget if budget else '?'}, "
        f"policy {meta.get('policy', '?')}, gamma {meta.get('gamma', '?')}, B = {threshold * 1e6:.1f} cm^3",
    ]
    grid = [
        _parameter(rec, f"grid.{k}") for k in ("x_count", "y_count", "yaw_count", "depths", "stiffnesses")
    ]
    if all(g is not None for g in grid):
        models = {k: _parameter(rec, f"models.{k}") for k in ("codega_ucb", "greedy")}
        lines.append(
            f"[replay] grid {grid[0]} x {grid[1]} starts x {grid[2]} yaws x {len(grid[3])} depths x "
            f"{len(grid[4])} stiffnesses; models {', '.join(f'{k} {v!r}' for k, v in models.items())}"
        )
    terrain = _terrain(path, mission_id)
    lines.append(f"[replay] terrain: {terrain or 'not in the record (the mission node does not know it)'}")
    previous: ScoopOutcome | None = None
    for o in rec.outcomes:
        lines.append(format_attempt(o))
        belief = format_belief(o, previous)
        if belief:
            lines.append(belief)
        previous = o
    volumes = ", ".join(f"{o.volume * 1e6:.1f}" for o in used)
    reached = [o.attempt for o in used if o.volume >= threshold]
    lines.append(
        f"[replay] volumes: {volumes or 'none'} cm^3 vs B = {threshold * 1e6:.1f} cm^3: "
        + (f"attempt {reached[0]} reached B" if reached else "none reached B")
    )
    lines.append(f"[replay] result: {_result_line(rec, budget)}")
    return lines


def _grid_extent(rec: RecordedMission) -> tuple[float, float, float, float] | None:
    """(left, right, bottom, top) of the posterior image in the tray frame, m, from the grid parameters."""
    values = [_parameter(rec, f"grid.{k}") for k in ("x_count", "x_step", "y_count", "y_step", "center")]
    if any(v is None for v in values):
        return None
    nx, dx, ny, dy, centre = values
    cx, cy = float(centre[0]), float(centre[1])
    return cx - nx * dx / 2, cx + nx * dx / 2, cy - ny * dy / 2, cy + ny * dy / 2


def draw_strip(rec: RecordedMission, views: dict[int, AttemptViews], path: Path, title: str) -> None:
    """Save one row per attempt: observation with the scoop, posterior UCB with the chosen start,
    the outcome, and the scoop's force (if recorded)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    threshold = float(rec.metadata.get("threshold_volume", "nan"))
    extent = _grid_extent(rec)
    rows = max(1, len(rec.outcomes))
    fig, axes = plt.subplots(
        rows, 4, figsize=(17, 3.2 * rows), squeeze=False, gridspec_kw={"width_ratios": [1.5, 1.2, 1.0, 1.0]}
    )
    for row, o in zip(axes, rec.outcomes, strict=False):
        v = views.get(int(o.attempt), AttemptViews())
        a = o.action
        ax_rgb, ax_ucb, ax_text, ax_force = row
        if v.rgb is not None:
            ax_rgb.imshow(v.rgb)
            if v.K is not None and v.T_tray_camera is not None:
                start, end = scoop_arrow(a.x, a.y, a.yaw, a.depth, o.surface_z)
                uv, _ = tray_to_pixel(np.stack([start, end]), v.K, v.T_tray_camera)
                if np.isfinite(uv).all():
                    ax_rgb.annotate(
                        "",
                        xy=uv[1],
                        xytext=uv[0],
                        arrowprops={"arrowstyle": "-|>", "color": "orangered", "lw": 2},
                    )
        else:
            ax_rgb.text(
                0.5, 0.5, "no observation recorded", ha="center", va="center", transform=ax_rgb.transAxes
            )
        ax_rgb.set_title(f"attempt {o.attempt}: observation", fontsize=9)
        ax_rgb.set_axis_off()
        if v.ucb is not None:
            ax_ucb.imshow(v.ucb, extent=extent, interpolation="nearest")
            if extent is not None:
                ax_ucb.plot([a.x], [a.y], marker="x", color="orangered", markersize=10, mew=2.5)
                ax_ucb.set_xlabel("x (m, tray)", fontsize=8)
                ax_ucb.set_ylabel("y (m)", fontsize=8)
                ax_ucb.tick_params(labelsize=7)
            else:
                ax_ucb.set_axis_off()
        else:
            ax_ucb.text(
                0.5, 0.5, "no posterior recorded", ha="center", va="center", transform=ax_ucb.transAxes
            )
            ax_ucb.set_axis_off()
        ax_ucb.set_title("posterior UCB (x: chosen start)", fontsize=9)
        reached = " >= B" if o.reached_threshold else ""
        text = [
            f"x {a.x:+.3f} y {a.y:+.3f} m, yaw {math.degrees(a.yaw):.0f} deg",
            f"depth {a.depth * 100:.1f} cm, {'hard' if a.stiffness else 'soft'}, rank {o.rank}",
            f"predicted {o.predicted_mean * 1e6:.1f} +- {o.predicted_std * 1e6:.1f} cm^3",
            f"measured {o.volume * 1e6:.1f} cm^3{reached}",
            f"B = {threshold * 1e6:.1f} cm^3",
        ]
        if o.error_code:
            text += textwrap.wrap(f"code {o.error_code}: {o.error_msg}", 44, max_lines=4)
        ax_text.text(
            0.0, 0.95, "\n".join(text), va="top", fontsize=8, family="monospace", transform=ax_text.transAxes
        )
        ax_text.set_axis_off()
        if v.force is not None:
            ax_force.plot(v.force_t, v.force, color="tab:blue", lw=1)
            ax_force.set_xlabel("s into the scoop", fontsize=8)
            ax_force.set_ylabel("|F| (N)", fontsize=8)
            ax_force.tick_params(labelsize=7)
            ax_force.grid(alpha=0.3)
            ax_force.set_title("force at the sensor", fontsize=9)
        else:
            ax_force.text(
                0.5, 0.5, "no wrench recorded", ha="center", va="center", transform=ax_force.transAxes
            )
            ax_force.set_axis_off()
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="scoop_replay",
        description="Print a mission's summary and redraw its figures from its MCAP record alone.",
    )
    p.add_argument("record", type=Path, help="the mission's record (<record_dir>/<mission_id>.mcap)")
    p.add_argument(
        "--out", type=Path, default=None, help="folder of the figures (default: ./replay-<mission id>)"
    )
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    path: Path = args.record
    if not path.is_file():
        print(f"[replay] no mission record at {path}", file=sys.stderr)
        return EXIT_USAGE
    try:
        rec = read_record(path)
        views = {n: _decoded(path, n, v) for n, v in rec.views.items()}
    except PlannerError as err:  # RecordError, or a view that cannot be decoded
        print(f"[replay] {err}", file=sys.stderr)
        return EXIT_DAMAGED
    for line in summary_lines(rec, path):
        print(line)
    mission_id = rec.metadata.get("mission_id", path.stem)
    first = next(
        (views[o.attempt] for o in rec.outcomes if views.get(o.attempt, AttemptViews()).rgb is not None), None
    )
    if first is None or first.K is None or first.T_tray_camera is None:
        print(
            "[replay] the record holds no observation to draw on (written before records held them, or "
            "with record.observation false): no figures",
            file=sys.stderr,
        )
        return EXIT_NO_OBSERVATION
    out = args.out if args.out is not None else Path(f"replay-{mission_id}")
    out.mkdir(parents=True, exist_ok=True)
    threshold = float(rec.metadata["threshold_volume"]) if "threshold_volume" in rec.metadata else None
    result = rec.result.get("code", "no result") if rec.result else "no result recorded"
    title = f"mission {mission_id} (replayed) | {rec.metadata.get('policy', '?')} | {result}"
    if threshold is not None:
        title += f", B = {threshold * 1e6:.0f} cm$^3$"
    draw_attempts(
        first.rgb, first.K, first.T_tray_camera, list(rec.outcomes), out / "attempts.png", title, threshold
    )
    draw_strip(rec, views, out / "strip.png", title)
    print(f"[replay] figures {out / 'attempts.png'}, {out / 'strip.png'}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
