"""Benchmark: where one 0.1 s control step of the deployment stack goes, all in one process, no transport.

Runs the pure parts that the nodes run — physics (``PhysicsWorld.step``), AMCL (``Localizer.step``),
detection + tracking, the planner (``Navigator.update``), the policy (``PolicyCore.decide``) — plus the
CDR encoding/decoding each node does, on the crowded corridor of ``stack_rtf.py`` (~15 humans kept
present, humans seeing the robot), with the robot driven by the policy itself (as in lockstep). Prints
mean / p50 / p99 per component [ms] and the physics step split into its parts (Bullet sub-steps, ray
batch, analytic human rays, crowd/ORCA, odometry + contacts + placing humans, the rest).

    .venv/bin/python tools/bench/stack_profile.py [--steps 300] [--checkpoint straight-line] [--head]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import ClassVar

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import pybullet as p
import torch

from mesa_deploy import malloc_tuning
from mesa_deploy.bus import messages as msg
from mesa_deploy.bus.codec import get_codec
from mesa_deploy.nav.amcl import AmclConfig, ParticleFilter
from mesa_deploy.nav.costmap import InflationConfig, inflate
from mesa_deploy.nav.detection import DetectorConfig, HumanDetector
from mesa_deploy.nav.subgoal import Navigator, SubgoalConfig
from mesa_deploy.nav.tracking import MultiTracker, TrackerConfig
from mesa_deploy.nodes import convert
from mesa_deploy.nodes.detector import SENSOR_OFFSET, humans_record, markers_record
from mesa_deploy.nodes.localization import Localizer
from mesa_deploy.physics import lidar as lidar_mod
from mesa_deploy.physics import world as world_mod
from mesa_deploy.physics.scenario import load_sim
from mesa_deploy.physics.world import PhysicsWorld
from mesa_deploy.policy.stack_policy import PolicyCore, crowd_state, load_policy_network

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stack_rtf import crowded_corridor

TIMES: dict[str, list[float]] = defaultdict(list)


class Timed:
    """Accumulates the wall time of a wrapped callable into ``TIMES[name]`` (summed per control step)."""

    acc: ClassVar[dict[str, float]] = defaultdict(float)

    @classmethod
    def wrap(cls, name: str, fn):
        def inner(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                cls.acc[name] += time.perf_counter() - t0

        return inner

    @classmethod
    def flush(cls) -> None:
        for k, v in cls.acc.items():
            TIMES[k].append(v * 1e3)
        cls.acc.clear()


def instrument() -> None:
    """Wrap the physics internals (module-level names the world and the LiDAR look up at call time)."""

    class P:  # a pybullet proxy whose hot calls are timed
        def __getattr__(self, name):
            return getattr(p, name)

    proxy = P()
    proxy.stepSimulation = Timed.wrap("phys/stepSimulation", p.stepSimulation)
    proxy.getContactPoints = Timed.wrap("phys/contacts", p.getContactPoints)
    proxy.resetBasePositionAndOrientation = Timed.wrap("phys/place_humans", p.resetBasePositionAndOrientation)
    world_mod.p = proxy
    lp = P()
    lp.rayTestBatch = Timed.wrap("phys/rayTestBatch", p.rayTestBatch)
    lidar_mod.p = lp
    lidar_mod.ray_circle_distances = Timed.wrap("phys/human_rays", lidar_mod.ray_circle_distances)
    PhysicsWorld._crowd_update = Timed.wrap("phys/crowd(ORCA)", PhysicsWorld._crowd_update)
    PhysicsWorld._maybe_scan = Timed.wrap("phys/lidar_total", PhysicsWorld._maybe_scan)
    PhysicsWorld._result = Timed.wrap("phys/result", PhysicsWorld._result)
    from mesa_deploy.physics import odometry, robot

    odometry.WheelOdometry.update = Timed.wrap("phys/odometry", odometry.WheelOdometry.update)
    robot.RobotBody.encoders = Timed.wrap("phys/encoders", robot.RobotBody.encoders)
    robot.RobotBody.apply = Timed.wrap("phys/motor", robot.RobotBody.apply)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--humans", type=int, default=15)
    ap.add_argument("--checkpoint", default=None, help="default mesa-tb3; 'straight-line' needs no network")
    ap.add_argument("--head", action="store_true")
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--no-physics-split", action="store_true", help="time the physics step only as a whole")
    args = ap.parse_args()
    malloc_tuning.tune()
    torch.set_num_threads(1)
    if not args.no_physics_split:
        instrument()
    codec = get_codec()
    with tempfile.TemporaryDirectory() as tmp:
        scen = Path(tmp) / "crowded.yaml"
        crowded_corridor(scen, args.humans)
        sim = load_sim(scen)
    world = PhysicsWorld(sim)
    grid = world.map
    loc = Localizer(ParticleFilter(grid, AmclConfig(), seed=0))
    det = HumanDetector(grid, DetectorConfig())
    tracker = MultiTracker(TrackerConfig())
    nav = Navigator(inflate(grid, InflationConfig()), SubgoalConfig(lookahead_m=1.5))
    net, desc = load_policy_network(args.checkpoint)
    core = PolicyCore(net, mode="head" if args.head else "lookahead")
    core.warm(range(1, 21))  # as the policy node does at start-up (--warm-humans 20)

    res = world.reset(args.seed)
    sx, sy, syaw = sim.robot.start
    loc.set_pose(np.array([sx, sy, syaw]), np.diag([0.05**2] * 3))
    nav.set_goal(np.array(sim.robot.goal))
    Timed.acc.clear()
    cmd = (0.0, 0.0)
    counts = []
    steps = 0
    wall0 = time.perf_counter()
    for k in range(args.steps + 20):
        warm = k < 20
        t = time.perf_counter

        def lap(name: str, t0: float, warm: bool = warm) -> float:
            t1 = time.perf_counter()
            if not warm:
                TIMES[name].append((t1 - t0) * 1e3)
            return t1

        t0 = t()
        res = world.step(cmd)
        t0 = lap("physics step", t0)
        if res.scan is None:
            continue
        scan_b = codec_enc(msg, codec, convert.scan_record(res.scan))
        odom_b = codec_enc(msg, codec, convert.odom_record(res.odom))
        for rec in (convert.truth_pose_record(res.robot), convert.truth_humans_record(res.humans)):
            codec_enc(msg, codec, rec)
        t0 = lap("sim: encode outputs", t0)
        scan = msg.decode(msg.LaserScan, scan_b, codec)
        odom = msg.decode(msg.Odometry, odom_b, codec)
        t0 = lap("decode scan+odom (each node)", t0)
        out = loc.step(scan, odom)
        pose_rec = out[0][1]
        t0 = lap("localization: amcl", t0)
        pose_b = [codec_enc(msg, codec, r) for _, r in out]
        t0 = lap("localization: encode", t0)
        pose = convert.pose_to_xy_yaw(pose_rec.pose)
        dets = det.detect(convert.scan_data(scan), pose, np.array(SENSOR_OFFSET))
        t0 = lap("detector: detect", t0)
        tracks = tracker.update(dets)
        t0 = lap("detector: track", t0)
        hum_b = codec_enc(msg, codec, humans_record(scan.stamp_ns, tracks))
        codec_enc(msg, codec, markers_record(scan.stamp_ns, tracks))
        t0 = lap("detector: encode humans+markers", t0)
        step = nav.update(pose[:2])
        t0 = lap("planner: navigator", t0)
        sub_b = codec_enc(msg, codec, msg.PointStamped(scan.stamp_ns, "map",
                                                       msg.Vec3(*map(float, step.subgoal_xy), 0.0)))  # fmt: skip
        t0 = lap("planner: encode", t0)
        hum = msg.decode(msg.TrackedHumans, hum_b, codec)
        sub = msg.decode(msg.PointStamped, sub_b, codec)
        msg.decode(msg.PoseWithCovarianceStamped, pose_b[0], codec)
        t0 = lap("policy: decode", t0)
        _, hp, hv, hr = convert.humans_arrays(hum)
        cs = crowd_state(pose, float(odom.linear_mps.x), np.array([sub.point_m.x, sub.point_m.y]), hp, hv, hr)
        d = core.decide(cs, convert.scan_data(scan), scan.stamp_ns, scan.stamp_ns)
        t0 = lap("policy: decide", t0)
        codec_enc(msg, codec, msg.CmdVel(d.v_mps, d.w_radps, scan.stamp_ns))
        lap("policy: encode", t0)
        cmd = (d.v_mps, d.w_radps)
        if not warm:
            Timed.flush()
            counts.append(len(res.humans.ids))
            steps += 1
        else:
            Timed.acc.clear()
        if res.reached_goal or res.timed_out:
            res = world.reset(args.seed + k)
            loc.set_pose(np.array([sx, sy, syaw]), np.diag([0.05**2] * 3))
            tracker = MultiTracker(TrackerConfig())
            nav.set_goal(np.array(sim.robot.goal))
    wall = time.perf_counter() - wall0
    world.close()
    print(f"policy {desc}, mode {'head' if args.head else 'lookahead'}; {steps} steps with a scan, "
          f"humans present mean {np.mean(counts):.1f}; {wall:.1f} s wall")  # fmt: skip
    print(f"{'component':36s} {'mean':>7s} {'p50':>7s} {'p99':>7s}  [ms per 0.1 s step]")
    total = 0.0
    for name, v in TIMES.items():
        a = np.asarray(v)
        if not name.startswith("phys/"):
            total += a.mean()
        print(f"{name:36s} {a.mean():7.2f} {np.percentile(a, 50):7.2f} {np.percentile(a, 99):7.2f}")
    print(f"{'sum (not counting phys/*)':36s} {total:7.2f}  -> compute-bound RTF {100.0 / total:.1f}x")
    load = os.getloadavg()
    print(f"machine: {os.cpu_count()} cpus, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    return 0


def codec_enc(m, codec, rec) -> bytes:
    return m.encode(rec, codec)


if __name__ == "__main__":
    raise SystemExit(main())
