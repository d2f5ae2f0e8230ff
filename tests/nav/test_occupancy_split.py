"""Every consumer of a map agrees which cell values are obstacles (one split: ``map_file.OCCUPIED_MIN``).

A percentage grid (raw mode, a SLAM node's OccupancyGrid) holds values between 0 and 100; the physics world,
the humans' spawn check, the costmap, the pose checks and the visibility rule must draw the same walls.
"""

from __future__ import annotations

import numpy as np

from mesa_deploy.nav.costmap import LETHAL_COST, inflate
from mesa_deploy.nav.map_file import OCCUPIED_MIN, OccupancyMap
from mesa_deploy.nav.pose_input import check_pose_input
from mesa_deploy.nav.visibility import solid_cells
from mesa_deploy.physics.walls import blocked_cells, merge_cells, rasterize_boxes

VALUES = (0, 1, 40, 50, OCCUPIED_MIN - 1, OCCUPIED_MIN, 80, 99, 100)


def _grid() -> OccupancyMap:
    data = np.zeros((3, 2 * len(VALUES) + 1), dtype=np.int8)
    for i, v in enumerate(VALUES):
        data[1, 2 * i + 1] = v  # isolated cells of each value, free cells between them
    return OccupancyMap(data, 1.0, (0.0, 0.0, 0.0))


def test_all_consumers_split_cell_values_at_the_same_threshold() -> None:
    grid = _grid()
    expect = grid.data >= OCCUPIED_MIN
    assert expect.sum() == sum(v >= OCCUPIED_MIN for v in VALUES)
    np.testing.assert_array_equal(grid.occupied(), expect)
    np.testing.assert_array_equal(grid.solid(), expect)
    np.testing.assert_array_equal(blocked_cells(grid), expect)
    np.testing.assert_array_equal(rasterize_boxes(merge_cells(blocked_cells(grid)), grid.shape), expect)
    np.testing.assert_array_equal(solid_cells(grid), expect)
    np.testing.assert_array_equal(inflate(grid).cost >= LETHAL_COST, expect)
    for i, v in enumerate(VALUES):
        x, y = 2 * i + 1.5, 1.5  # the centre of the cell holding v
        refused = check_pose_input("goal_pose", 0, "map", x, y, 0.0, newest_ns=None, grid=grid)
        assert bool(refused) == (v >= OCCUPIED_MIN), (v, refused)
