"""Sub-goal line of sight on a map with a door and a corner; no replan-every-step with the start in the
inscribed band; clear-and-replan with people as temporary cost."""

from __future__ import annotations

import numpy as np
import pytest

from mesa_deploy.errors import ConfigError
from mesa_deploy.nav.costmap import InflationConfig, inflate
from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.nav.subgoal import Navigator, SubgoalConfig, disc_points

RES = 0.05


def door_map() -> OccupancyMap:
    """5 m x 5 m room split at y = 2 m by a wall with a 0.8 m door at x ∈ [3.0, 3.8]."""
    data = np.zeros((100, 100), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    data[40, :] = 100  # wall at y = 2.0..2.05
    data[40, 60:76] = 0  # door: x = 3.0 .. 3.8
    return OccupancyMap(data=data, resolution_m=RES)


def line_clearance(cm, a, b) -> float:
    u = np.linspace(0.0, 1.0, 400)
    pts = a[None] + u[:, None] * (b - a)[None]
    rc = cm.grid.world_to_cell(pts)
    return float(cm.distance_m[rc[:, 0], rc[:, 1]].min())


def test_subgoal_never_cuts_the_door_jamb_along_the_whole_route():
    cm = inflate(door_map())
    nav = Navigator(cm, SubgoalConfig(lookahead_m=1.5))
    nav.set_goal(np.array([1.0, 3.5]))  # behind the wall: through the door, then back west
    robot = np.array([1.0, 1.0])
    step = nav.update(robot)
    path = step.plan.points_xy
    worst, closest, reached = np.inf, np.inf, False
    for _ in range(400):  # the robot drives straight at its sub-goal, 5 cm per step
        step = nav.update(robot)
        if step.reached:
            reached = True
            break
        worst = min(worst, line_clearance(cm, robot, step.subgoal_xy))
        rc = cm.grid.world_to_cell(robot)
        closest = min(closest, float(cm.distance_m[rc[0], rc[1]]))
        d = step.subgoal_xy - robot
        robot = robot + 0.05 * d / max(np.linalg.norm(d), 1e-9)
        assert step.replanned in ("", "deviation")
    assert reached
    rc = cm.grid.world_to_cell(path)
    path_min = float(cm.distance_m[rc[:, 0], rc[:, 1]].min())
    # the line to the sub-goal keeps min(0.25 m, the path's own clearance) from every wall, to one cell
    # (obstacle distances are per cell centre)
    assert worst >= min(0.25, path_min) - RES - 1e-9
    assert closest >= min(0.25, path_min) - RES - 1e-9
    assert worst > cm.config.inscribed_radius_m


def test_plain_lookahead_would_cut_the_corner_but_the_los_subgoal_does_not():
    from mesa_deploy.nav.subgoal import point_at

    cm = inflate(door_map(), InflationConfig(inflation_radius_m=0.55))  # a path that turns close to the jamb
    nav = Navigator(cm, SubgoalConfig(lookahead_m=1.5))
    nav.set_goal(np.array([1.0, 3.5]))
    path = nav.update(np.array([1.0, 1.0])).plan.points_xy
    cuts = 0
    for robot in path[(path[:, 1] > 1.2) & (path[:, 1] < 2.0)]:  # on the path, before the door
        nav = Navigator(cm, SubgoalConfig(lookahead_m=1.5))
        nav.set_goal(np.array([1.0, 3.5]))
        step = nav.update(robot)
        naive = point_at(step.plan.points_xy, step.progress_m + 1.5)
        cuts += (
            line_clearance(cm, robot, naive) < 0.16
        )  # the straight line to the 1.5 m point grazes the jamb
        assert line_clearance(cm, robot, step.subgoal_xy) >= 0.2
        assert np.linalg.norm(step.subgoal_xy - robot) >= 0.3  # still a useful distance ahead
    assert cuts >= 3


def test_start_in_the_inscribed_band_does_not_replan_every_step():
    data = np.zeros((40, 200), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    cm = inflate(OccupancyMap(data=data, resolution_m=RES))
    nav = Navigator(cm, SubgoalConfig(lookahead_m=1.0))
    nav.set_goal(np.array([9.0, 1.0]))
    start = np.array([1.0, 0.15])  # 0.125 m from the wall centre line: inside r_in = 0.155 m
    rc = cm.grid.world_to_cell(start)
    assert cm.cost[rc[0], rc[1]] == 253
    assert nav.update(start).replanned == "new_goal"
    reasons = [nav.update(start + np.array([0.02 * k, 0.005 * k])).replanned for k in range(1, 30)]
    assert reasons == [""] * 29
    assert nav.update(start + np.array([0.6, 0.15])).progress_m > 0.5  # progress is kept, not reset


def test_clear_replan_routes_around_people_and_falls_back_when_they_block():
    data = np.zeros((40, 200), np.int8)  # 2 m wide corridor
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    cm = inflate(OccupancyMap(data=data, resolution_m=RES), InflationConfig())
    nav = Navigator(cm, SubgoalConfig())
    nav.set_goal(np.array([9.0, 1.0]))
    nav.update(np.array([1.0, 1.0]))
    person = np.array([[3.0, 1.0]])
    nav.request_replan(person, np.array([0.3]))
    step = nav.update(np.array([1.0, 1.0]))
    assert step.replanned == "clear"
    gap = np.linalg.norm(step.plan.points_xy - person, axis=1).min()
    assert gap >= 0.3 + cm.config.inscribed_radius_m - RES
    # a wall of people across the corridor: no way around → the static plan, no error
    wall = np.array([[5.0, y] for y in np.arange(0.1, 2.0, 0.3)])
    nav.request_replan(wall, np.full(len(wall), 0.3))
    step = nav.update(np.array([1.0, 1.0]))
    assert step.replanned == "clear" and abs(step.plan.points_xy[:, 1] - 1.0).max() < 0.3


def test_disc_points_and_config_checks():
    pts = disc_points(np.array([[0.0, 0.0]]), np.array([0.1]), 0.05)
    assert len(pts) == 13 and np.hypot(*pts.T).max() <= 0.1 + 1e-9
    with pytest.raises(ConfigError, match="min_lookahead_m"):
        SubgoalConfig(lookahead_m=0.2, min_lookahead_m=0.3)


def test_unknown_cells_inflate_like_walls():
    from mesa_deploy.nav.costmap import INSCRIBED_COST, NO_INFO_COST

    data = np.zeros((40, 40), np.int8)
    data[18:22, 18:22] = -1  # an unknown blob (a SLAM map's unseen shelf) in free space
    m = OccupancyMap(data=data, resolution_m=RES)
    cm = inflate(m)
    assert cm.cost[20, 20] == NO_INFO_COST and cm.cost[20, 23] == INSCRIBED_COST
    assert cm.distance_m[20, 25] == pytest.approx(4 * RES)
    plain = inflate(m, InflationConfig(unknown_is_obstacle=False))
    assert plain.cost[20, 23] == 0 and np.isinf(plain.distance_m).all()
