"""Benchmark: human detection + tracking in the physics world of a scenario, without the rest of the stack.

The TurtleBot3 follows the planner's path through ``sim/<scenario>.yaml`` (humans see the robot, as in
``mesa-deploy sim``) with a pure-pursuit controller on the true pose; the detector gets every scan with
the true pose plus N(0, 3 cm) position and N(0, 0.01 rad) yaw noise (a localiser's error; its
``pose_std_m`` 3 cm). Scored per scan within 5 m against the visibility rule (docs/metrics.md,
:mod:`mesa_deploy.nav.visibility`) as in the ``mesa-deploy sim`` summary: precision (a detection or track
within 0.5 m of any true human is correct) and recall over visible humans, for the detections and for
the confirmed tracks; each visible human no track matched is put down to a remembered static disc, a
tentative (unconfirmed) track, no detection, or other.

    .venv/bin/python tools/bench/nav_detect_sim.py --scenario pillars --seed 1000 --duration 60 [--static-after 8]
"""

from __future__ import annotations

import argparse
import collections
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from nav_accuracy import pursuit, to_scan

from mesa_deploy.evaluate.stack_metrics import match_detections
from mesa_deploy.nav.costmap import inflate
from mesa_deploy.nav.detection import HumanDetector
from mesa_deploy.nav.planner import plan
from mesa_deploy.nav.subgoal import arclength
from mesa_deploy.nav.tracking import MultiTracker, TrackerConfig
from mesa_deploy.nav.visibility import visible_humans
from mesa_deploy.physics.scenario import load_sim
from mesa_deploy.physics.world import PhysicsWorld
from mesa_deploy.se2 import compose

RANGE_M, MATCH_M = 5.0, 0.5


def run(scenario: str, seed: int, duration_s: float, tracker: TrackerConfig) -> dict:
    sim = load_sim(scenario)
    sim = replace(sim, humans=replace(sim.humans, robot_visible=True))
    world = PhysicsWorld(sim)
    rng = np.random.default_rng(seed)
    c = collections.Counter()
    why: collections.Counter = collections.Counter()
    try:
        res = world.reset(seed=seed)
        offset = np.array([float(world.robot.scan_offset[0]), float(world.robot.scan_offset[1]), 0.0])
        start = np.array(sim.robot.start, dtype=np.float64)
        path = plan(inflate(world.map), start[:2], np.array(sim.robot.goal)).points_xy
        cum = arclength(path)
        det, trk = HumanDetector(world.map), MultiTracker(tracker)
        progress, t = 0.0, 0.0
        while not (res.reached_goal or res.timed_out) and t < duration_s:
            truth = np.array([res.robot.x_m, res.robot.y_m, res.robot.yaw_rad])
            if res.scan is not None:
                scan = to_scan(res.scan)
                est = truth + np.r_[rng.normal(0, 0.03, 2), rng.normal(0, 0.01)]
                d = det.detect(scan, est, offset, pose_std_m=0.03)
                tracks = trk.update(d)
                hp = np.asarray(res.humans.positions, dtype=np.float64).reshape(-1, 2)
                hr = np.asarray(res.humans.radii, dtype=np.float64).reshape(-1)
                vis = visible_humans(
                    world.map, compose(truth, offset), scan.angles(), scan.range_max_m, hp, hr
                )
                txy = np.array([h.position_xy for h in tracks]).reshape(-1, 2)
                for key, xy in (("trk", txy), ("det", d.centers_xy)):
                    tp_all, fp, _ = match_detections(xy, hp, truth[:2], RANGE_M, MATCH_M)
                    tp, _, fn = match_detections(xy, hp[vis], truth[:2], RANGE_M, MATCH_M)
                    c.update({f"{key}_tp": tp, f"{key}_fn": fn, f"{key}_tp_all": tp_all, f"{key}_fp": fp})
                for i in np.flatnonzero(vis):
                    if len(txy) and np.linalg.norm(txy - hp[i], axis=1).min() <= MATCH_M:
                        continue
                    s = trk.static_xyr
                    if (
                        len(s)
                        and (np.hypot(*(s[:, :2] - hp[i]).T) <= s[:, 2] + tracker.static_margin_m).any()
                    ):
                        why["static disc"] += 1
                    elif len(trk.x) and np.linalg.norm(trk.x[:, :2] - hp[i], axis=1).min() <= MATCH_M:
                        why["tentative track"] += 1
                    elif (
                        not len(d.centers_xy) or np.linalg.norm(d.centers_xy - hp[i], axis=1).min() > MATCH_M
                    ):
                        why["no detection"] += 1
                    else:
                        why["other"] += 1
            v, w, progress = pursuit(path, cum, truth, progress)
            res = world.step((v, w))
            t = res.stamp_ns * 1e-9
    finally:
        world.close()
    return {"t": t, "counts": c, "why": why}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="pillars")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=60.0, help="sim seconds (or until the goal) [s]")
    ap.add_argument(
        "--static-after",
        type=float,
        default=TrackerConfig.static_after_s,
        help="the tracker's static_after_s [s]",
    )
    args = ap.parse_args()
    r = run(args.scenario, args.seed, args.duration, TrackerConfig(static_after_s=args.static_after))
    c = r["counts"]
    for key, name in (("det", "detections"), ("trk", "confirmed tracks")):
        p = c[f"{key}_tp_all"] / max(c[f"{key}_tp_all"] + c[f"{key}_fp"], 1)
        rec = c[f"{key}_tp"] / max(c[f"{key}_tp"] + c[f"{key}_fn"], 1)
        print(
            f"{args.scenario} seed {args.seed}, {r['t']:.1f} s, static_after_s {args.static_after:g}: {name} "
            f"precision {p:.3f}, recall over visible humans {rec:.3f} (tp {c[f'{key}_tp']}, fn {c[f'{key}_fn']}, "
            f"fp {c[f'{key}_fp']})"
        )
    print("visible humans no track matched:", dict(r["why"]) or "none")


if __name__ == "__main__":
    main()
