"""Benchmark runner: every method on the same seeded test episodes, chunked over processes or a Ray cluster.

Work unit: one method × one chunk of consecutive seeds, run as *one* batched rollout
(:func:`run_chunk`). Chunks go to a backend:

* ``process`` (default): a ``spawn`` process pool with ``workers`` processes;
* ``ray``: ``ray.remote`` tasks on a local Ray (``ray.init(num_cpus=workers)``) or a cluster
  (``--address``); Ray is the optional extra ``mesa-deploy[ray]``; the package must be installed on every
  node;
* ``serial``: in this process (tests, debugging).

An episode's numbers depend on its seed only (see :mod:`.methods`), so every backend, chunk size and
worker count gives the same per-episode table, which :func:`evaluate` returns in seed order.
Test seeds are ``[seed_base, seed_base + episodes)`` and must stay below the validation stream
(:data:`~mesa_deploy.crowd.presets.VAL_SEED_BASE`), so they never overlap training or validation episodes.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import multiprocessing as mp
import os
import sys
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import numpy as np
from tqdm import tqdm

from ..config import to_dict
from ..crowd.presets import TEST_SEED_BASE, VAL_SEED_BASE
from ..crowd.rollout import rollout
from ..crowd.scenarios import ScenarioConfig, make_episode
from ..crowd.world import WorldConfig
from ..errors import ConfigError
from .methods import AliveOnly, MethodSpec, build_policy
from .metrics import MetricConfig, episode_metrics

Backend = Literal["process", "ray", "serial"]


@dataclass(frozen=True)
class EvalSpec:
    """What to evaluate. Two specs with equal :meth:`fingerprint` produce identical per-episode results."""

    scenario: ScenarioConfig
    methods: tuple[MethodSpec, ...]
    episodes: int = 500
    seed_base: int = TEST_SEED_BASE
    world: WorldConfig = field(default_factory=WorldConfig)
    metrics: MetricConfig = field(default_factory=MetricConfig)

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {self.episodes!r}")
        if self.seed_base < 0 or self.seed_base + self.episodes > VAL_SEED_BASE:
            raise ConfigError(
                f"test seeds [{self.seed_base}, {self.seed_base + self.episodes}) must lie in [0, {VAL_SEED_BASE}) "
                f"(validation and training seeds start at {VAL_SEED_BASE}); check --seed-base/--episodes"
            )
        names = [m.name for m in self.methods]
        if not names or len(set(names)) != len(names):
            raise ConfigError(f"--policies must name at least one method, each once; got {names}")

    @property
    def seeds(self) -> list[int]:
        return list(range(self.seed_base, self.seed_base + self.episodes))

    def describe(self) -> dict[str, Any]:
        """Plain-data description (with each checkpoint's file SHA-256) for summary.json."""
        return {
            "scenario": to_dict(self.scenario),
            "world": to_dict(self.world),
            "metrics": to_dict(self.metrics),
            "episodes": self.episodes,
            "seed_base": self.seed_base,
            "methods": [
                {"name": m.name, "checkpoint": m.checkpoint, "sha256": file_sha256(m.checkpoint)}
                for m in self.methods
            ],
        }

    def fingerprint(self) -> str:
        """Hash of everything that determines the results: checkpoint *contents* (not their paths) and
        the source of the code that computes them (:func:`code_sha256`), so results saved before a
        change of, say, the network's arithmetic are not reused after it."""
        d = self.describe()
        d["methods"] = [{"name": m["name"], "sha256": m["sha256"]} for m in d["methods"]]
        d["code"] = code_sha256()
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


# under mesa_deploy/: the code the benchmark's results depend on (world, policies, metrics, seeds, config parsing)
RESULT_CODE = ("config.py", "crowd", "policy", "evaluate", "learn/config.py")


@lru_cache(maxsize=4)
def code_sha256(root: Path | None = None) -> str:
    """SHA-256 over the ``.py`` files of :data:`RESULT_CODE` under ``root`` (default: this package),
    relative path and bytes of each, in sorted order."""
    root = root or Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for entry in RESULT_CODE:
        base = root / entry
        for f in sorted(base.rglob("*.py")) if base.is_dir() else [base] if base.is_file() else []:
            h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def file_sha256(path: str | None) -> str | None:
    if path is None:
        return None
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read checkpoint ({exc.strerror or exc})") from exc


@dataclass(frozen=True)
class ChunkTask:
    """One work unit: a method on consecutive seeds (picklable; workers rebuild everything from it)."""

    method: MethodSpec
    scenario: ScenarioConfig
    world: WorldConfig
    metrics: MetricConfig
    seeds: tuple[int, ...]


@lru_cache(maxsize=16)
def _policy(method: MethodSpec, world: WorldConfig):
    return build_policy(method, world)


def _one_thread() -> None:
    import torch

    from .. import malloc_tuning

    malloc_tuning.tune()  # spawned workers start with glibc's defaults
    torch.set_num_threads(1)


def run_chunk(task: ChunkTask) -> dict[str, np.ndarray]:
    """Roll out ``task.seeds`` as one batch and return their per-episode metric columns (seed order).

    Sets torch to one thread in the calling process (a worker), so results do not depend on thread count.
    """
    _one_thread()
    policy = AliveOnly(_policy(task.method, task.world))
    episodes = [make_episode(task.scenario, s) for s in task.seeds]
    return episode_metrics(rollout(task.world, episodes, policy), task.metrics)


def chunk_seeds(seeds: list[int], chunk_size: int) -> list[tuple[int, ...]]:
    """Consecutive chunks of at most ``chunk_size`` seeds."""
    if chunk_size < 1:
        raise ConfigError(f"--chunk-size must be >= 1, got {chunk_size!r}")
    return [tuple(seeds[i : i + chunk_size]) for i in range(0, len(seeds), chunk_size)]


def _concat(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _run_process(tasks: list[ChunkTask], workers: int, bar: tqdm) -> list[dict]:
    out: list[dict | None] = [None] * len(tasks)
    ctx = mp.get_context("spawn")  # no fork after torch/numba have started threads
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_one_thread) as pool:
        futures = {pool.submit(run_chunk, t): i for i, t in enumerate(tasks)}
        for fut in cf.as_completed(futures):
            i = futures[fut]
            out[i] = fut.result()
            bar.update(len(tasks[i].seeds))
    return out  # type: ignore[return-value]


# Ray on Linux binds a local cluster's services to the machine's network address, not to loopback;
# with this (read when ray is imported) a local cluster stays on 127.0.0.1, as everything else here does.
RAY_LOOPBACK_ENV = ("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")


def _run_ray(tasks: list[ChunkTask], workers: int, address: str | None, bar: tqdm) -> list[dict]:
    if not address and "ray" not in sys.modules:
        os.environ.setdefault(*RAY_LOOPBACK_ENV)
    try:
        import ray
    except ImportError as exc:
        raise ConfigError("--backend ray needs Ray: pip install 'mesa-deploy[ray]'") from exc
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        remote = ray.remote(num_cpus=1)(run_chunk)
        refs = [remote.remote(t) for t in tasks]
        index = {r: i for i, r in enumerate(refs)}
        out: list[dict | None] = [None] * len(tasks)
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for r in done:
                out[index[r]] = ray.get(r)
                bar.update(len(tasks[index[r]].seeds))
        return out  # type: ignore[return-value]
    finally:
        if started:
            ray.shutdown()


@dataclass
class EvalResult:
    spec: EvalSpec
    columns: dict[str, dict[str, np.ndarray]]  # method name -> per-episode columns in seed order
    wall_s: float
    backend: str
    workers: int


def evaluate(
    spec: EvalSpec,
    *,
    backend: Backend = "process",
    workers: int = 2,
    chunk_size: int = 25,
    address: str | None = None,
    progress: bool = True,
) -> EvalResult:
    """Run every method of ``spec`` on its seeds; see the module docstring for backends.

    Raises:
        ConfigError: bad backend/worker/chunk settings or a method that cannot be built (checked here,
            before any worker starts).
    """
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers!r}")
    for m in spec.methods:  # fail fast on missing/mismatched checkpoints
        build_policy(m, spec.world)
    chunks = chunk_seeds(spec.seeds, chunk_size)
    tasks = [ChunkTask(m, spec.scenario, spec.world, spec.metrics, c) for m in spec.methods for c in chunks]
    t0 = time.perf_counter()
    total = spec.episodes * len(spec.methods)
    with tqdm(total=total, unit="ep", disable=not progress, desc=f"eval {spec.scenario.name}") as bar:
        if backend == "serial":
            import torch

            threads = torch.get_num_threads()
            try:
                parts = []
                for t in tasks:
                    parts.append(run_chunk(t))
                    bar.update(len(t.seeds))
            finally:
                torch.set_num_threads(threads)
        elif backend == "process":
            parts = _run_process(tasks, workers, bar)
        elif backend == "ray":
            parts = _run_ray(tasks, workers, address, bar)
        else:
            raise ConfigError(f"--backend must be one of process, ray, serial; got {backend!r}")
    wall = time.perf_counter() - t0
    columns = {}
    for k, m in enumerate(spec.methods):
        columns[m.name] = _concat(parts[k * len(chunks) : (k + 1) * len(chunks)])
    return EvalResult(spec, columns, wall, backend, workers)
