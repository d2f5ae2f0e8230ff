"""RL episode collection on workers: in this process (``serial``), a local process pool (``process``) or Ray
(``ray``, local or a cluster at ``address``).

Results for a given run seed do not depend on the backend or the worker count:

* a round's episodes are cut into chunks of ``collect_chunk_episodes`` consecutive episode indices; the chunks
  are fixed by the config, never by the number of workers;
* each chunk is one batched :func:`~.collect.collect` call with the round's weights and its own exploration
  generator, seeded from ``(run seed, index of the chunk's first episode)``; its episode seeds are
  ``TrainConfig.rl_seed(episode index)``;
* every chunk runs with one torch thread, whatever process it lands in, so its products are the same floats;
* the results are gathered in chunk (= episode) order before anything is pushed to the replay memory.

A chunk's result is a pure function of (weights, chunk), so a cluster of any size returns the same transitions.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from ..crowd.scenarios import ScenarioConfig
from ..crowd.world import WorldConfig
from ..errors import ConfigError
from .collect import Collected, collect

__all__ = ["ChunkTask", "Collector", "chunk_rng", "collect_chunk", "round_chunks"]

EXPLORE_STREAM = 0x6578706C  # separates the exploration generators from every other use of the run seed


@dataclass(frozen=True)
class ChunkTask:
    policy: str  # network name
    net_kwargs: dict[str, Any]  # make_network config fields (robot_dim, n_actions)
    weights: dict[str, torch.Tensor]
    world: WorldConfig
    scenario: ScenarioConfig
    seeds: tuple[int, ...]  # episode seeds, in episode order
    epsilon: float
    explore_top_k: int
    rng_key: tuple[int, int]  # (run seed, first episode index)


def chunk_rng(run_seed: int, first_episode: int) -> np.random.Generator:
    """The exploration generator of the chunk whose first episode is ``first_episode``."""
    return np.random.default_rng([EXPLORE_STREAM, run_seed, first_episode])


def round_chunks(first_episode: int, n: int, chunk: int) -> list[tuple[int, int]]:
    """``(first episode, count)`` of each chunk of the round ``[first_episode, first_episode + n)``."""
    if chunk < 1:
        raise ConfigError(f"train.collect_chunk_episodes must be >= 1, got {chunk!r}")
    return [(a, min(chunk, first_episode + n - a)) for a in range(first_episode, first_episode + n, chunk)]


def _one_thread() -> None:
    from .. import malloc_tuning

    malloc_tuning.tune()  # spawned workers start with glibc's defaults
    torch.set_num_threads(1)


def collect_chunk(task: ChunkTask) -> Collected:
    """Collect one chunk with ε-greedy lookahead (one torch thread; restored afterwards in this process)."""
    from ..policy.networks import make_network
    from ..policy.value_policy import ValuePolicy, action_space_for

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        net = make_network(task.policy, **task.net_kwargs)
        net.load_state_dict(task.weights)
        net.eval()
        policy = ValuePolicy(
            net,
            action_space_for(task.world),
            epsilon=task.epsilon,
            explore_top_k=task.explore_top_k,
            rng=chunk_rng(*task.rng_key),
        )
        return collect(task.world, task.scenario, list(task.seeds), policy, lambda w, s, a: policy.last.best)
    finally:
        torch.set_num_threads(threads)


# Ray on Linux binds a local cluster's services to the machine's network address, not to loopback;
# with this (read when ray is imported) a local cluster stays on 127.0.0.1.
RAY_LOOPBACK_ENV = ("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")


class Collector:
    """Runs :class:`ChunkTask` lists on a backend and returns their results in task order. Keeps its pool
    (or Ray connection) across rounds; call :meth:`close` at the end."""

    def __init__(self, backend: str, workers: int, address: str | None = None):
        if backend not in ("serial", "process", "ray"):
            raise ConfigError(f"--backend must be one of process, ray, serial; got {backend!r}")
        if workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {workers!r}")
        self.backend, self.workers, self.address = backend, workers, address
        self._pool: cf.ProcessPoolExecutor | None = None
        self._ray = None
        self._ray_started = False
        self._remote = None

    def map(self, tasks: list[ChunkTask]) -> list[Collected]:
        if self.backend == "serial" or (self.backend == "process" and self.workers == 1):
            return [collect_chunk(t) for t in tasks]
        if self.backend == "process":
            if self._pool is None:
                ctx = mp.get_context("spawn")  # no fork after torch has started threads
                self._pool = cf.ProcessPoolExecutor(
                    max_workers=self.workers, mp_context=ctx, initializer=_one_thread
                )
            return list(self._pool.map(collect_chunk, tasks))
        return self._map_ray(tasks)

    def _map_ray(self, tasks: list[ChunkTask]) -> list[Collected]:
        if self._ray is None:
            if not self.address and "ray" not in sys.modules:
                os.environ.setdefault(*RAY_LOOPBACK_ENV)
            try:
                import ray
            except ImportError as exc:
                raise ConfigError("--backend ray needs Ray: pip install 'mesa-deploy[ray]'") from exc
            if not ray.is_initialized():
                if self.address:
                    ray.init(address=self.address, log_to_driver=False)
                else:
                    ray.init(num_cpus=self.workers, include_dashboard=False, log_to_driver=False)
                self._ray_started = True
            self._ray = ray
            self._remote = ray.remote(num_cpus=1)(collect_chunk)
        return self._ray.get([self._remote.remote(t) for t in tasks])  # in task order

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
        if self._ray is not None and self._ray_started:
            self._ray.shutdown()
        self._ray = None
