"""The mission's ports in-process: the simulator, the perception cores and the scoring core.

Used by the closed-loop and decision-latency benchmarks to run the mission loop
(scoop_planner.mission) without a ROS graph: the decision code is the same, only the
transport differs. Observations come from ``ScoopSim.render()``; patches and height maps from
scoop_perception's ``PatchExtractor`` (what ``/scoop_patches`` runs); scores from
scoop_model's ``Scorer`` (what ``/scoop_scorer`` runs); the scoop's tool motion from
``scoop_planner.scoop_motion`` (the trajectory node's paper geometry and speed caps), executed
by ``ScoopSim.execute``; the volume is what the simulated scoop holds at the measuring pose (the depth-based
measurement of ``/scoop_volume`` is not in this loop). Imports no rclpy.
"""

from __future__ import annotations

import itertools
import time
from typing import Any

import numpy as np

from scoop_model.scoring import ScoreRequest
from scoop_perception.observation import Observation
from scoop_perception.patch_service import PatchExtractor
from scoop_planner.action_grid import ActionGrid
from scoop_planner.mission import (
    Action,
    ExecutionReport,
    MissionCode,
    Patches,
    PlanResult,
    Posterior,
    StageError,
    SupportSet,
)
from scoop_planner.scoop_motion import execute_action
from scoop_planner.vol_max import HeightMap, height_map_from_cells

_ids = itertools.count()


def rgb_uint8(rgb: np.ndarray) -> np.ndarray:
    """An (H, W, 3) colour image as uint8 (float images in [0, 1] or [0, 255] are scaled)."""
    rgb = np.asarray(rgb)
    if rgb.dtype == np.uint8:
        return rgb
    scale = 255.0 if float(np.nanmax(rgb)) <= 1.0 + 1e-6 else 1.0
    return np.clip(np.nan_to_num(rgb) * scale + 0.5, 0, 255).astype(np.uint8)


class SimPorts:
    """MissionPorts over a ScoopSim, a PatchExtractor and a Scorer (any may be None if unused)."""

    def __init__(self, sim: Any, scorer: Any = None, model: str = "", extractor: Any = None) -> None:
        self.sim = sim
        self.scorer = scorer
        self.model = model
        self.extractor = extractor or PatchExtractor()
        self.last_result: Any = None
        self.sim_seconds = 0.0

    def observe(self) -> Observation:
        rgb, depth = self.sim.render()
        return Observation(
            observation_id=f"sim-{next(_ids)}",
            stamp=time.time(),
            frame_id="camera_color_optical_frame",
            rgb=rgb_uint8(rgb),
            depth=np.asarray(depth, dtype=np.float32),
            K=np.asarray(self.sim.intrinsics, dtype=np.float64),
            T_tray_camera=np.asarray(self.sim.T_tray_camera, dtype=np.float64),
        )

    def extract_patches(self, observation: Observation, grid: ActionGrid) -> Patches:
        try:
            res = self.extractor.extract(observation, grid.start_x, grid.start_y, grid.start_yaw)
        except Exception as err:
            raise StageError(MissionCode.PERCEPTION_FAILED, f"patch extraction: {err}") from err
        return Patches(res.patches, res.surface_z)

    def score(
        self, observation: Observation, patches: Patches, grid: ActionGrid, support: SupportSet
    ) -> Posterior:
        if self.scorer is None:
            raise StageError(
                MissionCode.SCORING_FAILED, "no model is loaded (codega-ucb and greedy need one)"
            )
        req = ScoreRequest(
            patch_index=grid.patch_index,
            scoop_depth=grid.depth,
            stiffness=grid.stiffness,
            patches=patches.patches,
            model=self.model,
            observation_id=observation.observation_id,
        )
        if len(support):
            req.support_patches = support.patches
            req.support_depth = support.depth
            req.support_stiffness = support.stiffness
            req.support_volume = support.volume
        try:
            res = self.scorer.score(req)
        except Exception as err:
            raise StageError(MissionCode.SCORING_FAILED, f"scoring: {err}") from err
        return Posterior(np.asarray(res.mean, dtype=np.float64), np.asarray(res.std, dtype=np.float64))

    def height_map(self, observation: Observation) -> HeightMap:
        hm = self.extractor.height_map(observation)
        return height_map_from_cells(hm.heights, hm.grid.x_min, hm.grid.y_min, hm.grid.resolution)

    def plan(self, action: Action, surface_z: float) -> PlanResult:
        # The scoop's tool motion is planned when it is executed (scoop_motion.execute_action);
        # reachability failures come back from the simulator.
        return PlanResult(True, plan=action)

    def execute(self, plan: Any, action: Action) -> ExecutionReport:
        try:
            self.last_result = execute_action(
                self.sim, action.x, action.y, action.yaw, action.depth, int(action.stiffness)
            )
        except Exception as err:
            self.last_result = None
            return ExecutionReport(False, False, f"simulator: {err}")
        self.sim_seconds += float(getattr(self.last_result, "sim_time", 0.0))
        return ExecutionReport(True, True, "")

    def measure(self) -> float:
        if self.last_result is None:
            raise StageError(MissionCode.MEASUREMENT_FAILED, "no scoop was executed")
        return float(self.last_result.volume)
