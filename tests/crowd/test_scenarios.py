"""Scenario generators: determinism, geometry promises, and errors for bad input."""

import numpy as np
import pytest

from mesa_deploy.crowd.scenarios import SCENARIOS, ScenarioConfig, make_episode
from mesa_deploy.errors import ScenarioError


def _arrays(e):
    return [
        e.robot_start,
        e.robot_goal,
        e.human_pos,
        e.human_goal,
        e.human_radius,
        e.human_v_pref,
        e.human_group,
    ]


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_same_seed_same_episode(name):
    a, b, c = make_episode(name, 7), make_episode(name, 7), make_episode(name, 8)
    for x, y in zip(_arrays(a), _arrays(b)):
        np.testing.assert_array_equal(x, y)
    if a.n_humans:
        assert not np.array_equal(a.human_pos, c.human_pos)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_no_overlap_at_start_or_goal(name):
    for seed in range(20):
        e = make_episode(name, seed)
        for pts in (e.human_pos, e.human_goal):
            d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
            need = e.human_radius[:, None] + e.human_radius[None]
            np.fill_diagonal(d, np.inf)
            assert np.all(d >= need)
        for p in (e.robot_start, e.robot_goal):
            assert np.all(np.linalg.norm(e.human_pos - p, axis=1) >= e.human_radius + 0.3)


@pytest.mark.parametrize("name, n", [("grouped-10", 10), ("grouped-15", 15)])
def test_grouped_matches_paper_setup(name, n):
    for seed in range(30):
        e = make_episode(name, seed)
        assert e.n_humans == n
        assert np.all((e.human_radius >= 0.2) & (e.human_radius <= 0.6))
        assert np.all((e.human_v_pref >= 0.5) & (e.human_v_pref <= 1.8))
        np.testing.assert_array_equal(e.robot_start, [0, -8])
        np.testing.assert_array_equal(e.robot_goal, [0, 8])
        assert e.time_limit_s == 40.0
        sizes = np.bincount(e.human_group)
        assert sizes.min() >= 1 and sizes.max() <= 4
        for g in range(sizes.size):  # a group shares its speed and keeps its formation offsets at the goal
            m = e.human_group == g
            assert np.ptp(e.human_v_pref[m]) == 0
            centre_start = e.human_pos[m] - e.human_offset[m]
            centre_goal = e.human_goal[m] - e.human_offset[m]
            assert np.allclose(centre_start, centre_start[0]) and np.allclose(centre_goal, centre_goal[0])


def test_circle_crossing_is_crowdnav():
    e = make_episode("circle-crossing", 3)
    assert e.n_humans == 5 and e.time_limit_s == 25.0
    assert np.allclose(e.human_radius, 0.3) and np.allclose(e.human_v_pref, 1.0)
    assert np.allclose(e.human_goal, -e.human_pos)
    assert np.all(np.abs(np.linalg.norm(e.human_pos, axis=1) - 4.0) <= 0.5 * np.sqrt(2) + 1e-9)


def test_corridor_has_walls_and_two_flows():
    e = make_episode("corridor", 0)
    assert e.walls.shape == (2, 4)
    assert np.all(np.abs(e.human_pos[:, 0]) < 2.5 - e.human_radius)
    dirs = np.sign(e.human_goal[:, 1] - e.human_pos[:, 1])
    assert set(dirs) == {-1.0, 1.0} or e.n_humans < 4


def test_errors_name_field_and_value():
    with pytest.raises(ScenarioError, match=r"unknown scenario 'nope'; known: \['circle-crossing'"):
        ScenarioConfig(name="nope")
    with pytest.raises(
        ScenarioError, match=r"'human_radius_m' must satisfy 0 < low <= high, got \(-0.1, 0.3\)"
    ):
        ScenarioConfig(human_radius_m=(-0.1, 0.3))
    with pytest.raises(ScenarioError, match=r"'n_humans' must be >= 0, got -1"):
        ScenarioConfig(n_humans=-1)
    with pytest.raises(ScenarioError, match=r"cannot place 200 humans without overlap"):
        make_episode(ScenarioConfig(name="circle-crossing", n_humans=200), 0)
    with pytest.raises(ScenarioError, match="seed must be a non-negative integer"):
        make_episode("empty", -3)


def test_n_humans_min_draws_a_seeded_count_in_range():
    cfg = ScenarioConfig(name="grouped-10", n_humans_min=2)
    counts = [make_episode(cfg, s).n_humans for s in range(60)]
    assert min(counts) >= 2 and max(counts) <= 10 and len(set(counts)) > 4
    assert counts == [make_episode(cfg, s).n_humans for s in range(60)]
    with pytest.raises(ScenarioError, match=r"'n_humans_min' must be >= 0, got -2"):
        ScenarioConfig(n_humans_min=-2)
