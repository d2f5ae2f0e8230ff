"""Time the physics world's wall building on a large SLAM-like map (60 m x 60 m at 0.05 m by default).

    .venv/bin/python tools/bench/map_walls.py [--size-m 60] [--resolution 0.05]

The map is a building of 6 m rooms on a grid, 1 m doors between neighbours, furniture boxes and
round pillars in every room, made SLAM-like by ``tools/make_maps.py`` (ragged walls of varying
thickness, unknown outside and inside obstacles, grey cells, speckles). Printed: cells, blocked cells,
the exact box cover, the built boxes, ORCA outline segments, and the seconds for each stage and for
the ``PhysicsWorld`` construction + first ``reset`` (pybullet bodies), in wall and in CPU time (the
CPU figure moves less when other jobs share the cores).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

from make_maps import rasterize

from mesa_deploy.physics.placement import FreeSpace
from mesa_deploy.physics.scenario import HumansConfig, RobotConfig, SimConfig
from mesa_deploy.physics.walls import blocked_cells, merge_cells, outline_segments
from mesa_deploy.physics.world import PhysicsWorld, wall_boxes


def building(size_m: float, resolution_m: float, seed: int = 3) -> dict:
    """Description of a grid of rooms (``room`` m pitch) with doors, furniture and pillars."""
    rng = np.random.default_rng(seed)
    pitch, wall = 6.0, 0.15
    n = int(size_m // pitch)
    free, solid, circle = [], [], []
    for i in range(n):
        for j in range(n):
            x0, y0 = i * pitch, j * pitch
            free.append((x0, y0, x0 + pitch - wall, y0 + pitch - wall))
            if i + 1 < n:  # door east
                yc = y0 + rng.uniform(1.0, pitch - 2.0)
                free.append((x0 + pitch - wall - 0.05, yc, x0 + pitch + 0.05, yc + 1.0))
            if j + 1 < n:  # door north
                xc = x0 + rng.uniform(1.0, pitch - 2.0)
                free.append((xc, y0 + pitch - wall - 0.05, xc + 1.0, y0 + pitch + 0.05))
            for _ in range(3):
                bx, by = x0 + rng.uniform(0.8, pitch - 2.0), y0 + rng.uniform(0.8, pitch - 2.0)
                solid.append((bx, by, bx + rng.uniform(0.3, 1.2), by + rng.uniform(0.3, 0.8)))
            circle.append(
                (x0 + rng.uniform(1, pitch - 1), y0 + rng.uniform(1, pitch - 1), rng.uniform(0.15, 0.3))
            )
    extent = n * pitch
    return {
        "size_m": (extent + 1.0, extent + 1.0), "origin": (-0.5, -0.5), "resolution_m": resolution_m,
        "wall_m": wall, "free": free, "solid": solid, "circle": circle,
        "slam": {"seed": seed, "wall_cells": (1.5, 3.5), "shell_cells": 1.5, "ragged": 0.25, "grey": 0.04,
                 "speckles": 4 * n * n, "keep_clear": [], "keep_clear_m": 0.5},
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size-m", type=float, default=60.0)
    ap.add_argument("--resolution", type=float, default=0.05)
    args = ap.parse_args(argv)
    occ_map = rasterize(building(args.size_m, args.resolution))
    merge_cells(np.zeros((2, 2), bool))  # numba compile outside the timing
    blocked = blocked_cells(occ_map)
    t0, c0 = time.perf_counter(), time.process_time()
    cover, built = wall_boxes(occ_map)
    t1, c1 = time.perf_counter(), time.process_time()
    segs = outline_segments(occ_map)
    t2, c2 = time.perf_counter(), time.process_time()
    space = FreeSpace.of(occ_map)
    t3, c3 = time.perf_counter(), time.process_time()
    free_rc = np.argwhere(space.clearance_m > 0.3)[0]
    start = occ_map.cell_to_world(free_rc)
    sim = SimConfig(map="<bench>", robot=RobotConfig(start=(float(start[0]), float(start[1]), 0.0),
                    goal=(float(start[0]) + 0.1, float(start[1]))), humans=HumansConfig(max_humans=0))  # fmt: skip
    t4, c4 = time.perf_counter(), time.process_time()
    world = PhysicsWorld(sim, occ_map)
    world.reset(0)
    t5, c5 = time.perf_counter(), time.process_time()
    for _ in range(10):
        world.step((0.0, 0.0))
    t6, c6 = time.perf_counter(), time.process_time()
    world.close()
    h, w = occ_map.shape
    print(f"map {occ_map.width_m:.0f} x {occ_map.height_m:.0f} m at {args.resolution} m: {h * w} cells, "
          f"{int(blocked.sum())} blocked (occupied or unknown)")  # fmt: skip
    print(f"box cover {len(cover)} boxes, built {len(built)} ({t1 - t0:.2f} s wall, {c1 - c0:.2f} s CPU); outline "
          f"{len(segs)} segments ({t2 - t1:.2f} s, {c2 - c1:.2f} s CPU); clearance field ({t3 - t2:.2f} s, "
          f"{c3 - c2:.2f} s CPU)")  # fmt: skip
    print(f"PhysicsWorld construction + reset {t5 - t4:.2f} s ({c5 - c4:.2f} s CPU); one control step (no humans) "
          f"{(t6 - t5) / 10 * 1000:.1f} ms ({(c6 - c5) / 10 * 1000:.1f} ms CPU)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
