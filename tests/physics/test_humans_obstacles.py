"""Physics-world humans avoid the map's wall boxes with RVO2's obstacle algorithm (convex polygons)."""

from __future__ import annotations

import numpy as np
from physics_helpers import RES, room_map, room_sim

from mesa_deploy.crowd.orca import box_polygons, obstacle_edges
from mesa_deploy.physics.humans import HumanCrowd
from mesa_deploy.physics.scenario import HumansConfig
from mesa_deploy.physics.walls import boxes_to_world, outline_segments
from mesa_deploy.physics.world import PhysicsWorld, wall_boxes


def room_with_block():
    """6 m x 4 m room with a 1 m x 1 m solid block at x in [2.5, 3.5], y in [1.5, 2.5]."""
    occ = room_map()
    k = round(0.2 / RES)
    data = occ.data.copy()
    r0, c0 = k + round(1.5 / RES), k + round(2.5 / RES)
    data[r0 : r0 + round(1.0 / RES), c0 : c0 + round(1.0 / RES)] = 100
    return type(occ)(data, occ.resolution_m, occ.origin_xy_yaw, occ.source)


def box_distance(p: np.ndarray, centres: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Distance from points (P, 2) to axis-aligned boxes (K, 2) -> (P, K); 0 inside."""
    d = np.maximum(np.abs(p[:, None, :] - centres[None]) - half[None], 0.0)
    return np.hypot(d[..., 0], d[..., 1])


def crowd_in_room_with_block():
    """(map, its wall boxes in cells, the boxes in the world (centres, half extents, yaw), a one-human crowd)."""
    occ = room_with_block()
    _, built = wall_boxes(occ)
    world_boxes = boxes_to_world(occ, built)
    crowd = HumanCrowd(
        HumansConfig(max_humans=1),
        occ,
        outline_segments(occ),
        np.random.default_rng(0),
        wall_boxes=world_boxes,
    )
    return occ, built, world_boxes, crowd


def test_wall_boxes_become_counter_clockwise_convex_polygons() -> None:
    _occ, built, (centres, half, yaw), crowd = crowd_in_room_with_block()
    edges = crowd.obstacles
    assert edges.shape == (4 * len(built), 12)
    np.testing.assert_array_equal(edges, obstacle_edges(box_polygons(centres, half, yaw)))
    # the box's inside is on the left of each edge (RVO2's counter-clockwise order); all corners convex
    mid = np.repeat(centres, 4, axis=0)
    e, q = edges[:, 2:4] - edges[:, 0:2], mid - edges[:, 0:2]
    assert (e[:, 0] * q[:, 1] - e[:, 1] * q[:, 0] > 0).all()
    assert (edges[:, 10:] == 1.0).all()


def test_a_human_walks_around_the_block_without_touching_it() -> None:
    """Routed past the block over a waypoint beside it, so the straight legs cut both of the block's
    upper corners: the human rounds them on ORCA alone, never closer than its radius to any wall
    box, no push-out. (Walking straight at a flat face, ORCA only brakes, as in RVO2.)"""
    _occ, _built, (centres, half, _yaw), crowd = crowd_in_room_with_block()
    start, via, goal = np.array([1.0, 2.1]), np.array([3.0, 2.8]), np.array([5.0, 2.1])
    crowd.active[0] = True
    crowd.pos[0] = crowd.next_pos[0] = start
    crowd.radius[0], crowd.speed[0] = 0.25, 0.8
    crowd.routes[0] = np.array([start, via, goal])
    crowd.route_idx[0], crowd.route_last[0] = 1, 2
    crowd.targets[0] = via
    path = [start]
    far = np.array([100.0, 100.0])
    for k in range(200):
        crowd.step(0.1 * k, 0.1, far, np.zeros(2), 0.1)
        if not crowd.active[0]:
            break
        path.append(crowd.next_pos[0].copy())
    path = np.array(path)
    assert not crowd.active[0] and np.linalg.norm(path[-1] - goal) < 0.5  # arrived (waypoint tolerance)
    assert box_distance(path, centres, half).min() >= 0.25 - 1e-9
    assert crowd.wall_pushes == 0
    # the corners were in the way: the path bends away from the straight legs
    assert box_distance(path, centres, half).min() < 0.35


def test_the_physics_world_gives_its_humans_the_wall_boxes(room) -> None:
    with PhysicsWorld(room_sim(), room) as world:
        world.reset(seed=0)
        assert world.crowd.obstacles.shape == (4 * len(world.solid_boxes), 12)
