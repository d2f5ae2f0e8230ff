"""Benchmark: navigation accuracy against the physics world's ground truth (the navigation accuracy targets).

Drives the TurtleBot3 along the planner's path through ``sim/corridor.yaml`` (humans walking in
both directions) with a pure-pursuit controller on the *ground-truth* pose (so the measurement does
not depend on the policy), runs the nav stack on the sensor data only and compares:

* localisation: particle filter (``set_pose`` at the start with Nav2's 0.5 m / π/12 initial std) —
  RMS position and yaw error over the traverse, with perfect and with imperfect odometry
  (wheel radii +1 % / +0.5 %, i.e. ~1.8°/m of false turning, separation +2 %, 0.01 √m random noise);
* global localisation: ``global_localise`` at the start — seconds of motion until the estimate is
  within 0.1 m / 5° and stays within 0.3 m afterwards (with the default ``global_init:
  scan_match``: scan-matched hypotheses, mixture phase; also printed: the slowest update and the
  wrong-convergence re-seedings of the global and tracking runs, which should be 0 there);
* detection within 5 m, using the localiser's pose: precision and recall against the true humans.
  A human is *detectable* under the stack's one visibility rule (:mod:`mesa_deploy.nav.visibility`,
  docs/metrics.md: ≥ 3 beams first hit its body, within 5 m, and at least half of the beams that
  would hit it unoccluded do), from the true sensor pose with the map and every human; a
  detection on any true human (≤ 0.3 m) is never a false positive. Recall with the fraction
  condition dropped (≥ 3 beams only) is printed as well. Detections and detectable humans are
  matched one-to-one (``linear_sum_assignment``, ≤ 0.3 m). The same scores are given for the
  published output (confirmed tracks);
* tracking: RMS of |v_track − v_true| and of the speed error ||v_track| − |v_true|| for confirmed
  tracks matched (≤ 0.3 m) to walking humans (true speed > 0.2 m/s), from 1 s after a track's
  confirmation.

    .venv/bin/python tools/bench/nav_accuracy.py [--seeds 3]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from mesa_deploy.nav.amcl import AmclConfig, ParticleFilter
from mesa_deploy.nav.costmap import inflate
from mesa_deploy.nav.detection import HumanDetector
from mesa_deploy.nav.planner import plan
from mesa_deploy.nav.scan import ScanData
from mesa_deploy.nav.subgoal import arclength, point_at, project
from mesa_deploy.nav.tracking import MultiTracker
from mesa_deploy.nav.visibility import VisibilityConfig, visible_humans
from mesa_deploy.physics.odometry import OdometryErrorConfig
from mesa_deploy.physics.scenario import load_sim
from mesa_deploy.physics.world import PhysicsWorld
from mesa_deploy.se2 import wrap

ROOT = Path(__file__).resolve().parents[2]
GLOBAL_PARTICLES = (
    0  # --global-particles: global_max_particles for the global-localisation runs (0 = default)
)
BAD_ODOM = OdometryErrorConfig(
    radius_error_left=0.01, radius_error_right=0.005, separation_error=0.02, noise_k_sqrt_m=0.01
)


def to_scan(s) -> ScanData:
    return ScanData(
        angle_min_rad=s.angle_min_rad,
        angle_increment_rad=s.angle_increment_rad,
        range_min_m=s.range_min_m,
        range_max_m=s.range_max_m,
        ranges=s.ranges,
        stamp_ns=s.stamp_ns,
    )


def pursuit(
    path: np.ndarray, cum: np.ndarray, pose: np.ndarray, progress: float
) -> tuple[float, float, float]:
    """Pure pursuit on the true pose → (v, ω, progress)."""
    pr = project(path, pose[:2], progress, progress + 1.0, cum)
    target = point_at(path, pr.s_m + 0.5, cum)
    d = target - pose[:2]
    alpha = float(wrap(math.atan2(d[1], d[0]) - pose[2]))
    v = 0.2 if abs(alpha) < 0.8 else 0.0
    w = float(np.clip(2.0 * alpha, -1.5, 1.5))
    return v, w, pr.s_m


def run(seed: int, odom_errors: OdometryErrorConfig, global_start: bool, with_humans: bool = True) -> dict:
    sim = load_sim(ROOT / "sim" / "corridor.yaml")
    sim = replace(sim, robot=replace(sim.robot, odometry=odom_errors))
    # humans see the robot (ORCA) so that they do not walk through it: a robot shoved by a kinematic
    # body is a kidnapping, not what this benchmark measures
    sim = replace(sim, humans=replace(sim.humans, robot_visible=True))
    if not with_humans:
        sim = replace(sim, humans=replace(sim.humans, flows=()))
    world = PhysicsWorld(sim)
    try:
        res = world.reset(seed=seed)
        offset = tuple(float(v) for v in (world.robot.scan_offset[0], world.robot.scan_offset[1], 0.0))
        start = np.array(sim.robot.start, dtype=np.float64)
        path = plan(inflate(world.map), start[:2], np.array(sim.robot.goal)).points_xy
        cum = arclength(path)
        cfg = replace(AmclConfig(), sensor_offset_xy_yaw=offset)
        if global_start and GLOBAL_PARTICLES:
            cfg = replace(cfg, global_max_particles=GLOBAL_PARTICLES)
        pf = ParticleFilter(world.map, cfg, seed=seed)
        if global_start:
            pf.global_localise()
        else:
            pf.set_pose(start, np.diag([0.5**2, 0.5**2, (math.pi / 12) ** 2]))
        det = HumanDetector(world.map)
        trk = MultiTracker()
        confirmed_at: dict[int, float] = {}
        loc_err, yaw_err, times, upd_s = [], [], [], []
        counts = np.zeros(10, np.int64)  # detections: tp fp fn tp3 fn3; confirmed tracks: the same
        vel_err, spd_err = [], []
        progress = 0.0
        t = 0.0
        while not (res.reached_goal or res.timed_out) and t < 80.0:
            truth = np.array([res.robot.x_m, res.robot.y_m, res.robot.yaw_rad])
            odom = np.array([res.odom.x_m, res.odom.y_m, res.odom.yaw_rad])
            if res.scan is not None:
                scan = to_scan(res.scan)
                t0 = time.perf_counter()
                if pf.update(odom, scan):
                    upd_s.append(time.perf_counter() - t0)
                est = pf.pose_at(odom)
                loc_err.append(float(np.linalg.norm(est[:2] - truth[:2])))
                yaw_err.append(abs(float(wrap(est[2] - truth[2]))))
                times.append(t)
                if not global_start:
                    c, ve, se = score_detection(det, trk, confirmed_at, scan, est, offset, truth, res, t)
                    counts += c
                    vel_err += ve
                    spd_err += se
            v, w, progress = pursuit(path, cum, truth, progress)
            res = world.step((v, w))
            t = res.stamp_ns * 1e-9
    finally:
        world.close()
    le, ye, tt = np.array(loc_err), np.array(yaw_err), np.array(times)
    out = {"duration_s": t, "reached": res.reached_goal}
    conv = None
    for i in range(len(le)):
        if le[i] < 0.1 and ye[i] < math.radians(5) and (le[i:] < 0.3).all():
            conv = float(tt[i])
            break
    out["converged_s"] = conv
    out["relocalisations"] = pf.n_relocalisations
    out["max_update_s"] = max(upd_s) if upd_s else 0.0
    settle = tt >= 2.0
    out["loc_rms_m"] = float(math.sqrt((le[settle] ** 2).mean()))
    out["yaw_rms_deg"] = float(math.degrees(math.sqrt((ye[settle] ** 2).mean())))
    out["loc_max_m"] = float(le[settle].max())
    if not global_start:
        out.update(
            counts=counts,
            vel_rms=float(math.sqrt(np.mean(np.square(vel_err)))) if vel_err else None,
            spd_rms=float(math.sqrt(np.mean(np.square(spd_err)))) if spd_err else None,
            n_vel=len(vel_err),
        )
    return out


def _match(centers: np.ndarray, truth_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one matches (≤ 0.3 m) between (D, 2) detections and (H, 2) humans → (det idx, human idx)."""
    from scipy.optimize import linear_sum_assignment

    if len(centers) == 0 or len(truth_xy) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    dd = np.linalg.norm(centers[:, None] - truth_xy[None], axis=2)
    r, c = linear_sum_assignment(np.where(dd < 0.3, dd, 1e6))
    ok = dd[r, c] < 0.3
    return r[ok], c[ok]


def _score(
    centers: np.ndarray, hp: np.ndarray, robot_xy: np.ndarray, detectable: np.ndarray, three_beams: np.ndarray
) -> tuple[int, int, int, int, int]:
    """(tp, fp, fn, and tp, fn under the ≥ 3-beam definition) of (D, 2) centres against the humans."""
    centers = np.asarray(centers).reshape(-1, 2)
    di, _ = _match(centers, hp[detectable])
    tp = len(di)
    fn = int(detectable.sum()) - tp
    d3, _ = _match(centers, hp[three_beams])
    tp3, fn3 = len(d3), int(three_beams.sum()) - len(d3)
    fp = 0
    for j, c in enumerate(centers):
        if j in set(di.tolist()) or np.linalg.norm(c - robot_xy) > 5.0:
            continue
        if len(hp) == 0 or np.linalg.norm(hp - c, axis=1).min() > 0.3:
            fp += 1
    return tp, fp, fn, tp3, fn3


def score_detection(det, trk, confirmed_at, scan, est, offset, truth, res, t):
    from mesa_deploy.se2 import compose

    d = det.detect(scan, est, offset)
    humans = trk.update(d)
    hp, hv, hr = res.humans.positions, res.humans.velocities, res.humans.radii
    hp = np.asarray(hp).reshape(-1, 2)
    sensor = compose(truth, np.array(offset))
    ang = scan.angles()
    near = np.linalg.norm(hp - truth[:2], axis=1) <= 5.0 if len(hp) else np.zeros(0, bool)
    detectable = visible_humans(det.grid, sensor, ang, scan.range_max_m, hp, hr)
    three = visible_humans(
        det.grid, sensor, ang, scan.range_max_m, hp, hr, VisibilityConfig(min_visible_fraction=0.0)
    )
    c_det = _score(d.centers_xy, hp, truth[:2], detectable, three)
    tracks = np.array([h.position_xy for h in humans]).reshape(-1, 2)
    c_trk = _score(tracks, hp, truth[:2], detectable, three)
    ve, se = [], []
    for h in humans:
        confirmed_at.setdefault(h.id, t)
        if t - confirmed_at[h.id] < 1.0 or len(hp) == 0:
            continue
        dd = np.linalg.norm(hp - h.position_xy, axis=1)
        i = int(np.argmin(dd))
        if dd[i] < 0.3 and np.linalg.norm(hv[i]) > 0.2 and near[i]:
            ve.append(float(np.linalg.norm(h.velocity_xy - hv[i])))
            se.append(float(np.linalg.norm(h.velocity_xy) - np.linalg.norm(hv[i])))
    return np.array([*c_det, *c_trk], np.int64), ve, se


def pr(c: np.ndarray) -> tuple[float, float, float]:
    """(precision, recall, recall under the ≥ 3-beam definition) from (tp, fp, fn, tp3, fn3)."""
    tp, fp, fn, tp3, fn3 = (int(v) for v in c)
    return tp / max(tp + fp, 1), tp / max(tp + fn, 1), tp3 / max(tp3 + fn3, 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument(
        "--global-particles",
        type=int,
        default=0,
        help="global_max_particles for the global localisation runs (0: default)",
    )
    args = ap.parse_args()
    global GLOBAL_PARTICLES
    GLOBAL_PARTICLES = args.global_particles
    from tqdm import tqdm

    rows = []
    for seed in tqdm(range(args.seeds), desc="corridor traverses"):
        a = run(seed, OdometryErrorConfig(), global_start=False)
        b = run(seed, BAD_ODOM, global_start=False)
        g = run(seed, BAD_ODOM, global_start=True)
        rows.append((seed, a, b, g))
    for seed, a, b, g in rows:
        print(f"seed {seed}: traverse {a['duration_s']:.1f} s reached={a['reached']}")
        print(
            f"  localisation RMS (perfect odom): {a['loc_rms_m'] * 100:.1f} cm, {a['yaw_rms_deg']:.2f} deg "
            f"(max {a['loc_max_m'] * 100:.1f} cm)"
        )
        print(
            f"  localisation RMS (odom errors):  {b['loc_rms_m'] * 100:.1f} cm, {b['yaw_rms_deg']:.2f} deg "
            f"(max {b['loc_max_m'] * 100:.1f} cm)"
        )
        print(
            f"  global localisation converged after {g['converged_s']} s of motion "
            f"(global_init {AmclConfig().global_init}; slowest update {g['max_update_s']:.2f} s; "
            f"wrong-convergence re-seedings: global run {g['relocalisations']}, tracking runs "
            f"{a['relocalisations']} / {b['relocalisations']})"
        )
        for name, r in (("perfect odom", a), ("odom errors", b)):
            pd, rd, rd3 = pr(r["counts"][:5])
            pt, rt, rt3 = pr(r["counts"][5:])
            tp, fp, fn = r["counts"][:3]
            print(
                f"  ({name}) detections within 5 m: precision {pd:.3f} recall {rd:.3f} (≥3-beam definition "
                f"{rd3:.3f}; tp {tp} fp {fp} fn {fn}); confirmed tracks: precision {pt:.3f} recall {rt:.3f} "
                f"({rt3:.3f}); track velocity RMS {r['vel_rms']:.3f} m/s, speed RMS {r['spd_rms']:.3f} m/s "
                f"over {r['n_vel']} track-scans"
            )
    print(f"summary over {len(rows)} seeds:")
    conv = [g["converged_s"] for _, _, _, g in rows]
    print(
        f"  global localisation within 10 s: {sum(c is not None and c <= 10.0 for c in conv)}/{len(rows)} "
        f"({[None if c is None else round(c, 1) for c in conv]})"
    )
    for name, k in (("perfect odom", 1), ("odom errors", 2)):
        tot = sum(r[k]["counts"] for r in rows)
        pd, rd, rd3 = pr(tot[:5])
        pt, rt, rt3 = pr(tot[5:])
        per = [pr(r[k]["counts"][:5]) for r in rows]
        vel = [r[k]["vel_rms"] for r in rows]
        loc = [r[k]["loc_rms_m"] * 100 for r in rows]
        yaw = [r[k]["yaw_rms_deg"] for r in rows]
        print(
            f"  ({name}) loc RMS {min(loc):.1f}-{max(loc):.1f} cm, {min(yaw):.2f}-{max(yaw):.2f} deg; detections "
            f"P {pd:.3f} R {rd:.3f} (≥3-beam R {rd3:.3f}), per seed P {min(p[0] for p in per):.3f}-"
            f"{max(p[0] for p in per):.3f} R {min(p[1] for p in per):.3f}-{max(p[1] for p in per):.3f}; "
            f"tracks P {pt:.3f} R {rt:.3f}; track velocity RMS {min(vel):.3f}-{max(vel):.3f} m/s"
        )


if __name__ == "__main__":
    main()
