"""Gymnasium ``VectorEnv`` over the batched crowd world: ``num_envs`` episodes advanced by one ``world.step``.

Each sub-environment behaves exactly like :class:`~mesa_deploy.policy.gym_env.CrowdNavEnv` (same spaces,
rewards, flags and episode for a seed), but the ``num_envs`` episodes live in one
:class:`~mesa_deploy.crowd.world.CrowdState` (humans padded to ``max_humans``) and move together, so a step
costs one ORCA / transition kernel call instead of ``num_envs``.

* ``reset(seed=s)`` seeds sub-environment ``i`` with ``s + i`` (a list gives one seed each), as
  :class:`gymnasium.vector.SyncVectorEnv` does: its first episode is ``make_episode(scenario, s + i)``, later
  episodes draw their scenario seed from the sub-environment's own ``np_random``, like ``CrowdNavEnv.reset()``.
  ``options={"reset_mask": mask}`` resets only the masked sub-environments.
* Autoreset (``metadata["autoreset_mode"]``, Gymnasium's definitions):
  ``NEXT_STEP`` (default): the step that ends an episode returns its last observation with ``terminated`` or
  ``truncated``; the next ``step`` ignores that sub-environment's action, starts a new episode and returns its
  first observation with reward 0 and both flags False. ``SAME_STEP``: the ending step already returns the new
  episode's first observation; the last observation and info of the ended episode are in
  ``info["final_obs"]`` / ``info["final_info"]`` (masked by ``info["_final_obs"]``). ``DISABLED``: nothing is
  reset by ``step``; reset finished sub-environments with ``reset(options={"reset_mask": ...})``.
* ``info`` holds, per key, an array over sub-environments plus a boolean ``"_key"`` array saying which entries
  are set (Gymnasium's vector info convention): ``outcome``, ``time_s``, ``min_gap_m``, ``min_wz_gap_m``,
  ``path_increment_m``, ``reward_terms`` (a dict of arrays) after a step, ``scenario_seed`` / ``outcome`` after
  a reset.

Registered as ``gymnasium.make_vec("MesaDeploy/CrowdNav-v0", num_envs=..., vectorization_mode="vector_entry_point")``.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..crowd.scenarios import ScenarioConfig, make_episode
from ..crowd.world import (
    COLLISION,
    OUTCOME_NAMES,
    RUNNING,
    SUCCESS,
    TIMEOUT,
    CrowdState,
    WorldConfig,
    reset,
    step,
)
from ..errors import ConfigError, ScenarioError
from .gym_env import OBS_BOUND, SEED_HIGH, CrowdNavEnv
from .lookahead import current_observation

_OUTCOMES = np.array([OUTCOME_NAMES[k] for k in range(4)], dtype=object)
_STEP_KEYS = ("outcome", "time_s", "min_gap_m", "min_wz_gap_m", "path_increment_m")


class CrowdNavVectorEnv(VectorEnv):
    """``num_envs`` crowd-navigation episodes in one batched world.

    Args:
        num_envs: number of sub-environments (>= 1).
        scenario, world, max_humans: as :class:`~mesa_deploy.policy.gym_env.CrowdNavEnv`.
        autoreset_mode: :class:`gymnasium.vector.AutoresetMode` (or its value string); default ``NEXT_STEP``.

    Raises:
        ConfigError / ScenarioError: as ``CrowdNavEnv``, or a bad ``num_envs`` / ``autoreset_mode``.
    """

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str | ScenarioConfig = "grouped-10",
        world: WorldConfig | None = None,
        max_humans: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ConfigError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            valid = [m.value for m in AutoresetMode]
            raise ConfigError(f"autoreset_mode {autoreset_mode!r} is not known; valid: {valid}") from None
        if render_mode is not None:
            raise ConfigError(
                f"render_mode {render_mode!r} is not supported by the vector env; use CrowdNavEnv"
            )
        single = CrowdNavEnv(scenario, world, max_humans)  # validates and defines the spaces
        self.scenario, self.world, self.max_humans = single.scenario, single.world, single.max_humans
        self.actions = single.actions
        self.num_envs = int(num_envs)
        self.single_observation_space = single.observation_space
        self.single_action_space = single.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"autoreset_mode": mode, "render_fps": 1.0 / self.world.dt_s}
        self.autoreset_mode = mode
        self.render_mode = None
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self.state: CrowdState | None = None

    # ----------------------------------------------------------------------------------------------

    def _episodes(self, idx: np.ndarray, seeds: list[int | None]) -> tuple[list, np.ndarray]:
        """New episodes for sub-environments ``idx`` (seed given: reseed, else draw from its np_random)."""
        episodes, ep_seeds = [], np.empty(len(idx), dtype=np.int64)
        for k, (i, seed) in enumerate(zip(idx, seeds)):
            if seed is not None or self._rngs[i] is None:
                self._rngs[i] = seeding.np_random(seed)[0]
            ep_seed = int(seed) if seed is not None else int(self._rngs[i].integers(0, SEED_HIGH))
            episode = make_episode(self.scenario, ep_seed)
            if episode.n_humans > self.max_humans:
                raise ScenarioError(
                    f"scenario {self.scenario.name!r} seed {ep_seed} has {episode.n_humans} humans, "
                    f"more than max_humans={self.max_humans}"
                )
            episodes.append(episode)
            ep_seeds[k] = ep_seed
        return episodes, ep_seeds

    def _restart(self, idx: np.ndarray, seeds: list[int | None]) -> np.ndarray:
        """Replace the episodes of ``idx`` in the batch; returns their scenario seeds."""
        episodes, ep_seeds = self._episodes(idx, seeds)
        assert self.state is not None
        walls = self.state.walls.shape[1]
        fresh = reset(self.world, episodes, min_humans=self.max_humans, min_walls=walls)
        if fresh.walls.shape[1] > walls:  # a wider wall list: widen the whole batch (NaN rows are padding)
            pad = np.full((self.num_envs, fresh.walls.shape[1] - walls, 4), np.nan)
            self.state.walls = np.concatenate([self.state.walls, pad], axis=1)
        for name, value in fresh.__dict__.items():
            getattr(self.state, name)[idx] = value
        return ep_seeds

    def _observation(self) -> dict[str, np.ndarray]:
        """The clipped joint state of every env (one numba pass, bit for bit the numpy joint state)."""
        assert self.state is not None
        robot, humans, mask = current_observation(
            self.world, self.state, self.state.human_pos.shape[1], OBS_BOUND
        )
        return {"robot": robot, "humans": humans, "mask": mask}

    @staticmethod
    def _put(info: dict[str, Any], key: str, values: Any, where: np.ndarray) -> None:
        """Set ``info[key]`` / ``info["_" + key]`` as Gymnasium's vector envs do: only when some entry is set,
        unset entries 0 (numbers) or None (objects), dicts entry by entry, ``final_obs`` one object per env."""
        if not where.any():
            return
        if key == "final_obs":
            array = np.full(len(where), None, dtype=object)
            for i in np.flatnonzero(where):
                array[i] = {k: v[i] for k, v in values.items()}
        elif isinstance(values, dict):
            array = {}
            for k, v in values.items():
                if not k.startswith("_"):  # masks are rebuilt from ``where``
                    CrowdNavVectorEnv._put(array, k, v, where)
        elif values.dtype == object:
            array = np.where(where, values, None)
        else:
            array = np.where(where, values, np.zeros((), values.dtype))
        if key in info:  # merge with entries already set (other sub-environments)
            if isinstance(array, dict):
                array = {**info[key], **array}
            else:
                array = np.where(where, array, info[key])
            where = where | info["_" + key]
        info[key] = array
        info["_" + key] = where.copy()

    def _reset_info(self, n: int, idx: np.ndarray, ep_seeds: np.ndarray) -> dict[str, Any]:
        where = np.zeros(n, dtype=bool)
        where[idx] = True
        seeds = np.zeros(n, dtype=np.int64)
        seeds[idx] = ep_seeds
        info: dict[str, Any] = {}
        self._put(info, "scenario_seed", seeds, where)
        self._put(info, "outcome", np.full(n, OUTCOME_NAMES[RUNNING], dtype=object), where)
        return info

    # ----------------------------------------------------------------------------------------------

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Start new episodes; returns ``(observations, info)`` (see the module docstring)."""
        n = self.num_envs
        if seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None if seed is None else int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ConfigError(f"reset: {len(seeds)} seeds for num_envs={n}")
        options = {} if options is None else dict(options)
        mask = options.pop("reset_mask", None)
        if options:
            raise ConfigError(f"reset options: unknown key(s) {sorted(options)}; known: ['reset_mask']")
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ConfigError(
                    f"reset_mask must be a bool array of shape ({n},) with a True entry, got {mask!r}"
                )
        if self.state is None or mask is None:
            if seed is not None:
                self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
            idx = np.arange(n)
            episodes, ep_seeds = self._episodes(idx, seeds)
            self.state = reset(self.world, episodes, min_humans=self.max_humans)
            self._autoreset[:] = False
        else:
            idx = np.flatnonzero(mask)
            ep_seeds = self._restart(idx, [seeds[i] for i in idx])
            self._autoreset[idx] = False
        return self._observation(), self._reset_info(n, idx, ep_seeds)

    def step(self, actions):
        """One step of every sub-environment; returns ``(obs, reward, terminated, truncated, info)``."""
        if self.state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        a = np.asarray(actions)
        n = self.num_envs
        if (
            a.shape != (n,)
            or not np.issubdtype(a.dtype, np.integer)
            or (a < 0).any()
            or (a >= self.actions.n).any()
        ):
            raise ConfigError(f"actions must be {n} integers in [0, {self.actions.n}), got {actions!r}")
        if self.autoreset_mode == AutoresetMode.DISABLED and self.state.done.any():
            raise gymnasium.error.ResetNeeded(
                f"sub-environments {np.flatnonzero(self.state.done).tolist()} have ended; reset them with "
                "reset(options={'reset_mask': ...}) (autoreset_mode DISABLED)"
            )
        restart = (
            self._autoreset.copy() if self.autoreset_mode == AutoresetMode.NEXT_STEP else np.zeros(n, bool)
        )
        env_action = self.actions.to_env(a.astype(np.int64), self.state.robot_pos, self.state.robot_goal)
        self.state, out = step(self.world, self.state, env_action)  # ended episodes are frozen
        outcome = self.state.outcome
        reward = out.reward.astype(np.float64)
        terminated = (outcome == SUCCESS) | (outcome == COLLISION)
        truncated = outcome == TIMEOUT
        stepped = ~restart
        ended = stepped & (terminated | truncated)
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        values = {
            "outcome": _OUTCOMES[outcome],
            "time_s": self.state.t_s.copy(),
            "min_gap_m": out.min_gap.copy(),
            "min_wz_gap_m": out.min_wz_gap.copy(),
            "path_increment_m": out.path_increment.copy(),
        }
        terms = {name: np.asarray(v, dtype=np.float64) for name, v in out.terms._asdict().items()}

        def step_info(where: np.ndarray) -> dict[str, Any]:
            info: dict[str, Any] = {}
            for key in _STEP_KEYS:
                self._put(info, key, values[key], where)
            self._put(info, "reward_terms", terms, where)
            return info

        # SAME_STEP: an ended sub-environment reports its new episode's reset info, the ended one in final_*
        info = step_info(stepped & ~ended if same_step else stepped)
        if same_step and ended.any():
            self._put(info, "final_obs", self._observation(), ended)
            self._put(info, "final_info", step_info(ended), ended)
            restart = ended
        if restart.any():
            idx = np.flatnonzero(restart)
            ep_seeds = self._restart(idx, [None] * len(idx))
            if not same_step:
                reward[idx] = 0.0
                terminated[idx] = False
                truncated[idx] = False
            for key, value in self._reset_info(n, idx, ep_seeds).items():
                if not key.startswith("_"):
                    self._put(info, key, value, restart)
        self._autoreset = terminated | truncated
        return self._observation(), reward, terminated, truncated, info
