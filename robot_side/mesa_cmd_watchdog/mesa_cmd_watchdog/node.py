"""``mesa_cmd_watchdog``: the rclpy node around :class:`~mesa_cmd_watchdog.core.CmdWatchdog`.

Subscribes ``input_topic`` (default ``mesa/cmd_vel``, where the mesa-deploy stack publishes through
zenoh-bridge-ros2dds), relays each command clamped to ``cmd_vel`` (the TurtleBot3 node's input),
publishes a stop when no command came for ``timeout_s`` (0.3 s) and on exit, and reports on
``/diagnostics`` once per ``diagnostics_period_s``. Topic names are relative: started in namespace
``/tb3`` it reads ``/tb3/mesa/cmd_vel`` and writes ``/tb3/cmd_vel``.

Parameters (``--ros-args -p name:=value``):

* ``stamped`` (bool): TwistStamped in and out (Jazzy's TurtleBot3 bring-up, ``enable_stamped_cmd_vel:
  true``) or Twist (Humble). Default: Twist when ``ROS_DISTRO`` is humble, else TwistStamped.
* ``model``: ``burger`` / ``waffle`` / ``waffle_pi`` (default ``TURTLEBOT3_MODEL``, else burger) picks
  the default limits; ``max_linear_mps`` / ``max_angular_radps`` override them (0: the model's).
* ``timeout_s`` (0.3), ``check_period_s`` (0.02), ``stop_repeats`` (3), ``diagnostics_period_s`` (1.0),
  ``frame_id`` (``base_footprint``, stamped output), ``input_topic``, ``output_topic``.

The staleness clock is the steady clock, so ``use_sim_time`` or a stepped system clock cannot hold
a command alive.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

from .core import CmdWatchdog, Limits, WatchdogConfig, limits_for

OLD_DISTROS = ("foxy", "galactic", "humble", "iron")  # TurtleBot3 bring-up with Twist on cmd_vel


def default_stamped() -> bool:
    return os.environ.get("ROS_DISTRO", "jazzy").lower() not in OLD_DISTROS


class WatchdogNode:
    """Wires a CmdWatchdog to an rclpy node. ``node`` is the rclpy Node."""

    def __init__(self, node) -> None:  # rclpy.node.Node (rclpy is imported lazily)
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Twist, TwistStamped
        from rcl_interfaces.msg import ParameterDescriptor
        from rclpy.clock import Clock, ClockType
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.node = node
        p = {
            "input_topic": "mesa/cmd_vel", "output_topic": "cmd_vel", "stamped": default_stamped(),
            "model": os.environ.get("TURTLEBOT3_MODEL", "burger"), "max_linear_mps": 0.0,
            "max_angular_radps": 0.0, "timeout_s": 0.3, "check_period_s": 0.02, "stop_repeats": 3,
            "diagnostics_period_s": 1.0, "frame_id": "base_footprint",
        }  # fmt: skip
        for name, default in p.items():  # numbers: 1 and 1.0 both accepted (-p timeout_s:=1)
            numeric = isinstance(default, float)
            p[name] = node.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=numeric)).value
            if numeric and not isinstance(p[name], (int, float)):
                raise ValueError(f"parameter {name} must be a number, got {p[name]!r}")
        limits = limits_for(p["model"])
        limits = Limits(
            float(p["max_linear_mps"] or limits.max_linear_mps),
            float(p["max_angular_radps"] or limits.max_angular_radps),
        )
        self.wd = CmdWatchdog(WatchdogConfig(float(p["timeout_s"]), limits, int(p["stop_repeats"])))
        self.params = p
        self._lock = threading.Lock()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._stamped = bool(p["stamped"])
        self._Twist, self._TwistStamped = Twist, TwistStamped
        msg_type = TwistStamped if self._stamped else Twist
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = node.create_publisher(msg_type, p["output_topic"], qos)
        self.diag_pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.sub = node.create_subscription(msg_type, p["input_topic"], self._on_cmd, qos)
        node.create_timer(float(p["check_period_s"]), self._on_check, clock=self._steady)
        node.create_timer(float(p["diagnostics_period_s"]), self._on_diag, clock=self._steady)
        self.name = f"{node.get_fully_qualified_name()}: {self.sub.topic_name} -> {self.pub.topic_name}"
        node.get_logger().info(
            f"relaying {self.sub.topic_name} -> {self.pub.topic_name} ({msg_type.__name__}), stop after "
            f"{self.wd.cfg.timeout_s:g} s of silence, |v| <= {limits.max_linear_mps:g} m/s, "
            f"|w| <= {limits.max_angular_radps:g} rad/s"
        )

    def _now(self) -> float:
        return time.monotonic()

    def _on_cmd(self, msg) -> None:
        twist = msg.twist if self._stamped else msg
        with self._lock:
            out = self.wd.command(float(twist.linear.x), float(twist.angular.z), self._now())
        self.publish(*out)

    def _on_check(self) -> None:
        with self._lock:
            out = self.wd.tick(self._now())
        if out is not None:
            self.publish(*out)

    def _on_diag(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        with self._lock:
            level, message, values = self.wd.status(self._now())
        st = DiagnosticStatus(level=bytes([int(level)]), name=self.name, message=message,
                              hardware_id="turtlebot3",
                              values=[KeyValue(key=k, value=v) for k, v in values.items()])  # fmt: skip
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.node.get_clock().now().to_msg()
        self.diag_pub.publish(arr)

    def publish(self, v_mps: float, w_radps: float) -> None:
        twist = self._Twist()
        twist.linear.x, twist.angular.z = float(v_mps), float(w_radps)
        if self._stamped:
            msg = self._TwistStamped(twist=twist)
            msg.header.stamp = self.node.get_clock().now().to_msg()
            msg.header.frame_id = self.params["frame_id"]
            self.pub.publish(msg)
        else:
            self.pub.publish(twist)

    def stop(self) -> None:
        """The stop sent on exit, ``stop_repeats`` times 20 ms apart."""
        for _ in range(self.wd.cfg.stop_repeats):
            self.publish(*self.wd.shutdown())
            time.sleep(0.02)


def main(argv: list[str] | None = None) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    argv = sys.argv if argv is None else argv
    # rclpy's own handler would shut the context down before the final stop could be sent
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    node = rclpy.create_node("mesa_cmd_watchdog")
    try:
        wd = WatchdogNode(node)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        node.destroy_node()
        rclpy.shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not done.is_set():
            executor.spin_once(timeout_sec=0.02)
    finally:
        wd.stop()
        node.get_logger().info("stopped: sent a zero command")
        executor.remove_node(node)
        node.destroy_node()
        rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
