"""Distil MeSA's one-pass policy head from its own lookahead (paper §III-B: a softmax policy output).

Greedy lookahead episodes (ε = 0) label every visited state with the lookahead's argmax; only the policy head
(the last linear layer after ϑ) is trained, by cross-entropy, so the value — and therefore the lookahead
policy — is bit-for-bit unchanged. Reports how often the head then agrees with the lookahead on held-out
validation episodes.

States visited by the lookahead are not the states the head meets when it drives: one wrong choice leads
to states the lookahead never visits, and the errors compound (a head agreeing 86 % of the time on the
lookahead's states can still time out in half its episodes). ``--dagger R`` adds R rounds of DAgger
(Ross et al. 2011): the current head drives ``--episodes`` new episodes, the lookahead labels every state
it visits, the labels join the data set and the head is retrained on all of it.

``python -m mesa_deploy.learn.distill IN.pt OUT.pt [--episodes 500] [--epochs 5] [--dagger R]``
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


class _HeadDriver:
    """The policy head as a robot policy, eager (its weights change between rounds; batch sizes vary)."""

    def __init__(self, net: torch.nn.Module, space) -> None:
        self.net, self.space = net, space

    def __call__(self, cfg: WorldConfig, state) -> np.ndarray:
        from ..policy.lookahead import current_joint_state
        from ..policy.value_policy import to_tensors

        with torch.inference_mode():
            logits = self.net.policy_logits(*to_tensors(current_joint_state(cfg, state)))
        return self.space.to_env(logits.argmax(-1).numpy(), state.robot_pos, state.robot_goal)


def _labelled(
    world: WorldConfig,
    scenario: ScenarioConfig,
    seeds: list[int],
    driver,
    teacher: ValuePolicy,
    chunk: int,
    desc: str,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(trunk inputs, lookahead labels) of every state ``driver`` visits on ``seeds``."""
    if driver is teacher:  # the lookahead drives: its own choice is the label
        label = lambda w, s, a: teacher.last.best
    else:  # the lookahead's choice in the state the driver reached
        label = lambda w, s, a: teacher.select(w, s)
    parts = []
    for k in tqdm(range(0, len(seeds), chunk), desc=desc, unit="chunk", leave=False):
        parts.append(collect(world, scenario, seeds[k : k + chunk], driver, label))
    n = max(p.state.humans.shape[1] for p in parts)  # chunks may differ in their largest crowd: pad
    pad = lambda a: np.pad(a, [(0, 0), (0, n - a.shape[1])] + [(0, 0)] * (a.ndim - 2))
    robot = np.concatenate([p.state.robot for p in parts])
    humans = np.concatenate([pad(p.state.humans) for p in parts])
    mask = np.concatenate([pad(p.state.mask) for p in parts])
    labels = np.concatenate([p.action for p in parts])
    return (torch.from_numpy(robot), torch.from_numpy(humans), torch.from_numpy(mask)), torch.from_numpy(
        labels
    )


def distill_head(
    net: torch.nn.Module,
    world: WorldConfig,
    scenario: ScenarioConfig,
    seeds: list[int],
    *,
    epochs: int = 5,
    batch_size: int = 128,
    lr: float = 1e-3,
    seed: int = 0,
    chunk: int = 32,
    dagger_seeds: list[list[int]] = (),
) -> torch.nn.Module:
    """Return a copy of ``net`` whose ``policy_head`` imitates the lookahead on ``seeds``' greedy episodes,
    then on the states the head itself visits on each list of ``dagger_seeds`` (one DAgger round each)."""
    if not hasattr(net, "policy_head"):
        raise ValueError(f"{type(net).__name__} has no policy head to distil")
    student = copy.deepcopy(net)
    space = action_space_for(world)
    teacher = ValuePolicy(net, space)
    head = student.policy_head
    feats: list[torch.Tensor] = []
    labels: list[torch.Tensor] = []
    gen = torch.Generator().manual_seed(seed)
    rounds = [(seeds, teacher, "lookahead labels")]
    rounds += [(s, None, f"DAgger round {r + 1}") for r, s in enumerate(dagger_seeds)]
    for round_seeds, driver, desc in rounds:
        driver = driver or _HeadDriver(student, space)  # the head as trained so far drives
        x, y = _labelled(world, scenario, list(round_seeds), driver, teacher, chunk, desc)
        with torch.no_grad():  # the trunk is frozen: compute its features once
            feats.append(student._trunk(*x)[0])  # q, the input of both heads
        labels.append(y)
        f_all, y_all = torch.cat(feats), torch.cat(labels)
        opt = torch.optim.Adam(head.parameters(), lr=lr)
        for _ in range(epochs):
            perm = torch.randperm(len(y_all), generator=gen)
            for i in range(0, len(y_all), batch_size):
                idx = perm[i : i + batch_size]
                loss = torch.nn.functional.cross_entropy(head(f_all[idx]), y_all[idx])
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
    ap.add_argument(
        "--dagger",
        type=int,
        default=0,
        help="DAgger rounds after the first fit (head drives, lookahead labels)",
    )
    a = ap.parse_args(argv)
    if a.episodes < 1 or a.epochs < 1 or a.dagger < 0:
        ap.error(
            f"need --episodes >= 1, --epochs >= 1, --dagger >= 0; got {a.episodes}, {a.epochs}, {a.dagger}"
        )
    torch.set_num_threads(1)
    net, meta = load_checkpoint(a.src)
    train = meta.config.get("train", {})
    cfg = TrainConfig()
    from .cli import _merge

    cfg = _merge(cfg, {k: v for k, v in train.items() if k in ("world", "scenario")}, a.src)
    # a stream disjoint from IL/RL/val/test: rl_seed(900 000 + ...) lies beyond any RL run's episodes
    seeds = [cfg.rl_seed(900_000 + i) for i in range(a.episodes)]
    dagger = [
        [cfg.rl_seed(900_000 + (r + 1) * a.episodes + i) for i in range(a.episodes)] for r in range(a.dagger)
    ]
    student = distill_head(net, cfg.world, cfg.scenario, seeds, epochs=a.epochs, dagger_seeds=dagger)
    from .trainer import validate

    v = validate(cfg.world, cfg, student)
    info: dict[str, Any] = dict(meta.config)
    info.update(v)
    info["head_distilled"] = {
        "episodes": a.episodes,
        "epochs": a.epochs,
        "dagger_rounds": a.dagger,
        "from": meta.weights_sha256,
    }
    save_checkpoint(a.dst, student, policy_name=meta.policy_name, config=info, extra=meta.extra)
    print(f"head agreement with the lookahead on validation: {v['head_agreement']:.3f}; {a.dst}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
