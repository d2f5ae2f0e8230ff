"""Start, goal and flows are checked against the map at load time; clearance and shortest paths."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from physics_helpers import RES, room_map, room_sim, with_flow

from mesa_deploy.errors import ConfigError
from mesa_deploy.nav.map_file import OccupancyMap, save_map
from mesa_deploy.physics.placement import FreeSpace, check_scenario, reachable, shortest_path_length
from mesa_deploy.physics.scenario import load_sim

R = 0.124  # footprint radius used in these checks [m]
ROOT = Path(__file__).resolve().parents[2]


def _divided_room() -> OccupancyMap:
    """room_map (6 x 4 m free) with a full-height wall at x in [3.0, 3.2): two halves, no passage."""
    m = room_map()
    data = m.data.copy()
    c0 = round((3.0 + 0.2) / RES)
    data[:, c0 : c0 + 4] = 100
    return dataclasses.replace(m, data=data)


def _check(sim, m=None):
    return check_scenario(sim, m if m is not None else room_map(), R)


def test_a_valid_room_scenario_passes() -> None:
    space = _check(room_sim())
    assert space.point_clearance((2.0, 2.0)) == pytest.approx(2.0, abs=RES)


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("start", (math.nan, 2.0, 0.0), ["robot.start", "finite"]),
        ("start", (2.0, 2.0, math.inf), ["robot.start", "finite"]),
        ("goal", (math.nan, 1.0), ["robot.goal", "finite"]),
        ("start", (-0.1, 2.0, 0.0), ["robot.start", "occupied cell"]),
        ("goal", (6.1, 2.0), ["robot.goal", "occupied cell"]),
        ("goal", (40.0, 2.0), ["robot.goal", "off the map", "map covers"]),
        ("start", (2.0, -30.0, 0.0), ["robot.start", "off the map"]),
        ("start", (0.05, 2.0, 0.0), ["robot.start", "footprint radius"]),
        ("goal", (5.95, 3.95), ["robot.goal", "footprint radius"]),
    ],
)
def test_bad_start_or_goal_is_named(field: str, value: tuple, words: list[str]) -> None:
    sim = room_sim(**{field: value})
    with pytest.raises(ConfigError) as exc:
        _check(sim)
    for w in words:
        assert w in str(exc.value)


def test_start_or_goal_in_unknown_space() -> None:
    m = room_map()
    data = m.data.copy()
    data[60:70, 80:90] = -1  # a patch nobody mapped: x 3.8..4.3, y 2.8..3.3
    m = dataclasses.replace(m, data=data)
    _check(room_sim(), m)
    with pytest.raises(ConfigError, match=r"robot\.start.* is in unknown space"):
        _check(room_sim(start=(4.0, 3.0, 0.0)), m)
    with pytest.raises(ConfigError, match=r"robot\.goal.* is in unknown space"):
        _check(room_sim(goal=(4.0, 3.0)), m)
    with pytest.raises(ConfigError, match=r"robot\.goal.* footprint radius"):
        _check(room_sim(goal=(4.0, 3.38)), m)  # 0.08 m from the patch


def test_unreachable_goal_is_refused() -> None:
    m = _divided_room()
    with pytest.raises(ConfigError, match=r"robot\.goal.* is unreachable from robot\.start"):
        _check(room_sim(start=(1.5, 2.0, 0.0), goal=(5.0, 2.0)), m)
    # a gap narrower than the footprint is no passage either; a wide one is
    for gap_m, ok in ((0.15, False), (0.6, True)):
        data = m.data.copy()
        rows = slice(round((0.2 + 1.8) / RES), round((0.2 + 1.8 + gap_m) / RES))
        c0 = round((3.0 + 0.2) / RES)
        data[rows, c0 : c0 + 4] = 0
        mm = dataclasses.replace(m, data=data)
        assert reachable(FreeSpace.of(mm), (1.5, 2.0), (5.0, 2.0), R) is ok


def test_one_pixel_map_and_far_origin_do_not_succeed() -> None:
    tiny = OccupancyMap(np.zeros((1, 1), dtype=np.int8), 0.05, (0.0, 0.0, 0.0), "<one pixel>")
    with pytest.raises(ConfigError, match="footprint radius|off the map"):
        _check(room_sim(start=(0.025, 0.025, 0.0), goal=(0.03, 0.03)), tiny)
    with pytest.raises(ConfigError, match="off the map"):
        _check(room_sim(), tiny)
    far = dataclasses.replace(room_map(), origin_xy_yaw=(1000.0, -500.0, 0.0))
    with pytest.raises(ConfigError, match=r"robot\.start.* off the map"):
        _check(room_sim(), far)


@pytest.mark.parametrize(
    ("flow_kw", "words"),
    [
        ({"spawn": (20.0, 20.0, 21.0, 21.0)}, ["humans.flows[0].spawn", "no free cell"]),
        ({"goal": (-0.2, -0.2, -0.05, 4.2)}, ["humans.flows[0].goal", "no free cell"]),
        ({"waypoints": ((3.0, -0.1),)}, ["humans.flows[0].waypoints[0]", "occupied cell"]),
        ({"waypoints": ((3.0, 50.0),)}, ["humans.flows[0].waypoints[0]", "off the map"]),
    ],
)
def test_flow_regions_must_be_on_free_cells(flow_kw: dict, words: list[str]) -> None:
    with pytest.raises(ConfigError) as exc:
        _check(with_flow(room_sim(), **flow_kw))
    for w in words:
        assert w in str(exc.value)


def test_load_sim_validates_against_the_file_map(tmp_path: Path) -> None:
    save_map(_divided_room(), tmp_path / "divided.yaml")
    doc = {"map": "divided.yaml", "robot": {"start": [1.5, 2.0, 0.0], "goal": [5.0, 2.0]}}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match=r"s\.yaml: field 'robot\.goal' .* unreachable"):
        load_sim(tmp_path / "s.yaml")
    doc["robot"]["goal"] = [2.5, 3.0]
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(doc))
    assert load_sim(tmp_path / "s.yaml").robot.goal == (2.5, 3.0)


def test_shortest_path_straight_and_around_a_wall() -> None:
    space = FreeSpace.of(room_map())
    d = shortest_path_length(space, (1.025, 2.025), (5.025, 2.025), R)
    assert d == pytest.approx(4.0, abs=1e-9)  # cell centres on one row: exact
    diag = shortest_path_length(space, (1.025, 1.025), (3.025, 3.025), R)
    assert diag == pytest.approx(2 * math.sqrt(2), abs=1e-9)
    # a wall from the bottom to y = 3 at x = 3: the path goes over its top end
    m = room_map()
    data = m.data.copy()
    data[: round((0.2 + 3.0) / RES), round(3.2 / RES) : round(3.4 / RES)] = 100
    around = shortest_path_length(FreeSpace.of(dataclasses.replace(m, data=data)), (1.0, 1.0), (5.0, 1.0), R)
    # floor: via the corner region (3.0..3.2, 3.0 + R); 8-connected paths are at most 8 % longer
    floor = 2 * math.hypot(2.1, 2.0 + R) + 0.2
    assert floor - 0.1 < around < 1.09 * floor
    assert shortest_path_length(FreeSpace.of(_divided_room()), (1.5, 2.0), (5.0, 2.0), R) == math.inf


@pytest.mark.parametrize("name", ["corridor", "hall", "office", "pillars", "clutter"])
def test_every_shipped_scenario_validates(name: str) -> None:
    sim = load_sim(name)
    assert sim.map_path().is_file()
