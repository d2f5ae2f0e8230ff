"""The robot-side bridge configs (Humble, Jazzy) and the laptop profile route the command to the
watchdog and nothing to /cmd_vel directly; the two bridge files differ only in DDS discovery."""

from __future__ import annotations

import json
from pathlib import Path

import zenoh

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
BRIDGES = {
    "humble": CONFIGS / "zenoh-bridge-ros2dds.json5",
    "jazzy": CONFIGS / "zenoh-bridge-ros2dds-jazzy.json5",
}


def _get(path: Path, key: str):
    return json.loads(zenoh.Config.from_file(str(path)).get_json(key))


def test_bridge_allow_lists_route_the_command_to_the_watchdog_only():
    for distro, path in BRIDGES.items():
        ros2dds = _get(path, "plugins/ros2dds")
        allow = ros2dds["allow"]
        assert "/mesa/cmd_vel" in allow["subscribers"] and "/cmd_vel" not in allow["subscribers"], distro
        for topic in ("/scan", "/odom", "/tf", "/tf_static", "/diagnostics", "/initialpose", "/goal_pose"):
            assert topic in allow["publishers"], (distro, topic)  # robot-side publishers, RViz's included
        assert "/tf" in allow["subscribers"]  # RViz on the robot side sees the stack's map -> odom
        assert ros2dds["domain"] == 30
    assert _get(BRIDGES["humble"], "plugins/ros2dds/ros_localhost_only") is True
    assert _get(BRIDGES["jazzy"], "plugins/ros2dds/ros_automatic_discovery_range") == "LOCALHOST"
    h, j = (_get(p, "plugins/ros2dds") for p in BRIDGES.values())
    h.pop("ros_localhost_only"), j.pop("ros_automatic_discovery_range")
    assert h == j
    assert _get(BRIDGES["humble"], "access_control") == _get(BRIDGES["jazzy"], "access_control")


def test_both_acls_pass_the_watchdog_input_key():
    for path, policy in ((BRIDGES["humble"], "laptop-stack"), (CONFIGS / "zenoh-robot.json5", "robot")):
        rules = _get(path, "access_control/rules")
        rule = next(r for r in rules if r["id"] == "watchdog-input")
        assert rule["key_exprs"] == ["mesa/cmd_vel"] and rule["permission"] == "allow"
        assert "put" in rule["messages"] and set(rule["flows"]) == {"ingress", "egress"}
        pol = next(p for p in _get(path, "access_control/policies") if p["id"] == policy)
        assert "watchdog-input" in pol["rules"], path
