"""Sub-goal selection on the global path (paper Algorithm 1 and §III-C).

Each control step the robot's position is projected onto the global path (searching forward from the
last progress point, within ``search_window_m``, so a path that doubles back cannot make progress
jump); the sub-goal ``g_sub`` is the farthest path point at most ``lookahead_m`` of arclength beyond
that projection that the robot sees in a straight line with clearance (the goal itself once less
than ``lookahead_m`` remains and it is in sight). The robot's policy drives straight at the sub-goal
and knows no walls, so the straight line must not cut through inflated space where the path turns (a
door with a 90° turn behind it, a box corner):

    clear(q)  ⇔  every point of the segment robot → q (sampled every quarter cell) has an obstacle
                distance ≥ need = min(los_clearance_m, min d over the path from the projection to q)
                − resolution / 2

with ``d`` the exact obstacle distance of the static costmap, except the first
``max(0, need − d(robot)) + resolution`` of the segment (a robot closer to a wall than ``need`` must
first get away from it). The line keeps ``los_clearance_m`` from walls, or the path's own clearance
where the path has less (a door). Candidates are walked back from the look-ahead point to
``min_lookahead_m``; if none is clear, the nearest candidate is taken (a robot pushed off the path
toward a wall is led back to the path).

The path is recomputed when

* a new goal is set (``new_goal``),
* the robot is farther than ``replan_deviation_m`` from the path (``deviation``: the paper's "robot
  diverges from the global path by a specified distance"),
* the path ahead (next ``block_horizon_m``) crosses a cell that is no longer traversable in the
  current costmap or passes within the inscribed radius of an extra obstacle point (``blocked``);
  extra obstacle points are then written into the grid before replanning,
* the map changed (``map_changed``),
* the behaviour layer asks for it (:meth:`Navigator.request_replan`, ``clear``): the people are then
  written into a temporary copy of the grid (Nav2's clear-and-replan with people as temporary cost);
  when no path exists around them the static map is used.

A plan's own start-escape cells (a start inside the inscribed band, :mod:`.planner`) were not
traversable when it was made; they do not count as blocked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, PlanningError
from .costmap import Costmap, inflate, with_obstacles
from .planner import Plan, PlannerConfig, plan


@dataclass(frozen=True)
class SubgoalConfig:
    """Sub-goal and replanning parameters."""

    lookahead_m: float = 1.5  # longest arclength from the robot's projection to the sub-goal [m]
    min_lookahead_m: float = 0.3  # shortest sub-goal arclength when nothing farther is in sight [m]
    los_clearance_m: float = (
        0.25  # clearance the robot → sub-goal line keeps where robot and path have it [m]
    )
    replan_deviation_m: float = 0.5  # replan when the robot is farther than this from the path [m]
    goal_tolerance_m: float = 0.2  # the goal counts as reached within this distance [m]
    block_horizon_m: float = 3.0  # arclength ahead checked for blocking [m]
    search_window_m: float = 2.0  # arclength ahead of the last progress point searched for the projection [m]

    def __post_init__(self) -> None:
        for name in (
            "lookahead_m",
            "min_lookahead_m",
            "los_clearance_m",
            "replan_deviation_m",
            "goal_tolerance_m",
            "block_horizon_m",
            "search_window_m",
        ):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0:
                raise ConfigError(f"SubgoalConfig: field '{name}' must be finite and > 0, got {v!r}")
        if self.min_lookahead_m > self.lookahead_m:
            raise ConfigError(
                f"SubgoalConfig: field 'min_lookahead_m' = {self.min_lookahead_m} must be ≤ "
                f"lookahead_m = {self.lookahead_m}"
            )


@dataclass(frozen=True)
class Projection:
    """Closest point of a path to a query point.

    Attributes:
        s_m: arclength of the closest point from the path start [m].
        point_xy: (2,) the closest point [m].
        distance_m: distance from the query point to it [m].
    """

    s_m: float
    point_xy: np.ndarray
    distance_m: float


def arclength(path_xy: np.ndarray) -> np.ndarray:
    """(K,) cumulative arclength [m] of a (K, 2) polyline, starting at 0."""
    seg = np.linalg.norm(np.diff(path_xy, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def project(
    path_xy: np.ndarray,
    xy: np.ndarray,
    s_min_m: float = 0.0,
    s_max_m: float = math.inf,
    cum: np.ndarray | None = None,
) -> Projection:
    """Closest point to ``xy`` (2,) on the segments of ``path_xy`` (K ≥ 2, 2) overlapping [s_min, s_max].

    All segments are vectorised; ties go to the earliest segment.
    """
    cum = arclength(path_xy) if cum is None else cum
    if len(path_xy) < 2:  # a one-point plan (start and goal in one cell)
        return Projection(
            s_m=0.0,
            point_xy=np.asarray(path_xy[0], dtype=np.float64).copy(),
            distance_m=float(np.linalg.norm(np.asarray(xy) - path_xy[0])),
        )
    # the window's first segment must exist even when s_min is at (or past) the path's end
    lo = min(len(path_xy) - 2, max(0, int(np.searchsorted(cum, s_min_m, side="right")) - 1))
    hi = min(len(path_xy) - 1, max(lo + 1, int(np.searchsorted(cum, s_max_m, side="left"))))
    a = path_xy[lo:hi]
    b = path_xy[lo + 1 : hi + 1]
    ab = b - a
    len2 = np.einsum("ij,ij->i", ab, ab)
    t = np.where(len2 > 0, np.einsum("ij,ij->i", np.asarray(xy) - a, ab) / np.where(len2 > 0, len2, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    # keep the projection inside the window on its boundary segments
    seg_len = np.sqrt(len2)
    s = cum[lo:hi] + t * seg_len
    s_clip = np.clip(s, s_min_m, s_max_m)
    t = np.clip(
        np.where(seg_len > 0, (s_clip - cum[lo:hi]) / np.where(seg_len > 0, seg_len, 1.0), 0.0), 0.0, 1.0
    )
    pts = a + t[:, None] * ab
    d = np.linalg.norm(pts - np.asarray(xy), axis=1)
    i = int(np.argmin(d))
    return Projection(s_m=float(cum[lo + i] + t[i] * seg_len[i]), point_xy=pts[i], distance_m=float(d[i]))


def point_at(path_xy: np.ndarray, s_m: float, cum: np.ndarray | None = None) -> np.ndarray:
    """(2,) point at arclength ``s_m`` along the polyline (clamped to its ends)."""
    cum = arclength(path_xy) if cum is None else cum
    s = float(np.clip(s_m, 0.0, cum[-1]))
    i = min(len(path_xy) - 2, max(0, int(np.searchsorted(cum, s, side="right")) - 1))
    seg = cum[i + 1] - cum[i]
    t = 0.0 if seg <= 0 else (s - cum[i]) / seg
    return path_xy[i] + t * (path_xy[i + 1] - path_xy[i])


@dataclass(frozen=True)
class NavStep:
    """Result of one :meth:`Navigator.update`.

    Attributes:
        subgoal_xy: (2,) sub-goal in the map frame [m].
        plan: the current global plan.
        progress_m: arclength of the robot's projection on the path [m].
        deviation_m: distance from the robot to the path [m].
        remaining_m: arclength from the projection to the goal [m].
        reached: whether the robot is within ``goal_tolerance_m`` of the goal.
        replanned: why the path was recomputed this step ('' = it was not).
    """

    subgoal_xy: np.ndarray
    plan: Plan
    progress_m: float
    deviation_m: float
    remaining_m: float
    reached: bool
    replanned: str


class Navigator:
    """Global path + sub-goal state for one robot (Algorithm 1's "calculate G, select g_sub").

    Args:
        costmap: inflated static map.
        config / planner_config: parameters.
    """

    def __init__(
        self,
        costmap: Costmap,
        config: SubgoalConfig | None = None,
        planner_config: PlannerConfig | None = None,
    ) -> None:
        self.config = config or SubgoalConfig()
        self.planner_config = planner_config or PlannerConfig()
        self._static = costmap
        self._costmap = costmap
        self._goal: np.ndarray | None = None
        self._plan: Plan | None = None
        self._cum: np.ndarray | None = None
        self._progress = 0.0
        self._pending = ""
        self._planned_ok: np.ndarray | None = None  # per plan cell: traversable when the plan was made
        self._temporary: np.ndarray | None = None  # people points for a requested 'clear' replan

    @property
    def goal_xy(self) -> np.ndarray | None:
        """(2,) current goal [m] or None."""
        return self._goal

    @property
    def plan(self) -> Plan | None:
        """Current plan or None before the first goal."""
        return self._plan

    def set_map(self, costmap: Costmap) -> None:
        """Replace the static costmap; the next :meth:`update` replans."""
        self._static = costmap
        self._costmap = costmap
        if self._goal is not None:
            self._pending = "map_changed"

    def set_goal(self, goal_xy: np.ndarray) -> None:
        """Set a new goal (2,) [m]; the next :meth:`update` plans to it."""
        self._goal = np.asarray(goal_xy, dtype=np.float64).reshape(2).copy()
        self._pending = "new_goal"

    def request_replan(self, people_xy: np.ndarray | None = None, people_radius_m: np.ndarray | None = None,
                       reason: str = "clear") -> None:  # fmt: skip
        """Replan at the next :meth:`update` (the behaviour layer's clear-and-replan); ``people_xy`` (N, 2)
        with radii (N,) [m] are temporary cost for that plan only."""
        if self._goal is None:
            return
        self._pending = reason
        self._temporary = None
        if people_xy is not None and len(people_xy):
            self._temporary = disc_points(np.asarray(people_xy, dtype=np.float64).reshape(-1, 2),
                                          np.asarray(people_radius_m, dtype=np.float64).reshape(-1),
                                          self._static.grid.resolution_m)  # fmt: skip

    def _replan(self, robot_xy: np.ndarray, costmap: Costmap) -> None:
        assert self._goal is not None
        self._plan = plan(costmap, robot_xy, self._goal, self.planner_config)
        self._cum = arclength(self._plan.points_xy)
        self._progress = 0.0
        cells = self._plan.cells
        self._planned_ok = costmap.traversable()[cells[:, 0], cells[:, 1]].copy()

    def _blocked(self, obstacles_xy: np.ndarray | None) -> bool:
        assert self._plan is not None and self._cum is not None and self._planned_ok is not None
        ahead = (self._cum >= self._progress) & (self._cum <= self._progress + self.config.block_horizon_m)
        pts = self._plan.points_xy[ahead]
        cells = self._plan.cells[ahead]
        if len(pts) == 0:
            return False
        # cells that were traversable when planned and are not now (start-escape cells never were)
        now_ok = self._costmap.traversable()[cells[:, 0], cells[:, 1]]
        if (self._planned_ok[ahead] & ~now_ok).any():
            return True
        if obstacles_xy is not None and len(obstacles_xy):
            d = np.linalg.norm(pts[:, None, :] - obstacles_xy[None, :, :], axis=2)
            return bool((d < self._costmap.config.inscribed_radius_m).any())
        return False

    def update(self, robot_xy: np.ndarray, obstacles_xy: np.ndarray | None = None) -> NavStep:
        """Advance along the path and pick the sub-goal for the robot at ``robot_xy`` (2,) [m].

        Args:
            robot_xy: robot position in the map frame [m].
            obstacles_xy: optional (N, 2) map-frame points of obstacles absent from the static map.
        Raises:
            PlanningError: no goal set, or (re)planning failed (see :func:`~mesa_deploy.nav.planner.plan`).
        """
        if self._goal is None:
            raise PlanningError("Navigator.update: no goal set (call set_goal first)")
        robot_xy = np.asarray(robot_xy, dtype=np.float64).reshape(2)
        obs = None if obstacles_xy is None else np.asarray(obstacles_xy, dtype=np.float64).reshape(-1, 2)
        reason = self._pending
        if not reason and self._plan is not None:
            proj = project(
                self._plan.points_xy,
                robot_xy,
                self._progress,
                self._progress + self.config.search_window_m,
                self._cum,
            )
            if proj.distance_m > self.config.replan_deviation_m:
                reason = "deviation"
            else:
                self._progress = max(self._progress, proj.s_m)
                if self._blocked(obs):
                    reason = "blocked"
        if reason:
            costmap = self._static
            if reason == "blocked" and obs is not None and len(obs):
                costmap = inflate(with_obstacles(self._static.grid, obs), self._static.config)
            temporary, self._temporary = self._temporary, None
            self._pending = ""
            if temporary is not None:
                try:
                    people = inflate(with_obstacles(costmap.grid, temporary), costmap.config)
                    self._replan(robot_xy, people)
                    costmap = people
                except PlanningError:  # no way around the people (or they stand on the start/goal)
                    self._replan(robot_xy, costmap)
            else:
                self._replan(robot_xy, costmap)
            self._costmap = costmap
        assert self._plan is not None and self._cum is not None
        proj = project(
            self._plan.points_xy,
            robot_xy,
            self._progress,
            self._progress + self.config.search_window_m,
            self._cum,
        )
        self._progress = max(self._progress, proj.s_m)
        total = float(self._cum[-1])
        remaining = max(0.0, total - self._progress)
        sub = self._subgoal(robot_xy, total)
        reached = bool(np.linalg.norm(robot_xy - self._goal) <= self.config.goal_tolerance_m)
        return NavStep(
            subgoal_xy=sub,
            plan=self._plan,
            progress_m=self._progress,
            deviation_m=proj.distance_m,
            remaining_m=remaining,
            reached=reached,
            replanned=reason,
        )

    def _subgoal(self, robot_xy: np.ndarray, total_m: float) -> np.ndarray:
        """The farthest path point within the look-ahead in clear line of sight (see module doc)."""
        assert self._plan is not None and self._cum is not None and self._goal is not None
        cfg, cm = self.config, self._static
        res = cm.grid.resolution_m
        s_hi = min(self._progress + cfg.lookahead_m, total_m)
        s_lo = min(self._progress + cfg.min_lookahead_m, s_hi)
        n = max(1, math.ceil((s_hi - s_lo) / res) + 1)
        s_cand = np.linspace(s_hi, s_lo, n)
        path = self._plan.points_xy
        cand = np.stack(
            [np.interp(s_cand, self._cum, path[:, 0]), np.interp(s_cand, self._cum, path[:, 1])], axis=1
        )
        if s_hi >= total_m:
            cand[0] = self._goal
        dist = cm.distance_m
        # obstacle distance along the path from the projection up to each candidate (its running minimum)
        in_win = (self._cum >= self._progress - res) & (self._cum <= s_hi + res)
        cells = self._plan.cells[in_win]
        path_d = dist[cells[:, 0], cells[:, 1]] if len(cells) else np.full(1, np.inf)
        path_s = self._cum[in_win] if len(cells) else np.zeros(1)
        run_min = np.minimum.accumulate(path_d)
        idx = np.clip(np.searchsorted(path_s, s_cand, side="right") - 1, 0, len(run_min) - 1)
        d_path = run_min[idx]
        d_robot = _distance_at(cm, robot_xy[None])[0]
        need = np.minimum(cfg.los_clearance_m, d_path) - 0.5 * res
        # samples every quarter cell along each robot → candidate segment; near a robot that has less
        # clearance than needed, the first (need - d_robot) + one cell of the line cannot have it yet
        length = np.linalg.norm(cand - robot_xy, axis=1)
        m = max(2, math.ceil(length.max() / (0.25 * res)) + 1)
        u = np.linspace(0.0, 1.0, m)
        pts = robot_xy[None, None, :] + u[None, :, None] * (cand - robot_xy)[:, None, :]
        d_line = _distance_at(cm, pts.reshape(-1, 2)).reshape(len(cand), m)
        exempt = u[None, :] * length[:, None] < np.maximum(0.0, need - d_robot)[:, None] + res
        ok = ((d_line >= need[:, None]) | exempt).all(axis=1)
        i = int(np.argmax(ok)) if ok.any() else len(cand) - 1
        return np.asarray(cand[i], dtype=np.float64).copy()


def _distance_at(costmap: Costmap, xy: np.ndarray) -> np.ndarray:
    """Obstacle distance [m] of the cells under the (N, 2) points (0 outside the grid)."""
    rc = costmap.grid.world_to_cell(xy)
    ok = costmap.grid.in_bounds(rc)
    out = np.zeros(len(rc))
    out[ok] = costmap.distance_m[rc[ok, 0], rc[ok, 1]]
    return out


def disc_points(centres_xy: np.ndarray, radii_m: np.ndarray, resolution_m: float) -> np.ndarray:
    """(K, 2) points filling the discs (centre, radius) at the grid resolution (people as obstacles)."""
    out = []
    for c, r in zip(centres_xy, radii_m):
        k = math.ceil(max(float(r), 0.0) / resolution_m)
        g = np.arange(-k, k + 1) * resolution_m
        dx, dy = np.meshgrid(g, g)
        keep = dx**2 + dy**2 <= max(float(r), 0.0) ** 2 + 1e-12
        out.append(np.stack([c[0] + dx[keep], c[1] + dy[keep]], axis=1))
    return np.concatenate(out) if out else np.zeros((0, 2))


__all__ = [
    "NavStep",
    "Navigator",
    "Projection",
    "SubgoalConfig",
    "arclength",
    "disc_points",
    "point_at",
    "project",
]
