"""The sim's robot side: the TurtleBot3 firmware keeps the last command (quantised and clamped as
turtlebot3_node and the OpenCR board do); the modelled watchdog stops a command older than 0.3 s."""

from __future__ import annotations

import math
import time

import pytest

from mesa_deploy.nodes.sim import (
    FIRMWARE_LIMITS,
    WATCHDOG_TIMEOUT_S,
    CommandLog,
    EpisodeStats,
    add_arguments,
    firmware_command,
    robot_command,
)


def test_firmware_limits_are_the_opencr_numbers():
    assert FIRMWARE_LIMITS["burger"] == pytest.approx((0.2108, 2.635), abs=5e-4)
    assert FIRMWARE_LIMITS["waffle_pi"] == pytest.approx((0.2661, 1.854), abs=5e-4)


@pytest.mark.parametrize("cmd, out", [
    ((0.22, 2.84), (0.2108, 2.635)),  # the e-Manual maxima are above the board's clamp
    ((-0.5, -9.0), (-0.2108, -2.635)),
    ((0.159, -0.019), (0.15, -0.01)),  # int32(x * 100): truncation toward zero
    ((0.009, 0.0099), (0.0, 0.0)),
    ((math.nan, 1.0), (0.0, 1.0)),
])  # fmt: skip
def test_firmware_command_truncates_and_clamps(cmd, out):
    assert firmware_command("burger", cmd) == pytest.approx(out, abs=5e-4)


def _argv_defaults() -> dict:
    import argparse

    p = argparse.ArgumentParser()
    add_arguments(p)
    return vars(p.parse_args([]))


def test_the_watchdog_is_modelled_by_default_and_the_old_flag_still_parses():
    import argparse

    assert _argv_defaults()["watchdog"] == WATCHDOG_TIMEOUT_S == 0.3
    p = argparse.ArgumentParser()
    add_arguments(p)
    assert p.parse_args(["--cmd-vel-timeout", "0"]).watchdog == 0.0


def test_bare_firmware_keeps_the_last_command_and_the_watchdog_stops_it():
    cmds = CommandLog()
    cmds.add(0.2, 0.5)
    time.sleep(0.05)  # at realtime factor 10: 0.5 s of sim time
    bare, watched = EpisodeStats(0, 0), EpisodeStats(0, 0)
    assert robot_command(cmds, 0.0, 10.0, bare) == (0.2, 0.5)  # --watchdog 0: kept, as the real board does
    assert bare.cmd_age_max_s >= 0.5
    assert robot_command(cmds, WATCHDOG_TIMEOUT_S, 10.0, watched) == (0.0, 0.0)
    assert watched.cmd_timeout_steps == 1
    cmds.add(0.1, 0.0)
    assert robot_command(cmds, WATCHDOG_TIMEOUT_S, 10.0, watched) == (0.1, 0.0)  # a fresh command drives


def test_mesa_deploy_sim_passes_the_watchdog_to_the_sim_node():
    import argparse

    from mesa_deploy.errors import ConfigError
    from mesa_deploy.nodes import cli_sim

    p = argparse.ArgumentParser()
    cli_sim.add_arguments(p)
    sim_argv = cli_sim.config_from_args(p.parse_args(["--no-record"])).extra_args["sim"]
    assert "--watchdog" not in sim_argv  # the sim node's default is the same rule
    assert _argv_defaults()["watchdog"] == 0.3
    sim_argv = cli_sim.config_from_args(p.parse_args(["--no-record", "--watchdog", "0"])).extra_args["sim"]
    assert sim_argv[sim_argv.index("--watchdog") + 1] == "0.0"
    with pytest.raises(ConfigError, match="--watchdog must be"):
        cli_sim.config_from_args(p.parse_args(["--no-record", "--watchdog", "nan"]))
