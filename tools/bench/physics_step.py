"""Benchmark: PhysicsWorld real-time factor (physics 240 Hz + 10 Hz LiDAR + 15 ORCA humans, corridor).

    .venv/bin/python tools/bench/physics_step.py                 # 60 s of sim time, pinned to one core
    .venv/bin/python tools/bench/physics_step.py --sim-s 30 --lidar lds01 --humans 15

The corridor scenario is modified so that the world stays full: every flow starts with enough
groups and a high arrival rate, so ``max_humans`` humans are present almost all the time (the
mean count is printed). Humans see the robot (ORCA extra agent). The robot drives along the
corridor at 0.22 m/s. Prints the real-time factor from wall time and from process CPU time, overall
and per block of 10 steps (best and median block: the best block approximates an idle machine when
other jobs share the cores), plus a per-part breakdown.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import argparse
import dataclasses
import statistics
import time

from tqdm import tqdm

from mesa_deploy.physics.scenario import load_sim
from mesa_deploy.physics.world import PhysicsWorld


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=60.0, help="simulated seconds to time")
    ap.add_argument("--humans", type=int, default=15)
    ap.add_argument("--lidar", default="hokuyo", choices=["hokuyo", "lds01"])
    ap.add_argument("--physics-hz", type=float, default=240.0)
    ap.add_argument("--human-rays", default="analytic", choices=["analytic", "bullet"])
    ap.add_argument("--cpu", type=int, default=0, help="pin to this core (-1: no pinning)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.cpu >= 0 and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {args.cpu})

    sim = load_sim("corridor")
    flows = tuple(dataclasses.replace(f, initial_groups=8, groups_per_min=40.0) for f in sim.humans.flows)
    sim = dataclasses.replace(
        sim,
        time_limit_s=1e6,
        humans=dataclasses.replace(sim.humans, max_humans=args.humans, flows=flows, robot_visible=True),
        physics=dataclasses.replace(
            sim.physics, lidar=args.lidar, physics_hz=args.physics_hz, human_rays=args.human_rays
        ),
    )
    world = PhysicsWorld(sim)
    world.reset(args.seed)
    for _ in range(20):  # warm-up: numba compilation of ORCA, caches
        world.step((0.22, 0.0))

    steps = round(args.sim_s / sim.physics.control_period_s)
    block = 10
    blocks_wall, blocks_cpu, counts, scans, collisions = [], [], [], 0, 0
    w0, c0 = time.perf_counter(), time.process_time()
    for k in tqdm(range(steps // block), desc="physics bench", unit="s·10", leave=False):
        bw, bc = time.perf_counter(), time.process_time()
        for _ in range(block):
            # keep to the corridor's centre line; turn around near the ends
            res = world.step((0.22, 0.0 if abs(world.robot.pose()[3]) < 1.6 else 1.0))
            counts.append(len(res.humans.ids))
            scans += res.scan is not None
            collisions += bool(res.collisions)
        blocks_wall.append(time.perf_counter() - bw)
        blocks_cpu.append(time.process_time() - bc)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    sim_s = len(counts) * sim.physics.control_period_s
    block_sim = block * sim.physics.control_period_s
    world.close()

    print(
        f"scenario      corridor, {args.humans} max humans (mean present {statistics.mean(counts):.1f}, "
        f"min {min(counts)}), lidar {args.lidar} ({scans} sweeps), physics {args.physics_hz:.0f} Hz, "
        f"human rays {args.human_rays}, pinned to cpu {args.cpu}"
    )
    print(
        f"simulated     {sim_s:.1f} s in {wall:.2f} s wall / {cpu:.2f} s CPU; steps with robot-human contact: {collisions}"
    )
    print(f"RTF overall   wall {sim_s / wall:.1f}x   cpu {sim_s / cpu:.1f}x")
    print(
        f"RTF per block best wall {block_sim / min(blocks_wall):.1f}x  median wall "
        f"{block_sim / statistics.median(blocks_wall):.1f}x  best cpu {block_sim / min(blocks_cpu):.1f}x  "
        f"median cpu {block_sim / statistics.median(blocks_cpu):.1f}x"
    )
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"machine       {os.cpu_count()} cpus, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
