"""Publish→receive latency between two processes on loopback (the launcher's topology, scouting off).

Measured end to end: from just before ``Publisher.publish(record)`` (so CDR encoding is included)
in this process to the subscriber callback having the decoded record in a child process. Both
sides read ``time.monotonic_ns()`` (CLOCK_MONOTONIC is system-wide on Linux), the child prints its
receive times, and this process pairs them by sequence number.

``--via direct``: the hub session itself publishes to the node (one link). ``--via hub`` (default):
a second node session publishes, as every node of the stack does, so a sample goes node → hub →
node wherever the hub forwards (router hub, client nodes; see mesa_deploy/bus/config.py).

    .venv/bin/python tools/bench/bus_latency.py [--count 1000] [--rate 100] [--via hub|direct]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from mesa_deploy.bus import Bus, free_loopback_port, hub_settings, node_settings
from mesa_deploy.bus.messages import CmdVel, LaserScan


def receiver(port: int, quiet_s: float) -> int:
    recv: dict[str, dict[int, int]] = {"scan": {}, "cmd_vel": {}}
    last = [time.monotonic()]
    with Bus(node_settings(port)) as bus:
        bus.subscribe(
            "scan",
            lambda m: (
                recv["scan"].__setitem__(m.stamp_ns, time.monotonic_ns()),
                last.__setitem__(0, time.monotonic()),
            ),
        )
        bus.subscribe(
            "cmd_vel",
            lambda m: (
                recv["cmd_vel"].__setitem__(int(m.v_mps), time.monotonic_ns()),
                last.__setitem__(0, time.monotonic()),
            ),
        )
        bus.wait_for_peers(1, timeout_s=30)
        print("ready", flush=True)
        started = False
        while True:
            time.sleep(0.1)
            started = started or bool(recv["scan"] or recv["cmd_vel"])
            if started and time.monotonic() - last[0] > quiet_s:
                break
    print(json.dumps({k: {str(s): t for s, t in v.items()} for k, v in recv.items()}), flush=True)
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--count", type=int, default=1000, help="measured messages per topic")
    p.add_argument("--rate", type=float, default=100.0, help="publish rate [Hz]")
    p.add_argument("--beams", type=int, default=360)
    p.add_argument(
        "--via", choices=("hub", "direct"), default="hub", help="publisher: another node, or the hub"
    )
    p.add_argument("--role", default="pub", help=argparse.SUPPRESS)
    p.add_argument("--port", type=int, default=0, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.role == "sub":
        return receiver(args.port, quiet_s=1.5)
    port = free_loopback_port()
    with Bus(hub_settings(port)) as hub, Bus(node_settings(port)) as sender:
        bus = sender if args.via == "hub" else hub
        child = subprocess.Popen([sys.executable, __file__, "--role", "sub", "--port", str(port)],
                                 stdout=subprocess.PIPE, text=True)  # fmt: skip
        assert child.stdout is not None
        if child.stdout.readline().strip() != "ready":
            raise SystemExit("receiver did not start")
        time.sleep(1.0)  # subscriptions propagate
        scan_pub, cmd_pub = bus.publisher("scan"), bus.publisher("cmd_vel")
        rng = np.random.default_rng(0)
        ranges = rng.uniform(0.12, 3.5, args.beams).astype(np.float32)
        sent: dict[str, dict[int, int]] = {"scan": {}, "cmd_vel": {}}
        period = 1.0 / args.rate
        warmup = 50
        for i in range(-warmup, args.count):
            t = time.monotonic_ns()
            scan_pub.publish(LaserScan(stamp_ns=i + warmup, frame_id="base_scan", angle_increment_rad=2 * np.pi / args.beams,
                                       range_min_m=0.12, range_max_m=3.5, ranges_m=ranges))  # fmt: skip
            sent["scan"][i + warmup] = t
            time.sleep(period / 2)
            t = time.monotonic_ns()
            cmd_pub.publish(CmdVel(float(i + warmup), 0.5))
            sent["cmd_vel"][i + warmup] = t
            time.sleep(period / 2)
        out, _ = child.communicate(timeout=60)
    recv = json.loads(out.strip().splitlines()[-1])
    print(f"bus latency (via {args.via}), publish(record) -> decoded record in another process, loopback, {args.rate:.0f} Hz, "
          f"{args.count} messages per topic after {warmup} warm-up")  # fmt: skip
    for topic, label in (("scan", f"LaserScan {args.beams} beams"), ("cmd_vel", "Twist (cmd_vel)")):
        lat = (
            np.array(
                [
                    recv[topic][str(s)] - t
                    for s, t in sent[topic].items()
                    if s >= warmup and str(s) in recv[topic]
                ]
            )
            * 1e-3
        )
        lost = args.count - lat.size
        p50, p90, p99 = np.percentile(lat, [50, 90, 99])
        print(
            f"  {label:<24} p50 {p50:7.1f} us   p90 {p90:7.1f} us   p99 {p99:7.1f} us   max {lat.max():8.1f} us   lost {lost}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
