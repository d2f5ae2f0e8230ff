"""Learning throughput and decision latency against their targets, one process.

Prints
* decision latency at 15 humans, one thread: full lookahead (81 candidates, env-side pricing + MeSA value) and
  MeSA's one-pass policy head, median / p90 over repeated decisions on grouped-15 states;
* RL collection throughput (batched ε-greedy lookahead over ``--parallel`` episodes) in episodes/s and
  decisions/s, and update cost per mini-batch of 100;
* the extrapolated wall time of the paper's full schedule (3000 IL demos + 400 IL epochs + 10 000 RL episodes
  with ``--updates`` mini-batches per episode) for MeSA at 10 humans — an estimate from measured unit costs, not
  a run.

* where one imitation update's time goes, as ratios to the whole update measured side by side in one run
  (interleaved, so the machine's load hits every part alike): forward, backward, optimiser step, the matrix
  products (profiler), the bi-GRU's share, the same update on 2 threads;
* with ``--run DIR``: the per-phase wall time of a real training run (its ``phases.json``) beside the estimate.

Usage: .venv/bin/python tools/bench/learn_speed.py [--threads 1] [--parallel 32] [--updates 10] [--run DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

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
    us = sum(
        e.self_cpu_time_total
        for e in prof.key_averages()
        if e.key in ("aten::mm", "aten::addmm", "aten::bmm")
    )
    return us * 1e-6 / steps


def update_flops(net, opt, mem, rng, world) -> float:
    """Matrix-product FLOPs of one imitation update of batch 100, forward + backward (torch's counter)."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        train_step(net, None, opt, mem.sample(rng, 100), world.step_discount, 1.0)
    return float(counter.get_total_flops())


def update_breakdown(net, mem, rng, world, repeats: int = 5, steps: int = 20) -> dict[str, float]:
    """Median seconds of the parts of one imitation update (batch 100), interleaved over ``repeats``."""
    import torch.nn.functional as F

    from mesa_deploy.learn.trainer import train_step_tensors
    from mesa_deploy.policy.value_policy import to_tensors

    opt = torch.optim.SGD(net.parameters(), lr=0.01, momentum=0.9)
    b = mem.sample(rng, 100)
    state, y, a = (
        to_tensors(b.state),
        torch.from_numpy(b.reward.astype(np.float32)),
        torch.from_numpy(b.action),
    )

    def loss():
        v, logits = net.forward_with_policy(*state)
        return F.mse_loss(v, y) + F.cross_entropy(logits, a)

    def forward():
        loss()

    def forward_backward():
        opt.zero_grad()
        loss().backward()

    def update():
        train_step_tensors(net, None, opt, state, y, None, a, world.step_discount, 1.0)

    humans = state[1]
    gru = net.human_gru

    def bigru():  # the network's bi-GRU alone, forward + backward, on the batch's humans
        gru(humans.requires_grad_(False)).sum().backward()

    parts = {
        "update (1 thread)": (update, 1),
        "forward": (forward, 1),
        "forward + backward": (forward_backward, 1),
        "bi-GRU forward + backward": (bigru, 1),
        "update (2 threads)": (update, 2),
    }
    times: dict[str, list[float]] = {k: [] for k in parts}
    threads = torch.get_num_threads()
    for _ in range(repeats):
        for k, (fn, th) in parts.items():
            torch.set_num_threads(th)
            fn()
            t = time.perf_counter()
            for _ in range(steps):
                fn()
            times[k].append((time.perf_counter() - t) / steps)
    torch.set_num_threads(threads)
    return {k: float(np.median(v)) for k, v in times.items()}


def print_breakdown(net, mem, rng, world) -> None:
    load0 = os.getloadavg()[0]
    parts = update_breakdown(net, mem, rng, world)
    whole = parts["update (1 thread)"]
    print(
        f"\none imitation update (batch 100), parts side by side, interleaved (ratio to the whole update on "
        f"1 thread, which took {whole * 1e3:.1f} ms here; load average {load0:.2f} -> {os.getloadavg()[0]:.2f}):"
    )
    for k, v in parts.items():
        print(f"  {k:<28} {v / whole:5.2f}")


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
    ap.add_argument(
        "--no-malloc-tuning", action="store_true", help="keep glibc's defaults (mesa_deploy/malloc_tuning.py)"
    )
    ap.add_argument("--parallel", type=int, default=32)
    ap.add_argument(
        "--updates",
        type=float,
        default=10.0,
        help="mini-batches per RL episode in the estimate (the paper schedule's updates_per_episode)",
    )
    ap.add_argument(
        "--run",
        type=Path,
        default=None,
        help="a training run folder: print its phases.json beside the estimate",
    )
    ap.add_argument(
        "--breakdown-only", action="store_true", help="only the update breakdown (a few minutes less)"
    )
    args = ap.parse_args()
    if not args.no_malloc_tuning:
        malloc_tuning.tune()
    torch.set_num_threads(args.threads)
    world = WorldConfig()
    net = make_network("mesa")
    if args.breakdown_only:
        space = action_space_for(world)
        demo = collect(
            world,
            ScenarioConfig(name="grouped-10"),
            list(range(10**6, 10**6 + 30)),
            OrcaRobot(),
            lambda w, s, a: space.nearest(a, s.robot_pos, s.robot_goal),
        )
        mem = ReplayMemory(len(demo.reward), 5, 10)
        mem.push(demo.state, demo.reward, demo.next_state, demo.terminal, demo.action)
        print_breakdown(net, mem, np.random.default_rng(0), world)
        return
    lat = decision_latency(net, world)
    print(
        f"decision latency, grouped-15, {args.threads} thread(s), malloc tuning {'off' if args.no_malloc_tuning else 'on'}, "
        f"load average {os.getloadavg()[0]:.2f}:"
    )
    for k, v in lat.items():
        head = k.startswith("head")
        what = "1 x 15, traced" if head else "81 x 15, incl. env pricing"
        target = "target <= 0.5 ms" if head else "target <= 3 ms; CrowdNav SARL 237 ms"
        print(
            f"  {k:<18} ({what}): median {np.median(v):.2f} ms, p90 {np.percentile(v, 90):.2f} ms   [{target}]"
        )

    scen = ScenarioConfig(name="grouped-10")
    space = action_space_for(world)
    # IL demonstrations
    t = time.perf_counter()
    demo = collect(
        world,
        scen,
        list(range(10**6, 10**6 + 250)),
        OrcaRobot(),
        lambda w, s, a: space.nearest(a, s.robot_pos, s.robot_goal),
    )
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
    c = collect(
        world, scen, list(range(2 * 10**6, 2 * 10**6 + args.parallel)), pol, lambda w, s, a: pol.last.best
    )
    rl_s = time.perf_counter() - t
    rl_s_per_ep = rl_s / args.parallel
    print(f"\nthroughput, grouped-10, {args.threads} thread(s):")
    print(f"  ORCA demonstrations: {1 / demo_s_per_ep:.1f} episodes/s ({rows_per_ep:.0f} steps/episode)")
    print(
        f"  RL collection (B={args.parallel}, lookahead): {1 / rl_s_per_ep:.2f} episodes/s, "
        f"{len(c.reward) / rl_s:.0f} decisions/s   [CrowdNav SARL: 0.31 episodes/s at 5 humans]"
    )
    print(
        f"  value update (batch 100, TD target): {upd_s * 1e3:.1f} ms, of which matrix products "
        f"(aten::mm/addmm/bmm, profiler) {mm_s * 1e3:.1f} ms"
    )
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
    if args.run is not None:
        doc = json.loads((args.run / "phases.json").read_text())
        print(
            f"\nreal run {args.run} ({doc.get('stopped') or 'complete'}; {doc['cpus']} CPUs, "
            f"{doc['threads']} torch thread(s), collection {doc['collect_backend']} x {doc['collect_workers']}):"
        )
        for k, p in doc["phases"].items():
            if k == "total":
                continue
            done = f"{p['done']} of {p['total']} {p['unit']}s" if "done" in p else ""
            print(
                f"  {k:<36} {p['wall_s'] / 60:7.1f} min  {done:<28} load average mean {p['load1_mean']:.1f}, "
                f"max {p['load1_max']:.1f}"
            )
        print(f"  {'total':<36} {doc['wall_s'] / 60:7.1f} min")
    print_breakdown(net, mem, rng, world)
    print(
        f"  {'matrix products (profiler)':<28} {mm_il_s / upd_s:5.2f}  (share of an update measured separately)"
    )
    print(f"  floor: matrix products of the 400 IL epochs alone on 2 cores ~ {floor / 60:.1f} min")
    # and the arithmetic itself: the same products at this core's best (large-matrix) rate, both cores
    flops, rate = update_flops(net, opt, mem, rng, world), gemm_rate()
    print(
        f"  arithmetic: {flops / 1e6:.0f} MFLOP of matrix products per IL update; at this core's large-GEMM rate "
        f"({rate / 1e9:.0f} GFLOP/s) the 400 IL epochs alone take {400 * il_rows / 100 * flops / rate / 2 / 60:.1f} min "
        f"on 2 cores (the update runs at {flops / mm_il_s / 1e9:.0f} GFLOP/s inside its products, "
        f"{flops / upd_s / 1e9:.0f} GFLOP/s overall)"
    )


if __name__ == "__main__":
    main()
