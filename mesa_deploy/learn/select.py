"""Validate saved checkpoints on more held-out episodes than training does, to pick the one to ship.

Training validates on 100 episodes, where one collision moves SR by 0.01: too coarse to tell 0.98 from 0.99.
This scores each checkpoint with the trainer's own :func:`~.trainer.validate` (greedy lookahead, validation
seeds from 100 000, never the benchmark's test seeds) on ``--episodes`` episodes of the checkpoint's own
training scenario and robot, but always with the paper's reward (``RewardConfig()`` defaults), so that the
returns of runs trained with another reward compare. One process per checkpoint.

``python -m mesa_deploy.learn.select CKPT [CKPT ...] [--episodes 500] [--workers 2] [--json OUT]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from ..config import from_mapping
from ..crowd.reward import RewardConfig
from .config import TrainConfig


def score(path: str, episodes: int) -> dict[str, Any]:
    """Validation figures of one checkpoint (``val_sr``, ``val_cr``, ``val_to``, ``val_time_s``, ``val_return``)."""
    import torch

    from .. import malloc_tuning
    from ..policy.checkpoint import load_checkpoint
    from .trainer import validate

    malloc_tuning.tune()
    torch.set_num_threads(1)
    net, meta = load_checkpoint(path)
    train = from_mapping(TrainConfig, meta.config.get("train", {}), source=path)
    world = dataclasses.replace(train.world, reward=RewardConfig())
    v = validate(world, train, net.eval(), n=episodes)
    return {"checkpoint": path, "rl_episode": meta.config.get("rl_episode"), "episodes": episodes, **v}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoints", nargs="+")
    p.add_argument("--episodes", type=int, default=500, help="validation episodes per checkpoint")
    p.add_argument("--workers", type=int, default=2, help="processes (one checkpoint each)")
    p.add_argument("--json", type=Path, default=None, help="also write the rows to this JSON file")
    a = p.parse_args(argv)
    if a.episodes < 1:
        p.error(f"--episodes must be >= 1, got {a.episodes}")
    for c in a.checkpoints:
        if not Path(c).is_file():
            p.error(f"{c}: no such checkpoint")
    with ProcessPoolExecutor(max_workers=max(1, a.workers)) as pool:
        rows = list(pool.map(score, a.checkpoints, [a.episodes] * len(a.checkpoints)))
    print(f"{'checkpoint':<48} {'RL ep':>6} {'SR':>6} {'CR':>6} {'TO':>6} {'time[s]':>8} {'return':>7}")
    for r in rows:
        print(f"{r['checkpoint']:<48} {r['rl_episode'] or 0:>6} {r['val_sr']:>6.3f} {r['val_cr']:>6.3f} "
              f"{r['val_to']:>6.3f} {r['val_time_s']:>8.2f} {r['val_return']:>7.3f}")  # fmt: skip
    if a.json is not None:
        a.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
