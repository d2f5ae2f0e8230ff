"""Decision latency of trained MeSA checkpoints: the lookahead beside the one-pass policy head, one thread.

The same measurement as ``tools/bench/learn_speed.py`` (:func:`learn_speed.decision_latency`: one grouped-15
state, interleaved repeats, median / p90), on the given checkpoints instead of an untrained network, so a
wider head (``head_hidden``, ``head_encoder``) is timed as shipped. Checkpoints are measured in alternation,
``--rounds`` times each, so the machine's load hits them alike.

Usage: .venv/bin/python tools/bench/head_latency.py CKPT [CKPT ...] [--repeats 200] [--rounds 2]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from learn_speed import decision_latency

from mesa_deploy import malloc_tuning
from mesa_deploy.crowd.world import WorldConfig
from mesa_deploy.policy.checkpoint import load_checkpoint


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", type=Path)
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    malloc_tuning.tune()
    torch.set_num_threads(1)
    world = WorldConfig()
    nets = {}
    for path in args.checkpoints:
        net, _ = load_checkpoint(path, expected_policy="mesa")
        head = f"hidden {list(net.config.head_hidden)}, encoder {net.config.head_encoder}"
        nets[path] = (net, head, sum(p.numel() for p in net.parameters()))
    times: dict[Path, dict[str, list[float]]] = {p: {} for p in nets}
    for _ in range(args.rounds):
        for path, (net, _, _) in nets.items():
            for k, v in decision_latency(net, world, args.repeats).items():
                times[path].setdefault(k, []).extend(v)
    print(f"decision latency, grouped-15, 1 thread, load average {os.getloadavg()[0]:.2f} (ms, median / p90)")
    for path, (_, head, n_params) in nets.items():
        print(f"{path} ({n_params} parameters; head: {head})")
        for k, v in times[path].items():
            print(f"  {k:<20} {np.median(v):6.2f} / {np.percentile(v, 90):6.2f}")


if __name__ == "__main__":
    main()
