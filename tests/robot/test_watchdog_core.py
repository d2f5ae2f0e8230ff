"""The robot-side watchdog's rule without ROS: relay, clamp, stop after the timeout, diagnostics."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from mesa_cmd_watchdog.core import MODEL_LIMITS, CmdWatchdog, Level, Limits, WatchdogConfig, limits_for


def test_firmware_limits_follow_the_opencr_formula():
    # OpenCR turtlebot3_ros2: max_linear = wheel_radius * 2 pi * rpm / 60, max_angular = max_linear / turning_radius
    for model, rpm, turning_radius in (("burger", 61, 0.080), ("waffle_pi", 77, 0.1435)):
        v = 0.033 * 2 * math.pi * rpm / 60
        lim = MODEL_LIMITS[model]
        assert v - 0.01 < lim.max_linear_mps <= v
        assert v / turning_radius - 0.01 < lim.max_angular_radps <= v / turning_radius
    assert limits_for("Burger") == Limits(0.21, 2.63)
    with pytest.raises(ValueError, match="model must be one of"):
        limits_for("kobuki")


def test_relays_then_stops_once_the_timeout_passes():
    wd = CmdWatchdog(WatchdogConfig(timeout_s=0.3, stop_repeats=2))
    assert wd.tick(0.0) is None  # nothing before the first command
    assert wd.command(0.1, 0.5, 1.0) == (0.1, 0.5)
    assert wd.tick(1.29) is None  # within the timeout: still fresh
    assert wd.tick(1.31) == (0.0, 0.0)
    assert wd.tick(1.33) == (0.0, 0.0)  # stop_repeats
    assert wd.tick(1.35) is None
    assert wd.timeouts == 1
    assert wd.command(0.05, 0.0, 2.0) == (0.05, 0.0)  # a new command re-arms
    assert wd.tick(2.2) is None
    assert wd.tick(2.4) == (0.0, 0.0)
    assert wd.timeouts == 2
    assert wd.shutdown() == (0.0, 0.0)


def test_a_stale_stop_after_a_stop_is_not_a_timeout():
    wd = CmdWatchdog()
    wd.command(0.0, 0.0, 0.0)
    assert wd.tick(1.0) == (0.0, 0.0)
    assert wd.timeouts == 0


@given(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True, allow_infinity=True))
def test_every_relayed_command_is_finite_and_within_limits(v, w):
    lim = MODEL_LIMITS["burger"]
    wd = CmdWatchdog(WatchdogConfig(limits=lim))
    out_v, out_w = wd.command(v, w, 0.0)
    assert abs(out_v) <= lim.max_linear_mps and abs(out_w) <= lim.max_angular_radps
    if math.isfinite(v) and math.isfinite(w):
        assert out_v == max(-lim.max_linear_mps, min(lim.max_linear_mps, v))
        assert out_w == max(-lim.max_angular_radps, min(lim.max_angular_radps, w))
    else:
        assert (out_v, out_w) == (0.0, 0.0) and wd.rejected == 1


def test_status_levels_and_counts():
    wd = CmdWatchdog(WatchdogConfig(timeout_s=0.3))
    level, msg, values = wd.status(0.0)
    assert level == Level.STALE and "no command" in msg and values["last_command_age_s"] == "none"
    wd.command(0.1, 0.0, 1.0)
    assert wd.status(1.1)[0] == Level.OK
    wd.command(1.0, 0.0, 1.2)  # clamped
    level, _, values = wd.status(1.25)
    assert level == Level.WARN and values["clamped"] == "1" and values["commands"] == "2"
    assert values["last_command_age_s"] == "0.050"
    assert wd.status(1.3)[0] == Level.OK  # WARN covers one report period
    level, msg, _ = wd.status(2.0)
    assert level == Level.STALE and "robot stopped" in msg


@pytest.mark.parametrize("kw, field", [({"timeout_s": 0.0}, "timeout_s"), ({"timeout_s": float("nan")}, "timeout_s"),
                                       ({"stop_repeats": 0}, "stop_repeats")])  # fmt: skip
def test_config_errors_name_the_field(kw, field):
    with pytest.raises(ValueError, match=field):
        WatchdogConfig(**kw)
    with pytest.raises(ValueError, match="max_linear_mps"):
        Limits(-1.0, 1.0)
