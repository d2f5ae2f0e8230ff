"""Global planner: Dijkstra on the inflated grid → path in map coordinates (paper §III-C).

Graph
    Nodes are the cells of a :class:`~mesa_deploy.nav.costmap.Costmap` the robot centre may occupy
    (cost < INSCRIBED; unknown cells only with ``allow_unknown``). **8-connected**: the 4 side
    neighbours at ``resolution`` and the 4 diagonal neighbours at ``√2 · resolution``; a diagonal
    step is allowed only when both side cells it passes are traversable (no corner cutting through
    an obstacle's inflation).
Edge weight
    ``step_m · (1 + cost_weight · cost(target) / 252)``: a path in free space costs its length in
    metres, inflated cells cost up to ``1 + cost_weight`` times more, so paths keep off walls the way
    NavFn's ``neutral + factor · cost`` weighting does (its 50 + 0.8·252 ratio ≈ our 1 + 4).
Search
    Single-source Dijkstra (:func:`scipy.sparse.csgraph.dijkstra`, exact shortest paths on
    non-negative weights) from the start cell; the path is read back through the predecessor array.
Start escape
    A robot whose centre is inside an obstacle's inscribed band (cost 253, not lethal) may leave it:
    the inscribed cells connected to the start cell become traversable at the maximum weight.

Errors are :class:`~mesa_deploy.errors.PlanningError` subclasses named like Nav2's planner
exceptions: :class:`StartOutsideMap`, :class:`GoalOutsideMap`, :class:`StartOccupied`,
:class:`GoalOccupied`, :class:`Unreachable`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from ..errors import ConfigError, PlanningError
from .costmap import INSCRIBED_COST, LETHAL_COST, NO_INFO_COST, Costmap


class StartOutsideMap(PlanningError):
    """The start point lies outside the map grid."""


class GoalOutsideMap(PlanningError):
    """The goal point lies outside the map grid."""


class StartOccupied(PlanningError):
    """The start cell is an obstacle or unknown."""


class GoalOccupied(PlanningError):
    """The goal cell is an obstacle, inside an obstacle's inscribed band, or unknown."""


class Unreachable(PlanningError):
    """No traversable path connects start and goal."""


@dataclass(frozen=True)
class PlannerConfig:
    """Dijkstra planner parameters."""

    cost_weight: float = 4.0  # weight of the inflation cost relative to distance (see module doc) [-]
    allow_unknown: bool = False  # whether unknown (-1) cells may be crossed (at the maximum weight)

    def __post_init__(self) -> None:
        if not math.isfinite(self.cost_weight) or self.cost_weight < 0:
            raise ConfigError(
                f"PlannerConfig: field 'cost_weight' must be finite and ≥ 0, got {self.cost_weight!r}"
            )


@dataclass(frozen=True)
class Plan:
    """A global path.

    Attributes:
        points_xy: (K, 2) map-frame waypoints [m]: the exact start, the centres of the intermediate
            cells, the exact goal (K ≥ 2; start and goal in one cell give K = 2).
        cells: (K, 2) int64 ``[row, col]`` of the cells visited (first = start cell, last = goal cell).
        length_m: polyline length of ``points_xy`` [m].
        cost: accumulated Dijkstra edge weight [m-equivalent].
    """

    points_xy: np.ndarray
    cells: np.ndarray
    length_m: float
    cost: float


_OFFSETS = ((0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1))


def _node_weights(costmap: Costmap, config: PlannerConfig, start_rc: tuple[int, int]) -> np.ndarray:
    """(H, W) float multiplier for entering each cell; ``nan`` where not traversable."""
    cost = costmap.cost.astype(np.float64)
    ok = costmap.cost < INSCRIBED_COST
    if config.allow_unknown:
        ok |= costmap.cost == NO_INFO_COST
    if costmap.cost[start_rc] == INSCRIBED_COST:
        labels, _ = ndimage.label(costmap.cost == INSCRIBED_COST)
        ok |= labels == labels[start_rc]
    cost = np.minimum(cost, INSCRIBED_COST)  # unknown / escape cells at the maximum weight
    return np.where(ok, 1.0 + config.cost_weight * cost / (INSCRIBED_COST - 1), np.nan)


def build_graph(weights: np.ndarray, resolution_m: float) -> sparse.csr_matrix:
    """Directed 8-connected grid graph (see module doc) as a sparse (H·W, H·W) matrix.

    Args:
        weights: (H, W) multiplier for entering each cell, ``nan`` = not traversable.
        resolution_m: cell size [m].
    """
    h, w = weights.shape
    ok = np.isfinite(weights)
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, vals = [], [], []
    for dr, dc in _OFFSETS:
        # source cells (r, c) and targets (r+dr, c+dc) both inside the grid
        rs = slice(max(0, -dr), h - max(0, dr))
        cs = slice(max(0, -dc), w - max(0, dc))
        rt = slice(max(0, dr), h - max(0, -dr))
        ct = slice(max(0, dc), w - max(0, -dc))
        valid = ok[rs, cs] & ok[rt, ct]
        step = resolution_m
        if dr and dc:
            step *= math.sqrt(2.0)
            # both side cells (r+dr, c) and (r, c+dc) must be traversable: no corner cutting
            valid &= ok[rt, cs] & ok[rs, ct]
        rows.append(idx[rs, cs][valid])
        cols.append(idx[rt, ct][valid])
        vals.append(step * weights[rt, ct][valid])
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    v = np.concatenate(vals)
    return sparse.csr_matrix((v, (r, c)), shape=(h * w, h * w))


def _cell_of(costmap: Costmap, xy: np.ndarray, what: str, outside: type[PlanningError]) -> tuple[int, int]:
    xy = np.asarray(xy, dtype=np.float64).reshape(2)
    if not np.all(np.isfinite(xy)):
        raise outside(f"{costmap.grid.source}: {what} {xy.tolist()} is not finite")
    rc = costmap.grid.world_to_cell(xy)
    if not costmap.grid.in_bounds(rc):
        raise outside(
            f"{costmap.grid.source}: {what} ({xy[0]:.3f}, {xy[1]:.3f}) m is outside the map "
            f"(cell row {rc[0]}, col {rc[1]}; grid {costmap.grid.shape[0]}x{costmap.grid.shape[1]})"
        )
    return int(rc[0]), int(rc[1])


def plan(
    costmap: Costmap, start_xy: np.ndarray, goal_xy: np.ndarray, config: PlannerConfig | None = None
) -> Plan:
    """Shortest weighted path from ``start_xy`` to ``goal_xy`` (both (2,) map frame [m]).

    Raises:
        StartOutsideMap / GoalOutsideMap: a point outside the grid (or not finite).
        StartOccupied: the start cell is lethal or unknown (and unknown is not allowed).
        GoalOccupied: the goal cell is lethal, inscribed, or unknown (and unknown is not allowed).
        Unreachable: start and goal are in different connected regions.
    """
    config = config or PlannerConfig()
    src = costmap.grid.source
    start_rc = _cell_of(costmap, start_xy, "start", StartOutsideMap)
    goal_rc = _cell_of(costmap, goal_xy, "goal", GoalOutsideMap)
    names = {
        LETHAL_COST: "an obstacle",
        INSCRIBED_COST: "within the inscribed radius of an obstacle",
        NO_INFO_COST: "unknown space",
    }
    sc = int(costmap.cost[start_rc])
    if sc == LETHAL_COST or (sc == NO_INFO_COST and not config.allow_unknown):
        raise StartOccupied(
            f"{src}: start {np.round(start_xy, 3).tolist()} m (cell {start_rc}) is {names[sc]}"
        )
    gc = int(costmap.cost[goal_rc])
    if gc in (LETHAL_COST, INSCRIBED_COST) or (gc == NO_INFO_COST and not config.allow_unknown):
        raise GoalOccupied(
            f"{src}: goal {np.round(goal_xy, 3).tolist()} m (cell {goal_rc}) is {names[gc]} "
            f"(inscribed radius {costmap.config.inscribed_radius_m:.3f} m)"
        )
    weights = _node_weights(costmap, config, start_rc)
    _, w = weights.shape
    graph = build_graph(weights, costmap.grid.resolution_m)
    s = start_rc[0] * w + start_rc[1]
    g = goal_rc[0] * w + goal_rc[1]
    dist, pred = csgraph.dijkstra(graph, directed=True, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        raise Unreachable(
            f"{src}: goal {np.round(goal_xy, 3).tolist()} m is unreachable from start "
            f"{np.round(start_xy, 3).tolist()} m (no traversable 8-connected path)"
        )
    chain = [g]
    while chain[-1] != s:
        chain.append(int(pred[chain[-1]]))
    nodes = np.array(chain[::-1], dtype=np.int64)
    cells = np.stack([nodes // w, nodes % w], axis=1)
    pts = costmap.grid.cell_to_world(cells)
    pts[0] = np.asarray(start_xy, dtype=np.float64)
    if len(pts) == 1:
        pts = np.vstack([pts, pts])
        cells = np.vstack([cells, cells])
    pts[-1] = np.asarray(goal_xy, dtype=np.float64)
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    return Plan(points_xy=pts, cells=cells, length_m=length, cost=float(dist[g]))
