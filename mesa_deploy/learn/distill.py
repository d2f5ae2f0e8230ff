"""Distil MeSA's one-pass policy head from its own lookahead (paper §III-B: a softmax policy output).

Greedy lookahead episodes (ε = 0) label every visited state with the lookahead's argmax; only the policy head
(the last linear layer after ϑ) is trained, by cross-entropy, so the value — and therefore the lookahead
policy — is bit-for-bit unchanged. Reports how often the head then agrees with the lookahead on held-out
validation episodes.

``python -m mesa_deploy.learn.distill IN.pt OUT.pt [--episodes 500] [--epochs 5]``
"""

from __future__ import annotations

import argparse
import copy
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from ..crowd.scenarios import ScenarioConfig
from ..crowd.world import WorldConfig
from ..policy.checkpoint import load_checkpoint, save_checkpoint
from ..policy.value_policy import ValuePolicy, action_space_for
from .collect import collect
from .config import TrainConfig


def distill_head(
    net: torch.nn.Module, world: WorldConfig, scenario: ScenarioConfig, seeds: list[int], *, epochs: int = 5,
    batch_size: int = 128, lr: float = 1e-3, seed: int = 0, chunk: int = 32,
) -> torch.nn.Module:
    """Return a copy of ``net`` whose ``policy_head`` imitates the lookahead on ``seeds``' greedy episodes."""
    if not hasattr(net, "policy_head"):
        raise ValueError(f"{type(net).__name__} has no policy head to distil")
    student = copy.deepcopy(net)
    space = action_space_for(world)
    teacher = ValuePolicy(net, space)
    parts = []
    for k in tqdm(range(0, len(seeds), chunk), desc="lookahead labels", unit="chunk", leave=False):
        parts.append(collect(world, scenario, seeds[k : k + chunk], teacher, lambda w, s, a: teacher.last.best))
    robot = torch.from_numpy(np.concatenate([p.state.robot for p in parts]))
    humans = torch.from_numpy(np.concatenate([p.state.humans for p in parts]))
    mask = torch.from_numpy(np.concatenate([p.state.mask for p in parts]))
    labels = torch.from_numpy(np.concatenate([p.action for p in parts]))
    with torch.no_grad():  # the trunk is frozen: compute its features once
        feats = student._trunk(robot, humans, mask)[0]  # q, the input of both heads
    head = student.policy_head
    opt = torch.optim.Adam(head.parameters(), lr=lr)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        perm = torch.randperm(len(labels), generator=gen)
        for i in range(0, len(labels), batch_size):
            idx = perm[i : i + batch_size]
            loss = torch.nn.functional.cross_entropy(head(feats[idx]), labels[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
    return student


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--epochs", type=int, default=5)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    net, meta = load_checkpoint(a.src)
    train = meta.config.get("train", {})
    cfg = TrainConfig()
    from .cli import _merge

    cfg = _merge(cfg, {k: v for k, v in train.items() if k in ("world", "scenario")}, a.src)
    seeds = [cfg.rl_seed(900_000 + i) for i in range(a.episodes)]  # a stream disjoint from IL/RL/val/test
    student = distill_head(net, cfg.world, cfg.scenario, seeds, epochs=a.epochs)
    from .trainer import validate

    v = validate(cfg.world, cfg, student)
    info: dict[str, Any] = dict(meta.config)
    info.update(v)
    info["head_distilled"] = {"episodes": a.episodes, "epochs": a.epochs, "from": meta.weights_sha256}
    save_checkpoint(a.dst, student, policy_name=meta.policy_name, config=info, extra=meta.extra)
    print(f"head agreement with the lookahead on validation: {v['head_agreement']:.3f}; {a.dst}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
