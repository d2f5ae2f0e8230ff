"""sim/<map>.yaml schema: shipped files load, bad files raise ConfigError naming file and field."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from mesa_deploy.errors import ConfigError
from mesa_deploy.nav.map_file import load_map
from mesa_deploy.physics.scenario import SIM_DIR, load_sim


@pytest.mark.parametrize("name", ["corridor", "hall", "office"])
def test_shipped_scenarios_load(name: str) -> None:
    sim = load_sim(name)
    assert sim.source == str(SIM_DIR / f"{name}.yaml")
    occ = load_map(sim.map_path())
    # start, goal and every spawn/goal rectangle centre lie on free cells
    pts = [sim.robot.start[:2], sim.robot.goal]
    for f in sim.humans.flows:
        pts += [
            ((f.spawn[0] + f.spawn[2]) / 2, (f.spawn[1] + f.spawn[3]) / 2),
            ((f.goal[0] + f.goal[2]) / 2, (f.goal[1] + f.goal[3]) / 2),
        ] + list(f.waypoints)
    for x, y in pts:
        r, c = occ.world_to_cell([x, y])
        assert occ.data[r, c] == 0, (name, x, y)


def test_corridor_mirrors_the_paper_run() -> None:
    sim = load_sim("corridor")
    (x0, y0, _), (x1, y1) = sim.robot.start, sim.robot.goal
    assert ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5 == pytest.approx(8.0)
    assert sim.robot.model == "burger" and sim.time_limit_s >= 8.0 / 0.22
    assert sim.physics.lidar == "hokuyo"
    flows = {f.name: f for f in sim.humans.flows}
    assert len(flows) == 2  # two-way flow
    for f in flows.values():
        assert 1 <= f.group_size[0] and f.group_size[1] <= 3
        assert 0.3 <= f.speed_mps[0] and f.speed_mps[1] <= 0.8


def _write(tmp_path: Path, doc: dict) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


GOOD = {
    "map": "m.yaml",
    "robot": {"start": [0, 0, 0], "goal": [1, 0]},
    "humans": {"flows": [{"name": "a", "spawn": [0, 0, 1, 1], "goal": [2, 2, 3, 3]}]},
}


@pytest.mark.parametrize(
    ("patch", "pattern"),
    [
        ({"colour": 1}, r"unknown field\(s\) \['colour'\]"),
        ({"source": "x"}, r"unknown field\(s\) \['source'\]"),
        ({"robot": {"start": [0, 0]}}, r"'robot.start' needs 3 items"),
        ({"robot": {"model": "kobuki"}}, r"'robot.model' = 'kobuki'"),
        ({"robot": {"goal_tolerance_m": "near"}}, r"'robot.goal_tolerance_m' must be a number"),
        ({"time_limit_s": -1}, r"'time_limit_s' must be > 0"),
        ({"physics": {"lidar": "velodyne"}}, r"'physics.lidar' = 'velodyne'"),
        ({"physics": {"control_period_s": 0.013}}, r"multiple of 1/physics_hz"),
        ({"physics": {"wall_rays": "gpu"}}, r"'physics.wall_rays' = 'gpu'"),
        (
            {"humans": {"flows": [{"name": "a", "spawn": [1, 0, 0, 1], "goal": [2, 2, 3, 3]}]}},
            r"flow 'a': field 'spawn' must be \[xmin, ymin, xmax, ymax\]",
        ),
        (
            {
                "humans": {
                    "flows": [
                        {"name": "a", "spawn": [0, 0, 1, 1], "goal": [2, 2, 3, 3], "group_size": [3, 1]}
                    ]
                }
            },
            r"flow 'a': field 'group_size' must be \[low, high\]",
        ),
        (
            {"humans": {"flows": [{"name": "a", "spawn": [0, 0, 1, 1], "goal": [2, 2, 3, 3], "speed": 1}]}},
            r"unknown field\(s\) \['humans.flows\[0\].speed'\]",
        ),
        ({"humans": {"max_humans": 2.5}}, r"'humans.max_humans' must be an integer"),
    ],
)
def test_bad_scenarios(tmp_path: Path, patch: dict, pattern: str) -> None:
    doc = {**GOOD, **patch}
    path = _write(tmp_path, doc)
    with pytest.raises(ConfigError, match=pattern) as info:
        load_sim(path)
    assert str(path) in str(info.value)


def test_missing_file() -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_sim("no_such_map")
