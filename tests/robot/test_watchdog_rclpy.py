"""The watchdog as a real rclpy node over FastDDS on loopback: relays clamped, stops within the timeout
of silence, stops on exit, reports on /diagnostics (Jazzy wheels; the ``ros`` extra)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]
TIMEOUT_S = 0.3


@pytest.mark.parametrize("stamped", [True, False], ids=["TwistStamped", "Twist"])
def test_watchdog_node_relays_clamps_and_stops(rclpy_env, stamped):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist, TwistStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    msg_type = TwistStamped if stamped else Twist
    proc = subprocess.Popen(
        [sys.executable, "-m", "mesa_cmd_watchdog", "--ros-args", "-p", f"stamped:={str(stamped).lower()}",
         "-p", f"timeout_s:={TIMEOUT_S}", "-p", "model:=burger", "-p", "diagnostics_period_s:=0.2"],
        env={**os.environ, **rclpy_env}, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("watchdog_test", context=ctx)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    got: list[tuple[float, float, float]] = []
    diags: list[tuple[int, str, dict]] = []

    def on_cmd(m) -> None:
        t = m.twist if stamped else m
        got.append((time.monotonic(), t.linear.x, t.angular.z))

    def on_diag(m) -> None:
        for s in m.status:
            if "mesa_cmd_watchdog" in s.name:
                diags.append((s.level[0], s.message, {kv.key: kv.value for kv in s.values}))

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(msg_type, "cmd_vel", on_cmd, qos)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    pub = node.create_publisher(msg_type, "mesa/cmd_vel", qos)

    def send(v: float, w: float) -> None:
        m = msg_type()
        t = m.twist if stamped else m
        t.linear.x, t.angular.z = v, w
        pub.publish(m)

    def spin_for(s: float) -> None:
        end = time.monotonic() + s
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)

    try:
        deadline = time.monotonic() + 30  # discovery
        while time.monotonic() < deadline and not got:
            send(0.5, -4.0)
            spin_for(0.1)
        assert got, proc.stdout.read1().decode() if proc.poll() is not None else "no relay in 30 s"
        for _ in range(10):  # 10 Hz, as the stack
            send(0.5, -4.0)
            spin_for(0.1)
        t_last = time.monotonic()
        send(0.5, -4.0)
        spin_for(1.0)
        moving = [g for g in got if g[1] != 0.0]
        assert moving and all((v, w) == (0.21, -2.63) for _, v, w in moving)  # the burger firmware limits
        stops = [t - t_last for t, v, w in got if (v, w) == (0.0, 0.0)]
        assert stops, "no stop after the commands went quiet"
        # the first stop: not before the timeout, and within it plus one check period and delivery
        assert TIMEOUT_S - 0.02 < stops[0] < TIMEOUT_S + 0.1, stops
        assert [t for t, v, _ in got if v != 0.0][
            -1
        ] <= t_last + 0.05  # nothing moving after the last command
        assert any(level == 1 for level, _, _ in diags), diags  # WARN while commands were being clamped
        level, msg, values = diags[-1]
        assert level == 3 and "robot stopped" in msg, diags[-1]  # STALE
        assert int(values["clamped"]) >= 11 and int(values["timeouts"]) >= 1
        # a stop on exit too
        n_before = len(got)
        send(0.1, 0.0)
        spin_for(0.2)
        assert got[-1][1:] == (0.1, 0.0)
        proc.send_signal(signal.SIGINT)
        spin_for(0.1)  # within the timeout: only the exit stop can explain a zero here
        assert proc.wait(10) == 0
        spin_for(0.2)
        assert len(got) > n_before and got[-1][1:] == (0.0, 0.0)
    finally:
        if proc.poll() is None:
            proc.kill()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
