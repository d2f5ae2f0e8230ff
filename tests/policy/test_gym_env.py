"""The gymnasium adapter: API conformance (env_checker), equivalence with the functional world, flags."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from mesa_deploy.crowd.scenarios import ScenarioConfig, make_episode
from mesa_deploy.crowd.world import RobotConfig, WorldConfig, reset, step
from mesa_deploy.errors import ConfigError, ScenarioError
from mesa_deploy.policy.actions import ActionSpace
from mesa_deploy.policy.gym_env import ENV_ID, CrowdNavEnv
from mesa_deploy.policy.lookahead import current_joint_state

STRAIGHT_FULL_SPEED = 1 + 4 * 16  # fastest speed, heading 0 (= towards the goal)


@pytest.mark.parametrize("scenario", ["grouped-10", "empty"])
@pytest.mark.parametrize("kinematics", ["holonomic", "unicycle"])
def test_check_env_passes_with_warnings_as_errors(scenario, kinematics):
    world = WorldConfig(robot=RobotConfig(kinematics=kinematics))
    env = gymnasium.make(
        ENV_ID, scenario=scenario, world=world, render_mode="rgb_array", disable_env_checker=True
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)  # with a spec, so it also checks the declared render modes and close()
    env.close()


def test_spaces():
    env = CrowdNavEnv("grouped-15")
    assert env.action_space == gymnasium.spaces.Discrete(81)
    assert env.observation_space["robot"].shape == (5,)
    assert env.observation_space["humans"].shape == (15, 7)
    assert env.observation_space["mask"].n == 15
    uni = CrowdNavEnv("empty", world=WorldConfig(robot=RobotConfig(kinematics="unicycle")))
    assert uni.observation_space["robot"].shape == (6,)
    assert uni.observation_space["humans"].shape == (1, 7)  # one always-masked slot
    obs, _ = uni.reset(seed=0)
    assert obs["mask"].tolist() == [0] and not obs["humans"].any()


def test_reset_seed_is_the_scenario_seed_and_obs_is_the_joint_state():
    env = CrowdNavEnv("grouped-10", max_humans=12)
    obs, info = env.reset(seed=17)
    assert info["scenario_seed"] == 17
    cfg = WorldConfig()
    state = reset(cfg, [make_episode("grouped-10", 17)])
    js = current_joint_state(cfg, state)
    np.testing.assert_array_equal(obs["robot"], js.robot[0])
    np.testing.assert_array_equal(obs["humans"][:10], js.humans[0])
    assert not obs["humans"][10:].any()
    assert obs["mask"].tolist() == [1] * 10 + [0] * 2


def test_reset_without_seed_draws_from_np_random():
    env = CrowdNavEnv("grouped-10")
    env.reset(seed=3)
    drawn = [env.reset()[1]["scenario_seed"] for _ in range(3)]
    env.reset(seed=3)
    again = [env.reset()[1]["scenario_seed"] for _ in range(3)]
    assert drawn == again and len(set(drawn)) == 3
    assert env.reset(options={"scenario_seed": 5})[1]["scenario_seed"] == 5
    with pytest.raises(ConfigError, match="unknown key"):
        env.reset(options={"seed": 5})


def test_steps_match_the_functional_world():
    cfg = WorldConfig()
    env = CrowdNavEnv("grouped-10", world=cfg)
    space = ActionSpace("holonomic", cfg.robot.v_pref_mps)
    obs, _ = env.reset(seed=2)
    state = reset(cfg, [make_episode("grouped-10", 2)])
    rng = np.random.default_rng(0)
    for _ in range(30):
        a = int(rng.integers(81))
        obs, reward, terminated, truncated, info = env.step(a)
        state, winfo = step(cfg, state, space.to_env(np.array([a]), state.robot_pos, state.robot_goal))
        assert reward == winfo.reward[0]
        assert info["reward_terms"]["warning_zone"] == winfo.terms.warning_zone[0]
        assert sum(info["reward_terms"].values()) == pytest.approx(reward)
        np.testing.assert_array_equal(obs["robot"], current_joint_state(cfg, state).robot[0])
        if terminated or truncated:
            break


def test_success_terminates_with_goal_reward():
    env = CrowdNavEnv("empty")
    env.reset(seed=0)
    total, steps = 0.0, 0
    while True:
        _, reward, terminated, truncated, info = env.step(STRAIGHT_FULL_SPEED)
        total += reward
        steps += 1
        if terminated or truncated:
            break
    assert terminated and not truncated and info["outcome"] == "success"
    assert steps == 63 and info["time_s"] == pytest.approx(15.75)
    assert reward == pytest.approx(10.0 + 0.01 * 0.25)
    # frozen afterwards: reward 0, same flags
    _, reward, terminated, truncated, info = env.step(STRAIGHT_FULL_SPEED)
    assert reward == 0.0 and terminated and info["outcome"] == "success"


def test_timeout_truncates():
    env = CrowdNavEnv(ScenarioConfig("empty", time_limit_s=1.0))
    env.reset(seed=0)
    for k in range(4):
        _, reward, terminated, truncated, info = env.step(0)  # stop
        assert truncated == (k == 3) and not terminated
    assert info["outcome"] == "timeout" and reward == pytest.approx(-10.0)


def test_collision_terminates():
    env = CrowdNavEnv("grouped-10")
    outcomes = set()
    for seed in range(6):
        env.reset(seed=seed)
        while True:
            _, _reward, terminated, truncated, info = env.step(STRAIGHT_FULL_SPEED)
            if terminated or truncated:
                break
        outcomes.add(info["outcome"])
        if info["outcome"] == "collision":
            assert terminated and not truncated and info["min_gap_m"] < 0
            assert info["reward_terms"]["navigation"] == pytest.approx(-0.25)
    assert "collision" in outcomes


def test_render_rgb_array():
    env = CrowdNavEnv("grouped-10", render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for _ in range(8):
        env.step(STRAIGHT_FULL_SPEED)
    later = env.render()
    assert first.shape == later.shape == (640, 640, 3) and first.dtype == np.uint8
    assert first.std() > 10  # not a blank image
    assert np.mean(np.any(first != later, axis=-1)) > 0.001  # people moved
    assert CrowdNavEnv("empty").render() is None


def test_bad_arguments():
    with pytest.raises(ScenarioError, match="unknown scenario"):
        CrowdNavEnv("nope")
    with pytest.raises(ConfigError, match="render_mode"):
        CrowdNavEnv("empty", render_mode="human")
    with pytest.raises(ConfigError, match="max_humans"):
        CrowdNavEnv("empty", max_humans=0)
    env = CrowdNavEnv("grouped-15", max_humans=10)
    with pytest.raises(ScenarioError, match="15 humans, more than max_humans=10"):
        env.reset(seed=0)
    env = CrowdNavEnv("empty")
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ConfigError, match="outside Discrete"):
        env.step(81)
