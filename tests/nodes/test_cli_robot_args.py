"""The robot side's ROS 2 flags: one declaration (bus.config.add_robot_ros_arguments) for the node processes'
``--distro`` and ``mesa-deploy robot``'s ``--ros-distro``, both landing in the same ZenohSettings fields."""

from __future__ import annotations

import argparse

import pytest

from mesa_deploy.bus import add_zenoh_arguments, settings_from_args, settings_to_argv
from mesa_deploy.bus.config import ZenohSettings
from mesa_deploy.errors import ConfigError
from mesa_deploy.nodes import cli_robot

ROBOT = ["--connect", "tcp/192.168.1.20:7447", "--map", "corridor"]


def _robot_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mesa-deploy robot")
    cli_robot.add_arguments(p)
    return p


def test_robot_cli_flags_reach_the_zenoh_settings(tmp_path):
    args = _robot_parser().parse_args(
        [*ROBOT, "--ros-distro", "jazzy", "--rmw", "zenoh", "--domain", "7", "--run-dir", str(tmp_path / "r")]
    )
    z = cli_robot.config_from_args(args).zenoh
    assert (z.distro, z.rmw, z.domain_id, z.allow_non_loopback) == ("jazzy", "zenoh", 7, True)
    defaults = _robot_parser().parse_args(ROBOT)
    assert (defaults.distro, defaults.rmw, defaults.domain_id) == ("humble", "bridge", 0)


def test_node_flags_round_trip_through_the_launcher_argv():
    p = argparse.ArgumentParser()
    add_zenoh_arguments(p)
    s = settings_from_args(p.parse_args(["--distro", "jazzy", "--rmw", "zenoh", "--domain", "3"]))
    assert (s.distro, s.rmw, s.domain_id) == ("jazzy", "zenoh", 3)
    again = settings_from_args(p.parse_args(settings_to_argv(s)))
    assert (again.distro, again.rmw, again.domain_id) == ("jazzy", "zenoh", 3)


@pytest.mark.parametrize("argv", [["--ros-distro", "iron"], ["--rmw", "fastdds"], ["--domain", "x"]])
def test_robot_cli_refuses_unknown_values(argv, capsys):
    with pytest.raises(SystemExit) as e:
        _robot_parser().parse_args([*ROBOT, *argv])
    assert e.value.code == 2 and f"argument {argv[0]}" in capsys.readouterr().err


def test_settings_name_the_field_and_the_allowed_values():
    with pytest.raises(ConfigError, match=r"distro 'iron' is not one of \['humble', 'jazzy'\]"):
        ZenohSettings(distro="iron")
    with pytest.raises(ConfigError, match=r"rmw 'dds' is not one of \['bridge', 'zenoh'\]"):
        ZenohSettings(rmw="dds")
