"""Inflated cost grid for the global planner (Nav2 inflation-layer semantics, own implementation).

Cost values follow the Nav2 ``nav2_costmap_2d`` convention:

==========  =====  =====================================================================
name        value  meaning
==========  =====  =====================================================================
FREE        0      farther than ``inflation_radius_m`` from every obstacle
(decay)     1-252  ``252 · exp(-k · (d - r_in))`` for ``r_in < d ≤ inflation_radius_m``
INSCRIBED   253    ``0 < d ≤ r_in``: the robot centre here would touch an obstacle
LETHAL      254    an occupied cell (``d = 0``)
NO_INFO     255    an unknown cell (map value -1)
==========  =====  =====================================================================

``d`` is the Euclidean distance [m] between cell centres and the nearest occupied cell centre
(exact, :func:`scipy.ndimage.distance_transform_edt`), ``r_in = robot_radius_m + margin_m`` is the
inscribed radius and ``k = cost_scaling_factor`` [1/m]. The decay formula is the one documented for
Nav2's inflation layer (``exp(-cost_scaling_factor · (distance - inscribed_radius)) · (INSCRIBED - 1)``).
Unknown cells are marked NO_INFO and, with ``unknown_is_obstacle`` (default), are obstacle sources for the
distance and the inflation too: in a SLAM-made map an unknown region inside the mapped area is a
shelf, a pillar or unseen space, and the simulated world builds walls from it, so paths and the
sub-goal's line of sight keep their clearance from it as from a wall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..errors import ConfigError
from .map_file import OCCUPIED_MIN, OccupancyMap

FREE_COST = 0
INSCRIBED_COST = 253
LETHAL_COST = 254
NO_INFO_COST = 255


@dataclass(frozen=True)
class InflationConfig:
    """Inflation parameters (defaults sized for a TurtleBot3 burger)."""

    robot_radius_m: float = 0.105  # Nav2 TurtleBot3 burger robot_radius [m]
    margin_m: float = 0.05  # extra clearance added to the robot radius → inscribed radius [m]
    inflation_radius_m: float = 1.0  # cells farther than this from obstacles cost 0 (Nav2 TB3 params) [m]
    cost_scaling_factor: float = 3.0  # exponential decay rate k [1/m] (Nav2 TurtleBot3 params)
    occupied_threshold: int = OCCUPIED_MIN  # map values ≥ this are obstacles
    unknown_is_obstacle: bool = True  # unknown cells (-1) inflate like obstacles (see module doc)

    def __post_init__(self) -> None:
        for name in ("robot_radius_m", "margin_m", "inflation_radius_m", "cost_scaling_factor"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise ConfigError(f"InflationConfig: field '{name}' must be finite and ≥ 0, got {v!r}")
        if self.inflation_radius_m < self.inscribed_radius_m:
            raise ConfigError(
                f"InflationConfig: field 'inflation_radius_m' = {self.inflation_radius_m} must be ≥ "
                f"robot_radius_m + margin_m = {self.inscribed_radius_m}"
            )
        if not 1 <= self.occupied_threshold <= 100:
            raise ConfigError(
                f"InflationConfig: field 'occupied_threshold' must be in [1, 100], got {self.occupied_threshold}"
            )

    @property
    def inscribed_radius_m(self) -> float:
        """Robot radius + margin [m]: closer than this to an obstacle is a collision."""
        return self.robot_radius_m + self.margin_m


@dataclass(frozen=True)
class Costmap:
    """Inflated costs on the grid of ``grid`` (same shape, rows/cols, origin, resolution).

    Attributes:
        grid: the source :class:`OccupancyMap` (geometry helpers ``world_to_cell``/``cell_to_world``).
        cost: (H, W) uint8 costs, see the module table.
        distance_m: (H, W) float64 distance of each cell centre to the nearest obstacle cell [m]
            (``inf`` when the map has no obstacle).
        config: the inflation config used.
    """

    grid: OccupancyMap
    cost: np.ndarray
    distance_m: np.ndarray
    config: InflationConfig

    def traversable(self) -> np.ndarray:
        """(H, W) bool: cells the robot centre may occupy (cost < INSCRIBED, known)."""
        return self.cost < INSCRIBED_COST


def inflation_cost(distance_m: np.ndarray, config: InflationConfig) -> np.ndarray:
    """Nav2-style cost for a distance to the nearest obstacle (any shape) → uint8 same shape.

    ``0 → LETHAL``, ``(0, r_in] → INSCRIBED``, ``(r_in, R] → 252·exp(-k (d - r_in))`` (floored to an
    integer as Nav2 does with its ``unsigned char`` cast), ``> R → FREE``.
    """
    d = np.asarray(distance_m, dtype=np.float64)
    r_in = config.inscribed_radius_m
    decay = (INSCRIBED_COST - 1) * np.exp(-config.cost_scaling_factor * (d - r_in))
    cost = np.where(d > config.inflation_radius_m, 0.0, np.floor(decay))
    cost = np.where(d <= r_in, INSCRIBED_COST, cost)
    cost = np.where(d <= 0.0, LETHAL_COST, cost)
    return cost.astype(np.uint8)


def inflate(grid: OccupancyMap, config: InflationConfig | None = None) -> Costmap:
    """Inflate the obstacles of ``grid`` into a :class:`Costmap`.

    Args:
        grid: occupancy map; cells ≥ ``config.occupied_threshold`` are obstacles, -1 is unknown.
        config: inflation parameters (defaults: :class:`InflationConfig`).
    Returns:
        Costmap with (H, W) uint8 costs and float64 obstacle distances [m].
    """
    config = config or InflationConfig()
    occupied = grid.data >= config.occupied_threshold
    sources = occupied | (grid.data < 0) if config.unknown_is_obstacle else occupied
    if sources.any():
        # EDT measures distance to the nearest zero, so obstacles are the zeros.
        distance = ndimage.distance_transform_edt(~sources) * grid.resolution_m
    else:
        distance = np.full(grid.shape, np.inf)
    cost = inflation_cost(distance, config)
    cost[(grid.data < 0) & ~occupied] = NO_INFO_COST
    cost.setflags(write=False)
    distance.setflags(write=False)
    return Costmap(grid=grid, cost=cost, distance_m=distance, config=config)


def with_obstacles(grid: OccupancyMap, obstacles_xy: np.ndarray) -> OccupancyMap:
    """Copy of ``grid`` with the cells under the (N, 2) map-frame points [m] set to occupied (100).

    Points outside the grid are ignored. Used to replan around obstacles seen by the LiDAR but absent
    from the static map.
    """
    pts = np.asarray(obstacles_xy, dtype=np.float64).reshape(-1, 2)
    data = np.array(grid.data, copy=True)
    if len(pts):
        rc = grid.world_to_cell(pts)
        ok = grid.in_bounds(rc)
        data[rc[ok, 0], rc[ok, 1]] = 100
    return OccupancyMap(
        data=data, resolution_m=grid.resolution_m, origin_xy_yaw=grid.origin_xy_yaw, source=grid.source
    )
