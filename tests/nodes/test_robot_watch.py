"""``mesa-deploy robot``'s console progress and set-up checks (nodes/robot_watch.py), against a robot
presented as zenoh-bridge-ros2dds / rmw_zenoh present one: liveliness tokens in their formats, scans,
tf_static through an AdvancedPublisher cache. Real zenoh sessions on loopback."""

from __future__ import annotations

import time

import numpy as np
import pytest

from mesa_deploy.bus import Bus, ZenohSettings, free_loopback_port, hub_settings, rmw_zenoh
from mesa_deploy.bus.messages import LaserScan, Quat, TFMessage, TransformStamped, Vec3, encode
from mesa_deploy.nodes.robot_watch import RobotWatch, command_type_error, parse_bridge_token, ros_type_of_dds

zenoh = pytest.importorskip("zenoh")
zext = pytest.importorskip("zenoh.ext")


def test_bridge_token_parsing_and_type_names():
    # zenoh-plugin-ros2dds liveliness_mgt.rs: "@/${zenoh_id}/@ros2_lv/MS/${ke}/${typ}/${qos_ke}", '/' as '§'
    key = "@/1f2e3d/@ros2_lv/MS/robot1§cmd_vel/geometry_msgs§msg§TwistStamped/:1::1,10"
    assert parse_bridge_token(key) == ("MS", "robot1/cmd_vel", "geometry_msgs/msg/TwistStamped")
    assert parse_bridge_token("@/1f2e3d/@ros2_lv/SS/x/y") is None and parse_bridge_token("scan") is None
    assert ros_type_of_dds("geometry_msgs::msg::dds_::Twist_") == "geometry_msgs/msg/Twist"
    assert ros_type_of_dds("nav_msgs/msg/Odometry") == "nav_msgs/msg/Odometry"


def test_command_type_error_names_the_fix():
    err = command_type_error("cmd_vel", "geometry_msgs/msg/TwistStamped", "humble", "geometry_msgs/msg/Twist")
    assert "takes geometry_msgs/msg/TwistStamped" in err and "--ros-distro jazzy" in err
    err = command_type_error("cmd_vel", "geometry_msgs/msg/Twist", "jazzy", "geometry_msgs/msg/TwistStamped")
    assert "--ros-distro humble" in err
    assert command_type_error("cmd_vel", "geometry_msgs/msg/Twist", "humble", "geometry_msgs/msg/Twist") == ""


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _robot_and_hub(settings: ZenohSettings):
    """A 'robot' router listening on loopback, and the launcher's hub connected to it."""
    port = free_loopback_port()
    robot = Bus(hub_settings(port)).open()
    hub_port = free_loopback_port()
    hub = Bus(hub_settings(hub_port, settings).replace(connect=(f"tcp/127.0.0.1:{port}",))).open()
    return robot, hub, f"tcp/127.0.0.1:{port}"


def _wait(cond, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.02)
    return cond()


def test_bridge_robot_progress_type_refusal_and_scan_gap():
    robot, hub, ep = _robot_and_hub(ZenohSettings(distro="humble"))
    lines: list[str] = []
    clock = Clock()
    try:
        w = RobotWatch(hub, endpoints=(ep,), cmd_topic="cmd_vel", log=lines.append, clock=clock).start()
        zid = str(robot.session.info.zid())
        toks = [
            robot.session.liveliness().declare_token(
                f"@/{zid}/@ros2_lv/MP/scan/sensor_msgs§msg§LaserScan/:2::1,5"
            ),
            robot.session.liveliness().declare_token(
                f"@/{zid}/@ros2_lv/MS/cmd_vel/geometry_msgs§msg§TwistStamped/:::1,10"
            ),
        ]
        clock.t = 6.0
        assert _wait(lambda: (w.poll(), w.fatal)[1] != "")
        assert "router connected" in "\n".join(lines)
        assert any("topics seen" in s and "scan (publisher, sensor_msgs/msg/LaserScan)" in s for s in lines)
        assert (
            "--ros-distro jazzy" in w.fatal
            and "/cmd_vel subscriber takes geometry_msgs/msg/TwistStamped" in w.fatal
        )
        assert any("waiting for the robot's scan on key 'scan' (" in s for s in lines)
        clock.t += 5.0  # repeated every 5 s, now knowing the publisher
        w.poll()
        assert (
            "waiting for the robot's scan on key 'scan' (publisher seen, sensor_msgs/msg/LaserScan"
            in lines[-1]
        )
        # scans: the first is reported, a 1 s gap is warned once, their return too
        pub = robot.publisher("scan")
        scan = LaserScan(
            stamp_ns=1,
            frame_id="base_scan",
            angle_max_rad=6.27,
            angle_increment_rad=0.0175,
            range_min_m=0.12,
            range_max_m=3.5,
            ranges_m=np.ones(360, np.float32),
        )
        assert _wait(
            lambda: (pub.publish(scan), w.poll(), any("first scan: 360 beams" in s for s in lines))[2]
        )
        clock.t += 1.5
        w.poll()
        w.poll()
        assert sum("no scan for 1.0 s" in s for s in lines) == 1
        assert _wait(lambda: (pub.publish(scan), w.poll(), any("scans back" in s for s in lines))[2])
        for t in toks:
            t.undeclare()
        w.close()
    finally:
        hub.close()
        robot.close()


def test_robot_tf_static_against_the_robot_description():
    robot, hub, ep = _robot_and_hub(ZenohSettings())
    lines: list[str] = []
    try:
        pub = zext.declare_advanced_publisher(
            robot.session, "tf_static", cache=zext.CacheConfig(max_samples=1), publisher_detection=True
        )
        pub.put(
            encode(
                TFMessage((TransformStamped(1, "base_link", "base_scan", Vec3(-0.064, 0.0, 0.122), Quat()),))
            )
        )
        w = RobotWatch(hub, endpoints=(ep,), robot="burger", log=lines.append).start()  # started after
        assert _wait(lambda: (w.poll(), any("tf_static puts base_scan at x=-0.064" in s for s in lines))[1])
        assert any("--robot burger assumes x=-0.032" in s for s in lines)
        w.close()
        pub.undeclare()
    finally:
        hub.close()
        robot.close()


def test_rmw_zenoh_robot_tokens_are_read():
    s = ZenohSettings(distro="jazzy", rmw="zenoh", domain_id=4)
    robot, hub, ep = _robot_and_hub(s)
    lines: list[str] = []
    try:
        w = RobotWatch(hub, endpoints=(ep,), log=lines.append).start()
        zid = str(robot.session.info.zid())
        tok = robot.session.liveliness().declare_token(
            rmw_zenoh.entity_token(
                "MS", 4, zid, 1, 2, "turtlebot3_node", "cmd_vel", "geometry_msgs/msg/Twist", "::,10:,:,:,,"
            )
        )
        assert _wait(lambda: (w.poll(), w.fatal)[1] != "")
        assert "takes geometry_msgs/msg/Twist" in w.fatal and "--ros-distro humble" in w.fatal
        tok.undeclare()
        w.close()
    finally:
        hub.close()
        robot.close()


@pytest.mark.slow
def test_mesa_deploy_robot_refuses_a_wrong_distro_with_a_clear_error(tmp_path):
    """The whole command against a Jazzy robot (its /mesa/cmd_vel subscriber is TwistStamped, as the
    bridge announces it) started with the default --ros-distro humble: a one-line error naming the fix,
    exit status 3, before any command is sent."""
    import subprocess
    import sys

    port = free_loopback_port()
    with Bus(hub_settings(port)) as robot:
        zid = str(robot.session.info.zid())
        tok = robot.session.liveliness().declare_token(
            f"@/{zid}/@ros2_lv/MS/mesa§cmd_vel/geometry_msgs§msg§TwistStamped/:::1,10"
        )
        got = []
        robot.session.declare_subscriber("**", lambda s: got.append(str(s.key_expr)))
        t0 = time.monotonic()
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "mesa_deploy.cli",
                "robot",
                "--connect",
                f"tcp/127.0.0.1:{port}",
                "--map",
                "corridor",
                "--run-dir",
                str(tmp_path / "run"),
            ],
            check=False,
            capture_output=True,
            text=True,
            timeout=120,
        )
        took = time.monotonic() - t0
        tok.undeclare()
    out = proc.stdout + proc.stderr
    assert proc.returncode == 3, out
    assert (
        "error: the robot's /mesa/cmd_vel subscriber takes geometry_msgs/msg/TwistStamped, but --ros-distro "
        "humble sends geometry_msgs/msg/Twist"
    ) in out and "--ros-distro jazzy" in out
    assert "robot: router connected" in out and "Traceback" not in out
    assert not any(k.endswith("cmd_vel") for k in got)  # nothing was sent to the robot
    assert took < 60
