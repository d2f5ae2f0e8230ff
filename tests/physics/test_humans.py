"""Simulated humans avoid the robot with its real extent and take the avoidance on themselves."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.physics.humans import HumanCrowd
from mesa_deploy.physics.robot import BURGER
from mesa_deploy.physics.scenario import HumansConfig


def closest_gap(
    responsibility: float,
    start: tuple[float, float],
    goal: tuple[float, float],
    seen_radius: float = BURGER.radius_m,
    visible: bool = True,
    robot_vel: tuple[float, float] = (0.0, 0.0),
) -> float:
    """One human walks from ``start`` to ``goal`` past a robot that starts at the origin and drives at
    ``robot_vel`` without reacting; the humans see it as a disc of ``seen_radius``. Returns the smallest gap
    between the human's disc and the robot's true bounding circle [m]."""
    cfg = HumansConfig(max_humans=1, robot_visible=visible, robot_responsibility=responsibility)
    grid = OccupancyMap(
        data=np.zeros((200, 200), np.int8), resolution_m=0.05, origin_xy_yaw=(-5.0, -5.0, 0.0), source="open"
    )
    crowd = HumanCrowd(cfg, grid, np.zeros((0, 4)), np.random.default_rng(0))
    crowd.active[0] = True
    crowd.pos[0] = crowd.next_pos[0] = start
    crowd.radius[0], crowd.speed[0] = 0.25, 0.8
    crowd.routes[0] = np.array([start, goal], dtype=np.float64)
    crowd.route_idx[0] = crowd.route_last[0] = 1
    crowd.targets[0] = goal
    gap, v = np.inf, np.asarray(robot_vel, dtype=np.float64)
    for k in range(120):
        crowd.step(0.1 * k, 0.1, v * 0.1 * k, v, seen_radius)
        if not crowd.active[0]:
            break
        for f in np.linspace(0, 1, 5):  # along the step, not only at its ends
            robot = v * 0.1 * (k + f)
            gap = min(gap, float(np.linalg.norm(crowd.positions_at(f)[0] - robot)) - 0.25 - BURGER.radius_m)
    return gap


def test_the_robot_is_seen_with_its_bounding_circle():
    # the URDF's collision box (0.140 m square centred 0.032 m behind base_footprint): rear corners
    assert BURGER.radius_m == pytest.approx(math.hypot(0.032 + 0.070, 0.070), abs=1e-3)


@pytest.mark.parametrize("start", [(-3.0, 0.05), (-3.0, -0.15), (0.1, 3.0)])
def test_a_human_walking_at_a_standing_robot_keeps_clear_of_its_real_extent(start):
    goal = (-start[0], -start[1]) if start[0] != 0.1 else (0.1, -3.0)
    gap = closest_gap(1.0, start, goal)
    assert gap > 0.0
    # seen as Nav2's 0.105 m disc, the human passes ~2 cm closer: into the box's rear corners
    assert closest_gap(1.0, start, goal, seen_radius=0.105) < gap - 0.015


def group_gap(responsibility: float, seen_radius: float = BURGER.radius_m) -> float:
    """Three humans abreast walk down a 2 m corridor at a robot driving at them at 0.22 m/s without reacting;
    the smallest gap between a human and the robot's true bounding circle [m] (deterministic: no spawns)."""
    cfg = HumansConfig(max_humans=3, robot_visible=True, robot_responsibility=responsibility)
    grid = OccupancyMap(
        data=np.zeros((200, 200), np.int8), resolution_m=0.05, origin_xy_yaw=(-5.0, -5.0, 0.0), source="open"
    )
    walls = np.array([[-5.0, 1.0, 5.0, 1.0], [-5.0, -1.0, 5.0, -1.0]])
    crowd = HumanCrowd(cfg, grid, walls, np.random.default_rng(0))
    for i, y in enumerate(np.linspace(-0.65, 0.65, 3)):
        crowd.active[i] = True
        crowd.pos[i] = crowd.next_pos[i] = (-3.0 - 0.3 * i, y)
        crowd.radius[i], crowd.speed[i] = 0.25, 0.8
        crowd.routes[i] = np.array([[-3.0, y], [3.0, y]])
        crowd.route_idx[i] = crowd.route_last[i] = 1
        crowd.targets[i] = (3.0, y)
    v, gap = np.array([-0.22, 0.0]), np.inf
    for k in range(150):
        crowd.step(0.1 * k, 0.1, v * 0.1 * k, v, seen_radius)
        for f in np.linspace(0, 1, 5):
            p = crowd.positions_at(f)[crowd.active]
            if len(p):
                gap = min(
                    gap, float((np.linalg.norm(p - v * 0.1 * (k + f), axis=1) - 0.25 - BURGER.radius_m).min())
                )
    return gap


def test_humans_take_the_avoidance_of_a_robot_that_does_not_reciprocate():
    # measured: full responsibility +4 mm, ORCA's reciprocal half -4 mm (contact), the 0.105 m disc -12 mm
    assert group_gap(1.0) > 0.0
    assert group_gap(0.5) < 0.0  # the robot's half of the avoidance is left undone
    assert group_gap(1.0, seen_radius=0.105) < 0.0  # its rear corners are not seen


def test_an_unseen_robot_is_walked_into():
    assert closest_gap(1.0, (-3.0, 0.05), (3.0, -0.05), visible=False) < 0.0


def test_responsibility_is_validated():
    with pytest.raises(ValueError, match="robot_responsibility"):
        HumansConfig(robot_responsibility=0.0)
    assert replace(HumansConfig(), robot_responsibility=0.5).robot_responsibility == 0.5
