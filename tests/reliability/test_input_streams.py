"""Bad sensor streams: NaN/inf/negative ranges, wrong beam count, stamps going backwards,
odometry jumps — handled in the pure layers (nav/scan.py, nodes/convert.py, nav/safety.py).

Rules under test (docs: nav/scan.py and nodes/convert.py module/class docstrings):

* a NaN, ±inf, negative, below-``range_min`` or above-``range_max`` range is never used as a return;
* a scan whose beam count is more than a beam outside what the header implies (nav/scan.py, or
  whose header is not finite) is rejected whole, and the safety filter then stops (``bad_scan``);
* :class:`ScanGuard` / :class:`OdomGuard` drop and count samples stamped before the last accepted one;
* :class:`OdomGuard` absorbs an odometry jump above its plausibility bound, so a particle filter fed
  its output is not dragged along by a 5 m teleport of the odometry.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mesa_deploy.bus import messages as M
from mesa_deploy.nav.amcl import AmclConfig, ParticleFilter
from mesa_deploy.nav.map_file import load_map
from mesa_deploy.nav.odom_guard import OdomGuard, OdomGuardConfig
from mesa_deploy.nav.raycast import synthetic_scan
from mesa_deploy.nav.safety import SafetyFilter
from mesa_deploy.nav.scan import ScanData, ScanGuard, classify_beams, implied_beams, scan_to_points
from mesa_deploy.nodes.convert import scan_data
from mesa_deploy.nodes.localization import Localizer

INC = 2 * math.pi / 360
NOW = 10_000_000_000


def ring(ranges, stamp_ns=NOW, angle_max=None, amin=-math.pi, inc=INC) -> ScanData:
    r = np.asarray(ranges, np.float32)
    amax = amin + (len(r) - 1) * inc if angle_max is None else angle_max
    return ScanData(amin, inc, 0.12, 3.5, r, stamp_ns, amax)


# ------------------------------------------------------------------ ranges
@settings(max_examples=400, deadline=None, derandomize=True)
@given(
    st.lists(
        st.one_of(
            st.floats(width=32),
            st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 0.0, 0.05, 3.5, 3.6, 1e30]),
        ),
        min_size=1,
        max_size=50,
    )
)
def test_bad_ranges_are_never_returns_and_every_beam_is_counted(ranges):
    s = ring(ranges)
    valid, st_ = classify_beams(s)
    r = np.asarray(s.ranges, np.float64)
    assert not st_.rejected
    with np.errstate(invalid="ignore"):
        assert np.array_equal(valid, np.isfinite(r) & (r >= 0.12) & (r <= 3.5))
    assert st_.n_valid + st_.n_nan + st_.n_no_return + st_.n_negative + st_.n_below_min == len(r)
    pts = scan_to_points(s, (1.0, 2.0, 0.3), (-0.032, 0.0, 0.0))
    assert np.isfinite(pts.points_xy).all() and len(pts.points_xy) == st_.n_valid


def test_nan_inf_and_negative_beams_do_not_stop_the_robot_but_a_real_return_does():
    """Bad beams mean "nothing seen there" (as ROS's inf): a scan of only bad beams is an empty scan."""
    f = SafetyFilter()
    junk = ring(np.tile(np.array([np.nan, np.inf, -np.inf, -1.0, 0.0, 99.0], np.float32), 60))
    assert f.filter(0.2, 0.0, junk, NOW, NOW) == (0.2, 0.0, "ok")
    r = np.asarray(junk.ranges).copy()
    r[180] = 0.15  # a genuine return 0.15 m straight ahead (beam 180 is at angle 0)
    assert f.filter(0.2, 0.5, ring(r), NOW, NOW) == (0.0, 0.5, "obstacle")


# ------------------------------------------------------------------ beam count and header
@pytest.mark.parametrize("n,amax,ok", [
    (360, -math.pi + 359 * INC, True),      # sensor_msgs/LaserScan: last beam at angle_max
    (358, -math.pi + 359 * INC, True),      # one beam within the drivers' conventions (nav/scan.py)
    (357, -math.pi + 359 * INC, False),     # more than a beam short
    (362, -math.pi + 359 * INC, False),     # more than a beam too many
    (180, -math.pi + 359 * INC, False),     # half a scan
    (360, -math.pi + 359.3 * INC, True),    # angle_max a little off the last beam: rounding
    (360, math.pi, True),                   # full turn [-π, π] for 2π/inc beams (some drivers)
    (361, math.pi, True),                   # ... or with the repeated beam
    (359, math.pi, True),                   # coin_d4_driver (LDS-03): count − 1 beams over a full turn
    (358, math.pi, False),
    (360, float("nan"), False),             # broken header
    (360, None, True),                      # angle_max unknown: no check
])  # fmt: skip
def test_wrong_beam_count_rejects_the_scan_and_stops_the_robot(n, amax, ok):
    s = ScanData(-math.pi, INC, 0.12, 3.5, np.full(n, 2.0, np.float32), NOW, amax)
    _, stats = classify_beams(s)
    assert (stats.rejected == "") is ok, stats.rejected
    v, w, reason = SafetyFilter().filter(0.2, 0.3, s, NOW, NOW)
    assert (v, w, reason) == ((0.2, 0.3, "ok") if ok else (0.0, 0.0, "bad_scan"))
    if not ok and amax is not None and math.isfinite(amax):
        assert f"beam count {n} != 36" in stats.rejected  # 360, or 361 for the full turn


@pytest.mark.parametrize(
    "field,value",
    [
        ("angle_min_rad", math.nan),
        ("angle_increment_rad", math.inf),
        ("angle_increment_rad", 0.0),
        ("range_max_m", -1.0),
        ("range_max_m", math.nan),
        ("range_min_m", math.nan),
    ],
)
def test_broken_scan_header_rejects_the_scan(field, value):
    import dataclasses

    s = dataclasses.replace(ring(np.full(360, 2.0)), **{field: value})
    _, stats = classify_beams(s)
    assert "bad scan header" in stats.rejected or "implied" in stats.rejected
    assert SafetyFilter().filter(0.2, 0.0, s, NOW, NOW) == (0.0, 0.0, "bad_scan")


def test_bus_scans_carry_angle_max_so_the_count_is_checked():
    good = M.LaserScan(
        stamp_ns=NOW,
        angle_min_rad=0.0,
        angle_max_rad=359 * INC,
        angle_increment_rad=INC,
        range_min_m=0.12,
        range_max_m=3.5,
        ranges_m=np.full(360, 1.0, np.float32),
    )
    wire = M.decode(M.LaserScan, M.encode(good))  # float32 on the wire: the rounding must survive it
    assert implied_beams(scan_data(wire)) == 360 and not classify_beams(scan_data(wire))[1].rejected
    short = M.decode(
        M.LaserScan, M.encode(M.LaserScan(**{**good.__dict__, "ranges_m": np.ones(300, np.float32)}))
    )
    assert "beam count 300 != 360" in classify_beams(scan_data(short))[1].rejected


# ------------------------------------------------------------------ stamps
def test_scan_guard_drops_and_counts_backwards_stamps_and_rejected_scans():
    g = ScanGuard()
    assert g.check(ring(np.full(360, 2.0), stamp_ns=100)) == ""
    assert g.check(ring(np.full(360, 2.0), stamp_ns=100)) == ""  # equal stamp: a lockstep retry
    assert g.check(ring(np.full(360, 2.0), stamp_ns=99)) == "stamp_backwards"
    assert g.check(ring(np.full(300, 2.0), stamp_ns=200, angle_max=-math.pi + 359 * INC)) == "rejected"
    assert g.last_reason.startswith("beam count 300")
    s = np.full(360, 2.0)
    s[:3] = [np.nan, -1.0, np.inf]
    assert g.check(ring(s, stamp_ns=150)) == ""  # rejected scans do not advance the stamp
    assert g.counts == {
        "accepted": 3,
        "rejected": 1,
        "stamp_backwards": 1,
        "beams_nan": 1,
        "beams_negative": 1,
        "beams_below_min": 0,
        "beams_no_return": 1,
    }
    g.reset()
    assert g.check(ring(np.full(360, 2.0), stamp_ns=1)) == ""  # after a reset (new episode) time may restart


def test_clock_going_backwards_stops_the_robot():
    f = SafetyFilter()
    scan = ring(np.full(360, 2.0), stamp_ns=NOW)
    # the clock jumped back 1 s: the inputs now look 1 s in the future → stale → stop
    assert f.filter(0.2, 0.0, scan, NOW - 1_000_000_000, NOW) == (0.0, 0.0, "stale_input")
    assert f.filter(0.2, 0.0, scan, NOW - 1_000_000_000, NOW - 1_000_000_000) == (0.0, 0.0, "stale_scan")


# ------------------------------------------------------------------ odometry
def test_odom_guard_passes_plausible_motion_unchanged():
    g = OdomGuard()
    for k in range(50):  # 0.22 m/s and 1 rad/s at 10 Hz
        raw = np.array([0.022 * k, 0.0, math.remainder(0.1 * k, 2 * math.pi)])
        assert np.allclose(g.check(k * 100_000_000, raw), raw)
    assert g.counts == {"accepted": 50, "jumps": 0, "stamp_backwards": 0, "nonfinite": 0}


def test_odom_guard_absorbs_a_5_m_teleport_and_keeps_later_increments():
    g = OdomGuard()
    outs = []
    for k in range(20):
        x = 0.02 * k + (5.0 if k >= 10 else 0.0)  # the odometry jumps 5 m forward at step 10
        yaw = 0.5 if k >= 10 else 0.0  # ... and turns 0.5 rad
        outs.append(g.check(k * 100_000_000, np.array([x, 1.0, yaw])))
    outs = np.array(outs)
    assert g.counts["jumps"] == 1 and g.counts["accepted"] == 20
    assert np.allclose(outs[10], outs[9])  # the jump step is zero motion
    steps = np.linalg.norm(np.diff(outs[:, :2], axis=0), axis=1)
    assert np.allclose(np.delete(steps, 9), 0.02)  # every other step keeps its 2 cm
    # after the jump the raw frame is turned by 0.5 rad: the guard's output keeps the old heading
    assert np.allclose(outs[11:, 2], 0.0, atol=1e-12)
    assert np.allclose(g.offset_xy_yaw[2], -0.5)


def test_odom_guard_drops_backwards_and_non_finite_samples():
    g = OdomGuard()
    assert g.check(1_000, np.zeros(3)) is not None
    assert g.check(999, np.zeros(3)) is None
    assert g.check(2_000, np.array([np.nan, 0.0, 0.0])) is None
    assert g.check(2_000, np.array([0.0, np.inf, 0.0])) is None
    assert g.check(3_000, np.zeros(3)) is not None
    assert g.counts == {"accepted": 2, "jumps": 0, "stamp_backwards": 1, "nonfinite": 2}
    rec = M.Odometry(stamp_ns=4_000, pose=M.Pose.from_xy_yaw(0.0, 0.0, 0.0))
    assert g.check_record(rec).stamp_ns == 4_000


def test_odom_guard_bound_scales_with_the_time_step():
    cfg = OdomGuardConfig()
    g = OdomGuard(cfg)
    g.check(0, np.zeros(3))
    # after a 10 s gap (odometry paused), 4 m is plausible: 0.5 m/s · 10 s + 5 cm
    assert np.allclose(g.check(10_000_000_000, np.array([4.0, 0.0, 0.0])), [4.0, 0.0, 0.0])
    assert g.counts["jumps"] == 0


ROOT = Path(__file__).resolve().parents[2]


def _run_localizer(guard: OdomGuard | None) -> list[float]:
    """Localizer on the office map, driving 0.5 m/s in 0.1 s steps, the odometry jumping 5 m at step 8.
    ``guard``: an OdomGuard applied to the records before the node (the node's own built-in guard sees
    no jump then), or None: the node's built-in guard is bypassed too (raw odometry into the filter).
    Returns the position error [m] of amcl_pose at every step."""
    grid = load_map(ROOT / "maps" / "office.yaml")
    loc = Localizer(ParticleFilter(grid, AmclConfig(min_particles=300, max_particles=600), seed=3))
    start = _free_start(grid)
    loc.set_pose(start, np.diag([0.05**2, 0.05**2, 0.03**2]))
    if guard is None:
        loc.odom_guard.check = lambda stamp_ns, xy_yaw: np.asarray(
            xy_yaw, dtype=np.float64
        )  # no guard at all
    errs = []
    for k in range(16):
        truth = start + np.array([0.05 * k, 0.0, 0.0])
        raw = truth - start + (np.array([5.0, 0.0, 0.0]) if k >= 8 else 0.0)  # odometry frame starts at 0
        stamp = 1_000_000_000 + k * 100_000_000
        odom = M.Odometry(stamp_ns=stamp, pose=M.Pose.from_xy_yaw(*raw))
        if guard is not None:
            odom = guard.check_record(odom)
        s = synthetic_scan(grid, truth, sensor_offset=(-0.032, 0.0, 0.0), stamp_ns=stamp)
        scan = M.LaserScan(
            stamp_ns=stamp,
            angle_min_rad=s.angle_min_rad,
            angle_increment_rad=s.angle_increment_rad,
            angle_max_rad=s.angle_min_rad + (len(s.ranges) - 1) * s.angle_increment_rad,
            range_min_m=s.range_min_m,
            range_max_m=s.range_max_m,
            ranges_m=s.ranges,
        )
        out = dict(loc.step(scan, odom))
        p = out["amcl_pose"].pose.position_m
        errs.append(math.hypot(p.x - truth[0], p.y - truth[1]))
    return errs


def _free_start(grid) -> np.ndarray:
    """A pose with 1 m of free space ahead and 0.6 m around it, found by ray casting (deterministic)."""
    from mesa_deploy.nav.raycast import raycast

    ang = np.arange(16) * (2 * np.pi / 16)
    h, w = grid.data.shape
    for r in range(h // 4, 3 * h // 4, 2):
        for c in range(w // 4, 3 * w // 4, 2):
            x = grid.origin_xy_yaw[0] + (c + 0.5) * grid.resolution_m
            y = grid.origin_xy_yaw[1] + (r + 0.5) * grid.resolution_m
            d = raycast(grid, np.array([x, y, 0.0]), ang, 3.5)
            if grid.data[r, c] == 0 and d.min() > 0.6 and d[0] > 1.5:
                return np.array([x, y, 0.0])
    raise AssertionError("no free start found")


def test_odometry_teleport_does_not_corrupt_the_particle_filter():
    with_guard = _run_localizer(OdomGuard())
    without = _run_localizer(None)
    assert max(with_guard) < 0.3, with_guard
    assert min(without[8:]) > 2.0, (
        without
    )  # the test can fail: unguarded, the estimate follows the jump (7 m)
