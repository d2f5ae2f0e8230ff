"""CDR encode/decode cost per message record (single process, no network).

.venv/bin/python tools/bench/bus_codec.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from mesa_deploy.bus import messages as M


def bench(label: str, rec, reps: int) -> None:
    payload = M.encode(rec)
    cls = type(rec)
    t0 = time.perf_counter()
    for _ in range(reps):
        M.encode(rec)
    t1 = time.perf_counter()
    for _ in range(reps):
        M.decode(cls, payload)
    t2 = time.perf_counter()
    print(
        f"  {label:<34} {len(payload):>9} B   encode {1e6 * (t1 - t0) / reps:9.1f} us   decode {1e6 * (t2 - t1) / reps:9.1f} us"
    )


def main() -> int:
    rng = np.random.default_rng(0)
    print("bus codec: record <-> CDR bytes (Humble typestore), mean over repetitions")
    bench("LaserScan 360 beams", M.LaserScan(ranges_m=rng.uniform(0, 3.5, 360).astype(np.float32)), 2000)
    bench("CmdVel (Twist)", M.CmdVel(0.2, 1.0), 5000)
    bench("Odometry", M.Odometry(pose=M.Pose.from_xy_yaw(1, 2, 0.3)), 2000)
    bench("TrackedHumans x10", M.TrackedHumans(ids=np.arange(10), positions_m=rng.normal(size=(10, 2)),
                                              velocities_mps=rng.normal(size=(10, 2)), radii_m=np.full(10, 0.3)), 2000)  # fmt: skip
    humans = [M.Marker(ns="humans", id=0, action=M.Marker.DELETEALL)]
    for i, (x, y, yaw) in enumerate(rng.uniform(-3, 3, (15, 3)).tolist()):
        humans += [M.Marker("humans", 2 * i, M.Marker.CYLINDER, pose=M.Pose.from_xy_yaw(x, y, 0.0),
                            scale_m=M.Vec3(0.6, 0.6, 1.7), color_rgba=(0.9, 0.5, 0.2, 0.6)),
                   M.Marker("humans", 2 * i + 1, M.Marker.ARROW, pose=M.Pose.from_xy_yaw(x, y, yaw),
                            scale_m=M.Vec3(0.8, 0.05, 0.05), color_rgba=(1, 0, 0, 1))]  # fmt: skip
    bench("MarkerArray x31 (humans/markers)", M.MarkerArray(stamp_ns=5, markers=tuple(humans)), 1000)
    bench(
        "PoseArray x2000 (particle cloud)", M.PoseArray(poses=np.tile([0, 0, 0, 0, 0, 0, 1.0], (2000, 1))), 20
    )
    bench("OccupancyGrid 384x384", M.OccupancyGrid(data=np.zeros((384, 384), np.int8)), 200)
    return 0


if __name__ == "__main__":
    sys.exit(main())
