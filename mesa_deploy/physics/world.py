"""PhysicsWorld: TurtleBot3 + LiDAR + wheel odometry + ORCA humans + map walls in pybullet.

Pure Python API, no transport: ``reset(seed)`` then ``step((v, ω))`` per control period, each
returning a :class:`~.types.StepResult`. Every world owns a private pybullet client
(``p.connect(p.DIRECT)``, ``physicsClientId`` everywhere), so several worlds can live in one
process. Frames: the pybullet world frame *is* the ``map`` frame; ``odom`` starts at the robot's
start pose (odometry reads (0, 0, 0) at reset).

Time: Bullet steps at ``physics_hz``; inside one step the robot's motor command is slewed
every sub-step, wheel encoders are integrated every sub-step, the crowd runs ORCA every
``crowd_dt_s`` and its positions are interpolated onto the kinematic human bodies every
sub-step, and a LiDAR sweep is cast whenever one falls due at the profile's rate.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import replace
from pathlib import Path
from typing import Self

import numpy as np

from ..nav.map_file import OccupancyMap, load_map
from .bullet import p
from .humans import HumanCrowd
from .lidar import Lidar, lidar_profile
from .odometry import WheelOdometry
from .robot import HUMAN_GROUP, RAY_GROUP, ROBOT_GROUP, WORLD_GROUP, RobotBody, clamp_cmd, robot_model
from .scenario import SimConfig, load_sim
from .types import HumansTruth, LaserScan, Odometry, RobotTruth, StepResult
from .walls import blocked_cells, boundary_boxes, boxes_to_world, merge_cells, outline_segments

NS = 1_000_000_000
PARK_Z = -50.0  # height [m] at which humans far from the robot wait (out of contact and ray reach)
# Contact pairs Bullet has to compute: only those with the robot. Ground, walls and the kinematic
# humans never act on each other (humans move by the crowd model), yet with masks of -1 every wall
# box resting on the ground plane and every human capsule reaching below it made a contact manifold
# per sub-step (~100 µs of a ~120 µs sub-step). RAY_GROUP in the mask keeps them visible to the
# LiDAR's ray batch (walls, and humans in "bullet" mode).
STATIC_MASK = ROBOT_GROUP | RAY_GROUP  # ground, walls and humans: touched by the robot and by rays only
ALL_BOXES_UP_TO = 1000  # maps with at most this many wall boxes get a body for every box [-]
NEAR_WALLS_M = 1.5  # larger maps: bodies for the boxes this close to the robot ... [m]
REFRESH_WALLS_M = 0.5  # ... chosen again when the robot has moved this far [m]


def wall_boxes(occ_map: OccupancyMap) -> tuple[np.ndarray, np.ndarray]:
    """The map's solid region as boxes: (exact cover, the boxes the simulation builds).

    The cover (:func:`~.walls.merge_cells`) holds every occupied and unknown cell
    (:func:`~.walls.blocked_cells`). The simulation builds only the cover's boxes that touch a
    passable cell (:func:`~.walls.boundary_boxes`: nothing in passable space reaches the others
    first) plus, where passable cells lie on the grid's edge, a one-cell frame just outside the grid,
    so that no robot leaves the map: outside the map is unknown space too.

    Returns:
        cover (K, 4) and built (K', 4) int64 cell boxes ``[row0, col0, row1, col1]`` (half-open;
        the frame's boxes have indices -1 and H / W).
    """
    blocked = blocked_cells(occ_map)
    cover = merge_cells(blocked)
    built = cover[boundary_boxes(cover, blocked)]
    h, w = blocked.shape
    frame = []
    if not blocked[0].all():
        frame.append((-1, -1, 0, w + 1))
    if not blocked[-1].all():
        frame.append((h, -1, h + 1, w + 1))
    if not blocked[:, 0].all():
        frame.append((0, -1, h, 0))
    if not blocked[:, -1].all():
        frame.append((0, w, h, w + 1))
    if frame:
        built = np.concatenate([built, np.array(frame, dtype=np.int64)])
    return cover, built


class PhysicsWorld:
    """The physics simulation of one scenario.

    Args:
        sim: scenario (:func:`~.scenario.load_sim`).
        occ_map: the map; loaded from ``sim.map_path()`` when omitted.
        gui: open the pybullet GUI instead of headless DIRECT mode.

    Raises:
        ConfigError / MapError: bad scenario or map.
    """

    def __init__(self, sim: SimConfig, occ_map: OccupancyMap | None = None, *, gui: bool = False) -> None:
        self.sim = sim
        self.map = occ_map if occ_map is not None else load_map(sim.map_path())
        self.model = robot_model(sim.robot.model, sim.source)
        prof = lidar_profile(sim.physics.lidar, sim.source)
        if sim.physics.lidar_noise_std_m is not None:
            prof = replace(prof, noise_std_m=sim.physics.lidar_noise_std_m)
        self.lidar_profile = prof
        self.wall_boxes, self.solid_boxes = wall_boxes(self.map)
        self._box_centres, self._box_half, grid_yaw = boxes_to_world(self.map, self.solid_boxes)
        self._box_orn = p.getQuaternionFromEuler([0, 0, grid_yaw])
        self.wall_segments = outline_segments(self.map)
        self.gui = gui
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        self.dt = 1.0 / sim.physics.physics_hz
        self.substeps = round(sim.physics.control_period_s * sim.physics.physics_hz)
        self._shape_cache: dict[int, int] = {}
        self._human_bodies: dict[int, int] = {}  # slot -> body id
        self._started = False

    # ------------------------------------------------------------------ lifecycle
    @classmethod
    def from_file(cls, sim_path: str | Path, *, gui: bool = False) -> PhysicsWorld:
        """Load ``sim/<map>.yaml`` (or a shipped name like ``"corridor"``) and its map."""
        return cls(load_sim(sim_path), gui=gui)

    def close(self) -> None:
        """Disconnect the private pybullet client (idempotent)."""
        if self.client >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = -1

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        with contextlib.suppress(Exception):  # interpreter shutdown may have torn pybullet down
            self.close()

    def _build_static(self) -> None:
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.dt, numSolverIterations=self.sim.physics.solver_iterations,
            numSubSteps=0, physicsClientId=c,
        )  # fmt: skip
        if self.gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=c)
        ground = p.createMultiBody(
            0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c), physicsClientId=c
        )
        p.setCollisionFilterGroupMask(ground, -1, WORLD_GROUP, STATIC_MASK, physicsClientId=c)
        self.ground = ground
        self.wall_bodies: set[int] = set()
        self._box_bodies: dict[int, int] = {}  # index into solid_boxes -> body id
        self._walls_at: tuple[float, float] | None = None
        self._walls_all = (
            self.gui or self.sim.physics.wall_rays == "bullet" or len(self.solid_boxes) <= ALL_BOXES_UP_TO
        )
        if self._walls_all:
            for i in range(len(self.solid_boxes)):
                self._add_box(i)

    def _add_box(self, i: int) -> None:
        """One static box body per merged box (a compound shape misses rays in pybullet 3.2.7)."""
        c = self.client
        (x, y), (hx, hy) = self._box_centres[i], self._box_half[i]
        h = self.sim.physics.wall_height_m
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[hx, hy, h / 2], physicsClientId=c)
        vis = -1
        if self.gui:
            vis = p.createVisualShape(
                p.GEOM_BOX, halfExtents=[hx, hy, h / 2], rgbaColor=[0.7, 0.7, 0.75, 1.0], physicsClientId=c
            )
        body = p.createMultiBody(
            0, col, vis, basePosition=[x, y, h / 2], baseOrientation=self._box_orn, physicsClientId=c
        )
        p.setCollisionFilterGroupMask(body, -1, WORLD_GROUP, STATIC_MASK, physicsClientId=c)
        self.wall_bodies.add(body)
        self._box_bodies[i] = body

    def _near_walls(self, x: float, y: float) -> None:
        """On large maps keep bodies only for the boxes within ``NEAR_WALLS_M`` of the robot.

        Bullet's cost per sub-step grows with the number of bodies (~28 ms for 3 200 static boxes,
        every box's bounding box is updated), while only boxes the robot can touch matter for contacts
        (the LiDAR meets walls in closed form against every box). The set is refreshed whenever the
        robot has moved ``REFRESH_WALLS_M`` from where it was last chosen, so every box within
        ``NEAR_WALLS_M - REFRESH_WALLS_M`` (1.0 m, far beyond any footprint) always has its body.
        """
        if self._walls_all:
            return
        if (
            self._walls_at is not None
            and math.hypot(x - self._walls_at[0], y - self._walls_at[1]) < REFRESH_WALLS_M
        ):
            return
        self._walls_at = (x, y)
        g = self.map._to_grid_frame(np.array([x, y])) / self.map.resolution_m  # (col, row) in cells
        b = self.solid_boxes
        dx = np.maximum(np.maximum(b[:, 1] - g[0], g[0] - b[:, 3]), 0.0)
        dy = np.maximum(np.maximum(b[:, 0] - g[1], g[1] - b[:, 2]), 0.0)
        want = set(np.flatnonzero(np.hypot(dx, dy) * self.map.resolution_m < NEAR_WALLS_M).tolist())
        for i in [i for i in self._box_bodies if i not in want]:
            body = self._box_bodies.pop(i)
            self.wall_bodies.discard(body)
            p.removeBody(body, physicsClientId=self.client)
        for i in sorted(want - self._box_bodies.keys()):
            self._add_box(i)

    def _human_shape(self, radius: float) -> tuple[int, int]:
        """Capsule of ``radius`` whose straight part spans z ∈ [0, height_m] (cached per mm).

        Capsules, not cylinders: Bullet ray-casts a cylinder ~10x slower; the capsule's
        cross-section is exactly the human's circle at every height of the straight part (the end
        caps reach below the ground, which static humans do not touch).
        """
        key = round(radius * 1000)
        c = self.client
        h = self.sim.humans.height_m
        if key not in self._shape_cache:
            self._shape_cache[key] = p.createCollisionShape(
                p.GEOM_CAPSULE, radius=key / 1000, height=h, physicsClientId=c
            )
        vis = -1
        if self.gui:
            vis = p.createVisualShape(
                p.GEOM_CAPSULE, radius=key / 1000, length=h, rgbaColor=[0.9, 0.5, 0.2, 1.0], physicsClientId=c
            )
        return self._shape_cache[key], vis

    def _add_human(self, slot: int) -> None:
        col, vis = self._human_shape(float(self.crowd.radius[slot]))
        x, y = self.crowd.pos[slot]
        body = p.createMultiBody(
            0, col, vis, basePosition=[x, y, self.sim.humans.height_m / 2], physicsClientId=self.client
        )
        p.setCollisionFilterGroupMask(body, -1, HUMAN_GROUP, STATIC_MASK, physicsClientId=self.client)
        self._human_bodies[slot] = body

    def _remove_human(self, slot: int) -> None:
        body = self._human_bodies.pop(slot, None)
        if body is not None:
            p.removeBody(body, physicsClientId=self.client)

    def reset(self, seed: int = 0) -> StepResult:
        """Start an episode: rebuild the world, place the robot at its start and the initial humans.

        The same ``seed`` gives the same episode (humans, noise). Returns the state at t = 0
        (with a LiDAR sweep).
        """
        if self.client < 0:
            raise RuntimeError("PhysicsWorld.reset after close()")
        ss = np.random.SeedSequence(seed)
        crowd_ss, lidar_ss, odom_ss = ss.spawn(3)
        self.lidar_rng = np.random.default_rng(lidar_ss)
        self._shape_cache.clear()
        self._human_bodies.clear()
        self._build_static()
        sx, sy, syaw = self.sim.robot.start
        self._near_walls(sx, sy)
        self.robot = RobotBody(self.client, self.model, self.sim.robot.drive, (sx, sy, syaw))
        p.changeDynamics(
            self.robot.body,
            -1,
            activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING,
            physicsClientId=self.client,
        )
        centres, half, grid_yaw = boxes_to_world(self.map, self.solid_boxes)
        self.lidar = Lidar(
            self.client, self.lidar_profile, self.sim.physics.human_rays, self.sim.physics.wall_rays,
            (centres, half, grid_yaw, self.sim.physics.wall_height_m),
        )  # fmt: skip
        self.odom = WheelOdometry(
            self.model.wheel_radius_m, self.model.wheel_separation_m, self.sim.robot.odometry,
            np.random.default_rng(odom_ss),
        )  # fmt: skip
        # let the robot settle on its wheels before t = 0
        for _ in range(int(0.2 / self.dt)):
            p.stepSimulation(physicsClientId=self.client)
        pl, pr, _, _ = self.robot.encoders()
        self.odom.reset(pl, pr)
        self.crowd = HumanCrowd(
            self.sim.humans,
            self.map,
            self.wall_segments,
            np.random.default_rng(crowd_ss),
            wall_boxes=(centres, half, grid_yaw),
        )
        robot_xy = np.array([sx, sy])
        for slot in self.crowd.populate([(robot_xy, self.model.radius_m + 0.5)]):
            self._add_human(slot)
        self.step_count = 0
        self.substep_count = 0
        self.cmd = (0.0, 0.0)
        self._crowd_t = 0.0
        self._crowd_next = 0.0
        self._scan_period = 1.0 / self.lidar_profile.rate_hz
        self._next_scan = 0.0
        self._started = True
        self._all_humans_real = self.gui or self.lidar.human_rays == "bullet"
        self._near = set(self._near_slots())
        self._place_humans(self._humans_xy_at(0.0), None, park_others=True)
        scan = self._maybe_scan(0.0)
        return self._result(scan, set(), False)

    # ------------------------------------------------------------------ stepping
    @property
    def time_s(self) -> float:
        """Sim time since reset [s]."""
        return self.substep_count * self.dt

    def _maybe_scan(self, t: float) -> LaserScan | None:
        if t + 1e-9 < self._next_scan:
            return None
        self._next_scan += self._scan_period
        x, y, z, yaw = self.robot.pose()
        c, s = math.cos(yaw), math.sin(yaw)
        off = self.robot.scan_offset
        xyz = np.array([x + c * off[0] - s * off[1], y + s * off[0] + c * off[1], z + off[2]])
        xy = self._humans_xy_at(t)
        if self.lidar.human_rays == "bullet":
            self._place_humans(xy, None)
        act = self.crowd.active
        return self.lidar.cast(xyz, yaw, round(t * NS), self.lidar_rng, (xy[act], self.crowd.radius[act]))

    def _humans_xy_at(self, t: float) -> np.ndarray:
        """(N, 2) crowd positions interpolated to sim time ``t``."""
        frac = min(max((t - self._crowd_t) / self.sim.humans.crowd_dt_s, 0.0), 1.0)
        return self.crowd.positions_at(frac)

    def _crowd_update(self, t: float) -> None:
        """Run the crowd model when its update falls due at sim time ``t``."""
        if t + 1e-9 < self._crowd_next:
            return
        hdt = self.sim.humans.crowd_dt_s
        x, y, _, _ = self.robot.pose()
        vx, vy, _ = self.robot.velocity()
        ev = self.crowd.step(t, hdt, np.array([x, y]), np.array([vx, vy]), self.model.radius_m)
        for slot in ev.removed:
            self._remove_human(slot)
        for slot in ev.spawned:
            self._add_human(slot)
        self._crowd_t = t
        self._crowd_next = t + hdt

    def _near_slots(self) -> list[int]:
        """Slots of humans that may touch the robot within the next control period."""
        xy = self._humans_xy_at(self.time_s)
        x, y, _, _ = self.robot.pose()
        reach = (
            self.crowd.radius
            + self.model.radius_m
            + 0.3
            + self.sim.physics.control_period_s * (self.crowd.speed + self.model.max_speed_mps)
        )
        close = np.hypot(xy[:, 0] - x, xy[:, 1] - y) < reach
        return [slot for slot in self._human_bodies if close[slot]]

    def _place_humans(self, xy: np.ndarray, slots: list[int] | None, park_others: bool = False) -> None:
        """Move the kinematic human bodies (all, or only ``slots``) to positions ``xy`` (N, 2).

        Humans that can touch the robot are moved every sub-step. With ``park_others`` the rest
        are parked below the ground: they take no part in contacts there and, more importantly,
        cost nothing in Bullet's ray casts (the LiDAR sees them in closed form; with
        ``human_rays="bullet"`` or the GUI every human stays at its real place).
        """
        zc = self.sim.humans.height_m / 2
        bodies = self._human_bodies
        keep = self._all_humans_real
        for slot in bodies if slots is None else slots:
            z = zc if keep or not park_others or slot in self._near else PARK_Z
            p.resetBasePositionAndOrientation(
                bodies[slot], [xy[slot, 0], xy[slot, 1], z], [0, 0, 0, 1], physicsClientId=self.client
            )

    def prepare_step(self) -> None:
        """Do now the part of the next :meth:`step` that does not depend on its command: the crowd
        update due at the current time (ORCA reads the robot's pose and velocity *before* the step,
        ``crowd_dt_s`` equal to the control period puts one at every step's first sub-step).

        Optional and exact: :meth:`step` runs whatever is still due, and nothing between the end of
        one step and the start of the next changes what the crowd sees, so the results are the same
        with or without this call. The sim node calls it after publishing a step's outputs and
        before waiting for the command, so ORCA runs while the pipeline computes that command.
        Call it only after the previous step's result has been used: it may spawn and remove humans.
        """
        if not self._started:
            raise RuntimeError("PhysicsWorld.prepare_step before reset()")
        self._crowd_update(self.time_s)

    def step(self, cmd: tuple[float, float]) -> StepResult:
        """Advance one control period with ``cmd = (v [m/s], ω [rad/s])`` (clamped to the model's limits).

        Raises:
            RuntimeError: before :meth:`reset`.
        """
        if not self._started:
            raise RuntimeError("PhysicsWorld.step before reset()")
        target = clamp_cmd(self.model, float(cmd[0]), float(cmd[1]))
        self.cmd = target
        c = self.client
        collisions: set[int] = set()
        wall_contact = False
        scan: LaserScan | None = None
        body_to_id = {}
        rx, ry, _, _ = self.robot.pose()
        self._near_walls(rx, ry)
        for _ in range(self.substeps):
            t = self.time_s
            self._crowd_update(t)
            if self._near:
                self._near = {s for s in self._near if s in self._human_bodies}
                self._place_humans(self._humans_xy_at(t), list(self._near))
            self.robot.apply(target, self.dt)
            p.stepSimulation(physicsClientId=c)
            self.substep_count += 1
            pl, pr, _, _ = self.robot.encoders()
            self.odom.update(pl, pr)
            for cp in p.getContactPoints(bodyA=self.robot.body, physicsClientId=c):
                other = cp[2]
                if other in self.wall_bodies:
                    wall_contact = True
                elif other != self.ground:
                    if not body_to_id:
                        body_to_id = {b: int(self.crowd.ids[s]) for s, b in self._human_bodies.items()}
                    if other in body_to_id:
                        collisions.add(body_to_id[other])
            new_scan = self._maybe_scan(self.time_s)
            if new_scan is not None:
                scan = new_scan
        self._near = set(self._near_slots())
        self._place_humans(self._humans_xy_at(self.time_s), None, park_others=True)
        self.step_count += 1
        return self._result(scan, collisions, wall_contact)

    # ------------------------------------------------------------------ outputs
    def _result(self, scan: LaserScan | None, collisions: set[int], wall_contact: bool) -> StepResult:
        t = self.time_s
        stamp = round(t * NS)
        x, y, _, yaw = self.robot.pose()
        vx, vy, wz = self.robot.velocity()
        _, _, el, er = self.robot.encoders()
        v_odom, w_odom = self.odom.twist(el, er)
        odom = Odometry(
            stamp_ns=stamp, frame_id="odom", child_frame_id="base_footprint",
            x_m=self.odom.x, y_m=self.odom.y, yaw_rad=self.odom.yaw, v_mps=v_odom, omega_radps=w_odom,
            pose_cov_diag=self.odom.pose_cov_diag(), twist_cov_diag=self.odom.twist_cov_diag(),
        )  # fmt: skip
        robot = RobotTruth(
            stamp_ns=stamp, x_m=x, y_m=y, yaw_rad=yaw, vx_mps=vx, vy_mps=vy,
            v_mps=vx * math.cos(yaw) + vy * math.sin(yaw), omega_radps=wz,
            cmd_v_mps=self.cmd[0], cmd_omega_radps=self.cmd[1],
        )  # fmt: skip
        cr = self.crowd
        act = cr.active
        frac = min(max((t - self._crowd_t) / self.sim.humans.crowd_dt_s, 0.0), 1.0)
        humans = HumansTruth(
            stamp_ns=stamp, ids=cr.ids[act].copy(), positions=cr.positions_at(frac)[act],
            velocities=cr.vel[act].copy(), radii=cr.radius[act].copy(), groups=cr.groups[act].copy(),
        )  # fmt: skip
        gx, gy = self.sim.robot.goal
        return StepResult(
            stamp_ns=stamp, scan=scan, odom=odom, robot=robot, humans=humans,
            collisions=tuple(sorted(collisions)), wall_contact=wall_contact,
            reached_goal=math.hypot(x - gx, y - gy) < self.sim.robot.goal_tolerance_m,
            timed_out=t + 1e-9 >= self.sim.time_limit_s,
        )  # fmt: skip
