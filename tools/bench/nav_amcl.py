"""Benchmark: AMCL-like particle filter update time and synthetic-world accuracy.

Prints (1) the time of one full filter update (beam rejection + motion + 60-beam likelihood field +
health check + KLD resampling + clustering) for 500 and 2000 particles on one core, median over
repeated updates, and of one local relocalisation search; (2) pose RMS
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
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from mesa_deploy.nav.amcl import AmclConfig, ParticleFilter
from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.nav.raycast import synthetic_room, synthetic_scan
from mesa_deploy.se2 import compose, wrap

OFFSET = (-0.032, 0.0, 0.0)


def room() -> OccupancyMap:
    return synthetic_room("bench-room")


def time_update(grid: OccupancyMap, n: int, repeats: int = 200) -> tuple[float, float]:
    """Median and p95 [ms] of one full tracking update with n particles (beam rejection, motion,
    sensor, health check, resampling)."""
    true = np.array([3.0, 2.0, 0.2])
    # the robot alternates between two poses 0.26 m apart (every call passes the gate) and each
    # scan is taken where the odometry says: a consistent tracking update
    scans = [
        synthetic_scan(
            grid,
            true + [0.26 * j, 0.0, 0.0],
            sensor_offset=OFFSET,
            noise_std_m=0.01,
            rng=np.random.default_rng(j),
        )
        for j in (0, 1)
    ]
    pf = ParticleFilter(grid, AmclConfig(min_particles=n, max_particles=max(n, 2000)), seed=0)
    pf.set_pose(true, np.diag([0.02, 0.02, 0.02]))
    times = []
    for k in range(repeats):
        odom = np.array([0.26 * (k % 2), 0.0, 0.0])
        pf.particles = pf.particles[np.arange(n) % len(pf.particles)]
        pf.weights = np.full(n, 1.0 / n)
        t0 = time.perf_counter()
        pf.update(odom, scans[k % 2])
        times.append(time.perf_counter() - t0)
    assert pf.n_relocalisations == 0 and pf.health.value == "OK", (
        "the timing loop must stay a tracking update"
    )
    return float(np.median(times) * 1e3), float(np.percentile(times, 95) * 1e3)


def time_local(grid: OccupancyMap, repeats: int = 50) -> float:
    """Median time [ms] of one local relocalisation search (window around the track, 0.5 m / ±20°)."""
    true = np.array([3.0, 2.0, 0.2])
    scan = synthetic_scan(grid, true, sensor_offset=OFFSET, noise_std_m=0.01, rng=np.random.default_rng(0))
    pf = ParticleFilter(grid, AmclConfig(), seed=0)
    pf.set_pose(true, np.diag([0.02, 0.02, 0.02]))
    pf.update(np.zeros(3), scan)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        pf.recovery.local_search(
            pf.field,
            pf._dfield,
            pf.coarse_table,
            pf.in_free_space,
            scan,
            pf.estimate.pose_xy_yaw,
            np.zeros(3),
            pf.monitor.last,
        )
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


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
        odom = compose(
            odom, np.array([0.22 * dt * (1 + rng.normal(0, 0.02)), 0.0, w * dt + rng.normal(0, 0.005)])
        )
        pf.update(odom, synthetic_scan(grid, true, sensor_offset=OFFSET, noise_std_m=0.01, rng=rng))
        est = pf.pose_at(odom)
        e = (float(np.linalg.norm(est[:2] - true[:2])), abs(float(wrap(est[2] - true[2]))))
        errs.append(e)
        if converged_s is None and e[0] < 0.1 and e[1] < math.radians(5):
            converged_s = (k + 1) * dt
    a = np.array(errs[50:])  # after 5 s
    return math.sqrt((a[:, 0] ** 2).mean()), math.degrees(math.sqrt((a[:, 1] ** 2).mean())), converged_s


def time_check(grid: OccupancyMap, repeats: int = 200) -> float:
    """Median time [ms] of the see-through part of the health check alone (90 beams at the estimate)."""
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
        med, p95 = time_update(grid, n)
        print(
            f"update time, {n} particles x 60 beams: median {med:.2f} ms, p95 {p95:.2f} ms (target ≤ 10 ms @500)"
        )
    print(f"  the see-through check alone (90 beams at the estimate): median {time_check(grid):.2f} ms")
    print(f"  one local relocalisation search (while not OK): median {time_local(grid):.2f} ms")
    seed_ms, mix_ms = time_seeding(grid)
    print(
        f"global localisation: first update (scan-matched seeding) median {seed_ms:.0f} ms, "
        f"next (mixture phase) {mix_ms:.0f} ms"
    )
    for seed in range(3):
        pos, yaw, _ = traverse(grid, seed, global_start=False)
        _, _, conv = traverse(grid, seed, global_start=True)
        print(
            f"synthetic room seed {seed}: tracking RMS {pos * 100:.1f} cm, {yaw:.2f} deg; "
            f"global localisation converged after {conv} s of motion"
        )


if __name__ == "__main__":
    main()
