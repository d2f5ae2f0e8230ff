"""A run leaves nothing behind: no zenoh shared-memory segments in /dev/shm, no ready/start markers."""

from __future__ import annotations

import time

import numpy as np

from mesa_deploy.bus import Bus, ZenohSettings, free_loopback_port, hub_settings, node_settings
from mesa_deploy.bus.messages import LaserScan
from mesa_deploy.nodes.stack import remove_run_markers


def _zenoh_shm_mappings() -> set[str]:
    with open("/proc/self/maps") as f:
        return {line.split()[-1] for line in f if line.rstrip().endswith(".zenoh")}


def test_sessions_map_no_shared_memory_segment_even_for_large_samples():
    """zenoh (1.x) maps /dev/shm/*.zenoh segments once a session with shared memory enabled sends a
    sample above its threshold (3 kB); with ``transport/shared_memory/enabled: false`` none is mapped
    (a mapping in this process is what would be left behind in /dev/shm)."""
    assert ZenohSettings().to_json()["transport/shared_memory/enabled"] is False
    before = _zenoh_shm_mappings()
    port = free_loopback_port()
    got: list[int] = []
    with Bus(hub_settings(port)) as _hub, Bus(node_settings(port)) as a, Bus(node_settings(port)) as b:
        b.subscribe("scan", lambda m: got.append(m.stamp_ns))
        assert a.wait_for_peers(1)
        pub = a.publisher("scan")
        deadline = time.monotonic() + 10
        i = 0
        while len(got) < 20 and time.monotonic() < deadline:
            pub.publish(
                LaserScan(
                    stamp_ns=i, frame_id="base_scan", range_max_m=3.5, ranges_m=np.full(4000, 1.0, np.float32)
                )
            )  # 16 kB: above the SHM threshold
            i += 1
            time.sleep(0.02)
        assert len(got) >= 20
        during = _zenoh_shm_mappings()
    assert during - before == set() and _zenoh_shm_mappings() - before == set()


def test_run_markers_are_removed(tmp_path):
    ready = tmp_path / "ready"
    ready.mkdir()
    for name in ("sim", "policy", "recorder"):
        (ready / name).touch()
    (tmp_path / "start").touch()
    (tmp_path / "logs").mkdir()
    remove_run_markers(tmp_path, ready)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["logs"]
    remove_run_markers(tmp_path, ready)  # idempotent, nothing there
