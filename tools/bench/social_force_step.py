"""Benchmark: social force human-steps per second on one core.

A human-step is one human advanced by one ``social_force_velocities`` call (dt = 0.25 s). Humans walk a
circle crossing (radius 6 m, radius U[0.2, 0.6] m, speed U[0.5, 1.8] m/s) so that interactions and
contacts are realistic; the timed calls are a warm rollout, not a static state.

    .venv/bin/python tools/bench/social_force_step.py            # N = 5, 10, 15 x B = 1, 64, 256
    .venv/bin/python tools/bench/social_force_step.py --walls 4 --iterations 1
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core, set before numpy loads its BLAS

import argparse
import dataclasses
import time

import numpy as np

from mesa_deploy.crowd.social_force import SocialForceConfig, social_force_velocities

DT_S = 0.25


def _arena_walls(n: int) -> np.ndarray | None:
    """``n`` segments of a square arena of half-width 9 m (0 = no walls)."""
    if n == 0:
        return None
    c = 9.0
    sides = np.array([[-c, -c, c, -c], [c, -c, c, c], [c, c, -c, c], [-c, c, -c, -c]])
    return np.resize(sides, (n, 4))


def bench(
    B: int, N: int, cfg: SocialForceConfig, walls: np.ndarray | None, min_time_s: float, seed: int = 0
) -> float:
    """Return human-steps/s for B episodes of N humans."""
    rng = np.random.default_rng(seed)
    ang = rng.uniform(0, 2 * np.pi, (B, N))
    ring = 6.0 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    pos, goal = ring.copy(), -ring
    radius = rng.uniform(0.2, 0.6, (B, N))
    speed = rng.uniform(0.5, 1.8, (B, N))
    active = np.ones((B, N), bool)
    vel = np.zeros((B, N, 2))

    def one_step(pos, vel):
        d = goal - pos
        dist = np.linalg.norm(d, axis=-1, keepdims=True)
        pref = d / np.maximum(dist, 1e-12) * np.minimum(speed[..., None], dist / DT_S)
        vel = social_force_velocities(pos, vel, pref, radius, speed, active, DT_S, cfg, walls=walls)
        return pos + DT_S * vel, vel

    for _ in range(20):  # warm-up: humans reach the crowded middle of the circle
        pos, vel = one_step(pos, vel)
    steps, t0 = 0, time.perf_counter()
    while True:
        pos, vel = one_step(pos, vel)
        steps += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= min_time_s and steps >= 3:
            return steps * B * N / elapsed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--humans", type=int, nargs="+", default=[5, 10, 15], help="N values")
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 64, 256], help="B values")
    parser.add_argument("--walls", type=int, default=0, help="wall segments per episode (0-8)")
    parser.add_argument(
        "--iterations",
        type=int,
        default=SocialForceConfig.implicit_iterations,
        help="Newton iterations per step (cfg.implicit_iterations)",
    )
    parser.add_argument("--min-time", type=float, default=1.0, help="seconds timed per configuration")
    args = parser.parse_args()
    cfg = dataclasses.replace(SocialForceConfig(), implicit_iterations=args.iterations)
    walls = _arena_walls(args.walls)
    print(
        f"social force, dt = {DT_S} s, implicit_iterations = {cfg.implicit_iterations}, "
        f"walls = {args.walls}, numpy {np.__version__}, 1 thread"
    )
    print(f"{'N':>4} {'B':>5} {'human-steps/s':>14} {'ms/call':>9}")
    for n in args.humans:
        for b in args.batch:
            rate = bench(b, n, cfg, walls, args.min_time)
            print(f"{n:>4} {b:>5} {rate:>14,.0f} {1e3 * b * n / rate:>9.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
