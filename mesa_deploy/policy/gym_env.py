"""Gymnasium adapter: one episode of the batched crowd world (B = 1) as a ``gymnasium.Env``.

The world itself stays functional (:func:`~mesa_deploy.crowd.world.reset` / :func:`~mesa_deploy.crowd.world.step`
on an explicit :class:`~mesa_deploy.crowd.world.CrowdState`); this class only holds the current state and translates:

* action: ``Discrete(81)``, an index into :class:`~mesa_deploy.policy.actions.ActionSpace` (holonomic:
  stop + 5 speeds × 16 headings relative to the goal direction; unicycle: stop + 5 speeds × 16 rotations);
* observation: the robot-centric joint state of paper eq. 1 (:func:`~mesa_deploy.policy.joint_state.joint_state`)
  as a ``Dict`` with ``"robot"`` Box(R,) float32 (R = 5 holonomic, 6 unicycle), ``"humans"``
  Box(N_max, 7) float32 sorted farthest → nearest with zero rows for padding, and ``"mask"``
  MultiBinary(N_max) (1 = real human). Values are clipped to ±``OBS_BOUND`` so they always lie in the
  (finite) Box; nothing in the arenas comes near it;
* ``reset(seed=s)`` builds the episode ``make_episode(scenario, s)`` — the same episode the CLI and the
  benchmark get for seed ``s``; ``reset()`` without a seed draws the scenario seed from ``self.np_random``;
* ``step`` returns the world's reward (paper eqs. 5–9), ``terminated`` on success or collision,
  ``truncated`` on timeout, and ``info`` with the outcome name, the reward terms, the closest surface gap
  along the step and the warning-zone gap.

A step of a running episode and the observation each run as one numba pass
(:func:`~mesa_deploy.crowd.running_step.step_running`, :func:`~mesa_deploy.policy.joint_state.observation`),
bit for bit what ``world.step`` and ``joint_state`` give (tests/policy/test_gym_env_exact.py).

Registered as ``gymnasium.make("MesaDeploy/CrowdNav-v0", scenario="grouped-10")``; the batched
:class:`~mesa_deploy.policy.vector_env.CrowdNavVectorEnv` is its vector entry point
(``gymnasium.make_vec(ENV_ID, num_envs=B, vectorization_mode="vector_entry_point")``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from ..crowd.reward import RewardTerms
from ..crowd.running_step import running_step_params, step_running
from ..crowd.scenarios import ScenarioConfig, make_episode
from ..crowd.world import COLLISION, OUTCOME_NAMES, SUCCESS, TIMEOUT, CrowdState, WorldConfig, reset, step
from ..errors import ConfigError, ScenarioError
from .actions import ActionSpace
from .joint_state import HUMAN_DIM, robot_dim
from .lookahead import current_observation

ENV_ID = "MesaDeploy/CrowdNav-v0"
OBS_BOUND = 1.0e3  # |feature| bound of the observation Boxes (m, m/s) [-]
SEED_HIGH = 2**31 - 1  # scenario seeds drawn by reset() without a seed lie in [0, SEED_HIGH)
_TERM_NAMES = RewardTerms._fields


class CrowdNavEnv(gymnasium.Env):
    """One crowd-navigation episode.

    Args:
        scenario: scenario name or :class:`ScenarioConfig` (default ``"grouped-10"``).
        world: world config (robot kinematics, crowd model, reward); default :class:`WorldConfig`.
        max_humans: N_max, the padded length of ``"humans"``/``"mask"``; default: the number of humans of
            the scenario's seed-0 episode (at least 1, so the ``empty`` scenario has one masked slot).
        render_mode: ``None`` or ``"rgb_array"`` ((H, W, 3) uint8 frames).

    Raises:
        ConfigError / ScenarioError: unknown scenario, bad render mode, ``max_humans`` < 1, or an episode
        with more humans than ``max_humans``.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        scenario: str | ScenarioConfig = "grouped-10",
        world: WorldConfig | None = None,
        max_humans: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.scenario = ScenarioConfig(name=scenario) if isinstance(scenario, str) else scenario
        self.world = WorldConfig() if world is None else world
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode {render_mode!r} is not supported; use None or 'rgb_array'")
        self.render_mode = render_mode
        if max_humans is None:
            max_humans = max(1, make_episode(self.scenario, 0).n_humans)
        if isinstance(max_humans, bool) or not isinstance(max_humans, (int, np.integer)) or max_humans < 1:
            raise ConfigError(f"max_humans must be an integer >= 1, got {max_humans!r}")
        self.max_humans = int(max_humans)
        rc = self.world.robot
        self.actions = ActionSpace(rc.kinematics, rc.v_pref_mps, rc.w_max_radps, self.world.dt_s)
        self.action_space = spaces.Discrete(self.actions.n)
        R, N = robot_dim(rc.kinematics), self.max_humans
        self.observation_space = spaces.Dict(
            {
                "robot": spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(R,), dtype=np.float32),
                "humans": spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(N, HUMAN_DIM), dtype=np.float32),
                "mask": spaces.MultiBinary(N),
            }
        )
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.world.dt_s}
        self.state: CrowdState | None = None
        self._params = running_step_params(self.world)
        self._path: list[np.ndarray] = []
        self._extent: tuple[float, float, float, float] | None = None

    # ----------------------------------------------------------------------------------------------

    def _observation(self) -> dict[str, np.ndarray]:
        """The observation of the current state (one numba pass)."""
        assert self.state is not None
        robot, humans, mask = current_observation(self.world, self.state, self.max_humans, OBS_BOUND)
        return {"robot": robot[0], "humans": humans[0], "mask": mask[0]}

    def _env_action(self, a: int) -> np.ndarray:
        """``ActionSpace.to_env`` of the one action ``a`` (the same numpy operations, so the same numbers)."""
        speed, angle = self.actions.table[a]
        if self.actions.kinematics == "unicycle":
            return np.array([[speed, angle]])
        d = self.state.robot_goal - self.state.robot_pos
        ang = np.arctan2(d[..., 1], d[..., 0]) + angle
        return np.array([[speed * np.cos(ang)[0], speed * np.sin(ang)[0]]])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start episode ``make_episode(scenario, seed)`` (seed drawn from ``np_random`` when None).

        ``options`` may hold ``{"scenario_seed": int}`` to pick the episode without reseeding the env.
        Returns ``(observation, info)``; info has ``scenario_seed`` and ``outcome`` ("running").
        """
        super().reset(seed=seed)
        options = {} if options is None else dict(options)
        unknown = sorted(set(options) - {"scenario_seed"})
        if unknown:
            raise ConfigError(f"reset options: unknown key(s) {unknown}; known: ['scenario_seed']")
        if "scenario_seed" in options:
            ep_seed = options["scenario_seed"]
        elif seed is not None:
            ep_seed = seed
        else:
            ep_seed = int(self.np_random.integers(0, SEED_HIGH))
        episode = make_episode(self.scenario, ep_seed)
        if episode.n_humans > self.max_humans:
            raise ScenarioError(
                f"scenario {self.scenario.name!r} seed {ep_seed} has {episode.n_humans} humans, "
                f"more than max_humans={self.max_humans}"
            )
        self.state = reset(self.world, [episode])
        self._path = [self.state.robot_pos[0].copy()]
        self._extent = None
        return self._observation(), {"scenario_seed": int(ep_seed), "outcome": OUTCOME_NAMES[0]}

    def step(self, action):
        """Advance by ``world.dt_s``. Returns ``(obs, reward, terminated, truncated, info)``.

        After the episode ended the world is frozen: further steps return reward 0 and the same flags.
        """
        if self.state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        a = int(action)
        if not 0 <= a < self.actions.n:
            raise ConfigError(f"action {action!r} is outside Discrete({self.actions.n})")
        if self.state.outcome[0]:  # ended: world.step keeps it frozen (reward 0, same flags)
            self.state, info = step(self.world, self.state, self._env_action(a))
        else:
            self.state, info = step_running(self.world, self._params, self.state, self._env_action(a))
        self._path.append(self.state.robot_pos[0].copy())
        outcome = int(self.state.outcome[0])
        terms = {name: float(value[0]) for name, value in zip(_TERM_NAMES, info.terms)}
        out_info = {
            "outcome": OUTCOME_NAMES[outcome],
            "time_s": float(self.state.t_s[0]),
            "reward_terms": terms,
            "min_gap_m": float(info.min_gap[0]),
            "min_wz_gap_m": float(info.min_wz_gap[0]),
            "path_increment_m": float(info.path_increment[0]),
        }
        terminated = outcome in (SUCCESS, COLLISION)
        truncated = outcome == TIMEOUT
        return self._observation(), float(info.reward[0]), terminated, truncated, out_info

    def render(self) -> np.ndarray | None:
        """(H, W, 3) uint8 image of the current state in ``"rgb_array"`` mode, else None."""
        if self.render_mode != "rgb_array":
            return None
        if self.state is None:
            raise gymnasium.error.ResetNeeded("call reset() before render()")
        from ..crowd.render import arena_extent, frame_rgb, scene_from_state

        scene, frame = scene_from_state(
            self.state,
            0,
            self.world.robot.radius_m,
            self.world.warning_zone,
            np.asarray(self._path),
            label=f"{self.scenario.name}",
        )
        if self._extent is None:  # fixed for the whole episode: everyone's start and goal
            act = self.state.human_active[0]
            self._extent = arena_extent(
                scene, [self.state.human_pos[0, act], self.state.human_goal[0, act]], 1.0
            )
        return frame_rgb(scene, frame, self._extent)


if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        ENV_ID,
        entry_point="mesa_deploy.policy.gym_env:CrowdNavEnv",
        vector_entry_point="mesa_deploy.policy.vector_env:CrowdNavVectorEnv",
    )
