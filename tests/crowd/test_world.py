"""The batched crowd world: collisions along a step, outcomes, kinematics, lookahead, batching, groups."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mesa_deploy.crowd.rollout import rollout
from mesa_deploy.crowd.scenarios import Episode, ScenarioConfig, make_episode
from mesa_deploy.crowd.world import (
    COLLISION,
    RUNNING,
    SUCCESS,
    TIMEOUT,
    RobotConfig,
    WorldConfig,
    human_velocities,
    reset,
    robot_kinematics,
    step,
    transition,
)
from mesa_deploy.policy.actions import ActionSpace
from mesa_deploy.policy.baselines import GoalSeeker, OrcaRobot, SocialForceRobot
from mesa_deploy.policy.lookahead import lookahead

FAST = WorldConfig(robot=RobotConfig(v_pref_mps=8.0))  # 2 m per 0.25 s step: can jump over a human


def _episode(humans=(), walls=None, start=(0.0, -1.0), goal=(0.0, 8.0), time_limit=40.0) -> Episode:
    """Hand-built episode; ``humans`` = [(pos, goal, radius, v_pref), ...], each its own group."""
    n = len(humans)
    arr = lambda i, shape: np.array([h[i] for h in humans], dtype=float).reshape(shape)
    return Episode(
        scenario="test",
        seed=0,
        robot_start=np.array(start, float),
        robot_goal=np.array(goal, float),
        time_limit_s=time_limit,
        human_pos=arr(0, (n, 2)),
        human_goal=arr(1, (n, 2)),
        human_radius=arr(2, (n,)),
        human_v_pref=arr(3, (n,)),
        human_group=np.arange(n),
        human_offset=np.zeros((n, 2)),
        walls=np.zeros((0, 4)) if walls is None else np.asarray(walls, float),
    )


def _towards_goal(state, speed):
    d = state.robot_goal - state.robot_pos
    return d / np.linalg.norm(d, axis=1, keepdims=True) * speed


# --------------------------------------------------------------------------------------------------
# collisions along the whole step


def _transition_one(robot_from, robot_to, human_at, walls=None):
    walls = np.zeros((0, 4)) if walls is None else walls
    return transition(
        FAST,
        robot_pos=np.array(robot_from, float),
        robot_new=np.array(robot_to, float),
        robot_goal=np.array([0.0, 8.0]),
        human_pos=np.array([human_at], float),
        human_new=np.array([human_at], float),
        human_vel=np.zeros((1, 2)),
        human_radius=np.array([0.3]),
        human_active=np.array([True]),
        walls=walls,
    )


def test_transition_passing_through_a_human_is_a_collision():
    # robot (r 0.3) from 1 m below to 1 m above a standing human (r 0.3): both end points are 0.4 m clear
    tq = _transition_one((0.0, -1.0), (0.0, 1.0), (0.0, 0.0))
    assert bool(tq.collided)
    assert float(tq.min_gap) == pytest.approx(-0.6)
    # the same move 0.7 m to the side never comes closer than 0.1 m
    tq = _transition_one((0.7, -1.0), (0.7, 1.0), (0.0, 0.0))
    assert not bool(tq.collided)
    assert float(tq.min_gap) == pytest.approx(0.1)


def test_step_passing_through_a_human_is_a_collision():
    # the human stands on its goal, so it does not move; the robot jumps 2 m straight through it
    for dx, expect in [(0.0, COLLISION), (0.7, RUNNING)]:
        state = reset(FAST, [_episode([((dx, 0.0), (dx, 0.0), 0.3, 1.0)])])
        new, info = step(FAST, state, np.array([[0.0, 8.0]]))
        np.testing.assert_allclose(new.robot_pos[0], [0.0, 1.0])
        np.testing.assert_allclose(new.human_pos[0, 0], [dx, 0.0])
        assert np.linalg.norm(new.robot_pos[0] - new.human_pos[0, 0]) > 0.6  # clear at the end of the step
        assert new.outcome[0] == expect
        if expect == COLLISION:
            assert info.terms.navigation[0] == pytest.approx(FAST.reward.collision_penalty)
            assert info.newly_done[0]


def test_wall_crossed_within_a_step_is_a_collision():
    wall = np.array([[-5.0, 0.0, 5.0, 0.0]])  # horizontal wall at y = 0
    tq = _transition_one((0.0, -1.0), (0.0, 1.0), (50.0, 50.0), walls=wall)
    assert bool(tq.collided)  # both ends are 1 m from the wall, the move crosses it
    tq = _transition_one((0.0, -1.0), (0.0, -0.4), (50.0, 50.0), walls=wall)
    assert not bool(tq.collided)  # ends 0.4 m from the wall > radius 0.3
    state = reset(FAST, [_episode(walls=wall)])
    new, _ = step(FAST, state, np.array([[0.0, 8.0]]))
    assert new.outcome[0] == COLLISION
    # NaN-padded wall rows are ignored
    state = reset(FAST, [_episode(walls=np.full((1, 4), np.nan))])
    new, _ = step(FAST, state, np.array([[0.0, 8.0]]))
    assert new.outcome[0] == RUNNING


# --------------------------------------------------------------------------------------------------
# outcomes


def test_goal_reached_on_empty_scenario():
    cfg = WorldConfig()
    traj = rollout(cfg, [make_episode("empty", 0)], GoalSeeker())
    assert traj.outcome[0] == SUCCESS
    # 16 m at 1 m/s in 0.25 s steps; after 63 steps the robot is 0.25 m < goal_radius 0.3 m from the goal
    assert traj.time_s[0] == pytest.approx(15.75)
    np.testing.assert_allclose(traj.robot_pos[-1, 0], [0.0, 7.75], atol=1e-9)
    last = int(traj.steps[0]) - 1
    assert traj.reward[last, 0] == pytest.approx(cfg.reward.goal_reward + cfg.reward.route_gain * 0.25)
    assert traj.reward[last - 1, 0] == pytest.approx(
        cfg.reward.route_gain * 0.25
    )  # not reached one step earlier
    assert traj.path_length[0] == pytest.approx(15.75)


def test_timeout_at_the_time_limit():
    cfg = WorldConfig()
    state = reset(cfg, [make_episode(ScenarioConfig("empty", time_limit_s=2.0), 0)])
    rewards = []
    for k in range(8):
        assert state.outcome[0] == RUNNING, k
        state, info = step(cfg, state, np.zeros((1, 2)))  # stand still
        rewards.append(info.reward[0])
    assert state.outcome[0] == TIMEOUT
    assert state.t_s[0] == pytest.approx(2.0)
    assert rewards[:-1] == [0.0] * 7
    assert rewards[-1] == pytest.approx(cfg.reward.timeout_penalty)


@settings(max_examples=40, deadline=None)
@given(limit=st.floats(0.25, 6.0))
def test_timeout_never_exceeds_the_limit(limit):
    # the episode ends at the last step end within the limit, also when the limit is not a multiple of dt
    cfg = WorldConfig()
    traj = rollout(
        cfg,
        [make_episode(ScenarioConfig("empty", time_limit_s=limit), 0)],
        lambda cfg, state: np.zeros((state.batch_size, 2)),
    )
    assert traj.outcome[0] == TIMEOUT
    assert limit - cfg.dt_s < traj.time_s[0] <= limit + 1e-9


def test_finished_episodes_are_frozen():
    cfg = WorldConfig()
    short = make_episode(ScenarioConfig("grouped-10", time_limit_s=1.0), 3)
    state = reset(cfg, [short, make_episode("grouped-10", 4)])
    action = np.zeros((2, 2))
    for _ in range(4):
        state, _ = step(cfg, state, action)
    assert state.outcome[0] == TIMEOUT and state.outcome[1] == RUNNING
    for _ in range(5):
        new, info = step(cfg, state, np.array([[1.0, 0.0], [0.0, 0.0]]))
        np.testing.assert_array_equal(new.robot_pos[0], state.robot_pos[0])
        np.testing.assert_array_equal(new.human_pos[0], state.human_pos[0])
        assert new.t_s[0] == state.t_s[0] and new.outcome[0] == TIMEOUT
        assert info.reward[0] == 0.0 and not info.newly_done[0] and info.path_increment[0] == 0.0
        assert all(t[0] == 0.0 for t in info.terms)
        assert not np.array_equal(new.human_pos[1], state.human_pos[1])  # the other episode goes on
        state = new


# --------------------------------------------------------------------------------------------------
# kinematics

coords = st.floats(-50.0, 50.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(ax=coords, ay=coords, theta=st.floats(-np.pi, np.pi))
def test_holonomic_speed_is_clipped_to_v_pref(ax, ay, theta):
    cfg = WorldConfig(robot=RobotConfig(v_pref_mps=0.7))
    vel, heading = robot_kinematics(cfg, np.array([theta]), np.array([[ax, ay]]))
    speed = float(np.hypot(*vel[0]))
    norm = float(np.hypot(ax, ay))
    assert speed <= 0.7 + 1e-12
    if norm <= 0.7:
        np.testing.assert_allclose(vel[0], [ax, ay], atol=1e-12)
    else:
        assert speed == pytest.approx(0.7)
        np.testing.assert_allclose(vel[0] * norm, np.array([ax, ay]) * speed, atol=1e-9)  # same direction
    if speed > 1e-9:
        assert float(heading[0]) == pytest.approx(np.arctan2(vel[0, 1], vel[0, 0]))


@settings(max_examples=200, deadline=None)
@given(v=st.floats(-5.0, 5.0), dtheta=st.floats(-10.0, 10.0), theta=st.floats(-np.pi, np.pi))
def test_unicycle_turn_and_speed_limits(v, dtheta, theta):
    cfg = WorldConfig(robot=RobotConfig(kinematics="unicycle", v_pref_mps=0.22, w_max_radps=2.84))
    vel, new_theta = robot_kinematics(cfg, np.array([theta]), np.array([[v, dtheta]]))
    turn = (float(new_theta[0]) - theta + np.pi) % (2 * np.pi) - np.pi
    assert abs(turn) <= 2.84 * 0.25 + 1e-9
    speed = float(np.hypot(*vel[0]))
    assert 0.0 <= speed <= 0.22 + 1e-12
    assert speed == pytest.approx(min(max(v, 0.0), 0.22), abs=1e-12)
    if speed > 1e-9:  # drives along the new heading (rotate, then move)
        np.testing.assert_allclose(vel[0] / speed, [np.cos(new_theta[0]), np.sin(new_theta[0])], atol=1e-9)


def test_step_moves_robot_at_most_v_pref_dt():
    cfg = WorldConfig(robot=RobotConfig(kinematics="unicycle", v_pref_mps=0.5))
    state = reset(cfg, [make_episode("grouped-10", s) for s in range(4)])
    rng = np.random.default_rng(0)
    for _ in range(10):
        theta0 = state.robot_theta.copy()
        new, info = step(cfg, state, rng.uniform(-3, 3, size=(4, 2)))
        running = ~state.done
        assert np.all(info.path_increment[running] <= 0.5 * 0.25 + 1e-12)
        turn = (new.robot_theta - theta0 + np.pi) % (2 * np.pi) - np.pi
        assert np.all(np.abs(turn) <= 2.84 * 0.25 + 1e-9)
        state = new


# --------------------------------------------------------------------------------------------------
# lookahead against the world


def _constant_velocity_state(cfg):
    """Two humans walking straight at their preferred speed, far from each other: ORCA keeps their velocity.
    The first crosses just ahead of the robot so that some actions collide and some enter its warning zone."""
    ep = _episode(
        [((-0.5, -7.4), (30.0, -7.4), 0.3, 1.0), ((10.0, 6.0), (-30.0, 6.0), 0.4, 1.2)],
        start=(0.0, -8.0),
        goal=(0.0, 8.0),
    )
    state = reset(cfg, [ep])
    state.human_vel[0] = [[1.0, 0.0], [-1.2, 0.0]]
    return state


def test_humans_keep_constant_velocity_in_the_lookahead_fixture():
    cfg = WorldConfig()
    state = _constant_velocity_state(cfg)
    np.testing.assert_allclose(human_velocities(cfg, state), state.human_vel, atol=1e-12)


@pytest.mark.parametrize("kinematics", ["holonomic", "unicycle"])
def test_lookahead_is_argmax_of_world_reward_plus_discounted_value(kinematics):
    cfg = WorldConfig(robot=RobotConfig(kinematics=kinematics))
    space = ActionSpace(kinematics, cfg.robot.v_pref_mps, cfg.robot.w_max_radps, cfg.dt_s)
    state = _constant_velocity_state(cfg)
    value_fn = lambda js: -js.robot[:, 0].astype(np.float64)  # V = −distance to goal
    la = lookahead(cfg, space, state, value_fn)
    env_actions = space.all_to_env(state.robot_pos, state.robot_goal)[0]
    scores = []
    outcomes = set()
    for a in range(space.n):
        new, info = step(cfg, state, env_actions[a][None])
        assert la.reward[0, a] == pytest.approx(info.reward[0], abs=1e-9), a  # lookahead R == world reward
        terminal = new.outcome[0] in (SUCCESS, COLLISION)
        assert la.terminal[0, a] == terminal
        outcomes.add(int(new.outcome[0]))
        d_after = np.linalg.norm(new.robot_goal[0] - new.robot_pos[0])
        scores.append(info.reward[0] + (0.0 if terminal else cfg.step_discount * -d_after))
    np.testing.assert_allclose(la.scores[0], scores, atol=1e-6)  # float32 joint state in V
    assert la.best[0] == int(np.argmax(scores))
    assert COLLISION in outcomes and RUNNING in outcomes  # the fixture exercises both branches
    assert np.any(la.reward[0] < 0) and np.unique(np.round(la.reward[0], 6)).size > 10  # penalties differ


def test_lookahead_on_empty_goes_straight_at_full_speed():
    cfg = WorldConfig()
    space = ActionSpace("holonomic", 1.0)
    state = reset(cfg, [make_episode("empty", 0)])
    la = lookahead(cfg, space, state, lambda js: -js.robot[:, 0].astype(np.float64))
    assert la.best[0] == 1 + (space.n_speeds - 1) * space.n_headings  # fastest speed, heading 0 = at the goal


# --------------------------------------------------------------------------------------------------
# robot visibility, batching, determinism, groups, outcomes


def _min_gaps(traj):
    return np.where(traj.alive, traj.min_gap, np.inf).min(axis=0)


def test_visible_robot_is_avoided_by_humans():
    eps = [make_episode("grouped-10", s) for s in range(8)]
    gaps, collisions = {}, {}
    for visible in (False, True):
        traj = rollout(WorldConfig(robot=RobotConfig(visible=visible)), eps, GoalSeeker())
        gaps[visible] = _min_gaps(traj)
        collisions[visible] = int(np.sum(traj.outcome == COLLISION))
    assert gaps[True].mean() > gaps[False].mean() + 0.05
    assert np.sum(gaps[True] > gaps[False]) >= 6
    assert collisions[True] < collisions[False]


def _mixed_batch():
    return [
        make_episode("grouped-10", 1),
        make_episode("grouped-15", 2),
        make_episode("corridor", 3),
        make_episode("empty", 4),
        make_episode("circle-crossing", 5),
    ]


@pytest.mark.parametrize("policy", [GoalSeeker(), OrcaRobot()], ids=lambda p: p.name)
def test_batched_step_equals_separate_episodes(policy):
    cfg = WorldConfig(robot=RobotConfig(visible=True))
    eps = _mixed_batch()  # different N (padding) and walls in one episode only
    batch = rollout(cfg, eps, policy)
    for b, ep in enumerate(eps):
        one = rollout(cfg, [ep], policy)
        T = int(one.steps[0])
        assert int(batch.steps[b]) == T and batch.outcome[b] == one.outcome[0]
        n = ep.n_humans
        np.testing.assert_allclose(batch.robot_pos[: T + 1, b], one.robot_pos[:, 0], atol=1e-10)
        np.testing.assert_allclose(batch.human_pos[: T + 1, b, :n], one.human_pos[:, 0, :n], atol=1e-10)
        np.testing.assert_allclose(batch.reward[:T, b], one.reward[:, 0], atol=1e-10)


def test_same_seed_same_rollout():
    cfg = WorldConfig(human_model="social_force")
    a = rollout(cfg, _mixed_batch(), SocialForceRobot())
    b = rollout(cfg, _mixed_batch(), SocialForceRobot())
    for name in ("robot_pos", "human_pos", "reward", "outcome", "time_s"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def _formation_deviation(state) -> np.ndarray:
    """Per episode, the largest distance of a group member from its slot (group mean centre + offset)."""
    out = np.zeros(state.batch_size)
    for b in range(state.batch_size):
        g = state.human_group[b]
        for gid in np.unique(g[state.human_active[b]]):
            m = g == gid
            if m.sum() < 2:
                continue
            centre = (state.human_pos[b, m] - state.human_offset[b, m]).mean(axis=0)
            out[b] = max(
                out[b],
                np.linalg.norm(state.human_pos[b, m] - centre - state.human_offset[b, m], axis=1).max(),
            )
    return out


def _group_episode(displace):
    offsets = np.array([[0.0, 0.6], [0.0, -0.6], [0.6, 0.0]])
    pos = np.array([-8.0, 3.0]) + offsets
    pos[0] += displace
    return Episode(
        scenario="test",
        seed=0,
        robot_start=np.array([0.0, -8.0]),
        robot_goal=np.array([0.0, 8.0]),
        time_limit_s=40.0,
        human_pos=pos,
        human_goal=np.array([8.0, 3.0]) + offsets,
        human_radius=np.full(3, 0.25),
        human_v_pref=np.full(3, 1.0),
        human_group=np.zeros(3, int),
        human_offset=offsets,
    )


def test_lone_group_keeps_its_formation_and_cohesion_restores_it():
    # Undisturbed: ORCA among the members bends the formation a little while they accelerate from rest
    # (their relative velocity is not yet zero); the cohesion term brings it back. Without cohesion the
    # dent stays, and a member started 1 m behind its slot never catches up.
    final = {}
    for gain in (0.5, 0.0):
        cfg = WorldConfig(cohesion_gain_hz=gain)
        for shift in (0.0, -1.0):
            state = reset(cfg, [_group_episode(np.array([shift, 0.0]))])
            devs = []
            for _ in range(60):  # 15 s; the group needs 16 s to cross
                state, _ = step(cfg, state, np.zeros((1, 2)))
                devs.append(_formation_deviation(state)[0])
            assert state.human_pos[0, :, 0].max() < 8.0  # still walking
            if shift == 0.0:
                assert max(devs) < 0.2
            final[gain, shift] = devs[-1]
    assert final[0.5, 0.0] < 0.01
    assert final[0.0, 0.0] > 0.1
    assert final[0.5, -1.0] < 0.1
    assert final[0.0, -1.0] > 0.7


def test_grouped_scenario_groups_stay_near_their_slots():
    # All groups cross the centre of the arena, where ORCA pushes members apart, so the bound is
    # statistical. Measured (20 episodes x 100 steps, worst member per episode): median 0.47 m, mean 0.81 m,
    # worst 6.5 m with cohesion 0.5 Hz; median 0.86 m, mean 1.32 m without cohesion.
    eps = [make_episode("grouped-10", s) for s in range(20)]
    stats = {}
    for gain in (0.5, 0.0):
        cfg = WorldConfig(cohesion_gain_hz=gain)
        state = reset(cfg, eps)
        devs = []
        for _ in range(100):
            state, _ = step(cfg, state, np.zeros((len(eps), 2)))
            devs.append(_formation_deviation(state))
        stats[gain] = np.array(devs)
    assert np.median(stats[0.5]) < 0.6
    assert np.median(stats[0.5][-1]) < 0.4  # re-formed after the crossing (t = 25 s)
    assert stats[0.5].mean() < 0.75 * stats[0.0].mean()


@pytest.mark.parametrize("kinematics", ["holonomic", "unicycle"])
def test_every_rollout_ends_in_success_collision_or_timeout(kinematics):
    cfg = WorldConfig(robot=RobotConfig(kinematics=kinematics))
    eps = [
        make_episode(name, s)
        for name in ("grouped-10", "corridor", "circle-crossing", "empty")
        for s in range(3)
    ]
    eps.append(make_episode(ScenarioConfig("grouped-15", time_limit_s=5.0), 0))
    for policy in (GoalSeeker(), OrcaRobot(), SocialForceRobot()):
        traj = rollout(cfg, eps, policy)
        assert set(traj.outcome.tolist()) <= {SUCCESS, COLLISION, TIMEOUT}
        limits = np.array([e.time_limit_s for e in eps])
        assert np.all(traj.time_s <= limits + 1e-9)
        assert np.all(traj.time_s == traj.steps * cfg.dt_s)
        timed_out = traj.outcome == TIMEOUT
        np.testing.assert_allclose(traj.time_s[timed_out], limits[timed_out])
