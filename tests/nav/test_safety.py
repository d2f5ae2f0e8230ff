"""Safety filter: limits (hypothesis), stale inputs, proximity stop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mesa_deploy.errors import ConfigError
from mesa_deploy.nav.safety import SafetyConfig, SafetyFilter
from mesa_deploy.nav.scan import ScanData

NOW = 10_000_000_000


def ring_scan(ranges, stamp_ns=NOW) -> ScanData:
    r = np.asarray(ranges, dtype=np.float32)
    return ScanData(
        angle_min_rad=-math.pi,
        angle_increment_rad=2 * math.pi / len(r),
        range_min_m=0.06,
        range_max_m=5.6,
        ranges=r,
        stamp_ns=stamp_ns,
    )


CLEAR = ring_scan(np.full(360, 2.0))


def obstacle_at(bearing_rad: float, dist_m: float) -> ScanData:
    r = np.full(360, np.inf)
    a = -math.pi + 2 * math.pi * np.arange(360) / 360
    # sensor sits 0.032 m behind the centre: put the return at dist_m from the centre
    cfg = SafetyConfig()
    px, py = dist_m * math.cos(bearing_rad), dist_m * math.sin(bearing_rad)
    sx = px - cfg.sensor_offset_xy_yaw[0]
    i = int(np.argmin(np.abs(np.angle(np.exp(1j * (a - math.atan2(py, sx)))))))
    r[i] = math.hypot(sx, py)
    return ring_scan(r)


def test_clear_commands_pass_and_limits_clamp():
    f = SafetyFilter()
    assert f.filter(0.1, 0.5, CLEAR, NOW, NOW) == (0.1, 0.5, "ok")
    assert f.filter(1.0, -9.0, CLEAR, NOW, NOW) == (0.22, -2.84, "clamped")
    assert f.filter(-1.0, 9.0, CLEAR, NOW, NOW) == (-0.22, 2.84, "clamped")


def test_stale_or_missing_inputs_stop():
    f = SafetyFilter()
    assert f.filter(0.1, 0.1, CLEAR, NOW, NOW - 600_000_000) == (0.0, 0.0, "stale_input")
    assert f.filter(0.1, 0.1, CLEAR, NOW, NOW + 600_000_000) == (0.0, 0.0, "stale_input")
    assert f.filter(0.1, 0.1, CLEAR, NOW, NOW - 400_000_000)[2] == "ok"
    assert f.filter(0.1, 0.1, None, NOW, NOW) == (0.0, 0.0, "no_scan")
    old = ring_scan(np.full(360, 2.0), stamp_ns=NOW - 700_000_000)
    assert f.filter(0.1, 0.1, old, NOW, NOW) == (0.0, 0.0, "stale_scan")
    assert f.filter(float("nan"), 0.1, CLEAR, NOW, NOW) == (0.0, 0.0, "invalid_command")
    assert f.filter(0.1, float("inf"), CLEAR, NOW, NOW) == (0.0, 0.0, "invalid_command")


def points_scan(points_xy) -> ScanData:
    """A ring scan with returns at the given robot-frame points (the sensor sits 0.032 m behind the centre)."""
    r = np.full(720, np.inf)
    a = -math.pi + 2 * math.pi * np.arange(720) / 720
    off = SafetyConfig().sensor_offset_xy_yaw[0]
    for px, py in points_xy:
        sx = px - off
        i = int(np.argmin(np.abs(np.angle(np.exp(1j * (a - math.atan2(py, sx)))))))
        r[i] = min(r[i], math.hypot(sx, py))
    return ScanData(
        angle_min_rad=-math.pi,
        angle_increment_rad=2 * math.pi / 720,
        range_min_m=0.06,
        range_max_m=5.6,
        ranges=r.astype(np.float32),
        stamp_ns=NOW,
    )


def test_obstacle_on_the_arc_stops_forward_only():
    f = SafetyFilter()
    near_front = obstacle_at(0.0, 0.14)  # 1.5 cm beyond the footprint + margin (0.125 m), dead ahead
    assert f.filter(0.2, 0.3, near_front, NOW, NOW) == (0.0, 0.3, "obstacle")
    assert f.filter(-0.1, 0.3, near_front, NOW, NOW) == (-0.1, 0.3, "ok")  # backing away is fine
    assert f.filter(0.0, 1.0, near_front, NOW, NOW) == (0.0, 1.0, "ok")  # turning in place
    near_back = obstacle_at(math.pi, 0.14)
    assert f.filter(0.2, 0.0, near_back, NOW, NOW) == (0.2, 0.0, "ok")
    assert f.filter(-0.2, 0.0, near_back, NOW, NOW)[2] == "obstacle"
    far_front = obstacle_at(0.0, 1.0)  # beyond what 1 s at 0.2 m/s reaches
    assert f.filter(0.2, 0.0, far_front, NOW, NOW) == (0.2, 0.0, "ok")


def test_wall_beside_passes_but_anything_in_the_swept_footprint_stops():
    f = SafetyFilter()
    wall = [(x, 0.15) for x in np.arange(-0.5, 0.8, 0.01)]  # a wall 0.15 m to the left, along the heading
    scan = points_scan(wall)
    assert f.filter(0.22, 0.0, scan, NOW, NOW) == (0.22, 0.0, "ok")  # the footprint never reaches it
    assert f.filter(0.22, -0.5, scan, NOW, NOW)[2] == "ok"  # turning away from it
    v, _w, reason = f.filter(0.22, 1.5, scan, NOW, NOW)  # turning into it
    assert reason in ("obstacle", "slowed") and v < 0.22
    # the same wall plus a box on the arc: 0.14 m ahead stops, 0.20 m ahead slows to ≤ 0.075 m / 1 s
    box = [(0.14, 0.0), (0.14, 0.03), (0.14, -0.03)]
    v, _w, reason = f.filter(0.22, 0.0, points_scan(wall + box), NOW, NOW)
    assert reason == "obstacle" and v == 0.0
    box = [(0.20, 0.0), (0.2, 0.03), (0.2, -0.03)]
    v, _w, reason = f.filter(0.22, 0.0, points_scan(wall + box), NOW, NOW)
    assert reason == "slowed" and 0.0 < v <= 0.075 + 1e-9
    # the old ±90° half-plane rule would stop here: a return at 0.19 m, 80° off the heading, beside the arc
    assert f.filter(0.22, 0.0, obstacle_at(math.radians(80), 0.19), NOW, NOW) == (0.22, 0.0, "ok")


def test_approach_slows_to_keep_the_collision_time_before_collision_away():
    cfg = SafetyConfig()
    f = SafetyFilter(cfg)
    box = [(0.3, y) for y in np.arange(-0.1, 0.11, 0.01)]  # a box face 0.3 m ahead
    v, _w, reason = f.filter(0.22, 0.0, points_scan(box), NOW, NOW)
    assert reason == "slowed"
    free = 0.3 - (cfg.footprint_radius_m + cfg.stop_margin_m)  # 0.175 m, to one simulation step
    assert v == pytest.approx(
        free / cfg.time_before_collision_s, abs=0.22 * cfg.simulation_time_step_s + 1e-9
    )
    assert v <= free / cfg.time_before_collision_s + 1e-9  # never later than time_before_collision


def test_free_arc_follows_the_unicycle_arc():
    f = SafetyFilter()
    # driving a quarter circle of radius 0.5 m to the left (v = 0.5, w = 1): a point on that circle
    # 30 deg along it is reached; the same point is not reached when turning right
    p = np.array([[0.5 * math.sin(math.radians(60)), 0.5 * (1 - math.cos(math.radians(60)))]])
    assert f.free_arc_m(p, 0.5, 1.0) < 0.5 * math.radians(60)
    assert f.free_arc_m(p, 0.5, -1.0) == math.inf


def test_config_validation():
    with pytest.raises(ConfigError, match="min_linear_mps"):
        SafetyConfig(min_linear_mps=0.1)
    with pytest.raises(ConfigError, match="finite"):
        SafetyConfig(max_angular_radps=float("nan"))


floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=300, deadline=None)
@given(
    v=floats,
    w=floats,
    age_ns=st.integers(-2_000_000_000, 2_000_000_000),
    scan_age_ns=st.integers(-2_000_000_000, 2_000_000_000),
    ranges=st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=0, max_size=40),
    max_v=st.floats(0.0, 2.0),
    max_w=st.floats(0.0, 5.0),
)
def test_output_never_exceeds_limits(v, w, age_ns, scan_age_ns, ranges, max_v, max_w):
    cfg = SafetyConfig(max_linear_mps=max_v, min_linear_mps=-max_v / 2, max_angular_radps=max_w)
    f = SafetyFilter(cfg)
    scan = (
        None
        if not ranges
        else ScanData(
            angle_min_rad=-math.pi,
            angle_increment_rad=2 * math.pi / len(ranges),
            range_min_m=0.06,
            range_max_m=5.6,
            ranges=np.asarray(ranges, np.float32),
            stamp_ns=NOW - scan_age_ns,
        )
    )
    out_v, out_w, reason = f.filter(v, w, scan, NOW, NOW - age_ns)
    assert math.isfinite(out_v) and math.isfinite(out_w)
    assert cfg.min_linear_mps <= out_v <= cfg.max_linear_mps
    assert abs(out_w) <= cfg.max_angular_radps
    if reason in ("invalid_command", "stale_input", "no_scan", "stale_scan"):
        assert out_v == 0.0 and out_w == 0.0
