"""Benchmark: ORCA human-steps per second (one core), for the crowd world's step budget.

Prints the numba compile time (cold cache, measured in a fresh NUMBA_CACHE_DIR) and then, for
N = 5, 10, 15 humans and B = 1, 64, 256 episodes, the throughput of :func:`orca_velocities`
(wrapper included, i.e. what the crowd world pays) as human-steps/s and microseconds per
human-step, on circle-crossing crowds (radius 4 m, r = 0.3 m, v_max = 1 m/s, dt = 0.25 s) that
move between calls, plus a variant with 4 corridor walls.

With ``--quality`` it also prints the circle-swap figures quoted in the ORCA module docstring
(40 noise seeds; arrival and deepest pair overlap along the steps).

Run: ``.venv/bin/python tools/bench/orca_step.py [--seconds 1.0] [--quality]``
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
_CACHE_DIR = tempfile.mkdtemp(prefix="orca_bench_numba_")
os.environ["NUMBA_CACHE_DIR"] = _CACHE_DIR  # cold cache: the first call is a real compile

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", ".."))
from mesa_deploy.crowd.orca import OrcaConfig, orca_velocities, preferred_velocities, simulate_orca

DT_S = 0.25
RADIUS_M = 0.3
VMAX_MPS = 1.0


def make_crowd(n_batch: int, n_humans: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Circle-crossing starts and goals (B, N, 2) [m] with random angles per episode."""
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0.0, 2.0 * np.pi, (n_batch, n_humans))
    pos = 4.0 * np.stack([np.cos(angle), np.sin(angle)], -1) + rng.uniform(-0.5, 0.5, (n_batch, n_humans, 2))
    return pos, -pos


def bench(n_batch: int, n_humans: int, seconds: float, walls: np.ndarray | None) -> tuple[float, int]:
    """Returns (human-steps/s, calls made)."""
    cfg = OrcaConfig()
    pos, goals = make_crowd(n_batch, n_humans, seed=n_batch * 100 + n_humans)
    vel = np.zeros_like(pos)
    radius = np.full((n_batch, n_humans), RADIUS_M)
    vmax = np.full((n_batch, n_humans), VMAX_MPS)
    active = np.ones((n_batch, n_humans), dtype=bool)
    spent = 0.0
    calls = 0
    while spent < seconds or calls < 5:
        pref = preferred_velocities(pos, goals, vmax, DT_S)
        t0 = time.perf_counter()
        vel = orca_velocities(pos, vel, pref, radius, vmax, active, DT_S, cfg, walls)
        spent += time.perf_counter() - t0
        pos = pos + vel * DT_S
        calls += 1
        if calls % 60 == 0:  # restart crossings so the crowd stays interacting
            pos, goals = make_crowd(n_batch, n_humans, seed=calls)
            vel = np.zeros_like(pos)
    return calls * n_batch * n_humans / spent, calls


def deepest_overlap_along_steps(traj: np.ndarray, radius: float) -> np.ndarray:
    """Per episode, max over steps and pairs of 2 r - closest distance within the step [m]."""
    a, step = traj[:-1], traj[1:] - traj[:-1]
    dp = a[..., :, None, :] - a[..., None, :, :]
    dv = step[..., :, None, :] - step[..., None, :, :]
    vv = (dv * dv).sum(-1)
    s = np.clip(-(dp * dv).sum(-1) / np.where(vv > 0, vv, 1.0), 0.0, 1.0)
    dist = np.linalg.norm(dp + s[..., None] * dv, axis=-1)
    n = traj.shape[2]
    dist[..., np.arange(n), np.arange(n)] = np.inf
    return (2 * radius - dist.min(axis=(-1, -2))).max(axis=0)


def quality(n_seeds: int = 40) -> None:
    """Circle swaps, CrowdNav convention (goal = -start, start noise +-0.05 m)."""
    for n, ring_m, steps in ((10, 6.0, 160), (20, 8.0, 240)):
        angle = 2 * np.pi * np.arange(n) / n
        ring = ring_m * np.stack([np.cos(angle), np.sin(angle)], -1)
        pos = np.array(
            [ring + np.random.default_rng(s).uniform(-0.05, 0.05, ring.shape) for s in range(n_seeds)]
        )
        traj = simulate_orca(pos, -pos, RADIUS_M, VMAX_MPS, steps, DT_S)
        at_goal = np.linalg.norm(traj + pos[None], axis=-1) < 1e-9  # (T+1, B, N)
        arrived = at_goal[-1].all(axis=-1)
        last = at_goal.all(axis=-1).argmax(axis=0)  # first step with everyone at the goal
        ov = deepest_overlap_along_steps(traj, RADIUS_M)
        print(
            f"{n} agents, ring {ring_m} m, {n_seeds} seeds: all arrived in {arrived.sum()} seeds, "
            f"everyone at goal after {last.min() * DT_S:.1f}-{last.max() * DT_S:.1f} s; deepest overlap "
            f"median {np.median(ov):.3f} m, p90 {np.quantile(ov, 0.9):.3f} m, max {ov.max():.3f} m "
            f"(seed {ov.argmax()}); seeds <= 0.01 m: {(ov <= 0.01).sum()}, <= 0.15 m: {(ov <= 0.15).sum()}"
        )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="timed seconds per configuration")
    parser.add_argument(
        "--quality", action="store_true", help="also print circle-swap arrival/overlap figures"
    )
    args = parser.parse_args()

    pos, _goals = make_crowd(1, 5, seed=0)
    ones = np.ones((1, 5))
    t0 = time.perf_counter()
    orca_velocities(
        pos,
        np.zeros_like(pos),
        -pos,
        0.3 * ones,
        ones,
        ones > 0,
        DT_S,
        walls=np.array([[-5.0, -5.0, 5.0, -5.0]]),
    )
    print(f"numba compile (cold cache, first call): {time.perf_counter() - t0:.2f} s")
    print(
        f"NUMBA_NUM_THREADS={os.environ['NUMBA_NUM_THREADS']}, dt={DT_S} s, r={RADIUS_M} m, "
        f"v_max={VMAX_MPS} m/s, {OrcaConfig()}"
    )
    corridor = np.array(
        [[-6.0, -4.5, 6.0, -4.5], [-6.0, 4.5, 6.0, 4.5], [-4.5, -6.0, -4.5, 6.0], [4.5, -6.0, 4.5, 6.0]]
    )
    for label, walls in (("no walls", None), ("4 walls", corridor)):
        print(f"\n{label}:")
        print(f"{'N':>3} {'B':>4} {'human-steps/s':>14} {'us/human-step':>14} {'env-steps/s':>12}")
        for n_humans in (5, 10, 15):
            for n_batch in (1, 64, 256):
                rate, _ = bench(n_batch, n_humans, args.seconds, walls)
                print(
                    f"{n_humans:>3} {n_batch:>4} {rate:>14,.0f} {1e6 / rate:>14.3f} {rate / n_humans:>12,.0f}"
                )
    if args.quality:
        print()
        quality()
    return 0


if __name__ == "__main__":
    sys.exit(main())
