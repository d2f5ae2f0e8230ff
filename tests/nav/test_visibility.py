"""The visibility rule (mesa_deploy.nav.visibility) on closed-form geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mesa_deploy.errors import ConfigError
from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.nav.visibility import VisibilityConfig, human_beam_counts, visible_humans

ANGLES = np.arange(360) * (2 * math.pi / 360)  # 1° beams
SENSOR = np.array([1.0, 5.0, 0.0])


def open_map(wall: bool = False, unknown: bool = False) -> OccupancyMap:
    """12 m x 10 m at 5 cm, free; optionally a wall (or an unknown band) across x = 4.0-4.1 m, y = 4-6 m."""
    d = np.zeros((200, 240), np.int8)
    if wall or unknown:
        d[80:120, 80:82] = -1 if unknown else 100
    return OccupancyMap(data=d, resolution_m=0.05, source="open")


def beams_on_disc(d: float, r: float) -> int:
    """Closed form: 1° beams (one at bearing 0) whose ray meets a disc of radius r centred d ahead."""
    half = math.degrees(math.asin(r / d))
    return 2 * math.floor(half) + 1


def test_a_lone_human_gets_the_closed_form_beam_count_and_is_visible():
    for d, r in ((1.0, 0.25), (2.0, 0.2), (4.5, 0.3)):
        hits, free = human_beam_counts(None, SENSOR, ANGLES, 5.6, [[SENSOR[0] + d, 5.0]], [r])
        assert hits[0] == free[0] == beams_on_disc(d, r)
        assert visible_humans(None, SENSOR, ANGLES, 5.6, [[SENSOR[0] + d, 5.0]], [r])[0]


def test_a_human_behind_a_wall_is_not_visible():
    h = np.array([[6.0, 5.0]])  # 5 m ahead, the wall at 3.0-3.1 m
    assert visible_humans(None, SENSOR, ANGLES, 5.6, h - [1.5, 0], [0.25])[0]
    for m in (open_map(wall=True), open_map(unknown=True)):  # unknown cells are solid (the physics' walls)
        hits, free = human_beam_counts(m, SENSOR, ANGLES, 5.6, h - [1.5, 0], [0.25])
        assert hits[0] == 0 and free[0] > 0
        assert not visible_humans(m, SENSOR, ANGLES, 5.6, h - [1.5, 0], [0.25])[0]
    # unknown cells see-through when the rule is told so
    cfg = VisibilityConfig(unknown_blocks=False)
    assert visible_humans(open_map(unknown=True), SENSOR, ANGLES, 5.6, h - [1.5, 0], [0.25], cfg)[0]


def test_a_human_beyond_five_metres_is_not_visible():
    far = np.array([[SENSOR[0] + 6.0, 5.0]])
    hits, _ = human_beam_counts(None, SENSOR, ANGLES, 10.0, far, [0.3])
    assert hits[0] >= 3  # a 10 m LiDAR sees it, the rule's 5 m does not
    assert not visible_humans(None, SENSOR, ANGLES, 10.0, far, [0.3])[0]
    assert visible_humans(None, SENSOR, ANGLES, 10.0, far, [0.3], VisibilityConfig(max_range_m=6.5))[0]


def test_a_human_with_two_beams_is_not_visible():
    d, bearing = 2.0, math.radians(0.5)  # between the beams at 0° and 1°
    r = d * math.sin(math.radians(0.8))  # reaches 0.8° either side: beams 0° and 1° only
    h = np.array([[SENSOR[0] + d * math.cos(bearing), 5.0 + d * math.sin(bearing)]])
    hits, _ = human_beam_counts(None, SENSOR, ANGLES, 5.6, h, [r])
    assert hits[0] == 2
    assert not visible_humans(None, SENSOR, ANGLES, 5.6, h, [r])[0]
    assert visible_humans(None, SENSOR, ANGLES, 5.6, h, [r], VisibilityConfig(min_beams=2))[0]


def test_humans_occlude_each_other():
    front = [SENSOR[0] + 1.0, 5.0]
    back = [SENSOR[0] + 3.0, 5.0]  # same bearing, its 0.3 m disc subtends less than the front 0.25 m one
    vis = visible_humans(None, SENSOR, ANGLES, 5.6, [front, back], [0.25, 0.3])
    assert vis.tolist() == [True, False]
    # partly hidden: the front one covers the back one's right edge → the fraction rule decides
    side = [SENSOR[0] + 3.0, 5.0 + 1.0]
    hits, free = human_beam_counts(None, SENSOR, ANGLES, 5.6, [front, side], [0.25, 0.3])
    assert 0 < hits[1] < free[1]
    vis = visible_humans(None, SENSOR, ANGLES, 5.6, [front, side], [0.25, 0.3])
    assert vis[1] == (hits[1] >= 3 and hits[1] >= 0.5 * free[1])


def test_sensor_heading_and_beam_range():
    h = [[SENSOR[0] + 2.0, 5.0]]
    few = np.radians([-1.0, 0.0, 1.0])  # three beams straight ahead
    assert visible_humans(None, SENSOR, few, 5.6, h, [0.25])[0]
    turned = SENSOR + [0, 0, math.pi]  # the three beams now look backwards
    assert not visible_humans(None, turned, few, 5.6, h, [0.25])[0]
    assert not visible_humans(None, SENSOR, few, 1.5, h, [0.25])[0]  # beyond the LiDAR's range


def test_config_validation_and_empty_input():
    assert visible_humans(None, SENSOR, ANGLES, 5.6, np.zeros((0, 2)), np.zeros(0)).shape == (0,)
    with pytest.raises(ConfigError, match="min_beams"):
        VisibilityConfig(min_beams=0)
    with pytest.raises(ConfigError, match="max_range_m"):
        VisibilityConfig(max_range_m=float("nan"))
