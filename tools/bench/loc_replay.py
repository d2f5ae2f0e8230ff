"""Benchmark: the localisation node's filter on the inputs of a recorded ``mesa-deploy sim`` run, offline.

Reads an MCAP recording (``mesa-deploy sim ... --record FILE``: ``map``, ``initialpose``,
``diagnostics`` (``sim/episode`` start: the episode seed), ``scan``, ``odom``, ``humans``,
``ground_truth/pose``) and feeds them to :class:`mesa_deploy.nodes.localization.Localizer` as the node
does in ``--lockstep``: per episode the filter is re-seeded from the episode seed and initialised at
``initialpose``; every scan is paired with the odometry of the same stamp and the update uses the
detector's tracks of the previous scan, predicted to the scan time. The pose compared with the ground
truth is the one the node publishes for the scan (the prediction before the update, as ``amcl_pose``).
The recorded run's own ``amcl_pose`` error is printed alongside.

Prints per episode: mean / max position error [m], max yaw error [deg], updates, updates without a
measurement, local / global relocalisations, beams not scored (on people / unknown cells / unmapped)
and the number of scans in each health state.

    .venv/bin/python tools/bench/loc_replay.py RUN.mcap [--people tracks|none|truth] [--max-particles N]

The robot's trajectory is the recorded one (driven by the recorded run's poses), so this measures the
filter alone on those inputs; a closed-loop run can differ once the poses differ.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from mesa_deploy.bus import messages as msg
from mesa_deploy.bus.codec import get_codec
from mesa_deploy.nav.amcl import AmclConfig, ParticleFilter
from mesa_deploy.nav.motion_model import MotionModelConfig
from mesa_deploy.nodes.convert import cov3_from_ros, grid_from_record, odom_xy_yaw, pose_to_xy_yaw
from mesa_deploy.nodes.localization import Localizer
from mesa_deploy.se2 import wrap

TOPICS = {
    "/map": msg.OccupancyGrid,
    "/initialpose": msg.PoseWithCovarianceStamped,
    "/scan": msg.LaserScan,
    "/odom": msg.Odometry,
    "/humans": msg.TrackedHumans,
    "/ground_truth/pose": msg.Odometry,
    "/amcl_pose": msg.PoseWithCovarianceStamped,
    "/ground_truth/humans": msg.TrackedHumans,
    "/diagnostics": msg.DiagnosticArray,
}


def read(path: Path) -> list[tuple[str, object]]:
    codec = get_codec()
    out = []
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=list(TOPICS)):
            out.append((channel.topic, msg.decode(TOPICS[channel.topic], message.data, codec)))
    return out


def replay(path: Path, people: str, config: AmclConfig, trace: int | None = None) -> list[dict]:
    records = read(path)
    grid = next(r for t, r in records if t == "/map")
    loc = Localizer(ParticleFilter(grid_from_record(grid), config))
    by_stamp: dict[str, dict[int, object]] = defaultdict(dict)
    for t, r in records:
        if t in ("/odom", "/ground_truth/pose", "/amcl_pose", "/humans", "/ground_truth/humans"):
            by_stamp[t][r.stamp_ns] = r
    episodes: list[dict] = []
    ep: dict | None = None
    for t, r in records:
        if t == "/diagnostics":
            for s in r.statuses:
                v = dict(s.values)
                if s.name == "sim/episode" and v.get("event") == "start":
                    loc.episode_seed(r.stamp_ns, int(v["seed"]))
                    base = {
                        k: x
                        for k, x in {**loc.health_values(), "updates": loc.updates}.items()
                        if isinstance(x, int)
                    }
                    ep = {
                        "seed": int(v["seed"]),
                        "err": [],
                        "yaw": [],
                        "rec": [],
                        "states": defaultdict(int),
                        "base": base,
                    }
                    episodes.append(ep)
        elif t == "/initialpose":
            loc.initial_pose(r.stamp_ns, pose_to_xy_yaw(r.pose), cov3_from_ros(r.covariance))
        elif t == "/scan" and ep is not None:
            odom = by_stamp["/odom"].get(r.stamp_ns)
            truth = by_stamp["/ground_truth/pose"].get(r.stamp_ns)
            if odom is None or truth is None:
                continue
            pending = loc.prepare(r, odom)
            if pending is None:
                continue
            out = loc.predicted(pending)
            if people == "truth":  # upper bound: the true humans at the scan time
                tracks = by_stamp["/ground_truth/humans"].get(r.stamp_ns)
            else:
                tracks = by_stamp["/humans"].get(loc.previous_stamp_ns) if people == "tracks" else None
            out += loc.finish(pending, tracks)
            pose = pose_to_xy_yaw(next(rec for topic, rec in out if topic == "amcl_pose").pose)
            gt = odom_xy_yaw(truth)
            ep["err"].append(math.hypot(*(pose[:2] - gt[:2])))
            ep["yaw"].append(abs(wrap(pose[2] - gt[2])))
            ep["states"][loc.pf.health.value] += 1
            rec = by_stamp["/amcl_pose"].get(r.stamp_ns)
            if rec is not None:
                ep["rec"].append(math.hypot(*(pose_to_xy_yaw(rec.pose)[:2] - gt[:2])))
            now = {**loc.health_values(), "updates": loc.updates}
            ep["stats"] = {k: x - ep["base"].get(k, 0) if isinstance(x, int) else x for k, x in now.items()}
            if trace == ep["seed"]:
                hv = ep["stats"]
                print(
                    f"  {len(ep['err']):5d} err {ep['err'][-1]:6.3f} yaw {math.degrees(ep['yaw'][-1]):6.1f} "
                    f"{hv['health']:8s} score {hv['score']:.2f} through {hv['through']:.2f} std {hv['std_xy_m']:.2f} "
                    f"loc {hv['local_relocalisations']} glob {hv['global_relocalisations']} "
                    f"people {hv['beams_people']} mix {loc.pf._mixture is not None}"
                )
    return episodes


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mcap", type=Path)
    ap.add_argument(
        "--people",
        choices=("tracks", "none", "truth"),
        default="tracks",
        help="beams rejected on: the detector's tracks (as the node), nothing, the true humans",
    )
    ap.add_argument("--max-particles", type=int, default=AmclConfig.max_particles)
    ap.add_argument(
        "--motion",
        type=float,
        nargs=4,
        default=None,
        metavar=("A1", "A2", "A3", "A4"),
        help="motion model alpha1..alpha4 (default: MotionModelConfig's)",
    )
    ap.add_argument(
        "--trace", type=int, default=None, metavar="SEED", help="print every scan of this episode"
    )
    a = ap.parse_args()
    if not a.mcap.is_file():
        print(f"error: {a.mcap}: no such file", file=sys.stderr)
        return 2
    config = AmclConfig(max_particles=a.max_particles)
    if a.motion is not None:
        config = replace(config, motion=MotionModelConfig(*a.motion))
    print(" seed  loc mean[m]  max[m]  yaw max[deg]  recorded mean/max[m]  stats")
    for e in replay(a.mcap, a.people, config, a.trace):
        err, rec = np.array(e["err"]), np.array(e["rec"] or [np.nan])
        st = e.get("stats", {})
        keys = (
            "updates",
            "skipped",
            "local_relocalisations",
            "global_relocalisations",
            "beams_people",
            "beams_unknown",
            "beams_unmapped",
        )
        print(
            f" {e['seed']:4d}  {err.mean():10.3f}  {err.max():6.3f}  {math.degrees(max(e['yaw'])):12.2f}  "
            f"{np.nanmean(rec):9.3f} / {np.nanmax(rec):6.3f}  "
            + " ".join(f"{k}={st.get(k)}" for k in keys)
            + " "
            + dict(e["states"]).__repr__()
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
