"""The robot description read from the URDFs, and the waffle_pi LiDAR offset reaching every user of it."""

from __future__ import annotations

import ast
import math
import time
from pathlib import Path

import numpy as np
import pytest

from mesa_deploy.errors import ConfigError
from mesa_deploy.nav.amcl import AmclConfig
from mesa_deploy.nav.safety import SafetyConfig, SafetyFilter
from mesa_deploy.nav.scan import ScanData
from mesa_deploy.robot_description import ROBOT_NAMES, parse_urdf, robot_description, safety_limits


def test_burger_and_waffle_pi_from_their_urdfs():
    b, w = robot_description("burger"), robot_description("waffle_pi")
    assert b.scan_xy_yaw == pytest.approx((-0.032, 0.0, 0.0)) and w.scan_xy_yaw == pytest.approx(
        (-0.064, 0.0, 0.0)
    )
    assert b.scan_xyz == pytest.approx((-0.032, 0.0, 0.182)) and w.scan_xyz == pytest.approx(
        (-0.064, 0.0, 0.132)
    )
    assert (b.wheel_radius_m, b.wheel_separation_m) == pytest.approx((0.033, 0.160))
    assert (w.wheel_radius_m, w.wheel_separation_m) == pytest.approx((0.033, 0.287))
    # OpenCR turtlebot3_ros2 TurtleBot3Core::begin: r·2π·rpm/60, / turning radius (half the separation)
    assert b.max_linear_mps == pytest.approx(0.033 * 2 * math.pi * 61 / 60) == pytest.approx(0.2108, abs=1e-4)
    assert b.max_angular_radps == pytest.approx(b.max_linear_mps / 0.080) == pytest.approx(2.635, abs=1e-3)
    assert w.max_linear_mps == pytest.approx(0.033 * 2 * math.pi * 77 / 60)
    assert w.max_angular_radps == pytest.approx(w.max_linear_mps / 0.1435) == pytest.approx(1.854, abs=1e-3)
    # burger body box 0.14 m centred 0.032 m behind the axle: x from -0.102 to 0.038
    assert b.footprint_box_m[:2] == pytest.approx((-0.102, 0.038))
    assert b.footprint_radius_m == pytest.approx(math.hypot(0.102, 0.070))  # the body box's rear corners
    assert w.footprint_radius_m > b.footprint_radius_m


def test_unknown_model_and_broken_urdf_are_clear_errors(tmp_path):
    with pytest.raises(ConfigError, match="'kobuki' is not one of"):
        robot_description("kobuki")
    bad = tmp_path / "burger.urdf"
    bad.write_text("<robot name='x'><joint name='base_joint' type='fixed'/></robot>")
    with pytest.raises(ConfigError, match="joint 'scan_joint' not found"):
        parse_urdf(bad, "burger")
    bad.write_text("<robot")
    with pytest.raises(ConfigError, match="cannot read the robot description"):
        parse_urdf(bad, "burger")


def test_defaults_are_the_burger_description():
    b = robot_description("burger")
    assert AmclConfig().sensor_offset_xy_yaw == b.scan_xy_yaw
    assert SafetyConfig().sensor_offset_xy_yaw == b.scan_xy_yaw
    s = SafetyConfig(**safety_limits("burger"))  # what the policy node builds: the firmware's clamps
    assert (s.max_linear_mps, s.min_linear_mps, s.max_angular_radps) == (
        b.max_linear_mps,
        -b.max_linear_mps,
        b.max_angular_radps,
    )


def test_waffle_pi_offset_and_limits_change_the_safety_filter():
    """A return 0.30 m ahead of the sensor is 0.268 m ahead of the burger's centre, 0.236 m of the waffle's:
    with the waffle's offset the same scan is an obstacle nearer the footprint."""
    w = SafetyConfig(**safety_limits("waffle_pi"))
    assert w.sensor_offset_xy_yaw == pytest.approx((-0.064, 0.0, 0.0)) and w.max_angular_radps < 1.9
    n = 360
    r = np.full(n, np.inf, np.float32)
    r[180] = 0.30  # straight ahead (angle_min -π)
    scan = ScanData(-math.pi, 2 * math.pi / n, 0.12, 3.5, r, 0, -math.pi + (n - 1) * 2 * math.pi / n)
    now = 0
    vb, _, _ = SafetyFilter(SafetyConfig(**safety_limits("burger"))).filter(0.2, 0.0, scan, now, now)
    vw, _, _ = SafetyFilter(w).filter(0.2, 0.0, scan, now, now)
    assert vw < vb
    _, ww, _ = SafetyFilter(w).filter(0.0, 5.0, scan, now, now)
    assert ww == pytest.approx(w.max_angular_radps)


@pytest.mark.parametrize(
    "node", ["localization", "detector", "planner", "map"]
)  # policy/sim: same base_parser
def test_every_node_takes_robot(node):
    import importlib

    from mesa_deploy.nodes.runtime import base_parser

    mod = importlib.import_module(f"mesa_deploy.nodes.{node}")
    p = base_parser(node, node)
    mod.add_arguments(p)
    req = []
    for a in p._actions:  # the node's required flags, filled with a placeholder
        if a.required:
            req += [a.option_strings[0], "x"]
    assert p.parse_args(req + ["--robot", "waffle_pi"]).robot == "waffle_pi"
    assert p.parse_args(req).robot == "burger"


@pytest.mark.parametrize(
    "node,call",
    [
        ("localization", "robot_description(a.robot)"),
        ("detector", "robot_description(self.args.robot)"),
        ("policy", "safety_limits(a.robot)"),
    ],
)
def test_node_setup_builds_its_config_from_robot(node, call):
    """The node class's setup passes its --robot into the config it builds (AmclConfig, detector offset,
    SafetyConfig); with the description tested above, waffle_pi's −0.064 m reaches the filter, the detector
    and the safety filter."""
    import mesa_deploy.nodes

    tree = ast.parse(
        (Path(mesa_deploy.nodes.__file__).parent / f"{node}.py").read_text()
    )  # no import (torch)
    # the node class's setup (nodes on the node base: ``setup, main = XNode.start, XNode.main``)
    setup = next(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == "setup")
    calls = {ast.unparse(n) for n in ast.walk(setup) if isinstance(n, ast.Call)}
    assert call in calls


def test_sim_tf_static_uses_the_scenario_model():
    pytest.importorskip("zenoh")
    from mesa_deploy.bus import Bus, free_loopback_port, hub_settings, node_settings
    from mesa_deploy.nodes.runtime import NodeContext, base_parser
    from mesa_deploy.nodes.sim import FIRMWARE_LIMITS, SimPublisher

    assert FIRMWARE_LIMITS["waffle_pi"] == (
        robot_description("waffle_pi").max_linear_mps,
        robot_description("waffle_pi").max_angular_radps,
    )
    port = free_loopback_port()
    got: list = []
    with Bus(hub_settings(port)) as hub, Bus(node_settings(port)) as bus:
        assert bus.wait_for_peers(1, 10)
        hub.subscribe("tf_static", got.append)
        time.sleep(0.3)
        SimPublisher(NodeContext("sim", base_parser("sim", "sim").parse_args([]), bus)).static(5, "waffle_pi")
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            time.sleep(0.02)
    tr = {t.child_frame_id: t for t in got[0].transforms}
    assert tr["base_scan"].translation_m.x == pytest.approx(-0.064) and tr[
        "base_scan"
    ].translation_m.z == pytest.approx(0.122)
    assert tr["base_link"].translation_m.z == pytest.approx(0.010)


def test_names():
    assert set(ROBOT_NAMES) == {"burger", "waffle_pi"}
