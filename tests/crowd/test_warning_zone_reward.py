"""Warning-zone geometry and reward terms against hand-computed values."""

import numpy as np
import pytest

from mesa_deploy.crowd.reward import RewardConfig, reward_terms
from mesa_deploy.crowd.warning_zone import (
    WarningZoneConfig,
    distance_to_sector,
    warning_zone_gap,
    zone_angle,
    zone_radius,
)

CFG = WarningZoneConfig()  # t_step 0.5 s, k_step 2


def test_zone_shape_formulas():
    # r_wz = r + k_step * s * t_step ; theta = 11pi/6 exp(-1.4 s) + pi/6
    assert zone_radius(np.array(1.0), np.array(0.3), CFG) == pytest.approx(1.3)
    assert zone_angle(np.array(1.0), CFG) == pytest.approx(11 * np.pi / 6 * np.exp(-1.4) + np.pi / 6)
    assert zone_angle(np.array(0.0), CFG) == pytest.approx(2 * np.pi)  # standing: full circle
    assert zone_angle(np.array(20.0), CFG) == pytest.approx(np.pi / 6, abs=1e-9)


@pytest.mark.parametrize(
    "robot, expected_gap",
    [
        ((1.5, 0.0), 1.5 - 1.3 - 0.3),  # straight ahead, 0.2 m inside the robot radius
        ((2.0, 0.0), 2.0 - 1.3 - 0.3),  # ahead, clear
        ((-1.0, 0.0), 1.0 - 0.3),  # behind: nearest point of the sector is the apex
        ((0.0, 1.0), None),  # to the side: distance to the bounding ray at half-angle
    ],
)
def test_gap_hand_cases(robot, expected_gap):
    half = 0.5 * (11 * np.pi / 6 * np.exp(-1.4) + np.pi / 6)
    if expected_gap is None:
        edge = np.array([np.cos(half), np.sin(half)])
        p = np.array(robot)
        expected_gap = abs(p[0] * edge[1] - p[1] * edge[0]) - 0.3  # perpendicular distance to the ray
    gap = warning_zone_gap(
        np.array([robot]),
        np.array([0.3]),
        np.zeros((1, 1, 2)),
        np.array([[[1.0, 0.0]]]),
        np.array([[0.3]]),
        CFG,
    )
    assert gap.shape == (1, 1)
    assert gap[0, 0] == pytest.approx(expected_gap, abs=1e-9)


def test_standing_human_zone_is_body_circle():
    gap = warning_zone_gap(
        np.array([[0.0, 0.5]]),
        np.array([0.3]),
        np.zeros((1, 1, 2)),
        np.zeros((1, 1, 2)),
        np.array([[0.3]]),
        CFG,
    )
    assert gap[0, 0] == pytest.approx(0.5 - 0.3 - 0.3)


def test_distance_to_sector_matches_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(50):
        heading, radius, angle = rng.uniform(-np.pi, np.pi), rng.uniform(0.3, 2), rng.uniform(0.2, 2 * np.pi)
        pts = rng.uniform(-3, 3, size=(40, 2))
        # dense sampling of the filled sector
        rr, tt = np.meshgrid(np.linspace(0, radius, 120), heading + np.linspace(-angle / 2, angle / 2, 240))
        samples = np.stack([rr * np.cos(tt), rr * np.sin(tt)], -1).reshape(-1, 2)
        brute = np.min(np.linalg.norm(pts[:, None] - samples[None], axis=-1), axis=1)
        exact = distance_to_sector(pts, np.zeros(2), heading, radius, angle)
        assert np.all(exact <= brute + 1e-9)
        assert np.allclose(exact, brute, atol=0.03)


def _terms(**kw):
    base = {
        "goal_dist_before": np.array([5.0]),
        "goal_dist_after": np.array([4.75]),
        "min_gap": np.array([np.inf]),
        "min_wz_gap": np.array([np.inf]),
        "reached": np.array([False]),
        "collided": np.array([False]),
        "timed_out": np.array([False]),
    }
    base.update({k: np.array([v]) for k, v in kw.items()})
    return reward_terms(RewardConfig(), **base)


def test_route_reward_eq6():
    t = _terms()
    assert t.route[0] == pytest.approx(0.01 * 0.25)
    assert t.total[0] == pytest.approx(0.0025)


def test_warning_zone_penalty_eq5_replaces_route():
    t = _terms(min_wz_gap=-0.5)
    assert t.warning_zone[0] == pytest.approx(0.2 * (np.exp(-0.5) - 1.0))
    assert t.route[0] == 0.0
    assert t.warning_zone[0] < 0


def test_literal_paper_offset_is_selectable():
    t = reward_terms(
        RewardConfig(wz_offset=0.3),
        goal_dist_before=np.array([1.0]),
        goal_dist_after=np.array([1.0]),
        min_gap=np.array([1.0]),
        min_wz_gap=np.array([0.0]),
        reached=np.array([False]),
        collided=np.array([False]),
        timed_out=np.array([False]),
    )
    assert t.warning_zone[0] == pytest.approx(0.2 * (1 - 0.3))


def test_discomfort_eq7_and_terminal_terms():
    assert _terms(min_gap=0.1).discomfort[0] == pytest.approx(0.25 * (0.1 - 0.3))
    assert _terms(min_gap=0.3).discomfort[0] == 0.0
    assert _terms(min_gap=-0.2).discomfort[0] == pytest.approx(0.25 * (0.0 - 0.3))
    assert _terms(reached=True).navigation[0] == 10.0
    assert _terms(collided=True).navigation[0] == -0.25
    assert _terms(timed_out=True).timeout[0] == -10.0


def test_every_penalty_is_non_positive():
    rng = np.random.default_rng(1)
    n = 1000
    t = reward_terms(
        RewardConfig(),
        goal_dist_before=rng.uniform(0, 10, n),
        goal_dist_after=rng.uniform(0, 10, n),
        min_gap=rng.uniform(-1, 2, n),
        min_wz_gap=rng.uniform(-3, 2, n),
        reached=np.zeros(n, bool),
        collided=rng.random(n) < 0.5,
        timed_out=rng.random(n) < 0.5,
    )
    assert np.all(t.warning_zone <= 0) and np.all(t.discomfort <= 0) and np.all(t.timeout <= 0)
