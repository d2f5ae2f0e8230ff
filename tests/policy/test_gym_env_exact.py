"""CrowdNavEnv against a reference adapter built from the pure functions (world.step, ActionSpace.to_env,
joint_state), over many random steps and episodes: observations bit for bit, rewards, flags and infos equal."""

from __future__ import annotations

import numpy as np
import pytest

from mesa_deploy.crowd.scenarios import ScenarioConfig, make_episode
from mesa_deploy.crowd.world import (
    COLLISION,
    OUTCOME_NAMES,
    SUCCESS,
    TIMEOUT,
    RobotConfig,
    WorldConfig,
    reset,
    step,
)
from mesa_deploy.policy.actions import ActionSpace
from mesa_deploy.policy.gym_env import OBS_BOUND, CrowdNavEnv
from mesa_deploy.policy.joint_state import HUMAN_DIM
from mesa_deploy.policy.lookahead import current_joint_state


class Reference:
    """The adapter written with the pure numpy functions only."""

    def __init__(self, scenario: ScenarioConfig, cfg: WorldConfig, max_humans: int):
        self.scenario, self.cfg, self.max_humans = scenario, cfg, max_humans
        rc = cfg.robot
        self.space = ActionSpace(rc.kinematics, rc.v_pref_mps, rc.w_max_radps, cfg.dt_s)

    def observation(self) -> dict[str, np.ndarray]:
        js = current_joint_state(self.cfg, self.state)
        n = js.humans.shape[1]
        humans = np.zeros((self.max_humans, HUMAN_DIM), dtype=np.float32)
        mask = np.zeros(self.max_humans, dtype=np.int8)
        humans[:n], mask[:n] = js.humans[0], js.mask[0]
        robot = np.clip(js.robot[0], -OBS_BOUND, OBS_BOUND).astype(np.float32)
        return {"robot": robot, "humans": np.clip(humans, -OBS_BOUND, OBS_BOUND), "mask": mask}

    def reset(self, seed: int) -> dict[str, np.ndarray]:
        self.state = reset(self.cfg, [make_episode(self.scenario, seed)])
        return self.observation()

    def step(self, a: int):
        env_action = self.space.to_env(np.array([a]), self.state.robot_pos, self.state.robot_goal)
        self.state, info = step(self.cfg, self.state, env_action)
        outcome = int(self.state.outcome[0])
        out_info = {
            "outcome": OUTCOME_NAMES[outcome],
            "time_s": float(self.state.t_s[0]),
            "reward_terms": {k: float(v[0]) for k, v in info.terms._asdict().items()},
            "min_gap_m": float(info.min_gap[0]),
            "min_wz_gap_m": float(info.min_wz_gap[0]),
            "path_increment_m": float(info.path_increment[0]),
        }
        terminated, truncated = outcome in (SUCCESS, COLLISION), outcome == TIMEOUT
        return self.observation(), float(info.reward[0]), terminated, truncated, out_info


def _assert_obs_identical(got: dict, want: dict) -> None:
    assert got.keys() == want.keys()
    for key, w in want.items():
        g = got[key]
        assert g.dtype == w.dtype and g.shape == w.shape, key
        if g.dtype == np.float32:  # bit for bit: -0.0 and NaN payloads included
            g, w = g.view(np.uint32), w.view(np.uint32)
        np.testing.assert_array_equal(g, w, err_msg=key)


def _same_info(got: dict, want: dict) -> bool:
    """Equal keys and values, floats compared as bit patterns (so NaN == NaN, inf == inf)."""
    if got.keys() != want.keys():
        return False
    for k, w in want.items():
        g = got[k]
        if isinstance(w, dict):
            if not _same_info(g, w):
                return False
        elif isinstance(w, float):
            if type(g) is not float or np.float64(g).tobytes() != np.float64(w).tobytes():
                return False
        elif g != w:
            return False
    return True


@pytest.mark.parametrize(
    "scenario, kinematics, human_model, visible",
    [
        ("grouped-10", "holonomic", "orca", False),
        ("grouped-15", "unicycle", "orca", False),
        ("corridor", "holonomic", "orca", False),
        ("empty", "holonomic", "orca", False),
        ("circle-crossing", "holonomic", "social_force", True),
    ],
)
def test_random_steps_equal_the_reference(scenario, kinematics, human_model, visible):
    cfg = WorldConfig(robot=RobotConfig(kinematics=kinematics, visible=visible), human_model=human_model)
    sc = ScenarioConfig(scenario)
    env = CrowdNavEnv(sc, world=cfg, max_humans=max(1, make_episode(sc, 0).n_humans) + 2)
    ref = Reference(sc, cfg, env.max_humans)
    rng = np.random.default_rng(11)
    steps, outcomes = 0, []
    for seed in range(8):
        obs, _ = env.reset(seed=seed)
        _assert_obs_identical(obs, ref.reset(seed))
        p_random = 0.5 if seed % 2 else 0.03  # any action, else full speed at most 1/8 turn off the goal
        for t in range(400):
            a = int(rng.integers(81)) if rng.random() < p_random else int(1 + 4 * 16 + rng.integers(-2, 3))
            got, want = env.step(a), ref.step(a)
            _assert_obs_identical(got[0], want[0])
            assert got[1:4] == want[1:4], f"seed {seed} step {t}: {got[1:4]} != {want[1:4]}"
            assert _same_info(got[4], want[4]), f"seed {seed} step {t}:\n{got[4]}\n{want[4]}"
            steps += 1
            if got[2] or got[3]:
                outcomes.append(got[4]["outcome"])
                break
    assert steps > 100 and len(outcomes) >= 6 and len(set(outcomes)) >= 2, outcomes
    stepped_past_the_end = env.step(0), ref.step(0)  # frozen after the end: world.step's masked path
    _assert_obs_identical(stepped_past_the_end[0][0], stepped_past_the_end[1][0])
    assert stepped_past_the_end[0][1:4] == stepped_past_the_end[1][1:4]
    assert _same_info(stepped_past_the_end[0][4], stepped_past_the_end[1][4])
