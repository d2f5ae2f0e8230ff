"""URDF files: ROS TurtleBot3 frame/joint names, kinematic parameters, loadable in pybullet."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pybullet as p
import pytest

from mesa_deploy.physics.robot import BURGER, ROBOT_MODELS, WAFFLE_PI

COMMON_LINKS = {"base_footprint", "base_link", "base_scan", "wheel_left_link", "wheel_right_link", "imu_link"}


def _parse(model):
    root = ET.parse(model.urdf_path).getroot()
    links = {link.get("name") for link in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}
    return root, links, joints


@pytest.mark.parametrize("model", list(ROBOT_MODELS.values()), ids=list(ROBOT_MODELS))
def test_names_and_tree(model) -> None:
    _, links, joints = _parse(model)
    assert COMMON_LINKS <= links
    casters = {"caster_back_link"} if model is BURGER else {"caster_back_left_link", "caster_back_right_link"}
    assert casters <= links
    assert {"base_joint", "wheel_left_joint", "wheel_right_joint", "scan_joint", "imu_joint"} <= set(joints)
    tree = {
        name: (j.find("parent").get("link"), j.find("child").get("link"), j.get("type"))
        for name, j in joints.items()
    }
    assert tree["base_joint"] == ("base_footprint", "base_link", "fixed")
    assert tree["scan_joint"] == ("base_link", "base_scan", "fixed")
    assert tree["wheel_left_joint"][2] == tree["wheel_right_joint"][2] == "continuous"


@pytest.mark.parametrize("model", list(ROBOT_MODELS.values()), ids=list(ROBOT_MODELS))
def test_published_dimensions(model) -> None:
    root, _, joints = _parse(model)
    y_left = float(joints["wheel_left_joint"].find("origin").get("xyz").split()[1])
    y_right = float(joints["wheel_right_joint"].find("origin").get("xyz").split()[1])
    assert y_left - y_right == pytest.approx(model.wheel_separation_m, abs=1e-9)
    base_z = float(joints["base_joint"].find("origin").get("xyz").split()[2])
    wheel_z = float(joints["wheel_left_joint"].find("origin").get("xyz").split()[2])
    for wheel in ("wheel_left_link", "wheel_right_link"):
        vis = root.findall(f"link[@name='{wheel}']/visual/geometry/cylinder")
        col = root.findall(f"link[@name='{wheel}']/collision/geometry/sphere")  # smooth rolling contact
        assert {float(g.get("radius")) for g in vis + col} == {model.wheel_radius_m}
    assert base_z + wheel_z == pytest.approx(model.wheel_radius_m)  # wheel axle at wheel radius height
    masses = [float(m.get("value")) for m in root.iter("mass")]
    assert sum(masses) == pytest.approx(model.mass_kg, rel=0.05)


def test_limits() -> None:
    assert (BURGER.max_speed_mps, BURGER.max_yaw_rate_radps, BURGER.wheel_separation_m) == (0.22, 2.84, 0.160)
    assert (WAFFLE_PI.max_speed_mps, WAFFLE_PI.max_yaw_rate_radps, WAFFLE_PI.wheel_separation_m) == (
        0.26,
        1.82,
        0.287,
    )


@pytest.mark.parametrize("model", list(ROBOT_MODELS.values()), ids=list(ROBOT_MODELS))
def test_loads_in_pybullet_with_revolute_wheels(model) -> None:
    c = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(model.urdf_path), physicsClientId=c)
        assert p.getBodyInfo(body, physicsClientId=c)[0].decode() == "base_footprint"
        info = {
            p.getJointInfo(body, j, physicsClientId=c)[1].decode(): p.getJointInfo(body, j, physicsClientId=c)
            for j in range(p.getNumJoints(body, physicsClientId=c))
        }
        assert info["wheel_left_joint"][2] == p.JOINT_REVOLUTE
        assert info["wheel_right_joint"][2] == p.JOINT_REVOLUTE
        assert info["scan_joint"][12].decode() == "base_scan"
        # wheel axes point to the robot's left (+y), so positive joint speed drives forward
        assert p.getJointInfo(body, info["wheel_left_joint"][0], physicsClientId=c)[13] == pytest.approx(
            (0, 0, 1)
        )
    finally:
        p.disconnect(c)
