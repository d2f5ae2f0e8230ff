"""The live_view node as a real process: a WebSocket client speaking Foxglove's protocol
(subprotocol ``foxglove.sdk.v1`` of foxglove-sdk 0.30) sees every bus topic with its ros2msg schema and receives the very CDR bytes
published on the bus, including a latched map published before the client connected."""

from __future__ import annotations

import dataclasses
import json
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("foxglove", reason="the live view is optional (foxglove extra)")
from websockets.sync.client import connect

from mesa_deploy.bus import Bus, free_loopback_port, hub_settings, node_settings, settings_to_argv
from mesa_deploy.bus.messages import LaserScan, OccupancyGrid, decode

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]
MESSAGE_DATA = 0x01  # server → client binary opcode: u8 op, u32 subscription id, u64 log time, payload


def _recv_until(ws, want, timeout_s: float = 20.0, before_each=None):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if before_each is not None:
            before_each()
        try:
            frame = ws.recv(timeout=0.2)
        except TimeoutError:
            continue
        got = want(frame)
        if got is not None:
            return got
    raise AssertionError("expected frame not received")


def test_a_foxglove_client_gets_every_topic_and_the_latched_map(tmp_path):
    port, ws_port = free_loopback_port(), free_loopback_port()
    with Bus(hub_settings(port)) as bus:
        pub_map, pub_scan = bus.publisher("map"), bus.publisher("scan")
        node = subprocess.Popen(
            [sys.executable, "-m", "mesa_deploy.nodes.live_view", "--port", str(ws_port),
             "--ready-file", str(tmp_path / "ready"), *settings_to_argv(node_settings(port))],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 60
            while not (tmp_path / "ready").exists():
                assert node.poll() is None, node.stdout.read()
                assert time.monotonic() < deadline, "live_view not ready"
                time.sleep(0.05)
            grid = OccupancyGrid(stamp_ns=5, data=np.arange(12, dtype=np.int8).reshape(3, 4))
            map_bytes = pub_map.publish(grid)  # before any client: it must be re-sent on subscribe
            scan = LaserScan(stamp_ns=7, angle_increment_rad=0.1, range_max_m=3.5,
                             ranges_m=np.linspace(0.2, 3.0, 36, dtype=np.float32))  # fmt: skip
            time.sleep(0.5)
            with connect(f"ws://127.0.0.1:{ws_port}", subprotocols=["foxglove.sdk.v1"]) as ws:
                channels: dict[str, dict] = {}

                def advertised(frame):
                    if isinstance(frame, str):
                        msg = json.loads(frame)
                        if msg.get("op") == "advertise":
                            channels.update({c["topic"]: c for c in msg["channels"]})
                    return True if {"/map", "/scan"} <= channels.keys() else None

                scan_bytes = b""
                deadline = time.monotonic() + 20
                while not {"/map", "/scan"} <= channels.keys():  # /scan is advertised once it has flowed
                    assert time.monotonic() < deadline, channels.keys()
                    scan_bytes = pub_scan.publish(scan)
                    try:
                        advertised(ws.recv(timeout=0.2))
                    except TimeoutError:
                        pass
                for topic, msgtype in (
                    ("/map", "nav_msgs/msg/OccupancyGrid"),
                    ("/scan", "sensor_msgs/msg/LaserScan"),
                ):
                    c = channels[topic]
                    assert (c["encoding"], c["schemaName"], c["schemaEncoding"]) == (
                        "cdr",
                        msgtype,
                        "ros2msg",
                    )
                    assert "float32[] ranges" in c["schema"] or topic == "/map"
                subs = [
                    {"id": 1, "channelId": channels["/map"]["id"]},
                    {"id": 2, "channelId": channels["/scan"]["id"]},
                ]
                ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

                def data(sub_id):
                    def pick(frame):
                        if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                            sid, _t = struct.unpack_from("<IQ", frame, 1)
                            if sid == sub_id:
                                return frame[13:]
                        return None

                    return pick

                assert _recv_until(ws, data(1)) == map_bytes  # the latched map, sent again for this client
                # fresh scans (new stamps), as a sensor sends them: a resent sample with the same stamp and
                # payload is forwarded once (the recorder's rule, mesa_deploy.bus.recorder)
                sent = {scan_bytes}
                stamps = iter(range(8, 10_000))

                def send_fresh_scan():
                    sent.add(pub_scan.publish(dataclasses.replace(scan, stamp_ns=next(stamps))))

                got = _recv_until(ws, data(2), before_each=send_fresh_scan)
                assert got in sent
                np.testing.assert_array_equal(decode(LaserScan, got).ranges_m, scan.ranges_m)
        finally:
            node.terminate()
            assert node.wait(timeout=20) == 0


def test_the_stack_starts_and_stops_the_live_view_with_foxglove(tmp_path):
    from pathlib import Path

    from mesa_deploy.bus import ZenohSettings
    from mesa_deploy.nodes.stack import EXIT_OK, StackConfig, StackRun

    port = free_loopback_port()
    cfg = StackConfig(map="corridor", scenario=str(Path(__file__).with_name("short_corridor.yaml")), episodes=1,
                      seed=3, record=None, checkpoint="straight-line", run_dir=tmp_path / "run",
                      zenoh=ZenohSettings(), foxglove_port=port)  # fmt: skip
    run = StackRun(cfg, log=lambda s: None)
    assert run.run() == EXIT_OK, run.node_status
    assert "live_view" in run.node_status and run.sup.nodes["live_view"].restarts == 0
    log = (tmp_path / "run" / "logs" / "live_view.log").read_text()
    assert f"ws://127.0.0.1:{port}" in log
