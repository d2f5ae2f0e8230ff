"""Benchmark: human detection + tracking time per scan with 15 humans (synthetic scans, one core).

Also prints detection precision/recall over the visible humans (mesa_deploy.nav.visibility) within 5 m,
a round-pillar room's precision, and track speed RMS error on the synthetic
sequence (discs walking at constant velocity inside a 10 m x 10 m room, 360-beam 5.6 m LiDAR, 1 cm
range noise). Physics-world figures: tools/bench/nav_accuracy.py.

    .venv/bin/python tools/bench/nav_detect.py
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from mesa_deploy.nav.detection import HumanDetector
from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.nav.raycast import synthetic_scan
from mesa_deploy.nav.tracking import MultiTracker
from mesa_deploy.nav.visibility import visible_humans


def main() -> None:
    d = np.zeros((200, 200), np.int8)
    d[:2, :] = d[-2:, :] = 100
    d[:, :2] = d[:, -2:] = 100
    grid = OccupancyMap(data=d, resolution_m=0.05, source="bench-box")
    rng = np.random.default_rng(0)
    robot = np.array([5.0, 5.0, 0.0])
    n = 15
    # humans on parallel lanes, bouncing between x = 1 and x = 9
    pos = np.column_stack([rng.uniform(1.5, 8.5, n), np.linspace(1.0, 9.0, n)])
    pos[np.abs(pos[:, 1] - 5.0) < 0.5, 1] += 0.8
    speed = rng.uniform(0.3, 1.2, n) * rng.choice([-1, 1], n)
    radius = rng.uniform(0.2, 0.28, n)
    det = HumanDetector(grid)
    trk = MultiTracker()
    t_det, t_trk, n_det = [], [], []
    tp = fp = fn = 0
    speed_err = []
    last_flip = np.full(n, -10.0)
    dt = 0.1
    for k in range(300):
        pos[:, 0] += speed * dt
        flip = (pos[:, 0] < 1.0) | (pos[:, 0] > 9.0)
        speed[flip] *= -1
        last_flip[flip] = k * dt
        scan = synthetic_scan(
            grid,
            robot,
            range_max_m=5.6,
            circles_xyr=np.column_stack([pos, radius]),
            noise_std_m=0.01,
            rng=rng,
            stamp_ns=int(k * dt * 1e9),
        )
        t0 = time.perf_counter()
        dets = det.detect(scan, robot)
        t1 = time.perf_counter()
        humans = trk.update(dets)
        t2 = time.perf_counter()
        t_det.append(t1 - t0)
        t_trk.append(t2 - t1)
        n_det.append(len(dets.centers_xy))
        # accuracy within 5 m over the visible humans (the stack's visibility rule, docs/metrics.md);
        # occluded ones are neither required nor false positives
        vis = visible_humans(grid, robot, scan.angles(), 5.6, pos, radius)
        matched = set()
        for i in np.flatnonzero(vis):
            if len(dets.centers_xy):
                dd = np.linalg.norm(dets.centers_xy - pos[i], axis=1)
                j = int(np.argmin(dd))
                if dd[j] < 0.3 and j not in matched:
                    tp += 1
                    matched.add(j)
                    continue
            fn += 1
        for j, c in enumerate(dets.centers_xy):
            if (
                j not in matched
                and np.linalg.norm(c - robot[:2]) <= 5.0
                and np.linalg.norm(pos - c, axis=1).min() > 0.3
            ):
                fp += 1
        if k >= 20:
            for h in humans:
                dd = np.linalg.norm(pos - h.position_xy, axis=1)
                i = int(np.argmin(dd))
                if dd[i] < 0.3 and vis[i] and k * dt - last_flip[i] > 2.0:  # settled after a turn-around
                    speed_err.append(np.linalg.norm(h.velocity_xy - np.array([speed[i], 0.0])))
    td = np.array(t_det) * 1e3
    tt = np.array(t_trk) * 1e3
    print(
        f"15 humans, {len(td)} scans: detect median {np.median(td):.2f} ms (p95 {np.percentile(td, 95):.2f}), "
        f"track median {np.median(tt):.2f} ms (p95 {np.percentile(tt, 95):.2f}), "
        f"total median {np.median(td + tt):.2f} ms (target ≤ 5 ms); {np.mean(n_det):.1f} detections/scan"
    )
    print(
        f"synthetic: precision {tp / max(tp + fp, 1):.3f}, recall {tp / max(tp + fn, 1):.3f} within 5 m "
        f"(tp {tp}, fp {fp}, fn {fn}); track velocity RMS error {math.sqrt(np.mean(np.square(speed_err))):.3f} m/s "
        f"over {len(speed_err)} track-scans (> 2 s after a turn-around)"
    )


def pillar_room(mapped: bool, seed: int = 0, n_scans: int = 400) -> tuple[int, int, int, int]:
    """The 10 m room with 9 round pillars (r 0.1-0.3 m; rasterised into the map or absent from it), the
    robot driving a loop, 6 people walking straight lines bouncing off the walls. Returns confirmed tracks'
    (TP, FP, FN over visible humans, FP on pillars) within 5 m (a track ≤ 0.3 m from a person is a TP)."""
    rng = np.random.default_rng(seed)
    d = np.zeros((200, 200), np.int8)
    d[:2, :] = d[-2:, :] = 100
    d[:, :2] = d[:, -2:] = 100
    walls = OccupancyMap(data=d.copy(), resolution_m=0.05, source="bench-box")
    gx, gy = np.meshgrid([2.5, 5.0, 7.5], [2.5, 5.0, 7.5])
    pillars = np.column_stack([gx.ravel() + 0.3, gy.ravel() - 0.3, rng.uniform(0.1, 0.3, 9)])
    if mapped:
        cells = walls.cell_to_world(np.stack(np.mgrid[0:200, 0:200], axis=-1))
        for x, y, r in pillars:
            d[np.hypot(cells[..., 0] - x, cells[..., 1] - y) <= r] = 100
    grid = OccupancyMap(data=d, resolution_m=0.05, source="bench-pillars")
    det, trk = HumanDetector(grid), MultiTracker()
    n = 6
    pos = np.column_stack([rng.uniform(1.0, 9.0, n), np.array([1.3, 3.7, 6.2, 8.7, 4.4, 1.9])])
    vel = rng.uniform(0.3, 1.0, (n, 1)) * np.array([[1.0, 0.0]]) * rng.choice([-1, 1], (n, 1))
    tp = fp = fn = fp_pillar = 0
    for k in range(n_scans):
        t = 0.1 * k
        a = 2 * math.pi * t / 40.0
        robot = np.array([5.0 + 3.7 * math.cos(a), 5.0 + 3.7 * math.sin(a), a + math.pi / 2])
        pos += vel * 0.1
        out = (pos[:, 0] < 0.6) | (pos[:, 0] > 9.4)
        vel[out] *= -1
        circles = np.vstack([pillars, np.column_stack([pos, np.full(n, 0.25)])])
        scan = synthetic_scan(
            walls,
            robot,
            range_max_m=5.6,
            circles_xyr=circles,
            noise_std_m=0.01,
            rng=rng,
            stamp_ns=round(t * 1e9),
        )
        pose = robot + np.r_[rng.normal(0, 0.02, 2), rng.normal(0, math.radians(0.3))]
        tracks = trk.update(det.detect(scan, pose, pose_std_m=0.02))
        vis = visible_humans(walls, robot, scan.angles(), 5.6, circles[:, :2], circles[:, 2])[len(pillars) :]
        xy = np.array([h.position_xy for h in tracks]).reshape(-1, 2)
        xy = xy[np.linalg.norm(xy - robot[:2], axis=1) <= 5.0]
        dd = np.linalg.norm(xy[:, None] - pos[None], axis=2)
        on_person = (dd <= 0.3).any(axis=1)
        fp += int((~on_person).sum())
        fp_pillar += int(
            (
                (np.linalg.norm(xy[:, None] - pillars[None, :, :2], axis=2) <= pillars[:, 2] + 0.3).any(
                    axis=1
                )
                & ~on_person
            ).sum()
        )
        seen = (dd <= 0.3).any(axis=0) if len(xy) else np.zeros(n, bool)
        tp += int((vis & seen).sum())
        fn += int((vis & ~seen).sum())
    return tp, fp, fn, fp_pillar


if __name__ == "__main__":
    main()
    for mapped in (True, False):
        tp, fp, fn, fpp = pillar_room(mapped)
        print(
            f"round-pillar room ({'pillars in the map' if mapped else 'pillars absent from the map'}), confirmed "
            f"tracks within 5 m: precision {tp / max(tp + fp, 1):.3f}, recall over visible humans "
            f"{tp / max(tp + fn, 1):.3f} (tp {tp}, fp {fp} of which on pillars {fpp}, fn {fn})"
        )
