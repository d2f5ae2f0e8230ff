"""Benchmark: AMCL-like particle filter update time and synthetic-world accuracy.

Prints (1) the time of one full filter update (motion + 60-beam likelihood field + KLD resampling
+ clustering) for 500 and 2000 particles on one core, median over repeated updates; (2) pose RMS
error over a synthetic room traverse (ray-cast scans, noisy odometry). The physics-world figures
are in tools/bench/nav_accuracy.py.

    .venv/bin/python tools/bench/nav_amcl.py
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # one core

import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from mesa_deploy.nav.amcl import AmclConfig, ParticleFilter
from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.nav.motion_model import wrap
from mesa_deploy.nav.raycast import synthetic_room, synthetic_scan
from mesa_deploy.nav.scan import compose

OFFSET = (-0.032, 0.0, 0.0)


def room() -> OccupancyMap:
    return synthetic_room("bench-room")


def time_update(grid: OccupancyMap, n: int, repeats: int = 200) -> dict[str, tuple[float, float]]:
    """Median and p95 [ms] of one full update with n particles, with the wrong-convergence check
    ("check") and without it ("no check", ``wrong_fraction`` > 1), interleaved call by call so that
    both see the same machine load."""
    true = np.array([3.0, 2.0, 0.2])
    # the robot alternates between two poses 0.26 m apart (every call passes the gate) and each
    # scan is taken where the odometry says: a consistent tracking update (with one fixed scan the
    # wrong-convergence check would rightly fire and re-seed)
    scans = [synthetic_scan(grid, true + [0.26 * j, 0.0, 0.0], sensor_offset=OFFSET, noise_std_m=0.01,
                            rng=np.random.default_rng(j)) for j in (0, 1)]
    filters = {}
    for name, frac in (("check", AmclConfig().global_loc.wrong_fraction), ("no check", 2.0)):
        cfg = AmclConfig(min_particles=n, max_particles=max(n, 2000))
        cfg = replace(cfg, global_loc=replace(cfg.global_loc, wrong_fraction=frac))
        pf = ParticleFilter(grid, cfg, seed=0)
        pf.set_pose(true, np.diag([0.02, 0.02, 0.02]))
        filters[name] = pf
    times: dict[str, list[float]] = {name: [] for name in filters}
    for k in range(repeats):
        odom = np.array([0.26 * (k % 2), 0.0, 0.0])
        for name, pf in filters.items():
            pf.particles = pf.particles[np.arange(n) % len(pf.particles)]
            pf.weights = np.full(n, 1.0 / n)
            t0 = time.perf_counter()
            pf.update(odom, scans[k % 2])
            times[name].append(time.perf_counter() - t0)
    assert filters["check"].n_relocalisations == 0, "the timing loop must stay a tracking update"
    return {name: (float(np.median(t) * 1e3), float(np.percentile(t, 95) * 1e3)) for name, t in times.items()}


def traverse(grid: OccupancyMap, seed: int, global_start: bool) -> tuple[float, float, float | None]:
    rng = np.random.default_rng(seed)
    pf = ParticleFilter(grid, AmclConfig(), seed=seed)
    true = np.array([1.0, 2.0, 0.0])
    odom = np.zeros(3)
    if global_start:
        pf.global_localise()
    else:
        pf.set_pose(true + rng.normal(0, [0.1, 0.1, 0.05]), np.diag([0.25, 0.25, (math.pi / 12) ** 2]))
    errs, converged_s = [], None
    dt = 0.1
    for k in range(350):  # 35 s at 0.22 m/s ≈ 7.7 m
        w = (0.4 * math.sin((k + 1) / 20) - 0.4 * math.sin(k / 20)) / dt
        true = compose(true, np.array([0.22 * dt, 0.0, w * dt]))
        odom = compose(odom, np.array([0.22 * dt * (1 + rng.normal(0, 0.02)), 0.0, w * dt + rng.normal(0, 0.005)]))
        pf.update(odom, synthetic_scan(grid, true, sensor_offset=OFFSET, noise_std_m=0.01, rng=rng))
        est = pf.pose_at(odom)
        e = (float(np.linalg.norm(est[:2] - true[:2])), abs(float(wrap(est[2] - true[2]))))
        errs.append(e)
        if converged_s is None and e[0] < 0.1 and e[1] < math.radians(5):
            converged_s = (k + 1) * dt
    a = np.array(errs[50:])  # after 5 s
    return math.sqrt((a[:, 0] ** 2).mean()), math.degrees(math.sqrt((a[:, 1] ** 2).mean())), converged_s


def time_check(grid: OccupancyMap, repeats: int = 200) -> float:
    """Median time [ms] of the wrong-convergence check alone (see-through at the estimate)."""
    from mesa_deploy.nav.global_loc import see_through
    from mesa_deploy.nav.laser_model import LikelihoodField

    field = LikelihoodField(grid)
    true = np.array([3.0, 2.0, 0.2])
    scan = synthetic_scan(grid, true, sensor_offset=OFFSET, noise_std_m=0.01, rng=np.random.default_rng(0))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        see_through(field, true, scan, np.array(OFFSET))
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def time_seeding(grid: OccupancyMap, repeats: int = 5) -> tuple[float, float]:
    """Median time [ms] of the first update after ``global_localise`` (scan-matched seeding + the
    mixture update) and of the second update (mixture phase)."""
    first, second = [], []
    for k in range(repeats):
        pf = ParticleFilter(grid, AmclConfig(), seed=k)
        true = np.array([3.0 + 0.5 * k, 2.0, 0.2])
        pf.global_localise()
        s0 = synthetic_scan(grid, true, sensor_offset=OFFSET, noise_std_m=0.01, rng=np.random.default_rng(k))
        t0 = time.perf_counter()
        pf.update(np.zeros(3), s0)
        first.append(time.perf_counter() - t0)
        true2 = compose(true, np.array([0.3, 0.0, 0.0]))
        s1 = synthetic_scan(grid, true2, sensor_offset=OFFSET, noise_std_m=0.01, rng=np.random.default_rng(k))
        t0 = time.perf_counter()
        pf.update(np.array([0.3, 0.0, 0.0]), s1)
        second.append(time.perf_counter() - t0)
    return float(np.median(first) * 1e3), float(np.median(second) * 1e3)


def main() -> None:
    grid = room()
    for n in (500, 2000):
        t = time_update(grid, n)
        print(f"update time, {n} particles x 60 beams: median {t['check'][0]:.2f} ms, p95 {t['check'][1]:.2f} ms "
              f"(target ≤ 10 ms @500); without the wrong-convergence check (interleaved) median "
              f"{t['no check'][0]:.2f} ms, p95 {t['no check'][1]:.2f} ms")
    print(f"  the check alone (90-beam see-through at the estimate): median {time_check(grid):.2f} ms")
    seed_ms, mix_ms = time_seeding(grid)
    print(f"global localisation: first update (scan-matched seeding) median {seed_ms:.0f} ms, "
          f"next (mixture phase) {mix_ms:.0f} ms")
    for seed in range(3):
        pos, yaw, _ = traverse(grid, seed, global_start=False)
        _, _, conv = traverse(grid, seed, global_start=True)
        print(f"synthetic room seed {seed}: tracking RMS {pos * 100:.1f} cm, {yaw:.2f} deg; "
              f"global localisation converged after {conv} s of motion")


if __name__ == "__main__":
    main()
