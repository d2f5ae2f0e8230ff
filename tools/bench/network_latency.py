"""Decision latency of the value networks on one CPU thread.

Measures, under ``torch.inference_mode()`` with ``torch.set_num_threads(1)``:

- value of the lookahead batch: ``B = 81`` candidate next states x ``N = 15`` humans, every network;
- the same with a padded batch (``N = 20`` slots, 5..15 real humans per row), every network;
- MeSA's value on the lookahead batch, traced (what evaluation and the deployment's lookahead run);
- MeSA's one-pass policy head (``forward_with_policy``) on ``1 x 15``, eager and traced (what ``ValuePolicy`` runs).

Prints median and p90 wall time and median thread-CPU time in milliseconds, and the load average. Targets: MeSA value 81 x 15 <= 3 ms median, policy
head <= 0.5 ms median. Run: ``.venv/bin/python tools/bench/network_latency.py [--repeats 300]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable

import torch

from mesa_deploy import malloc_tuning
from mesa_deploy.policy.networks import NETWORKS, MesaNetwork, make_network
from mesa_deploy.policy.traced import TracedCall, TracedHead


def _time_ms(fn: Callable[[], object], repeats: int, warmup: int) -> tuple[float, float, float]:
    """(median wall, p90 wall, median thread-CPU) in ms. Thread-CPU time excludes time the thread was
    preempted, so it is the steadier figure on a shared machine; wall time is what a decision costs."""
    for _ in range(warmup):
        fn()
    wall, cpu = [], []
    for _ in range(repeats):
        c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
        fn()
        wall.append((time.perf_counter_ns() - t0) / 1e6)
        cpu.append((time.thread_time_ns() - c0) / 1e6)
    wall.sort()
    return statistics.median(wall), wall[min(len(wall) - 1, int(0.9 * len(wall)))], statistics.median(cpu)


def _inputs(b: int, n: int, real: tuple[int, int] | None, seed: int) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    robot = torch.rand(b, 5, generator=g)
    humans = torch.randn(b, n, 7, generator=g)
    if real is None:
        mask = torch.ones(b, n, dtype=torch.bool)
    else:
        counts = torch.randint(real[0], real[1] + 1, (b,), generator=g)
        mask = torch.arange(n).unsqueeze(0) < counts.unsqueeze(1)
    return robot, humans, mask


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=300)
    parser.add_argument("--warmup", type=int, default=30)
    args = parser.parse_args()
    malloc_tuning.tune()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    print(
        f"torch {torch.__version__}, threads={torch.get_num_threads()}, {platform.processor() or platform.machine()}"
    )
    full = _inputs(81, 15, None, seed=1)
    padded = _inputs(81, 20, (5, 15), seed=2)
    rows = []
    nets = {name: make_network(name).eval() for name in NETWORKS}  # built outside inference_mode
    mesa = nets["mesa"]
    assert isinstance(mesa, MesaNetwork)
    one = _inputs(1, 15, None, seed=3)
    with torch.inference_mode():
        for name, net in nets.items():
            rows.append(
                (f"{name} value", "81 x 15", *_time_ms(lambda net=net: net(*full), args.repeats, args.warmup))
            )
            rows.append(
                (
                    f"{name} value",
                    "81 x 20 pad",
                    *_time_ms(lambda net=net: net(*padded), args.repeats, args.warmup),
                )
            )
        value = TracedCall(mesa)  # what the lookahead runs in evaluation and deployment
        rows.append(
            ("mesa value (traced)", "81 x 15", *_time_ms(lambda: value(*full), args.repeats, args.warmup))
        )
        head = _time_ms(lambda: mesa.forward_with_policy(*one), args.repeats, args.warmup)
        rows.append(("mesa policy head", "1 x 15", *head))
        traced = TracedHead(mesa)  # what ValuePolicy(mode="head") runs (mesa_deploy/policy/traced.py)
        rows.append(
            ("mesa head (traced)", "1 x 15", *_time_ms(lambda: traced(*one), args.repeats, args.warmup))
        )
        print(f"traced/eager head cpu-time ratio: {rows[-1][4] / head[2]:.2f}")
    print(f"{'network':<20} {'batch':<12} {'median ms':>10} {'p90 ms':>10} {'cpu ms':>10}")
    for name, batch, med, p90, cpu in rows:
        print(f"{name:<20} {batch:<12} {med:>10.3f} {p90:>10.3f} {cpu:>10.3f}")
    print(
        f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())} (wall figures are noisy when > 1 per core)"
    )


if __name__ == "__main__":
    main()
