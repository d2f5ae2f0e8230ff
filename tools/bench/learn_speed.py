"""Learning throughput and decision latency against their targets, one process.

Prints
* decision latency at 15 humans, one thread: full lookahead (81 candidates, env-side pricing + MeSA value) and
  MeSA's one-pass policy head, median / p90 over repeated decisions on grouped-15 states;
* RL collection throughput (batched ε-greedy lookahead over ``--parallel`` episodes) in episodes/s and
  decisions/s, and update cost per mini-batch of 100;
* the extrapolated wall time of the paper's full schedule (3000 IL demos + 400 IL epochs + 10 000 RL episodes
  with ``--updates`` mini-batches per episode) for MeSA at 10 humans — an estimate from measured unit costs, not
  a run.

Usage: .venv/bin/python tools/bench/learn_speed.py [--threads 1] [--parallel 32] [--updates 5]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from mesa_deploy import malloc_tuning
from mesa_deploy.crowd.scenarios import ScenarioConfig, make_episode
from mesa_deploy.crowd.world import WorldConfig, reset, step
from mesa_deploy.learn.collect import collect
from mesa_deploy.learn.memory import ReplayMemory
from mesa_deploy.learn.trainer import train_step
from mesa_deploy.policy.baselines import OrcaRobot
from mesa_deploy.policy.networks import make_network
from mesa_deploy.policy.value_policy import ValuePolicy, action_space_for


def decision_latency(net, world: WorldConfig, repeats: int = 200) -> dict[str, np.ndarray]:
    """Wall ms per decision on one grouped-15 state: lookahead eager (training collection), lookahead traced
    (evaluation and deployment), head (traced). Interleaved, so machine load hits all three alike."""
    space = action_space_for(world)
    pols = {
        "lookahead": ValuePolicy(net, space),
        "lookahead traced": ValuePolicy(net, space, traced=True),
        "head": ValuePolicy(net, space, mode="head"),  # joint state + MeSA's head (traced) + argmax
    }
    state = reset(world, [make_episode("grouped-15", 0)])
    for _ in range(12):  # walk into the crowd a little so the state is typical
        state, _ = step(world, state, pols["lookahead"](world, state))
    times: dict[str, list[float]] = {k: [] for k in pols}
    for pol in pols.values():
        for _ in range(10):  # builds the traces for this shape, warms caches
            pol.select(world, state)
    for _ in range(repeats):
        for k, pol in pols.items():
            t = time.perf_counter()
            pol.select(world, state)
            times[k].append(time.perf_counter() - t)
    # the head as a robot in head mode runs it: decision after decision, no lookahead batch in between to
    # evict the caches (blocks of 20, alternating with a lookahead call so load still hits both alike)
    times["head, back to back"] = []
    for _ in range(repeats // 20):
        pols["lookahead traced"].select(world, state)
        for _ in range(20):
            t = time.perf_counter()
            pols["head"].select(world, state)
            times["head, back to back"].append(time.perf_counter() - t)
    return {k: np.array(v) * 1e3 for k, v in times.items()}


def matmul_share(net, target, opt, mem, rng, world, steps: int = 20) -> float:
    """Seconds per update (TD with ``target``, imitation without) spent in matrix products (profiler self
    time of aten::mm/addmm/bmm)."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            train_step(net, target, opt, mem.sample(rng, 100), world.step_discount, 1.0)
    us = sum(e.self_cpu_time_total for e in prof.key_averages() if e.key in ("aten::mm", "aten::addmm", "aten::bmm"))
    return us * 1e-6 / steps


def update_flops(net, opt, mem, rng, world) -> float:
    """Matrix-product FLOPs of one imitation update of batch 100, forward + backward (torch's counter)."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        train_step(net, None, opt, mem.sample(rng, 100), world.step_discount, 1.0)
    return float(counter.get_total_flops())


def gemm_rate(n: int = 512, seconds: float = 0.5) -> float:
    """This core's sustained float32 matrix-product rate [FLOP/s] on a large square product (the best case)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    for _ in range(3):
        a @ b
    reps, t = 0, time.perf_counter()
    while time.perf_counter() - t < seconds:
        a @ b
        reps += 1
    return 2 * n**3 * reps / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-malloc-tuning", action="store_true", help="keep glibc's defaults (mesa_deploy/malloc_tuning.py)")
    ap.add_argument("--parallel", type=int, default=32)
    ap.add_argument("--updates", type=float, default=5.0, help="mini-batches per RL episode in the estimate")
    args = ap.parse_args()
    if not args.no_malloc_tuning:
        malloc_tuning.tune()
    torch.set_num_threads(args.threads)
    world = WorldConfig()
    net = make_network("mesa")
    lat = decision_latency(net, world)
    print(f"decision latency, grouped-15, {args.threads} thread(s), malloc tuning {'off' if args.no_malloc_tuning else 'on'}, "
          f"load average {os.getloadavg()[0]:.2f}:")
    for k, v in lat.items():
        head = k.startswith("head")
        what = "1 x 15, traced" if head else "81 x 15, incl. env pricing"
        target = "target <= 0.5 ms" if head else "target <= 3 ms; CrowdNav SARL 237 ms"
        print(f"  {k:<18} ({what}): median {np.median(v):.2f} ms, p90 {np.percentile(v, 90):.2f} ms   [{target}]")

    scen = ScenarioConfig(name="grouped-10")
    space = action_space_for(world)
    # IL demonstrations
    t = time.perf_counter()
    demo = collect(world, scen, list(range(10**6, 10**6 + 250)), OrcaRobot(),
                   lambda w, s, a: space.nearest(a, s.robot_pos, s.robot_goal))
    demo_s_per_ep = (time.perf_counter() - t) / 250
    rows_per_ep = len(demo.reward) / 250
    # update cost
    mem = ReplayMemory(len(demo.reward), 5, 10)
    mem.push(demo.state, demo.reward, demo.next_state, demo.terminal, demo.action)
    rng = np.random.default_rng(0)
    opt = torch.optim.SGD(net.parameters(), lr=0.01, momentum=0.9)
    target = make_network("mesa")
    t = time.perf_counter()
    for _ in range(50):
        train_step(net, target, opt, mem.sample(rng, 100), world.step_discount, 1.0)
    upd_s = (time.perf_counter() - t) / 50
    mm_s = matmul_share(net, target, opt, mem, rng, world)
    mm_il_s = matmul_share(net, None, opt, mem, rng, world)  # imitation: no target network
    # RL collection
    pol = ValuePolicy(net, space, epsilon=0.3, rng=rng)
    t = time.perf_counter()
    c = collect(world, scen, list(range(2 * 10**6, 2 * 10**6 + args.parallel)), pol, lambda w, s, a: pol.last.best)
    rl_s = time.perf_counter() - t
    rl_s_per_ep = rl_s / args.parallel
    print(f"\nthroughput, grouped-10, {args.threads} thread(s):")
    print(f"  ORCA demonstrations: {1 / demo_s_per_ep:.1f} episodes/s ({rows_per_ep:.0f} steps/episode)")
    print(f"  RL collection (B={args.parallel}, lookahead): {1 / rl_s_per_ep:.2f} episodes/s, "
          f"{len(c.reward) / rl_s:.0f} decisions/s   [CrowdNav SARL: 0.31 episodes/s at 5 humans]")
    print(f"  value update (batch 100, TD target): {upd_s * 1e3:.1f} ms, of which matrix products "
          f"(aten::mm/addmm/bmm, profiler) {mm_s * 1e3:.1f} ms")
    il_rows = 3000 * rows_per_ep
    est = {
        "IL demos (3000)": 3000 * demo_s_per_ep,
        "IL 400 epochs (batch 100)": 400 * il_rows / 100 * upd_s,
        "RL collection (10 000 episodes)": 10_000 * rl_s_per_ep,
        f"RL updates ({args.updates:g}/episode x 9000)": 9000 * args.updates * upd_s,
    }
    print("\nextrapolated full paper schedule, MeSA, 10 humans:")
    for k, v in est.items():
        print(f"  {k:<36} {v / 60:7.1f} min")
    print(f"  {'total':<36} {sum(est.values()) / 60:7.1f} min   [target <= 30 min; CrowdNav SARL ~10.4 h]")
    # a floor no overhead removal can beat: the matrix products of the 400 imitation epochs alone, split
    # perfectly over both cores
    floor = 400 * il_rows / 100 * mm_il_s / 2
    print(f"  floor: matrix products of the 400 IL epochs alone on 2 cores ~ {floor / 60:.1f} min")
    # and the arithmetic itself: the same products at this core's best (large-matrix) rate, both cores
    flops, rate = update_flops(net, opt, mem, rng, world), gemm_rate()
    print(f"  arithmetic: {flops / 1e6:.0f} MFLOP of matrix products per IL update; at this core's large-GEMM rate "
          f"({rate / 1e9:.0f} GFLOP/s) the 400 IL epochs alone take {400 * il_rows / 100 * flops / rate / 2 / 60:.1f} min "
          f"on 2 cores (the update runs at {flops / mm_il_s / 1e9:.0f} GFLOP/s inside its products, "
          f"{flops / upd_s / 1e9:.0f} GFLOP/s overall)")


if __name__ == "__main__":
    main()
