"""Helpers for physics tests: a synthetic walled room and scenario builders."""

from __future__ import annotations

import dataclasses

import numpy as np

from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.physics.scenario import FlowConfig, HumansConfig, PhysicsConfig, RobotConfig, SimConfig

RES = 0.05


def room_map(width_m: float = 6.0, height_m: float = 4.0, wall_m: float = 0.2) -> OccupancyMap:
    """Free rectangle [0, width] x [0, height] surrounded by ``wall_m`` thick walls; origin at (-wall, -wall)."""
    k = round(wall_m / RES)
    w, h = round(width_m / RES) + 2 * k, round(height_m / RES) + 2 * k
    data = np.full((h, w), 100, dtype=np.int8)
    data[k:-k, k:-k] = 0
    return OccupancyMap(data, RES, (-wall_m, -wall_m, 0.0), "<room>")


def room_sim(**robot_kw) -> SimConfig:
    robot = RobotConfig(**{"start": (2.0, 2.0, 0.0), "goal": (5.0, 2.0), **robot_kw})
    return SimConfig(map="<room>", time_limit_s=60.0, robot=robot, humans=HumansConfig(max_humans=0))


def with_flow(sim: SimConfig, **flow_kw) -> SimConfig:
    flow = FlowConfig(**{"name": "f", "spawn": (0.3, 0.5, 0.8, 3.5), "goal": (5.2, 0.5, 5.7, 3.5), **flow_kw})
    return dataclasses.replace(sim, humans=HumansConfig(max_humans=6, flows=(flow,)))


def with_physics(sim: SimConfig, **kw) -> SimConfig:
    return dataclasses.replace(sim, physics=PhysicsConfig(**kw))
