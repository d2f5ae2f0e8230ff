"""Episode metrics on hand-made trajectories (closed form), vectorised vs a plain loop, and a real rollout."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mesa_deploy.crowd.rollout import Trajectory, rollout
from mesa_deploy.crowd.scenarios import make_episode
from mesa_deploy.crowd.world import COLLISION, SUCCESS, TIMEOUT, WorldConfig
from mesa_deploy.evaluate.metrics import (
    MetricConfig,
    episode_metrics,
    outcome_lists,
    summarize,
)
from mesa_deploy.policy.baselines import GoalSeeker

DT = 0.25


def make_traj(
    pos,
    *,
    theta=None,
    vel=None,
    min_gap=None,
    wz=None,
    reward=None,
    outcome=SUCCESS,
    start=None,
    goal=None,
    disc=0.9,
    seed=0,
):
    """One-episode Trajectory from robot positions p_0..p_n (n steps); other records default to benign."""
    pos = np.asarray(pos, float)
    n = len(pos) - 1
    inc = np.hypot(*np.diff(pos, axis=0).T)
    if vel is None:
        vel = np.vstack([[0.0, 0.0], np.diff(pos, axis=0) / DT])
    if theta is None:
        theta = np.full(n + 1, math.pi / 2)
    start = pos[0] if start is None else np.asarray(start, float)
    goal = pos[-1] if goal is None else np.asarray(goal, float)
    col = lambda x, default: np.asarray(default if x is None else x, float)[:, None]
    return Trajectory(
        dt_s=DT,
        robot_pos=pos[:, None],
        robot_vel=np.asarray(vel, float)[:, None],
        robot_theta=np.asarray(theta, float)[:, None],
        human_pos=np.zeros((n + 1, 1, 1, 2)),
        human_vel=np.zeros((n + 1, 1, 1, 2)),
        human_radius=np.full((1, 1), 0.3),
        human_active=np.ones((1, 1), bool),
        human_group=np.zeros((1, 1), int),
        robot_start=start[None],
        robot_goal=goal[None],
        walls=np.zeros((1, 0, 4)),
        alive=np.ones((n, 1), bool),
        reward=col(reward, np.zeros(n)),
        min_gap=col(min_gap, np.full(n, 5.0)),
        min_wz_gap=col(wz, np.full(n, 5.0)),
        path_increment=inc[:, None],
        outcome=np.array([outcome]),
        time_s=np.array([n * DT]),
        seeds=np.array([seed]),
        step_discount=disc,
    )


def one(tr, **kw):
    return {k: v[0] for k, v in episode_metrics(tr, **kw).items()}


def straight(n=8):
    return [(0.0, -8.0 + DT * k) for k in range(n + 1)]  # 1 m/s along +y


def test_straight_line_closed_form():
    m = one(make_traj(straight(8)))
    assert m["outcome"] == "success" and m["success"] == 1 and m["steps"] == 8
    assert m["time_s"] == pytest.approx(2.0)
    assert m["path_length_m"] == pytest.approx(2.0)
    assert m["deviation_m"] == 0.0 and m["max_deviation_m"] == 0.0
    assert m["path_irregularity_radpm"] == 0.0
    # v: 0 then 1 m/s -> a_1 = 4 m/s², a_k = 0 after -> one jerk of 16 m/s³ among n − 1 = 7 values
    assert m["jerk_mps3"] == pytest.approx(16.0 / 7)


def test_jerk_of_constant_acceleration_is_zero_and_short_episode_is_nan():
    n = 6
    v = np.array([[0.0, 0.5 * k] for k in range(n + 1)])  # a = 2 m/s² throughout
    pos = np.cumsum(np.vstack([[0, 0], v[1:] * DT]), axis=0)
    assert one(make_traj(pos, vel=v))["jerk_mps3"] == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(one(make_traj(straight(1)))["jerk_mps3"])


def test_deviation_mean_and_max_over_sampled_positions():
    pos = [(0, 0), (1, 1), (1, 2), (-2, 3), (0, 4)]
    m = one(make_traj(pos, start=(0, 0), goal=(0, 4)))
    assert m["deviation_m"] == pytest.approx((0 + 1 + 1 + 2 + 0) / 5)
    assert m["max_deviation_m"] == pytest.approx(2.0)
    # beyond the segment's end the distance is to the end point, not to the infinite line
    m = one(make_traj([(0, 0), (0, 7)], start=(0, 0), goal=(0, 4)))
    assert m["max_deviation_m"] == pytest.approx(3.0)


def test_path_irregularity_counts_only_unnecessary_turning():
    pos = straight(4)
    # facing the goal (π/2), turn to 0 and back: π rad of unnecessary rotation over 1 m
    theta = [math.pi / 2, 0.0, math.pi / 2, math.pi / 2, math.pi / 2]
    assert one(make_traj(pos, theta=theta))["path_irregularity_radpm"] == pytest.approx(math.pi / 1.0)
    # starting backwards (−π/2) and turning once to face the goal: that rotation was needed
    theta = [-math.pi / 2, math.pi / 2, math.pi / 2, math.pi / 2, math.pi / 2]
    assert one(make_traj(pos, theta=theta))["path_irregularity_radpm"] == pytest.approx(0.0)
    # wrap-around: +179° -> −179° is a 2° turn, not 358°
    theta = np.deg2rad([90, 179, -179, 90, 90])
    expected = np.deg2rad(89 + 2 + 91)
    assert one(make_traj(pos, theta=theta))["path_irregularity_radpm"] == pytest.approx(expected)
    # never moved -> undefined
    assert math.isnan(one(make_traj([(0, 0), (0, 0)], goal=(0, 1)))["path_irregularity_radpm"])


def test_safety_metrics_count_steps():
    m = one(
        make_traj(straight(4), min_gap=[1.0, 0.15, 0.5, 0.25], wz=[0.1, -0.2, 0.0, 0.3]),
        cfg=MetricConfig(discomfort_dist_m=0.2),
    )
    assert m["min_gap_m"] == pytest.approx(0.15)
    assert m["discomfort_steps"] == 1 and m["discomfort_freq"] == pytest.approx(0.25)
    assert m["wz_steps"] == 2 and m["wz_freq"] == pytest.approx(0.5)  # k_wz ≤ 0 intrudes


def test_no_humans_gives_nan_min_gap():
    assert math.isnan(one(make_traj(straight(3), min_gap=[np.inf] * 3))["min_gap_m"])


def test_discounted_return_closed_form():
    m = one(make_traj(straight(3), reward=[0.0, 0.0, 10.0], disc=0.9))
    assert m["discounted_return"] == pytest.approx(10 * 0.81)


def test_unfinished_episode_is_rejected():
    with pytest.raises(ValueError, match=r"seeds \[7\] are still running"):
        episode_metrics(make_traj(straight(2), outcome=0, seed=7))


def _cols(rows):
    keys = rows[0].keys()
    return {k: np.array([r[k] for r in rows], dtype=object if k == "outcome" else None) for k in keys}


def test_summarize_rates_success_means_and_pooled_frequencies():
    rows = [
        one(make_traj(straight(8), min_gap=[0.1] * 8, seed=0)),  # success, 8 s·0.25, 8 danger steps
        one(make_traj(straight(4), outcome=COLLISION, min_gap=[0.5, 0.1, 0.1, -0.1], seed=1)),
        one(make_traj(straight(2), outcome=TIMEOUT, seed=2)),
        one(make_traj(straight(6), seed=3)),
    ]
    s = summarize(_cols(rows))
    assert (s["sr"], s["cr"], s["to"]) == (0.5, 0.25, 0.25)
    assert s["nt_s"] == pytest.approx((2.0 + 1.5) / 2)  # successes only
    assert s["pl_m"] == pytest.approx((2.0 + 1.5) / 2)
    assert s["discomfort_freq"] == pytest.approx((8 + 3) / (8 + 4 + 2 + 6))  # pooled over all steps
    assert s["min_gap_m"] == pytest.approx((0.1 - 0.1 + 5.0 + 5.0) / 4)
    assert outcome_lists(_cols(rows)) == {"collision": [1], "timeout": [2]}


def test_summarize_with_no_success_has_nan_means():
    s = summarize(_cols([one(make_traj(straight(2), outcome=COLLISION))]))
    assert s["cr"] == 1.0 and math.isnan(s["nt_s"]) and math.isnan(s["deviation_m"])


# ----------------------------------------------------------------------------- equivalence


def reference_metrics(pos, vel, theta, gap, wz, reward, start, goal, disc, cfg):
    """Plain per-episode loop over p_0..p_n (the definitions of docs/metrics.md, written out)."""
    n = len(gap)
    length = sum(math.dist(pos[k], pos[k + 1]) for k in range(n))
    d = np.asarray(goal) - np.asarray(start)

    def dist_seg(p):
        t = min(1.0, max(0.0, float(np.dot(np.asarray(p) - start, d) / np.dot(d, d))))
        return math.dist(p, np.asarray(start) + t * d)

    devs = [dist_seg(p) for p in pos[: n + 1]]
    turn = sum(abs((theta[k + 1] - theta[k] + math.pi) % (2 * math.pi) - math.pi) for k in range(n))
    g = np.asarray(goal) - np.asarray(pos[0])
    need = abs((math.atan2(g[1], g[0]) - theta[0] + math.pi) % (2 * math.pi) - math.pi)
    acc = [(np.asarray(vel[k]) - vel[k - 1]) / DT for k in range(1, n + 1)]
    jerks = [np.linalg.norm((acc[k] - acc[k - 1]) / DT) for k in range(1, n)]
    return {
        "path_length_m": length,
        "deviation_m": sum(devs) / len(devs),
        "max_deviation_m": max(devs),
        "path_irregularity_radpm": max(turn - need, 0.0) / length if length > 0 else math.nan,
        "jerk_mps3": sum(jerks) / len(jerks) if jerks else math.nan,
        "min_gap_m": min(gap),
        "discomfort_steps": sum(x < cfg.discomfort_dist_m for x in gap),
        "wz_steps": sum(x <= 0 for x in wz),
        "discounted_return": sum(disc**k * r for k, r in enumerate(reward)),
    }


@settings(max_examples=25, deadline=None)
@given(lengths=st.lists(st.integers(1, 12), min_size=1, max_size=5), seed=st.integers(0, 10_000))
def test_vectorised_metrics_equal_a_plain_loop_and_ignore_padding(lengths, seed):
    rng = np.random.default_rng(seed)
    B, T = len(lengths), max(lengths)
    pos = np.zeros((T + 1, B, 2))
    vel = np.zeros((T + 1, B, 2))
    theta = np.zeros((T + 1, B))
    alive = np.zeros((T, B), bool)
    gap, wz, rew = (rng.normal(0.5, 0.5, (T, B)) for _ in range(3))
    start, goal = rng.normal(0, 3, (B, 2)), rng.normal(0, 3, (B, 2))
    for b, n in enumerate(lengths):
        v = rng.normal(0, 1, (n, 2))
        vel[1 : n + 1, b] = v
        pos[0, b] = start[b]
        pos[1 : n + 1, b] = start[b] + np.cumsum(v * DT, axis=0)
        theta[1 : n + 1, b] = rng.uniform(-np.pi, np.pi, n)
        theta[0, b] = rng.uniform(-np.pi, np.pi)
        alive[:n, b] = True
        pos[n + 1 :, b], vel[n + 1 :, b], theta[n + 1 :, b] = pos[n, b], 0.0, theta[n, b]  # frozen rows
        rew[n:, b] = 0.0
    inc = np.hypot(*np.diff(pos, axis=0).transpose(2, 0, 1)) * alive
    tr = Trajectory(
        dt_s=DT,
        robot_pos=pos,
        robot_vel=vel,
        robot_theta=theta,
        human_pos=np.zeros((T + 1, B, 1, 2)),
        human_vel=np.zeros((T + 1, B, 1, 2)),
        human_radius=np.full((B, 1), 0.3),
        human_active=np.ones((B, 1), bool),
        human_group=np.zeros((B, 1), int),
        robot_start=start,
        robot_goal=goal,
        walls=np.zeros((B, 0, 4)),
        alive=alive,
        reward=rew,
        min_gap=np.where(alive, gap, 99.0),
        min_wz_gap=np.where(alive, wz, 99.0),
        path_increment=inc,
        outcome=np.full(B, SUCCESS),
        time_s=np.array(lengths) * DT,
        seeds=np.arange(B),
        step_discount=0.9,
    )
    cfg = MetricConfig()
    got = episode_metrics(tr, cfg)
    for b, n in enumerate(lengths):
        ref = reference_metrics(
            pos[:, b], vel[:, b], theta[:, b], gap[:n, b], wz[:n, b], rew[:n, b], start[b], goal[b], 0.9, cfg
        )
        for k, v in ref.items():
            assert got[k][b] == pytest.approx(v, rel=1e-9, abs=1e-9, nan_ok=True), (k, b)


def test_real_rollout_goal_seeker_in_the_empty_scenario():
    cfg = WorldConfig()
    tr = rollout(cfg, [make_episode("empty", 0)], GoalSeeker())
    m = one(tr)
    assert m["outcome"] == "success"
    # 16 m straight at 1 m/s in 0.25 s steps, stopping within the 0.3 m goal radius
    assert 15.7 <= m["path_length_m"] <= 16.0 and m["deviation_m"] == pytest.approx(0.0, abs=1e-12)
    assert m["time_s"] == pytest.approx(m["steps"] * 0.25)
    assert m["path_irregularity_radpm"] == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(m["min_gap_m"]) and m["discomfort_steps"] == 0
