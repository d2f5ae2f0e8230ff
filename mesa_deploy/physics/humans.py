"""Human flows for the physics world (pure numpy): spawning, routes and ORCA motion.

Humans live in ``max_humans`` slots. Each flow (:class:`~.scenario.FlowConfig`) releases groups
of 1–3 at Poisson times into its spawn rectangle; members stand side by side across the walking
direction, share the group's speed and keep their offset at every route point, so the group
keeps a loose formation. Velocities come from :func:`mesa_deploy.crowd.orca.orca_velocities`
(B = 1) with the map's walls as RVO2 obstacles and, optionally, the robot as an extra agent: the
physics world's wall boxes (:func:`~.walls.boxes_to_world`) become counter-clockwise convex
4-vertex polygons (:func:`mesa_deploy.crowd.orca.box_polygons`), the same obstacle algorithm as
the crowd world; without boxes the outline segments are used as two-sided walls. After
integration, :func:`~.walls.push_out_of_walls` guarantees no disc overlaps a wall (counted in
``wall_pushes``). A human leaves at its goal or when stuck for ``stuck_timeout_s``.

The robot as the humans see it (``robot_visible``): a disc of the radius the world passes — the
bounding circle of the robot's collision geometry around ``base_footprint`` (burger: 0.124 m, reaching
the rear corners of its box), not Nav2's 0.105 m ``robot_radius`` — moving with the robot's velocity.
The robot does not run ORCA: it does not take its half of a reciprocal avoidance (a stopped or
turning robot takes none), so ORCA's ½ would leave half of every conflict unresolved and humans walk
into a standing robot. Humans therefore take ``humans.robot_responsibility`` of it, by default all of
it (1.0, RVO2's treatment of a non-cooperating agent); ORCA's own ``extra_responsibility`` is not used
for the robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..crowd.orca import box_polygons, obstacle_edges, orca_velocities, preferred_velocities
from ..nav.map_file import OCCUPIED_MIN, OccupancyMap
from .scenario import FlowConfig, HumansConfig
from .walls import point_segment_distance, push_out_of_walls


@dataclass
class CrowdEvents:
    """Slots whose human appeared / left during one :meth:`HumanCrowd.step`."""

    spawned: list[int]
    removed: list[int]


class HumanCrowd:
    """State and update of all humans in one physics world.

    Args:
        cfg: :class:`HumansConfig`; occ_map: the map (spawn points must be on passable cells);
        walls: (S, 4) outline segments [m] (spawn clearance, push-out); rng: the crowd's random stream.
        wall_boxes: ``(centres (K, 2), half_extents (K, 2), yaw)`` of the solid boxes
            (:func:`~.walls.boxes_to_world`), the obstacles ORCA avoids; None: the outline segments.
    """

    def __init__(
        self,
        cfg: HumansConfig,
        occ_map: OccupancyMap,
        walls: np.ndarray,
        rng: np.random.Generator,
        wall_boxes: tuple[np.ndarray, np.ndarray, float] | None = None,
    ):
        self.cfg = cfg
        self.map = occ_map
        self.walls = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
        if wall_boxes is not None:
            self.obstacles = obstacle_edges(box_polygons(*wall_boxes))
        else:
            self.obstacles = obstacle_edges([s.reshape(2, 2) for s in self.walls])
        self.rng = rng
        n = cfg.max_humans
        self.pos = np.zeros((n, 2))
        self.next_pos = np.zeros((n, 2))  # position at the end of the current crowd step
        self.vel = np.zeros((n, 2))
        self.radius = np.full(n, 0.25)
        self.speed = np.full(n, 0.5)
        self.active = np.zeros(n, dtype=bool)
        self.ids = np.full(n, -1, dtype=np.int64)
        self.groups = np.full(n, -1, dtype=np.int64)
        self.routes: list[np.ndarray] = [np.zeros((1, 2)) for _ in range(n)]  # (P, 2) route points
        self.route_idx = np.zeros(n, dtype=np.int64)
        self.route_last = np.zeros(n, dtype=np.int64)  # index of the final goal in each route
        self.targets = np.zeros((n, 2))  # current route point of each human [m]
        self.slow_s = np.zeros(n)
        self.wall_pushes = 0
        self._next_id = 0
        self._next_group = 0
        self._next_arrival = np.array([self._arrival_gap(f) for f in cfg.flows])

    # ------------------------------------------------------------------ spawning
    def _arrival_gap(self, flow: FlowConfig) -> float:
        if flow.groups_per_min <= 0:
            return math.inf
        return float(self.rng.exponential(60.0 / flow.groups_per_min))

    def _passable(self, xy: np.ndarray) -> np.ndarray:
        rc = self.map.world_to_cell(xy)
        inside = self.map.in_bounds(rc)
        rcc = np.clip(rc, 0, np.array(self.map.shape) - 1)
        val = self.map.data[rcc[..., 0], rcc[..., 1]]
        return inside & (val >= 0) & (val < OCCUPIED_MIN)

    def _clear(self, xy: np.ndarray, radii: np.ndarray, avoid: list[tuple[np.ndarray, float]]) -> bool:
        gap = self.cfg.spawn_clearance_m
        if not self._passable(xy).all():
            return False
        if self.walls.shape[0]:
            dist, _ = point_segment_distance(xy, self.walls)
            if (dist.min(axis=1) < radii + gap).any():
                return False
        act = self.active
        if act.any():
            d = np.linalg.norm(xy[:, None, :] - self.pos[None, act], axis=-1)
            if (d < radii[:, None] + self.radius[None, act] + gap).any():
                return False
        for centre, r in avoid:
            if (np.linalg.norm(xy - centre, axis=-1) < radii + r + gap).any():
                return False
        return True

    def _try_spawn_group(
        self, flow: FlowConfig, avoid: list[tuple[np.ndarray, float]], along: float | None
    ) -> list[int]:
        """Place one group of ``flow``; ``along`` in [0, 1] places it part-way along the route."""
        rng = self.rng
        free_slots = np.flatnonzero(~self.active)
        size = int(rng.integers(flow.group_size[0], flow.group_size[1] + 1))
        if size > free_slots.size:
            return []
        sx0, sy0, sx1, sy1 = flow.spawn
        gx0, gy0, gx1, gy1 = flow.goal
        start = np.array([rng.uniform(sx0, sx1), rng.uniform(sy0, sy1)])
        goal = np.array([rng.uniform(gx0, gx1), rng.uniform(gy0, gy1)])
        route = np.vstack([start, np.asarray(flow.waypoints, dtype=np.float64).reshape(-1, 2), goal])
        seg = np.diff(route, axis=0)
        seg_len = np.linalg.norm(seg, axis=-1)
        centre, idx, heading = start, 1, seg[0]
        if along is not None and seg_len.sum() > 0:
            s = along * seg_len.sum()
            k = int(np.searchsorted(np.cumsum(seg_len), s, side="right"))
            k = min(k, len(seg_len) - 1)
            frac = (s - seg_len[:k].sum()) / max(seg_len[k], 1e-9)
            centre = route[k] + min(frac, 1.0) * seg[k]
            idx, heading = k + 1, seg[k]
        radii = rng.uniform(flow.radius_m[0], flow.radius_m[1], size=size)
        hn = np.linalg.norm(heading)
        side = np.array([-heading[1], heading[0]]) / hn if hn > 1e-9 else np.array([0.0, 1.0])
        widths = 2 * radii + self.cfg.group_gap_m
        lateral = np.cumsum(widths) - widths / 2 - widths.sum() / 2  # centred line across the heading
        offsets = lateral[:, None] * side[None, :]
        xy = centre + offsets
        if not self._clear(xy, radii, avoid):
            return []
        speed = float(rng.uniform(flow.speed_mps[0], flow.speed_mps[1]))
        slots = [int(s) for s in free_slots[:size]]
        group = self._next_group
        self._next_group += 1
        for k, slot in enumerate(slots):
            self.pos[slot] = xy[k]
            self.next_pos[slot] = xy[k]
            self.vel[slot] = 0.0
            self.radius[slot] = radii[k]
            self.speed[slot] = speed
            self.active[slot] = True
            self.ids[slot] = self._next_id
            self._next_id += 1
            self.groups[slot] = group
            self.routes[slot] = route + offsets[k]
            self.route_idx[slot] = idx
            self.route_last[slot] = len(route) - 1
            self.targets[slot] = self.routes[slot][idx]
            self.slow_s[slot] = 0.0
        return slots

    def populate(self, avoid: list[tuple[np.ndarray, float]], attempts: int = 20) -> list[int]:
        """Place every flow's ``initial_groups`` along its route (episode start)."""
        spawned: list[int] = []
        for flow in self.cfg.flows:
            for _ in range(flow.initial_groups):
                for _ in range(attempts):
                    got = self._try_spawn_group(flow, avoid, along=float(self.rng.uniform(0.05, 0.95)))
                    if got:
                        spawned += got
                        break
        return spawned

    # ------------------------------------------------------------------ motion
    def step(
        self,
        t_s: float,
        dt: float,
        robot_xy: np.ndarray,
        robot_vel: np.ndarray,
        robot_radius: float,
    ) -> CrowdEvents:
        """Advance from ``t_s`` to ``t_s + dt``: arrivals, ORCA velocities, new target positions.

        After the call ``pos`` holds the positions at ``t_s`` and ``next_pos`` those at
        ``t_s + dt``; :meth:`positions_at` interpolates between them.
        """
        cfg = self.cfg
        self.pos[:] = self.next_pos
        removed = self._retire(dt)
        avoid = [(np.asarray(robot_xy, dtype=np.float64), robot_radius + 0.3)]
        spawned: list[int] = []
        for i, flow in enumerate(cfg.flows):
            if t_s >= self._next_arrival[i]:
                got = self._try_spawn_group(flow, avoid, along=None)
                if got or self.active.sum() + flow.group_size[0] > cfg.max_humans:
                    # released (or no room: drop the arrival instead of queueing forever)
                    self._next_arrival[i] = t_s + self._arrival_gap(flow)
                spawned += got
        act = self.active
        if not act.any():
            self.vel[:] = 0.0
            return CrowdEvents(spawned, removed)
        pref = preferred_velocities(self.pos, self.targets, self.speed, dt)
        pref[~act] = 0.0
        extra: dict[str, np.ndarray] = {}
        orca_cfg = cfg.orca
        if cfg.robot_visible:
            orca_cfg = replace(cfg.orca, extra_responsibility=cfg.robot_responsibility)
            extra = {
                "extra_pos": np.asarray(robot_xy, dtype=np.float64).reshape(1, 1, 2),
                "extra_vel": np.asarray(robot_vel, dtype=np.float64).reshape(1, 1, 2),
                "extra_radius": np.array([[robot_radius]]),
            }
        new_vel = orca_velocities(
            self.pos[None], self.vel[None], pref[None], self.radius[None], self.speed[None], act[None], dt,
            orca_cfg, obstacles=self.obstacles if self.obstacles.shape[0] else None, **extra,
        )[0]  # fmt: skip
        new_vel[~act] = 0.0
        nxt = self.pos + new_vel * dt
        fixed, moved = push_out_of_walls(nxt[act], self.radius[act], self.walls)
        self.wall_pushes += int(moved.sum())
        nxt[act] = fixed
        self.next_pos[:] = np.where(act[:, None], nxt, self.pos)
        self.vel[:] = (self.next_pos - self.pos) / dt
        self._advance_routes()
        return CrowdEvents(spawned, removed)

    def _advance_routes(self) -> None:
        """Switch to the next route point for humans within ``waypoint_tolerance_m`` of theirs."""
        tol = self.cfg.waypoint_tolerance_m
        while True:
            close = np.linalg.norm(self.targets - self.next_pos, axis=-1) < tol
            due = np.flatnonzero(self.active & close & (self.route_idx < self.route_last))
            if due.size == 0:
                return
            for i in due:
                self.route_idx[i] += 1
                self.targets[i] = self.routes[i][self.route_idx[i]]

    def _retire(self, dt: float) -> list[int]:
        """Deactivate humans at their final goal or stuck too long; returns their slots."""
        act = self.active
        at_goal = (self.route_idx >= self.route_last) & (
            np.linalg.norm(self.targets - self.pos, axis=-1) < self.cfg.waypoint_tolerance_m
        )
        slow = np.linalg.norm(self.vel, axis=-1) < 0.05
        self.slow_s = np.where(act & slow, self.slow_s + dt, 0.0)
        gone = np.flatnonzero(act & (at_goal | (self.slow_s >= self.cfg.stuck_timeout_s)))
        self.active[gone] = False
        self.vel[gone] = 0.0
        return [int(i) for i in gone]

    def positions_at(self, frac: float) -> np.ndarray:
        """(N, 2) positions a fraction ``frac`` ∈ [0, 1] into the current crowd step."""
        return self.pos + frac * (self.next_pos - self.pos)
