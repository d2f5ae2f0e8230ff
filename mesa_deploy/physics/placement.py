"""Where a disc may stand on a map: clearance, reachability, shortest paths (pure numpy/scipy).

The free space of the simulated world is the complement of :func:`~.walls.blocked_cells` (occupied
and unknown cells; outside the grid is blocked too). For a robot of footprint radius ``R``:

- a point is *free* when it lies on the grid, in a passable cell, and its clearance (distance to the
  nearest blocked cell's square) is at least ``R``;
- the *inflated* grid keeps the cells whose centre has clearance ≥ ``R - 0.75 · resolution`` (a
  cell's tolerance: a free point's own cell always passes, its centre being within ``0.71 ·
  resolution`` of the point), as Nav2's inflation layer marks the inscribed radius lethal;
- a goal is *reachable* when its cell lies in the start cell's 8-connected component of the
  inflated grid; :func:`shortest_path_length` is the 8-connected Dijkstra path length there
  (Nav2's NavFn is Dijkstra on such a grid), a floor for any path the robot can drive.

:func:`check_scenario` applies these rules to a scenario's start, goal and human flows and raises a
:class:`~mesa_deploy.errors.ConfigError` naming the file, the field and the value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from ..errors import ConfigError
from ..nav.map_file import UNKNOWN, OccupancyMap
from .walls import blocked_cells

CELL_TOLERANCE = 0.75  # inflated grid: clearance ≥ R - CELL_TOLERANCE · resolution at the cell centre [cells]


@dataclass(frozen=True)
class FreeSpace:
    """Clearance field of a map (build once with :meth:`of`, query many points)."""

    occ_map: OccupancyMap
    blocked: np.ndarray  # (H, W) bool, :func:`~.walls.blocked_cells`
    nearest: np.ndarray  # (2, H, W) int: [row, col] of the nearest blocked cell (the padded frame included)
    clearance_m: np.ndarray  # (H, W) distance from each cell centre to the nearest blocked square [m]

    @classmethod
    def of(cls, occ_map: OccupancyMap) -> FreeSpace:
        blocked = blocked_cells(occ_map)
        padded = np.pad(blocked, 1, constant_values=True)  # outside the grid is blocked
        _, idx = ndimage.distance_transform_edt(~padded, return_indices=True)
        nearest = idx[:, 1:-1, 1:-1] - 1
        h, w = blocked.shape
        rows, cols = np.mgrid[0:h, 0:w]
        # centre-to-square distance: the offset to the blocked cell's centre minus half a cell per axis
        dr = np.maximum(np.abs(nearest[0] - rows) - 0.5, 0.0)
        dc = np.maximum(np.abs(nearest[1] - cols) - 0.5, 0.0)
        clearance = np.hypot(dr, dc) * occ_map.resolution_m
        clearance[blocked] = 0.0
        return cls(occ_map, blocked, nearest, clearance)

    def point_clearance(self, xy: Any) -> float:
        """Distance [m] from a map-frame point to the nearest blocked cell (0 in one, off the grid: 0)."""
        m = self.occ_map
        rc = m.world_to_cell(np.asarray(xy, dtype=np.float64))
        if not bool(m.in_bounds(rc)) or self.blocked[rc[0], rc[1]]:
            return 0.0
        nr, nc = self.nearest[:, rc[0], rc[1]]
        g = m._to_grid_frame(np.asarray(xy, dtype=np.float64)) / m.resolution_m  # (col, row) in cells
        dx = max(nc - g[0], 0.0, g[0] - (nc + 1))
        dy = max(nr - g[1], 0.0, g[1] - (nr + 1))
        return float(math.hypot(dx, dy) * m.resolution_m)

    def inflated(self, radius_m: float) -> np.ndarray:
        """(H, W) bool: cells a disc of ``radius_m`` may be centred in (see module doc)."""
        return self.clearance_m >= radius_m - CELL_TOLERANCE * self.occ_map.resolution_m

    def where(self, xy: Any) -> str | None:
        """Why a point is not passable: ``"off the map"``, ``"in an occupied cell"``, ``"in unknown space"``
        (None when it lies in a passable cell)."""
        m = self.occ_map
        rc = m.world_to_cell(np.asarray(xy, dtype=np.float64))
        if not bool(m.in_bounds(rc)):
            return "off the map"
        if m.data[rc[0], rc[1]] == UNKNOWN:
            return "in unknown space"
        if self.blocked[rc[0], rc[1]]:
            return "in an occupied cell"
        return None


def _map_extent(m: OccupancyMap) -> str:
    corners = m.cell_to_world(np.array([[0, 0], [m.shape[0] - 1, m.shape[1] - 1]]))
    r = m.resolution_m / 2
    return (f"x {corners[:, 0].min() - r:.2f}..{corners[:, 0].max() + r:.2f}, "
            f"y {corners[:, 1].min() - r:.2f}..{corners[:, 1].max() + r:.2f} m")  # fmt: skip


def check_pose(space: FreeSpace, xy: Any, radius_m: float, where: str) -> None:
    """Raise ConfigError (message starting with ``where``) unless ``xy`` is a free point for ``radius_m``."""
    vals = [float(v) for v in xy]
    if not all(math.isfinite(v) for v in vals):
        raise ConfigError(f"{where} must be finite numbers, got {vals}")
    why = space.where(vals[:2])
    if why is not None:
        extra = f" (the map covers {_map_extent(space.occ_map)})" if why == "off the map" else ""
        raise ConfigError(f"{where} is {why} of map {space.occ_map.source}{extra}")
    gap = space.point_clearance(vals[:2])
    if gap < radius_m:
        raise ConfigError(
            f"{where} is {gap:.3f} m from a wall or unknown cell of map {space.occ_map.source}, "
            f"within the robot's footprint radius {radius_m:.3f} m"
        )


def reachable(space: FreeSpace, start_xy: Any, goal_xy: Any, radius_m: float) -> bool:
    """Whether the goal's cell lies in the start cell's 8-connected component of the inflated grid."""
    m = space.occ_map
    ok = space.inflated(radius_m)
    s = m.world_to_cell(np.asarray(start_xy[:2], dtype=np.float64))
    g = m.world_to_cell(np.asarray(goal_xy[:2], dtype=np.float64))
    if not (bool(m.in_bounds(s)) and bool(m.in_bounds(g)) and ok[s[0], s[1]] and ok[g[0], g[1]]):
        return False
    labels, _ = ndimage.label(ok, structure=np.ones((3, 3), dtype=bool))
    return bool(labels[s[0], s[1]] == labels[g[0], g[1]])


def shortest_path_length(space: FreeSpace, start_xy: Any, goal_xy: Any, radius_m: float) -> float:
    """8-connected Dijkstra path length [m] from the start's cell to the goal's cell on the inflated grid,
    plus the start's and goal's offsets from their cell centres; ``inf`` when unreachable."""
    m = space.occ_map
    ok = space.inflated(radius_m)
    s = m.world_to_cell(np.asarray(start_xy[:2], dtype=np.float64))
    g = m.world_to_cell(np.asarray(goal_xy[:2], dtype=np.float64))
    if not (bool(m.in_bounds(s)) and bool(m.in_bounds(g)) and ok[s[0], s[1]] and ok[g[0], g[1]]):
        return math.inf
    h, w = ok.shape
    index = np.full((h, w), -1, dtype=np.int64)
    cells = np.argwhere(ok)
    index[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
    rows, cols, weights = [], [], []
    res = m.resolution_m
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r, c = cells[:, 0], cells[:, 1]
        r2, c2 = r + dr, c + dc
        inside = (r2 < h) & (c2 >= 0) & (c2 < w)
        r, c, r2, c2 = r[inside], c[inside], r2[inside], c2[inside]
        good = ok[r2, c2]
        rows.append(index[r[good], c[good]])
        cols.append(index[r2[good], c2[good]])
        weights.append(np.full(int(good.sum()), res * math.hypot(dr, dc)))
    i, j, wts = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
    graph = sparse.csr_matrix((wts, (i, j)), shape=(len(cells), len(cells)))
    src, dst = int(index[s[0], s[1]]), int(index[g[0], g[1]])
    dist = csgraph.dijkstra(graph, directed=False, indices=src)[dst]
    if not math.isfinite(dist):
        return math.inf
    centres = m.cell_to_world(np.array([s, g]))
    off = np.hypot(*(np.asarray(start_xy[:2], float) - centres[0])) + np.hypot(
        *(np.asarray(goal_xy[:2], float) - centres[1])
    )
    return float(dist + off)


def _rect_cells(m: OccupancyMap, rect: tuple[float, float, float, float]) -> np.ndarray:
    """(H, W) bool: cells whose centre lies inside the map-frame rectangle."""
    h, w = m.shape
    rc = np.stack(np.mgrid[0:h, 0:w], axis=-1)
    xy = m.cell_to_world(rc)
    x0, y0, x1, y1 = rect
    return (xy[..., 0] >= x0) & (xy[..., 0] <= x1) & (xy[..., 1] >= y0) & (xy[..., 1] <= y1)


def check_scenario(sim: Any, occ_map: OccupancyMap, robot_radius_m: float) -> FreeSpace:
    """Validate a :class:`~.scenario.SimConfig`'s start, goal and human flows against its map.

    Start and goal: finite, on the map, in a passable cell, at least ``robot_radius_m`` from any
    blocked cell, and the goal reachable from the start on the inflated grid. Human flows: every
    ``spawn`` and ``goal`` rectangle holds a cell where its smallest human fits, every waypoint lies in
    a passable cell.

    Raises:
        ConfigError: naming the scenario file, the field and the value.
    """
    src = sim.source
    space = FreeSpace.of(occ_map)
    start, goal = tuple(sim.robot.start), tuple(sim.robot.goal)
    check_pose(space, start, robot_radius_m, f"{src}: field 'robot.start' = {list(start)}")
    check_pose(space, goal, robot_radius_m, f"{src}: field 'robot.goal' = {list(goal)}")
    if not reachable(space, start, goal, robot_radius_m):
        raise ConfigError(
            f"{src}: field 'robot.goal' = {list(goal)} is unreachable from robot.start = {list(start)} on map "
            f"{occ_map.source} for a robot of footprint radius {robot_radius_m:.3f} m (no free passage)"
        )
    for k, flow in enumerate(sim.humans.flows):
        for name in ("spawn", "goal"):
            rect = getattr(flow, name)
            fits = _rect_cells(occ_map, rect) & (space.clearance_m >= flow.radius_m[0])
            if not fits.any():
                raise ConfigError(
                    f"{src}: field 'humans.flows[{k}].{name}' = {list(rect)} (flow {flow.name!r}) holds no free "
                    f"cell of map {occ_map.source} where a human of radius {flow.radius_m[0]} m fits "
                    f"(the map covers {_map_extent(occ_map)})"
                )
        for j, wp in enumerate(flow.waypoints):
            vals = [float(v) for v in wp]
            why = "not finite" if not all(math.isfinite(v) for v in vals) else space.where(vals)
            if why is not None:
                raise ConfigError(
                    f"{src}: field 'humans.flows[{k}].waypoints[{j}]' = {vals} (flow {flow.name!r}) is {why} "
                    f"of map {occ_map.source}"
                )
    return space
