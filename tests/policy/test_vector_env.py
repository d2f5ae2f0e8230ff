"""CrowdNavVectorEnv: the batched world as a Gymnasium VectorEnv, checked against Gymnasium's own SyncVectorEnv
over the single-episode CrowdNavEnv (same observations, rewards, flags and info, autoreset included)."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from mesa_deploy.crowd.scenarios import ScenarioConfig
from mesa_deploy.crowd.world import RobotConfig, WorldConfig
from mesa_deploy.errors import ConfigError
from mesa_deploy.policy.gym_env import ENV_ID, CrowdNavEnv
from mesa_deploy.policy.vector_env import CrowdNavVectorEnv

SHORT = ScenarioConfig("grouped-10", time_limit_s=3.0)  # timeouts after 12 steps: many autoresets


def run_both(
    mode: AutoresetMode, scenario, n_envs: int, steps: int, world: WorldConfig | None = None
) -> dict:
    ref = SyncVectorEnv([lambda: CrowdNavEnv(scenario, world) for _ in range(n_envs)], autoreset_mode=mode)
    ours = CrowdNavVectorEnv(n_envs, scenario, world, autoreset_mode=mode)
    assert ours.observation_space == ref.observation_space and ours.action_space == ref.action_space
    assert ours.metadata["autoreset_mode"] == mode
    oa, ia = ref.reset(seed=11)
    ob, ib = ours.reset(seed=11)
    assert data_equivalence(oa, ob) and data_equivalence(ia, ib)
    ref.action_space.seed(5)
    counts = {"ends": 0, "collisions": 0}
    for t in range(steps):
        action = ref.action_space.sample()
        a, b = ref.step(action), ours.step(action)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), a, b):
            assert data_equivalence(x, y), f"step {t}: {name} differs:\n{x}\n{y}"
        assert ours.observation_space.contains(b[0])
        counts["ends"] += int((a[2] | a[3]).sum())
        info = a[4].get("final_info", a[4])
        counts["collisions"] += int((info.get("outcome", np.array([])) == "collision").sum())
    return counts


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_equals_gymnasium_sync_vector_env_with_autoreset(mode):
    counts = run_both(mode, SHORT, 4, 40)
    assert counts["ends"] >= 8  # every sub-environment ended and restarted at least twice


def test_equals_sync_vector_env_with_walls_and_unicycle():
    """Corridor (walls) and the unicycle robot (6 robot features), random actions hit walls and humans."""
    world = WorldConfig(robot=RobotConfig(kinematics="unicycle", v_pref_mps=1.0))
    counts = run_both(AutoresetMode.NEXT_STEP, ScenarioConfig("corridor", time_limit_s=4.0), 3, 40, world)
    assert counts["ends"] >= 6


def test_make_vec_uses_the_batched_env_and_default_autoreset_is_next_step():
    envs = gymnasium.make_vec(
        ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", scenario="circle-crossing"
    )
    assert isinstance(envs.unwrapped, CrowdNavVectorEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = envs.reset(seed=0)
    assert obs["humans"].shape == (3, 5, 7) and list(info["scenario_seed"]) == [0, 1, 2]
    envs.close()


def test_disabled_mode_resets_only_the_masked_sub_environments():
    env = CrowdNavVectorEnv(3, SHORT, autoreset_mode="Disabled")
    obs, _ = env.reset(seed=3)
    stop = np.zeros(3, dtype=np.int64)  # action 0: stand still -> all time out together
    for _ in range(12):
        obs, _, _, truncated, _ = env.step(stop)
    assert truncated.all()
    with pytest.raises(gymnasium.error.ResetNeeded, match="reset_mask"):
        env.step(stop)
    before = {k: v.copy() for k, v in obs.items()}
    obs, info = env.reset(seed=[None, 40, None], options={"reset_mask": np.array([False, True, False])})
    assert list(info["_scenario_seed"]) == [False, True, False] and info["scenario_seed"][1] == 40
    single, _ = CrowdNavEnv(SHORT).reset(seed=40)
    assert data_equivalence({k: v[1] for k, v in obs.items()}, single)
    assert data_equivalence({k: v[0] for k, v in obs.items()}, {k: v[0] for k, v in before.items()})


def test_bad_arguments_are_config_errors():
    with pytest.raises(ConfigError, match="num_envs"):
        CrowdNavVectorEnv(0)
    with pytest.raises(ConfigError, match="autoreset_mode"):
        CrowdNavVectorEnv(2, autoreset_mode="sometimes")
    env = CrowdNavVectorEnv(2, SHORT)
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(np.zeros(2, dtype=np.int64))
    env.reset(seed=0)
    with pytest.raises(ConfigError, match="actions"):
        env.step(np.array([0, 81]))
    with pytest.raises(ConfigError, match="reset options"):
        env.reset(options={"scenario_seed": 3})
