"""ScoopSim: the simulated cell as a plain Python object (no ROS).

    sim = ScoopSim(seed=0)
    info = sim.reset(seed=3, spec={"composition": "partition", "materials": ["Sand", "Gravel"]})
    rgb, depth = sim.render()              # overhead camera, depth in m along the optical axis
    res = sim.execute(times, T_tray_tool, phases, "hard")  # a scoop's tool poses, through impedance control
    res.volume                              # m^3 held at the measuring pose
    rgb, depth = sim.render_measurement()   # camera view of the scoop at cell.T_tray_measure

Everything is in the tray frame (origin at the centre of the tray floor, z up), SI units.
The same reset seed gives the same terrain, and the same sequence of execute() calls then
gives the same outcomes. The simulator plans no scoop: execute() tracks the tool poses it is
given (``scoop_planner.scoop_motion.execute_action`` plans a scoop action's and hands them over).

The fast path (default) teleports the arm to the scoop start and runs the soil-coupled
physics only for the scoop itself; `full_cycle=True` also drives the approach from the
parked pose and the transfer to the measuring pose through the controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from scoop_description import CELL
from scoop_description.transforms import matrix_from_pose
from scoop_sim import bowl
from scoop_sim.appearance import TerrainPainter
from scoop_sim.errors import InvalidSpecError
from scoop_sim.impedance import ImpedanceController, Stiffness
from scoop_sim.kinematics import site_pose, solve_ik
from scoop_sim.materials import MATERIAL_NAMES, MATERIALS
from scoop_sim.robot import JOINT_NAMES
from scoop_sim.scene import TIMESTEP, build_model
from scoop_sim.soil import ScoopEvent, SoilModel
from scoop_sim.soil_params import SOIL_PARAMS, SoilParams
from scoop_sim.terrain import MAX_ELEVATION, Terrain, TerrainInfo, TerrainSpec, random_spec, terrain_id
from scoop_sim.trajectory import PHASE_LIFT, PoseTrajectory, _Builder, from_waypoints

# rad, the park pose: cell.yaml's observing pose, the arm folded away from the tray, out of the
# camera's view. On the planner's preferred IK branch (elbow q3 < 0, sin q5 > 0): the planner
# never changes branch (a Cartesian controller cannot), so the park pose decides the branch of a
# whole mission; this one plans the most grid actions and its measuring pose leaves the bowl in
# full view. Same scoop pose as the former [-pi/2, -1.9, 2.2, -1.87, -pi/2, 0] (other branch).
Q_PARK = np.array(CELL.q_observe)
Q_READY = np.array([math.pi / 2, -1.2, 1.6, -1.97, -math.pi / 2, 0.0])  # rad, scoop over the tray
# rad, IK seed of the measuring pose: the branch whose wrist stays out of the overhead camera's
# view of the bowl (the elbow-up branch nearest Q_READY puts wrists 1 and 2 over the back of
# the bowl, between it and the camera, and hides ~15 % of the opening)
Q_MEASURE = np.array([-1.15, -2.57, -2.23, -4.62, -0.42, 1.57])


@dataclass
class ScoopResult:
    """Outcome of one executed scoop (tray frame, SI units)."""

    terrain_id: str
    volume: float  # m^3 held at the measuring pose
    volume_at_lift: float  # m^3 held when the scoop left the soil
    reached_depth: float  # m, deepest blade tip below the pre-scoop surface
    peak_force: float  # N, largest soil force on the scoop
    jammed: bool  # the blade stalled against the soil
    materials: tuple[str, ...]  # materials in the held volume
    material_volumes: tuple[float, ...]  # m^3, per entry of materials
    times: np.ndarray = field(repr=False)  # (T,) s
    T_tray_tool: np.ndarray = field(repr=False)  # (T, 4, 4) executed scoop_tip poses
    sim_time: float = 0.0  # s of simulated time
    force_limited: bool = False  # the soil force passed ScoopSim.max_force: aborted and retracted


class ScoopSim:
    """MuJoCo UR5e + scoop + tray + terrain with the soil model; see the module docstring."""

    def __init__(
        self,
        width: int = 640,
        height: int = 480,
        seed: int = 0,
        cell: float = 0.005,
        timestep: float = TIMESTEP,
        spec: TerrainSpec | dict | None = None,
        max_force: float | None = CELL.default_max_force,
        soil_params: SoilParams = SOIL_PARAMS,
        branch_guard: bool = False,
    ) -> None:
        self.soil_params = soil_params
        if max_force is not None and not max_force > 0.0:
            raise InvalidSpecError(f"max_force must be > 0 N or None (no limit), got {max_force}")
        self.max_force = max_force
        self.width, self.height = int(width), int(height)
        self.terrain = Terrain(CELL.tray_size[:2], cell)
        self.model = build_model(self.terrain.nx, self.terrain.ny, self.width, self.height, timestep)
        self.data = mujoco.MjData(self.model)
        self._scratch = mujoco.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        self.T_tray_base = matrix_from_pose(CELL.T_tray_base)
        # branch_guard: keep the elbow and wrist on their IK branch (impedance.py); the live
        # simulator's arm persists across scoops and turns it on
        self.controller = ImpedanceController(
            self.model, "scoop_tip", self.T_tray_base[:3, :3], branch_guard=branch_guard
        )
        self._site = self.model.site("scoop_tip").id
        self._scoop_body = self.model.body("scoop").id
        self._content_geom = self.model.geom("content").id
        self._hfield = self.model.hfield("terrain").id
        self._tex = self.model.texture("terrain_tex").id
        self._renderer: mujoco.Renderer | None = None
        self._uploaded = (-1, -1)
        self.soil: SoilModel
        self.info: TerrainInfo
        self.reset(seed, spec)

    # ------------------------------------------------------------------ terrain
    def reset(self, seed: int, spec: TerrainSpec | dict | None = None, keep_arm: bool = False) -> TerrainInfo:
        """New terrain from `spec` (TerrainSpec, dict or None = random from seed).

        The arm is parked (out of the camera's view) unless keep_arm; the scoop is emptied.
        """
        seed = int(seed)
        if seed < 0:
            raise InvalidSpecError(f"seed must be >= 0, got {seed}")
        if spec is None:
            spec = random_spec(np.random.default_rng(np.random.SeedSequence([seed, 11])))
        elif isinstance(spec, dict):
            spec = TerrainSpec.from_dict(spec)
        elif not isinstance(spec, TerrainSpec):
            raise InvalidSpecError(f"spec must be a TerrainSpec, a dict or None, got {type(spec).__name__}")
        self.terrain.generate(spec, seed)
        self.soil = SoilModel(self.terrain, self.soil_params)
        tex_shape = (int(self.model.tex_height[self._tex]), int(self.model.tex_width[self._tex]))
        self._painter = TerrainPainter(self.terrain, tex_shape, seed)
        self._paint_version = -1
        self.info = TerrainInfo(terrain_id(spec, seed), spec.composition, spec.materials, seed, spec)
        if not keep_arm:
            mujoco.mj_resetData(self.model, self.data)
            self._teleport(Q_PARK)
            self.controller.stiffness = Stiffness.preset("hard")
            self.time = 0.0
        return self.info

    def surface_height(self, x: float | np.ndarray, y: float | np.ndarray) -> np.ndarray:
        """True terrain height (m above the tray floor) at tray points."""
        return self.terrain.surface_height(x, y)

    def height_map(self) -> np.ndarray:
        """True heights (ny, nx) on the grid terrain.xs, terrain.ys; row 0 at y = -0.3 m."""
        return self.terrain.height.copy()

    # ------------------------------------------------------------------ arm state
    def _teleport(self, q: np.ndarray) -> None:
        self.data.qpos[:] = q
        self.data.qvel[:] = 0.0
        self.data.qacc[:] = 0.0
        self.data.qacc_warmstart[:] = 0.0  # no solver state carries over from earlier motion
        self.data.qfrc_applied[:] = 0.0
        self.data.xfrc_applied[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self.controller.set_target(
            self.data.site_xpos[self._site].copy(), self.data.site_xmat[self._site].reshape(3, 3)
        )

    def tool_pose(self) -> np.ndarray:
        """T_tray_tool (4x4): the scoop_tip frame now."""
        return site_pose(self.data, self._site)

    def joint_positions(self) -> np.ndarray:
        """(6,) rad in JOINT_NAMES order."""
        return self.data.qpos[:6].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.data.qvel[:6].copy()

    joint_names = JOINT_NAMES

    def set_stiffness(self, trans: np.ndarray | float, rot: np.ndarray | float) -> None:
        """Translational (N/m) and rotational (Nm/rad) stiffness per base_link axis."""
        self.controller.stiffness = Stiffness(
            np.broadcast_to(trans, 3).astype(float), np.broadcast_to(rot, 3).astype(float)
        )

    def set_target(self, T_tray_tool: np.ndarray, twist: np.ndarray | None = None) -> None:
        """The controller's target pose of scoop_tip (tray frame) and, if known, its twist (6,)
        (linear m/s, angular rad/s, tray frame) fed forward to the damping."""
        self.controller.set_target(T_tray_tool[:3, 3], T_tray_tool[:3, :3], twist)

    def solve_ik(self, T_tray_tool: np.ndarray, q_seed: np.ndarray | None = None) -> np.ndarray:
        """Joint angles (6,) that put scoop_tip at T_tray_tool; raises UnreachableError."""
        seed = self.data.qpos[:6] if q_seed is None else q_seed
        return solve_ik(self.model, self._scratch, self._site, T_tray_tool[:3, 3], T_tray_tool[:3, :3], seed)

    # ------------------------------------------------------------------ physics
    def step(self, n: int = 1) -> None:
        """Advance physics by n steps: controller torques, soil force, MuJoCo step."""
        m, d = self.model, self.data
        for _ in range(n):
            tau, _ = self.controller.torques(d)
            p = d.site_xpos[self._site].copy()
            R = d.site_xmat[self._site].reshape(3, 3).copy()
            if not (np.all(np.isfinite(tau)) and np.all(np.isfinite(p)) and np.all(np.isfinite(R))):
                self.recover()
                continue
            d.qfrc_applied[:6] = tau
            f, point = self.soil.step(p, R, self.dt)
            self.soil_force, self.soil_point = f, point
            com = d.xipos[self._scoop_body]
            d.xfrc_applied[self._scoop_body, :3] = f
            r = point - com
            d.xfrc_applied[self._scoop_body, 3:] = (
                r[1] * f[2] - r[2] * f[1],
                r[2] * f[0] - r[0] * f[2],
                r[0] * f[1] - r[1] * f[0],
            )
            mujoco.mj_step(m, d)
            self.time += self.dt

    def recover(self) -> None:
        """After a numerical failure: the arm stops at its last finite joints (parked if none),
        holding that pose; a scoop in progress ends."""
        q = self.data.qpos[:6].copy()
        if not np.all(np.isfinite(q)):
            q = self._last_good_q if self._last_good_q is not None else Q_PARK
        self.soil.state.anchor = None
        self.soil.state.last_tip = None
        self.soil.finish()
        self._teleport(np.asarray(q, dtype=float))
        self._last_good_q = self.data.qpos[:6].copy()
        self.soil_force, self.soil_point = np.zeros(3), self.data.site_xpos[self._site].copy()

    _last_good_q: np.ndarray | None = None
    soil_force = np.zeros(3)  # N, last soil force on the scoop (tray frame)
    soil_point = np.zeros(3)  # its point of application
    time = 0.0  # s, simulated

    def _track(
        self,
        traj: PoseTrajectory,
        settle: float,
        record: list | None,
        every: int = 10,
        until_out: bool = False,
        max_force: float | None = None,
    ) -> bool:
        """Drive the controller's target along traj; until_out: stop once a scoop has ended (the
        bowl left the soil after penetrating), which skips the rest of the rise. max_force: N,
        stop (return True) at the first step whose soil force norm exceeds it, as the arm
        driver's force limit aborts a goal; None: no limit."""
        pos, rot, phases = traj.dense(self.dt, settle)
        n_events = len(self.soil.events)
        twist = np.zeros((len(pos), 6))
        twist[1:, :3] = np.diff(pos, axis=0) / self.dt
        twist[1:, 3:] = Rotation.from_matrix(rot[1:] @ rot[:-1].transpose(0, 2, 1)).as_rotvec() / self.dt
        c = self.controller
        for k in range(len(pos)):
            c.target_pos, c.target_rot, c.target_twist = pos[k], rot[k], twist[k]
            self.step()
            if record is not None and k % every == 0:
                record.append((self.time, self.tool_pose()))
            if until_out and phases[k] >= PHASE_LIFT and len(self.soil.events) > n_events:
                break
            if max_force is not None and float(np.linalg.norm(self.soil_force)) > max_force:
                return True
        return False

    def _retract(self, record: list | None) -> None:
        """After an abort: pull the tool straight up (tray z) by cell.yaml's retract_height on a
        minimum-jerk profile of peak speed retract_speed, with the free-space (hard) stiffness,
        keeping its orientation, as the arm driver does; the scoop ends when the bowl leaves."""
        T = self.tool_pose()
        height, speed = CELL.retract_height, CELL.retract_speed
        duration = 1.875 * height / speed
        times = np.linspace(0.0, duration, max(2, math.ceil(duration / 0.05) + 1))
        tau = times / duration
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        poses = np.repeat(T[None], len(times), axis=0)
        poses[:, 2, 3] = T[2, 3] + height * s
        self.controller.stiffness = Stiffness.preset("hard")
        self._track(
            from_waypoints(times, poses, np.full(len(times), PHASE_LIFT)), 0.1, record, until_out=True
        )

    # ------------------------------------------------------------------ the scoop
    def execute(
        self,
        times: np.ndarray,
        T_tray_tool: np.ndarray,
        phases: np.ndarray,
        stiffness: int | str,
        full_cycle: bool = False,
    ) -> ScoopResult:
        """Execute one scoop given as tool poses and return its outcome.

        times: (N,) s from 0, increasing; T_tray_tool: (N, 4, 4) scoop_tip poses in the tray
        frame; phases: (N,) ScoopTrajectory.PHASE_* (the scoop ends once the bowl has left the
        soil in PHASE_LIFT or later). The arm starts at the first pose (teleported there, or
        driven from where it is with full_cycle, which also moves it to the measuring pose after).
        stiffness: 'soft' / 0 (250 N/m, 6 Nm/rad) or 'hard' / 1 (750 N/m, 20 Nm/rad).
        A soil force above ``self.max_force`` (default cell.yaml's default_max_force, the arm
        driver's limit; None: none) aborts the scoop there and retracts the tool straight up, as
        the graph's arm driver does; the outcome is what the bowl then holds (force_limited).
        Raises InvalidActionError for a malformed trajectory or stiffness, UnreachableError when
        the arm cannot reach the start pose.
        """
        traj = from_waypoints(times, T_tray_tool, phases)
        stiff = Stiffness.preset(stiffness)
        pos0, rot0, _ = traj.sample(0.0)
        T0 = np.eye(4)
        T0[:3, :3], T0[:3, 3] = rot0, pos0
        q0 = self.solve_ik(T0, Q_READY)
        record: list = []
        self.soil.new_scoop()
        n_events = len(self.soil.events)
        t_start = self.time
        if full_cycle:
            self.controller.stiffness = Stiffness.preset("hard")
            self._joint_move(q0, record)
        else:
            self._teleport(q0)
        self.controller.stiffness = stiff
        aborted = self._track(traj, 0.15, record, until_out=not full_cycle, max_force=self.max_force)
        if aborted:
            self._retract(record)
        self.soil.finish()
        event = self.soil.events[-1] if len(self.soil.events) > n_events else None
        at_lift = float(self.soil.state.content.sum())
        if full_cycle:
            self.controller.stiffness = Stiffness.preset("hard")
            self._to_measure(record)
        else:
            self._hold_at_measure()
            self._teleport(Q_PARK)
        content = self.soil.state.content
        names = tuple(MATERIAL_NAMES[i] for i in np.nonzero(content > 1e-9)[0])
        vols = tuple(float(content[MATERIAL_NAMES.index(n)]) for n in names)
        times = np.array([r[0] - t_start for r in record])
        poses = np.array([r[1] for r in record]) if record else np.zeros((0, 4, 4))
        return ScoopResult(
            terrain_id=self.info.terrain_id,
            volume=float(content.sum()),
            volume_at_lift=at_lift,
            reached_depth=event.reached_depth if event else 0.0,
            peak_force=event.peak_force if event else 0.0,
            jammed=event.jammed if event else False,
            materials=names,
            material_volumes=vols,
            times=times,
            T_tray_tool=poses,
            sim_time=self.time - t_start,
            force_limited=aborted,
        )

    def last_event(self) -> ScoopEvent | None:
        """The soil model's record of the last finished scoop (None before the first)."""
        return self.soil.events[-1] if self.soil.events else None

    def measure_pose(self) -> np.ndarray:
        """cell.T_tray_measure as a 4x4."""
        return matrix_from_pose(CELL.T_tray_measure)

    def _hold_at_measure(self) -> None:
        """Fast path: what the level bowl at the measuring pose holds; the rest spills there."""
        T = self.measure_pose()
        cap, rim = self.soil.capacity(T[:3, :3], T[:3, 3])
        self.soil._spill(cap, rim, None, None)

    def _joint_move(self, q_goal: np.ndarray, record: list | None, duration: float | None = None) -> None:
        """Drive the tool through the controller along a joint-space interpolation to q_goal."""
        q_start = self.data.qpos[:6].copy()
        dur = duration if duration is not None else max(1.0, float(np.max(np.abs(q_goal - q_start))) / 1.0)
        b = None
        n = 30
        for k in range(n + 1):
            u = k / n
            s = 10 * u**3 - 15 * u**4 + 6 * u**5
            self._scratch.qpos[:6] = q_start + s * (q_goal - q_start)
            mujoco.mj_kinematics(self.model, self._scratch)
            p = self._scratch.site_xpos[self._site].copy()
            R = self._scratch.site_xmat[self._site].reshape(3, 3).copy()
            if b is None:
                b = _Builder(p, R)
            else:
                b.segment(lambda _s, p=p: p, lambda _s, R=R: R, dur / n, 0, n=1)
        self._track(b.build(), 0.3, record)

    def _to_measure(self, record: list | None) -> None:
        T = self.measure_pose()
        q = self.solve_ik(T, self.data.qpos[:6])
        self._joint_move(q, record)

    # ------------------------------------------------------------------ camera
    @property
    def intrinsics(self) -> np.ndarray:
        """3x3 K of the overhead camera at this resolution."""
        return CELL.intrinsics(self.width, self.height)

    @property
    def T_tray_camera(self) -> np.ndarray:
        """4x4 pose of the camera's optical frame (z forward, x right, y down) in the tray frame."""
        return matrix_from_pose(CELL.T_tray_camera)

    def _sync_render(self) -> mujoco.Renderer:
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        r = self._renderer
        ctx = r._mjr_context
        if self._uploaded[0] != self.terrain.version:
            self.model.hfield_data[:] = np.clip(self.terrain.height / MAX_ELEVATION, 0.0, 1.0).ravel()
            mujoco.mjr_uploadHField(self.model, ctx, self._hfield)
            tex = self._painter.paint()[::-1]
            adr = self.model.tex_adr[self._tex]
            self.model.tex_data[adr : adr + tex.size] = tex.ravel()
            mujoco.mjr_uploadTexture(self.model, ctx, self._tex)
            self._uploaded = (self.terrain.version, 0)
        self._update_content_geom()
        return r

    def _update_content_geom(self) -> None:
        """The held material as a box whose top is the free surface of the held volume."""
        g = self._content_geom
        content = self.soil.state.content
        vol = float(content.sum())
        if vol <= 1e-9:
            self.model.geom_rgba[g] = (0, 0, 0, 0)
            self.model.geom_size[g] = (1e-4, 1e-4, 1e-4)
            return
        zf = bowl.fill_level(vol)
        a_front = min(zf, 0.0) * bowl.RAMP / bowl.LIP if zf < 0 else 0.0
        x0, x1 = -bowl.L, a_front
        z0 = -bowl.LIP
        self.model.geom_size[g] = ((x1 - x0) / 2, bowl.W / 2 - 1e-4, max((zf - z0) / 2, 1e-4))
        self.model.geom_pos[g] = ((x0 + x1) / 2, 0.0, (zf + z0) / 2)
        w = content / vol
        rgb = sum(w[i] * np.array(MATERIALS[MATERIAL_NAMES[i]].rgb) for i in np.nonzero(w)[0])
        self.model.geom_rgba[g] = (*rgb, 1.0)

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """Overhead RGB (H, W, 3) uint8 and depth (H, W) float32 in m along the optical axis (0 = none)."""
        r = self._sync_render()
        mujoco.mj_forward(self.model, self.data)
        r.update_scene(self.data, camera="overhead")
        rgb = r.render().copy()
        r.enable_depth_rendering()
        r.update_scene(self.data, camera="overhead")
        depth = r.render().astype(np.float32)
        r.disable_depth_rendering()
        depth[depth >= self.model.vis.map.zfar * self.model.stat.extent * 0.99] = 0.0
        return rgb, depth

    def render_measurement(self, q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """RGB-D with the scoop at the measuring pose (the arm is put there kinematically).

        q: (6,) rad, the arm's joints at the measuring pose (e.g. the planner's IK branch); by
        default the branch from Q_MEASURE, which keeps the wrist out of the camera's view of the bowl.
        """
        q_saved, v_saved = self.data.qpos.copy(), self.data.qvel.copy()
        if q is None:
            q = self.solve_ik(self.measure_pose(), Q_MEASURE)
        else:
            q = np.asarray(q, dtype=float).reshape(6)
        self.data.qpos[:6] = q
        mujoco.mj_forward(self.model, self.data)
        try:
            return self.render()
        finally:
            self.data.qpos[:] = q_saved
            self.data.qvel[:] = v_saved
            mujoco.mj_forward(self.model, self.data)

    def close(self) -> None:
        """Free the renderer's GL context."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
