"""Imitation then value RL for every crowd value network (paper §IV-A; CrowdNav's two phases).

Algorithm
---------
1. **Imitation**: ``il_episodes`` ORCA-robot demonstrations, each visited state labelled with its
   Monte-Carlo return (value target) and the nearest discrete action (policy-head target);
   ``il_epochs`` epochs of mini-batch regression (SGD + momentum, lr ``il_lr``).
2. **RL**: rounds of ``parallel_episodes`` episodes collected at once with ε-greedy one-step lookahead
   (ε linear ``epsilon_start → epsilon_end`` over ``epsilon_decay_episodes``); transitions go to a replay
   memory; after ``rl_warmup_episodes``, ``updates_per_episode`` mini-batches of ``rl_batch_size`` per
   collected episode regress V(s) on ``r + γ̄ V_target(s')`` (TD(0), target network refreshed every
   ``target_update_episodes``). MeSA's policy head is trained alongside by cross-entropy on the greedy
   lookahead choice, so a one-pass mode exists.

Logging and persistence
-----------------------
``out_dir/log.csv`` (one row per RL round / IL epoch, with the machine's 1-minute load average),
``phases.json`` (wall time, units done and load average of each phase: demonstrations, imitation,
reinforcement, validation; summed over resumed runs; :mod:`.phase_log`), ``curves.png``, ``best.pt`` /
``last.pt`` (model checkpoints with the full config; with ``keep_validated`` also ``val_<episode>.pt`` per
validation), ``train_state.pt`` (everything needed to resume: networks, optimiser, replay memory, RNG
states, counters; written atomically every ``il_checkpoint_epochs`` imitation epochs and every
``checkpoint_interval_episodes`` RL episodes). A wall-time budget (``run(max_wall_s=…)``,
:mod:`.wall_budget`) stops the run cleanly at the next epoch or round: state saved, the current network
validated and saved as ``last.pt`` (and ``best.pt`` if best), ``stopped`` and ``summary.json`` say where.

RL episodes are collected in chunks on a :class:`~.parallel.Collector` (this process, a process pool or Ray);
the results do not depend on where the chunks run (see :mod:`.parallel`).
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from ..config import to_dict
from ..crowd.presets import VAL_SEED_BASE
from ..crowd.world import WorldConfig
from ..errors import TrainingError
from ..policy.baselines import OrcaRobot
from ..policy.joint_state import HUMAN_DIM, robot_dim
from ..policy.lookahead import current_joint_state
from ..policy.networks import make_network
from ..policy.value_policy import ValuePolicy, action_space_for, to_tensors
from .collect import collect, monte_carlo_returns, n_step_transitions, outcome_rates
from .config import TrainConfig
from .memory import Batch, ReplayMemory, concat_batches
from .parallel import ChunkTask, Collector, round_chunks
from .phase_log import PhaseLog
from .wall_budget import WallBudget

LOG_FIELDS = [
    "phase",
    "episode",
    "epoch",
    "epsilon",
    "loss",
    "value_loss",
    "policy_loss",
    "train_sr",
    "train_cr",
    "val_sr",
    "val_cr",
    "val_to",
    "val_time_s",
    "val_return",
    "head_agreement",
    "memory",
    "wall_s",
    "load1",
]


def _optimizer(cfg: TrainConfig, params, lr: float) -> torch.optim.Optimizer:
    if cfg.optimizer == "adam":
        return torch.optim.Adam(params, lr=lr)
    return torch.optim.SGD(params, lr=lr, momentum=0.9)


def _has_head(net: torch.nn.Module) -> bool:
    return hasattr(net, "forward_with_policy")


def train_step(
    net: torch.nn.Module,
    target: torch.nn.Module | None,
    opt: torch.optim.Optimizer,
    batch: Batch,
    discount: float,
    head_weight: float,
) -> tuple[float, float]:
    """One regression step; returns (value loss, policy loss)."""
    y = torch.from_numpy(batch.reward.astype(np.float32))
    nxt = None
    if target is not None:
        nxt = (*to_tensors(batch.next_state), torch.from_numpy(np.asarray(batch.terminal, bool)))
    return train_step_tensors(
        net,
        target,
        opt,
        to_tensors(batch.state),
        y,
        nxt,
        torch.from_numpy(batch.action),
        discount,
        head_weight,
    )


def train_step_tensors(
    net: torch.nn.Module,
    target: torch.nn.Module | None,
    opt: torch.optim.Optimizer,
    state: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    y: torch.Tensor,
    next_state: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor] | None,
    labels: torch.Tensor,
    discount: float,
    head_weight: float,
) -> tuple[float, float]:
    """:func:`train_step` on tensors: ``state`` (robot, humans, mask), value targets ``y`` (B,) (the reward
    when ``target`` is given), ``next_state`` (robot, humans, mask, terminal) for the TD target
    ``y + γ̄ V_target(s') (1 − terminal)`` (paper eq. 3), action ``labels`` (B,), -1 = none."""
    r, h, m = state
    if target is not None:
        with torch.no_grad():
            nv = target(*next_state[:3])
        y = y + discount * nv * (~next_state[3]).float()
    if _has_head(net):
        v, logits = net.forward_with_policy(r, h, m)
    else:
        v, logits = net(r, h, m), None
    value_loss = torch.nn.functional.mse_loss(v, y)
    loss = value_loss
    policy_loss = torch.zeros(())
    if logits is not None and head_weight > 0 and bool((labels >= 0).any()):
        keep = labels >= 0
        policy_loss = torch.nn.functional.cross_entropy(logits[keep], labels[keep])
        loss = loss + head_weight * policy_loss
    if not bool(torch.isfinite(loss)):
        raise TrainingError(
            f"training diverged: non-finite loss (value {float(value_loss.detach()):g}, policy "
            f"{float(policy_loss.detach()):g}); stopped, nothing saved from here on (best.pt keeps the last "
            "finite model, if any). Check the learning rates il_lr / rl_lr and the reward settings"
        )
    opt.zero_grad()
    loss.backward()
    opt.step()
    return float(value_loss.detach()), float(policy_loss.detach())


def validate(
    world: WorldConfig, cfg: TrainConfig, net: torch.nn.Module, n: int | None = None
) -> dict[str, float]:
    """Greedy lookahead on the held-out validation seeds; also how often MeSA's head agrees with it."""
    from ..crowd.scenarios import make_episode
    from ..crowd.world import reset, step

    n = cfg.val_episodes if n is None else n
    space = action_space_for(world)
    pol = ValuePolicy(net, space)
    state = reset(world, [make_episode(cfg.scenario, VAL_SEED_BASE + i) for i in range(n)])
    agree, total = 0, 0
    ret = np.zeros(n)
    k = 0
    while not state.done.all():
        alive = ~state.done
        idx = pol.select(world, state)
        if _has_head(net):
            with torch.inference_mode():
                _, logits = net.forward_with_policy(*to_tensors(current_joint_state(world, state)))
            agree += int(np.sum((logits.argmax(-1).numpy() == idx) & alive))
            total += int(alive.sum())
        state, info = step(world, state, space.to_env(idx, state.robot_pos, state.robot_goal))
        ret += world.step_discount**k * info.reward
        k += 1
    rates = outcome_rates(state.outcome)
    succ = state.outcome == 1
    return {
        "val_sr": rates["sr"],
        "val_cr": rates["cr"],
        "val_to": rates["to"],
        "val_time_s": float(state.t_s[succ].mean()) if succ.any() else float("nan"),
        "val_return": float(ret.mean()),
        "head_agreement": agree / total if total else float("nan"),
    }


class Trainer:
    def __init__(
        self,
        cfg: TrainConfig,
        out_dir: str | Path,
        *,
        command: str = "",
        backend: str = "process",
        workers: int = 2,
        address: str | None = None,
    ):
        self.cfg = cfg
        self.world = cfg.world
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.command = command
        torch.set_num_threads(cfg.threads)
        torch.manual_seed(cfg.seed)
        self.rng = np.random.default_rng(cfg.seed)
        self.space = action_space_for(self.world)
        self.n_humans = max(1, self._max_humans())
        self.net = make_network(cfg.policy, robot_dim=robot_dim(self.world.robot.kinematics))
        if _has_head(self.net) and self.net.config.n_actions != self.space.n:
            self.net = make_network(
                cfg.policy, robot_dim=robot_dim(self.world.robot.kinematics), n_actions=self.space.n
            )
        self.net_kwargs: dict[str, Any] = {"robot_dim": robot_dim(self.world.robot.kinematics)}
        if _has_head(self.net):
            self.net_kwargs["n_actions"] = self.net.config.n_actions
        if cfg.init_checkpoint:
            self._load_init(cfg.init_checkpoint)
        self.target = copy.deepcopy(self.net)
        self.demo: ReplayMemory | None = None  # IL demonstrations (MC returns), mixed into RL batches
        self.memory = ReplayMemory(
            cfg.memory_capacity, robot_dim(self.world.robot.kinematics), self.n_humans, HUMAN_DIM
        )
        self.opt = _optimizer(cfg, self.net.parameters(), cfg.rl_lr)
        self.il_done = False
        self.il_epoch = 0  # imitation epochs done
        self.rl_episode = 0
        self.collector = Collector(backend, workers, address)
        self.stopped: str | None = None  # where a wall-time budget stopped the run
        self.phase_log = PhaseLog(self.out / "phases.json")
        self.best_key: tuple | None = None
        self.budget = WallBudget()  # the run's wall time and this call's budget

    # ---------------------------------------------------------------- helpers
    def _load_init(self, path: str) -> None:
        from ..errors import CheckpointError
        from ..policy.checkpoint import load_checkpoint

        net, _ = load_checkpoint(path, expected_policy=self.cfg.policy)
        try:
            self.net.load_state_dict(net.state_dict())
        except RuntimeError as exc:
            raise CheckpointError(
                f"{path}: weights do not fit a {self.cfg.policy} network for this world: {exc}"
            ) from exc

    def demonstrations(self) -> tuple[ReplayMemory, dict[str, float]]:
        """ORCA-robot demonstrations on the IL seeds, each row labelled with its Monte-Carlo return and the
        nearest discrete action. Deterministic (seeded), so a resumed run regenerates the same rows."""
        cfg = self.cfg
        orca = OrcaRobot()
        parts = []
        chunk = 250
        bar = tqdm(total=cfg.il_episodes, desc="demonstrations", unit="ep", leave=False)
        for start in range(0, cfg.il_episodes, chunk):
            seeds = [cfg.il_seed(i) for i in range(start, min(cfg.il_episodes, start + chunk))]
            label = lambda w, s, a: self.space.nearest(a, s.robot_pos, s.robot_goal)
            parts.append(collect(self.world, cfg.scenario, seeds, orca, label))
            bar.update(len(seeds))
        bar.close()
        rows = sum(len(p.reward) for p in parts)
        demo = ReplayMemory(rows, self.memory.robot.shape[1], self.n_humans, HUMAN_DIM)  # sized: no overwrite
        for p in parts:
            g = monte_carlo_returns(p, self.world.step_discount)
            demo.push(p.state, g, p.next_state, np.ones_like(p.terminal), p.action)
        assert demo.overwrites == 0
        return demo, outcome_rates(np.concatenate([p.outcome for p in parts]))

    def rl_batch(self) -> Batch:
        """A mini-batch of ``rl_batch_size`` rows: ``rl_demo_fraction`` of them from the demonstrations
        (target = their MC return: ``terminal`` is set), the rest from the RL replay memory."""
        cfg = self.cfg
        n_demo = round(cfg.rl_demo_fraction * cfg.rl_batch_size) if self.demo is not None else 0
        rl = self.memory.sample(self.rng, cfg.rl_batch_size - n_demo)
        if n_demo == 0:
            return rl
        demo = self.demo.sample(self.rng, n_demo)
        # demo rows teach the value only: MeSA's head imitates the lookahead's choices, not ORCA's
        return concat_batches(rl, demo._replace(action=np.full_like(demo.action, -1)))

    def _max_humans(self) -> int:
        from ..crowd.scenarios import make_episode

        full = dataclasses.replace(self.cfg.scenario, n_humans_min=None)  # the largest count a seed can draw
        return max(make_episode(full, self.cfg.il_seed(i)).n_humans for i in range(5))

    def wall(self) -> float:
        return self.budget.elapsed()

    def log(self, row: dict[str, Any]) -> None:
        path = self.out / "log.csv"
        new = not path.exists()
        with path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=LOG_FIELDS)
            if new:
                w.writeheader()
            w.writerow({k: row.get(k, "") for k in LOG_FIELDS} | {"load1": f"{os.getloadavg()[0]:.2f}"})

    def phase(
        self, name: str, seconds: float, done: int | None = None, total: int | None = None, unit: str = ""
    ) -> None:
        """Add ``seconds`` of wall time to phase ``name`` (with units done so far) and rewrite phases.json."""
        self.phase_log.add(name, seconds, done, total, unit)
        self.write_phases()

    def write_phases(self) -> None:
        self.phase_log.write(
            self.wall(),
            threads=self.cfg.threads,
            collect_backend=self.collector.backend,
            collect_workers=self.collector.workers,
            stopped=self.stopped,
        )

    def _out_of_time(self) -> bool:
        return self.budget.out_of_time()

    def validate(self) -> dict[str, float]:
        t = time.time()
        v = validate(self.world, self.cfg, self.net)
        self.phase("validation", time.time() - t, unit="validation")
        return v

    def _meta(self, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        return {
            "train": to_dict(self.cfg),
            "command": self.command,
            "wall_s": self.wall(),
            "il_epoch": self.il_epoch,
            "rl_episode": self.rl_episode,
            "stopped": self.stopped,
            **(extra or {}),
        }

    def save_model(self, name: str, extra: dict[str, Any] | None = None) -> None:
        from ..policy.checkpoint import save_checkpoint

        save_checkpoint(self.out / name, self.net, policy_name=self.cfg.policy, config=self._meta(extra))

    def save_state(self) -> None:
        mem = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in self.memory.state_dict().items()}
        state = {
            "net": self.net.state_dict(),
            "target": self.target.state_dict(),
            "opt": self.opt.state_dict(),
            "memory": mem,
            "rng": json.dumps(self.rng.bit_generator.state),
            "torch_rng": torch.get_rng_state(),
            "il_done": self.il_done,
            "il_epoch": self.il_epoch,
            "rl_episode": self.rl_episode,
            "wall_s": self.wall(),
            "phases": json.dumps(self.phase_log.phases),
            "best_key": json.dumps(self.best_key),
            "config": json.dumps(to_dict(self.cfg)),
            "log_bytes": (self.out / "log.csv").stat().st_size if (self.out / "log.csv").exists() else 0,
        }
        tmp = self.out / "train_state.pt.tmp"
        torch.save(state, tmp)
        os.replace(tmp, self.out / "train_state.pt")

    def load_state(self) -> bool:
        path = self.out / "train_state.pt"
        if not path.exists():
            return False
        s = torch.load(path, weights_only=True)
        if json.loads(s["config"]) != to_dict(self.cfg):
            from ..errors import ConfigError

            raise ConfigError(
                f"{path}: saved training config differs from the requested one; use a new --out"
            )
        self.net.load_state_dict(s["net"])
        self.target.load_state_dict(s["target"])
        self.opt = _optimizer(
            self.cfg, self.net.parameters(), self.cfg.rl_lr if s["il_done"] else self.cfg.il_lr
        )
        self.opt.load_state_dict(s["opt"])
        self.memory.load_state_dict({k: v.numpy() for k, v in s["memory"].items()})
        self.rng.bit_generator.state = json.loads(s["rng"])
        torch.set_rng_state(s["torch_rng"])
        self.il_done, self.rl_episode = bool(s["il_done"]), int(s["rl_episode"])
        self.il_epoch = int(s.get("il_epoch", self.cfg.il_epochs if self.il_done else 0))
        self.phase_log.phases = json.loads(s["phases"]) if "phases" in s else {}
        bk = json.loads(s["best_key"])
        self.best_key = tuple(bk) if bk is not None else None
        self.budget.resume(s["wall_s"])
        log = self.out / "log.csv"
        if log.exists() and "log_bytes" in s:  # drop rows logged after this checkpoint: they are redone now
            with log.open("r+b") as f:
                f.truncate(int(s["log_bytes"]))
        return True

    # ---------------------------------------------------------------- phases
    def imitation(self) -> None:
        cfg = self.cfg
        if cfg.il_episodes == 0:
            self.il_done = True
            return
        t = time.time()
        demo, demo_rates = self.demonstrations()
        self.phase("demonstrations", time.time() - t, cfg.il_episodes, cfg.il_episodes, "episode")
        rows = len(demo)
        if cfg.rl_demo_fraction > 0:
            self.demo = demo
        if self.il_epoch == 0:  # a resumed run keeps the optimiser state it saved
            self.opt = _optimizer(cfg, self.net.parameters(), cfg.il_lr)
        # the demonstrations as tensors once (zero-copy views of the memory): a mini-batch is an index_select
        d = {
            k: torch.from_numpy(getattr(demo, k)[:rows])
            for k in ("robot", "humans", "mask", "reward", "action")
        }
        bar = tqdm(range(self.il_epoch, cfg.il_epochs), desc="imitation", unit="epoch", leave=False)
        for epoch in bar:
            t = time.time()
            perm = torch.from_numpy(self.rng.permutation(rows))
            vl = pl = 0.0
            nb = 0
            for k in range(0, rows, cfg.il_batch_size):
                idx = perm[k : k + cfg.il_batch_size]
                v, p_ = train_step_tensors(
                    self.net,
                    None,
                    self.opt,
                    (d["robot"][idx], d["humans"][idx], d["mask"][idx]),
                    d["reward"][idx],
                    None,
                    d["action"][idx],
                    self.world.step_discount,
                    cfg.policy_head_weight,
                )
                vl, pl, nb = vl + v, pl + p_, nb + 1
            self.il_epoch = epoch + 1
            bar.set_postfix(value_loss=f"{vl / nb:.4f}")
            self.log(
                {
                    "phase": "il",
                    "epoch": epoch,
                    "value_loss": vl / nb,
                    "policy_loss": pl / nb,
                    "loss": (vl + pl) / nb,
                    "train_sr": demo_rates["sr"],
                    "train_cr": demo_rates["cr"],
                    "memory": rows,
                    "wall_s": self.wall(),
                }
            )
            self.phase("imitation", time.time() - t, self.il_epoch, cfg.il_epochs, "epoch")
            if self.il_epoch < cfg.il_epochs and self._out_of_time():
                self.stopped = f"imitation stopped after epoch {self.il_epoch} of {cfg.il_epochs}"
                break
            if self.il_epoch < cfg.il_epochs and self.il_epoch % cfg.il_checkpoint_epochs == 0:
                self.save_state()
        bar.close()
        if self.stopped is not None:  # the partial imitation result: validated and saved, state resumable
            v = self.validate()
            self.log(
                {"phase": "il_val", "episode": 0, "epoch": self.il_epoch - 1, **v, "wall_s": self.wall()}
            )
            self._maybe_best(v)
            self.save_model("last.pt", v)
            self.save_state()
            return
        self.target.load_state_dict(self.net.state_dict())
        self.il_done = True
        self.opt = _optimizer(cfg, self.net.parameters(), cfg.rl_lr)
        v = self.validate()
        self.log({"phase": "il_val", "episode": 0, **v, "wall_s": self.wall()})
        self._maybe_best(v)
        self.save_model("last.pt", v)
        self.save_state()

    def _maybe_best(self, v: dict[str, float]) -> None:
        t = v["val_time_s"] if np.isfinite(v["val_time_s"]) else 1e9
        key = (round(v["val_sr"], 4), -round(v["val_cr"], 4), -t)
        if self.best_key is None or key > tuple(self.best_key):
            self.best_key = key
            self.save_model("best.pt", v)

    def reinforcement(self, max_rounds: int | None = None) -> None:
        """RL rounds until ``rl_episodes``; ``max_rounds`` stops early (tests simulate a crash with it)."""
        cfg = self.cfg
        rounds = 0
        bar = tqdm(total=cfg.rl_episodes, initial=self.rl_episode, desc="RL", unit="ep")
        next_val = (self.rl_episode // cfg.val_interval_episodes + 1) * cfg.val_interval_episodes
        next_ckpt = (
            self.rl_episode // cfg.checkpoint_interval_episodes + 1
        ) * cfg.checkpoint_interval_episodes
        next_target = (self.rl_episode // cfg.target_update_episodes + 1) * cfg.target_update_episodes
        while self.rl_episode < cfg.rl_episodes:
            if max_rounds is not None and rounds >= max_rounds:
                break
            rounds += 1
            t_round = time.time()
            n = min(cfg.parallel_episodes, cfg.rl_episodes - self.rl_episode)
            epsilon = cfg.epsilon(self.rl_episode)
            weights = {k: v.detach().clone() for k, v in self.net.state_dict().items()}
            tasks = [
                ChunkTask(
                    cfg.policy,
                    self.net_kwargs,
                    weights,
                    self.world,
                    cfg.scenario,
                    tuple(cfg.rl_seed(e) for e in range(a, a + k)),
                    epsilon,
                    cfg.explore_top_k,
                    (cfg.seed, a),
                )
                for a, k in round_chunks(self.rl_episode, n, cfg.collect_chunk_episodes)
            ]
            parts = self.collector.map(tasks)  # in episode order, whatever the backend
            for c in parts:
                if cfg.rl_n_step == 1:
                    self.memory.push(c.state, c.reward, c.next_state, c.terminal, c.action)
                else:
                    g, nxt, term = n_step_transitions(c, cfg.rl_n_step, self.world.step_discount)
                    self.memory.push(c.state, g, nxt, term, c.action)
            self.phase("rl collection", time.time() - t_round, unit="episode")
            t_update = time.time()
            self.rl_episode += n
            vl = pl = 0.0
            updates = 0
            if self.rl_episode > cfg.rl_warmup_episodes:
                updates = round(cfg.updates_per_episode * n)
                for _ in range(updates):
                    v, p_ = train_step(
                        self.net,
                        self.target,
                        self.opt,
                        self.rl_batch(),
                        self.world.step_discount**cfg.rl_n_step,
                        cfg.policy_head_weight,
                    )
                    vl, pl = vl + v, pl + p_
            if self.rl_episode >= next_target:
                self.target.load_state_dict(self.net.state_dict())
                next_target += cfg.target_update_episodes
            self.phase("rl updates", time.time() - t_update, unit="update")
            self.phase("reinforcement", time.time() - t_round, self.rl_episode, cfg.rl_episodes, "episode")
            rates = outcome_rates(np.concatenate([c.outcome for c in parts]))
            out_of_time = self.rl_episode < cfg.rl_episodes and self._out_of_time()
            if out_of_time:
                self.stopped = f"RL stopped at episode {self.rl_episode} of {cfg.rl_episodes}"
            row = {
                "phase": "rl",
                "episode": self.rl_episode,
                "epsilon": epsilon,
                "value_loss": vl / max(updates, 1),
                "policy_loss": pl / max(updates, 1),
                "loss": (vl + pl) / max(updates, 1),
                "train_sr": rates["sr"],
                "train_cr": rates["cr"],
                "memory": len(self.memory),
                "wall_s": self.wall(),
            }
            if self.rl_episode >= next_val or self.rl_episode >= cfg.rl_episodes or out_of_time:
                v = self.validate()
                row.update(v)
                self._maybe_best(v)
                self.save_model("last.pt", v)
                if cfg.keep_validated:
                    self.save_model(f"val_{self.rl_episode:05d}.pt", v)
                if self.rl_episode >= next_val:
                    next_val += cfg.val_interval_episodes
                bar.set_postfix(val_sr=f"{v['val_sr']:.2f}", val_cr=f"{v['val_cr']:.2f}")
            self.log(row)
            bar.update(n)
            if self.rl_episode >= next_ckpt or self.rl_episode >= cfg.rl_episodes or out_of_time:
                self.save_state()
                if self.rl_episode >= next_ckpt:
                    next_ckpt += cfg.checkpoint_interval_episodes
            if out_of_time:
                break
        bar.close()

    def run(
        self, resume: bool = False, max_rounds: int | None = None, max_wall_s: float | None = None
    ) -> Path:
        """Imitation then RL (resuming from ``train_state.pt`` with ``resume``); ``max_wall_s`` is a wall-time
        budget for this call: the run stops cleanly at the next epoch or round after it (``self.stopped``)."""
        self.budget.start(max_wall_s)
        try:
            return self._run(resume, max_rounds)
        finally:
            self.collector.close()

    def _run(self, resume: bool, max_rounds: int | None) -> Path:
        if resume and self.load_state():
            tqdm.write(
                f"resumed from {self.out / 'train_state.pt'} at IL epoch {self.il_epoch}, "
                f"RL episode {self.rl_episode}"
            )
        else:
            for name in ("log.csv", "phases.json"):
                if (self.out / name).exists():
                    (self.out / name).unlink()
        if not self.il_done:
            self.imitation()
        elif self.cfg.rl_demo_fraction > 0 and self.cfg.il_episodes > 0 and self.demo is None:
            self.demo, _ = self.demonstrations()  # resumed: the same seeded rows as before the crash
        if self.stopped is None:
            self.reinforcement(max_rounds)
        if self.rl_episode < self.cfg.rl_episodes and self.stopped is None:
            return self.out  # max_rounds: a simulated crash
        from .curves import plot_curves

        plot_curves(
            self.out / "log.csv",
            self.out / "curves.png",
            title=f"{self.cfg.policy} on {self.cfg.scenario.name}",
        )
        self.write_phases()  # with the final wall time and the stop, if any
        with (self.out / "summary.json").open("w") as f:
            json.dump(
                {
                    "wall_s": self.wall(),
                    "best": self.best_key,
                    "config": to_dict(self.cfg),
                    "command": self.command,
                    "stopped": self.stopped,
                    "il_epoch": self.il_epoch,
                    "rl_episode": self.rl_episode,
                },
                f,
                indent=1,
            )
        return self.out
