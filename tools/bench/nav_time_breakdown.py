"""Benchmark: where an episode's time goes and who enters whose warning zone, from a ``mesa-deploy sim`` recording.

Reads an MCAP recording (``mesa-deploy sim ... --record FILE``: ``cmd_vel``, ``ground_truth/pose``,
``ground_truth/humans``, ``diagnostics`` with the ``sim/episode`` start / end statuses) and prints per
episode the control steps (0.1 s each) by what the robot was commanded:

* ``full``: v ≥ 95 % of the fastest command of the episode;
* ``stopped``: v < 0.02 m/s, split by whether a human's surface is within 1 m ahead (±60° of the
  heading) — waiting for people — or not;
* ``slow, human ahead`` / ``slow, other``: anything between, split the same way;

and every warning-zone entry (the robot's 0.105 m disc entering a human's dynamic zone,
:mod:`mesa_deploy.crowd.warning_zone`, as the episode metrics count them) with the robot's commanded
speed, the human's speed, its bearing from the robot's heading and its heading relative to the
robot's (180° = head-on), and the surface gap at entry; the smallest gap of the episode likewise.

    .venv/bin/python tools/bench/nav_time_breakdown.py RUN.mcap [--events]
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from mesa_deploy.bus import messages as msg
from mesa_deploy.bus.codec import get_codec
from mesa_deploy.crowd.warning_zone import WarningZoneConfig, warning_zone_gap
from mesa_deploy.se2 import wrap

TOPICS = {
    "/cmd_vel": msg.CmdVel,
    "/ground_truth/pose": msg.Odometry,
    "/ground_truth/humans": msg.TrackedHumans,
    "/diagnostics": msg.DiagnosticArray,
}
ROBOT_RADIUS_M = (
    0.105  # the warning-zone test's robot disc (Nav2 burger robot_radius), as the episode metrics
)
AHEAD_M = 1.0  # a human's surface this close ...
AHEAD_RAD = math.radians(60.0)  # ... within this of the heading: "human ahead" [rad]


def _xy_yaw(pose: object) -> np.ndarray:
    return np.array([pose.position_m.x, pose.position_m.y, pose.yaw_rad])


def read(path: Path) -> list[dict]:
    """Episodes, each {seed, steps: [(pose (3,), cmd_v, humans)]} joined on the ground-truth stamps
    (messages in log order: a step's command is the first ``cmd_vel`` logged after its pose)."""
    codec = get_codec()
    by_topic: dict[str, dict[int, object]] = collections.defaultdict(dict)
    marks: list[tuple[int, str, int]] = []
    cmd_at: dict[int, float] = {}
    last_gt: int | None = None
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=list(TOPICS)):
            rec = msg.decode(TOPICS[channel.topic], message.data, codec)
            if channel.topic == "/diagnostics":
                for s in rec.statuses:
                    v = dict(s.values)
                    if s.name == "sim/episode" and v.get("event") in ("start", "end"):
                        marks.append((rec.stamp_ns, v["event"], int(v.get("seed", -1))))
                continue
            if (
                channel.topic == "/cmd_vel"
            ):  # a Twist has no stamp: the answer to the last step logged before it
                if last_gt is not None and last_gt not in cmd_at:
                    cmd_at[last_gt] = rec.v_mps
                continue
            by_topic[channel.topic][rec.stamp_ns] = rec
            if channel.topic == "/ground_truth/pose":
                last_gt = rec.stamp_ns
    episodes, cur = [], None
    for stamp, event, seed in sorted(marks):
        if event == "start":
            cur = {"seed": seed, "t0": stamp}
        elif cur is not None:
            cur["t1"] = stamp
            episodes.append(cur)
            cur = None
    for ep in episodes:
        steps = []
        for t in sorted(s for s in by_topic["/ground_truth/pose"] if ep["t0"] <= s <= ep["t1"]):
            hum = by_topic["/ground_truth/humans"].get(t)
            if hum is None or t not in cmd_at:
                continue
            steps.append((_xy_yaw(by_topic["/ground_truth/pose"][t].pose), float(cmd_at[t]), hum))
        ep["steps"] = steps
    return episodes


def breakdown(steps: list) -> tuple[collections.Counter, list[tuple], tuple]:
    cfg = WarningZoneConfig()
    v_top = max((v for _, v, _ in steps), default=0.0)
    cats: collections.Counter = collections.Counter()
    events, inside, worst = [], set(), (math.inf, None)
    for i, (p, v, h) in enumerate(steps):
        ahead = False
        if len(h.radii_m):
            rel = h.positions_m - p[:2]
            gap = np.hypot(rel[:, 0], rel[:, 1]) - h.radii_m - ROBOT_RADIUS_M
            bearing = wrap(np.arctan2(rel[:, 1], rel[:, 0]) - p[2])
            ahead = bool(np.any((gap < AHEAD_M) & (np.abs(bearing) <= AHEAD_RAD)))
            k = warning_zone_gap(
                p[None, :2],
                np.array([ROBOT_RADIUS_M]),
                h.positions_m[None],
                h.velocities_mps[None],
                h.radii_m[None],
                cfg,
            )[0]
            now = set()
            for q in np.flatnonzero(k <= 0):
                hid = int(h.ids[q])
                now.add(hid)
                if hid not in inside:
                    hv = h.velocities_mps[q]
                    events.append(
                        (
                            i / 10.0,
                            v,
                            float(np.hypot(*hv)),
                            math.degrees(bearing[q]),
                            math.degrees(wrap(math.atan2(hv[1], hv[0]) - p[2])),
                            float(gap[q]),
                        )
                    )
            inside = now
            j = int(np.argmin(gap))
            if gap[j] < worst[0]:
                worst = (
                    float(gap[j]),
                    (i / 10.0, v, math.degrees(bearing[j]), float(np.hypot(*h.velocities_mps[j]))),
                )
        else:
            inside = set()
        where = "human ahead" if ahead else "other"
        if v >= 0.95 * v_top and v > 0:
            cats["full"] += 1
        elif abs(v) < 0.02:
            cats[f"stopped, {where}"] += 1
        else:
            cats[f"slow, {where}"] += 1
    return cats, events, worst


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mcap", type=Path, nargs="+")
    ap.add_argument("--events", action="store_true", help="print every warning-zone entry")
    a = ap.parse_args()
    names = ("full", "slow, human ahead", "slow, other", "stopped, human ahead", "stopped, other")
    total: collections.Counter = collections.Counter()
    n_events, head_on = 0, 0
    print(
        " seed  time[s]  "
        + "  ".join(f"{n}[s]" for n in names)
        + "  wz entries (head-on)  min gap[m] (robot v, bearing)"
    )
    for path in a.mcap:
        if not path.is_file():
            print(f"error: {path}: no such file", file=sys.stderr)
            return 2
        for ep in read(path):
            cats, events, worst = breakdown(ep["steps"])
            total.update(cats)
            ho = sum(1 for e in events if abs(e[4]) >= 135.0)
            n_events, head_on = n_events + len(events), head_on + ho
            w = worst[1] or (math.nan, math.nan, math.nan, math.nan)
            print(
                f" {ep['seed']:4d}  {len(ep['steps']) / 10:7.1f}  "
                + "  ".join(f"{cats[n] / 10:{len(n) + 3}.1f}" for n in names)
                + f"  {len(events):10d} ({ho})  {worst[0]:8.3f} ({w[1]:.2f} m/s, {w[2]:.0f}°)"
            )
            if a.events:
                for t, v, hs, b, hd, g in events:
                    print(
                        f"        t {t:6.1f} s  robot v {v:4.2f}  human {hs:4.2f} m/s  bearing {b:5.0f}°  "
                        f"heading {hd:5.0f}°  gap {g:5.2f} m"
                    )
    steps = sum(total.values())
    if steps:
        print(
            "all: "
            + ", ".join(f"{n} {100 * total[n] / steps:.0f} %" for n in names)
            + f"; warning-zone entries {n_events}, head-on (human heading within 45° of opposite) {head_on}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
