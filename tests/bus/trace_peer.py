"""Child process for test_trace.py: a hub and a node session in one process, tracing on (env), three scans,
then two explicit garbage collections (a young one and a full one)."""

from __future__ import annotations

import gc
import sys
import threading

import numpy as np

from mesa_deploy.bus import Bus, free_loopback_port, hub_settings, node_settings
from mesa_deploy.bus.messages import LaserScan


def main() -> int:
    port = free_loopback_port()
    got: list[int] = []
    done = threading.Event()
    with Bus(hub_settings(port)) as hub, Bus(node_settings(port), ordered=True) as node:
        node.wait_for_peers(1, timeout_s=10)

        def on_scan(s: LaserScan) -> None:
            got.append(s.stamp_ns)
            if {101, 102, 103} <= set(got):
                done.set()

        hub.subscribe("scan", on_scan)
        pub = node.publisher("scan")
        for _ in range(200):  # the subscription's declaration reaches the node asynchronously
            for stamp in (101, 102, 103):
                pub.publish(LaserScan(stamp_ns=stamp, ranges_m=np.ones(8, np.float32)))
            if done.wait(0.05):
                break
    gc.collect(0)
    gc.collect(2)
    return 0 if done.is_set() else 1


if __name__ == "__main__":
    sys.exit(main())
