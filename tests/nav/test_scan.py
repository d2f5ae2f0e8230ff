"""ScanData guards and scan → points conversion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mesa_deploy.nav.raycast import raycast, synthetic_scan
from mesa_deploy.nav.scan import ScanData, classify_beams, scan_to_points
from mesa_deploy.se2 import compose


def scan(ranges, inc=math.pi / 2, amin=0.0) -> ScanData:
    return ScanData(
        angle_min_rad=amin,
        angle_increment_rad=inc,
        range_min_m=0.1,
        range_max_m=5.0,
        ranges=np.asarray(ranges, dtype=np.float32),
        stamp_ns=7,
    )


def test_points_in_map_frame_with_sensor_offset():
    s = scan([1.0, 2.0, 1.0, 3.0])  # beams at 0, 90, 180, 270 deg
    pts = scan_to_points(s, pose_xy_yaw=(1.0, 1.0, math.pi / 2), sensor_offset=(0.5, 0.0, 0.0))
    # sensor at (1, 1.5) facing +y; beam 0 → +y, beam 1 → -x, beam 2 → -y, beam 3 → +x
    assert np.allclose(pts.origin_xy, [1.0, 1.5])
    assert np.allclose(pts.points_xy, [[1.0, 2.5], [-1.0, 1.5], [1.0, 0.5], [4.0, 1.5]], atol=1e-6)
    assert pts.beam_index.tolist() == [0, 1, 2, 3]


def test_bad_beams_are_dropped_and_counted():
    s = scan([1.0, np.nan, np.inf, -1.0, 0.05, 6.0, 2.0, 0.1, -np.inf], inc=0.1)
    valid, st = classify_beams(s)
    assert valid.tolist() == [True, False, False, False, False, False, True, True, False]
    assert (st.n_valid, st.n_nan, st.n_no_return, st.n_negative, st.n_below_min) == (3, 1, 2, 1, 2)
    assert st.n_valid + st.n_nan + st.n_no_return + st.n_negative + st.n_below_min == st.n_beams
    pts = scan_to_points(s)
    assert pts.beam_index.tolist() == [0, 6, 7] and np.isfinite(pts.points_xy).all()


def test_wrong_beam_count_and_bad_header_reject_the_scan():
    pts = scan_to_points(scan([1.0, 1.0, 1.0]), expected_beams=360)
    assert len(pts.points_xy) == 0 and "beam count 3 != expected 360" in pts.stats.rejected
    bad = ScanData(
        angle_min_rad=float("nan"),
        angle_increment_rad=0.1,
        range_min_m=0.1,
        range_max_m=5.0,
        ranges=np.ones(3, np.float32),
    )
    pts = scan_to_points(bad)
    assert len(pts.points_xy) == 0 and "bad scan header" in pts.stats.rejected
    empty = scan_to_points(scan([]))
    assert empty.points_xy.shape == (0, 2)


def test_compose_inverse_roundtrip():
    from mesa_deploy.se2 import inverse

    p = np.array([1.0, -2.0, 2.5])
    assert np.allclose(compose(p, inverse(p)), 0.0, atol=1e-12)


def test_raycast_against_disc_and_wall(room):
    r = raycast(
        None,
        np.array([0.0, 0.0, 0.0]),
        np.array([0.0, math.pi / 2]),
        5.0,
        circles_xyr=np.array([[2.0, 0.0, 0.5]]),
    )
    assert r[0] == pytest.approx(1.5) and np.isinf(r[1])
    s = synthetic_scan(room, np.array([5.0, 2.0, 0.0]), n_beams=4, range_max_m=5.0)
    # room interior y in [0.1, 3.9]: beams at +90 deg and -90 deg hit at 1.9 m (± march step)
    assert s.ranges[1] == pytest.approx(1.9, abs=0.02) and s.ranges[3] == pytest.approx(1.9, abs=0.02)


# ------------------------------------------------------------------ every TurtleBot3 LiDAR's header
# Headers as the drivers write them (float32 on the wire: each goes through the CDR codec).
def _wire(amin, amax, inc, rmin, rmax, ranges):
    from mesa_deploy.bus import messages as M
    from mesa_deploy.nodes.convert import scan_data

    m = M.LaserScan(
        stamp_ns=1,
        frame_id="base_scan",
        angle_min_rad=amin,
        angle_max_rad=amax,
        angle_increment_rad=inc,
        range_min_m=rmin,
        range_max_m=rmax,
        ranges_m=np.asarray(ranges, np.float32),
    )
    return scan_data(M.decode(M.LaserScan, M.encode(m)))


def lds01(n=360):
    """hls_lfcd_lds_driver: inc 2π/360, angle_min 0, angle_max 2π − inc, 360 ranges, 0.12–3.5 m."""
    inc = 2.0 * math.pi / 360.0
    return _wire(0.0, 2.0 * math.pi - inc, inc, 0.12, 3.5, np.full(n, 1.0))


def lds02(speed_deg_s: float, first_deg: float, last_deg: float):
    """ld08_driver (LiPkg::ToLaserscan): ANGLE_TO_RADIAN(a) = a·3141.59/180000, inc from the motor
    speed (mSpeed / 2300 degrees), count ceil((max − min) / inc) in float32, NaN-filled, 0–100 m."""
    f = np.float32
    a2r = lambda a: f(f(a) * f(3141.59) / f(180000))
    amin, amax, inc = a2r(first_deg), a2r(last_deg), a2r(f(speed_deg_s) / f(2300))
    n = math.ceil(f((amax - amin) / inc))
    r = np.full(n, np.nan)
    r[::2] = 1.5
    r[1::7] = 0.0  # points the driver's filter zeroed
    return _wire(float(amin), float(amax), float(inc), 0.0, 100.0, r)


def lds03(count: int):
    """coin_d4_driver (grab_synchronized_data): inc 2π/count, angle_min 0, angle_max 2π, 0.10–100 m,
    and count − 1 points (its loop runs i = count−1 … 1)."""
    return _wire(0.0, 2.0 * math.pi, 2.0 * math.pi / count, 0.10, 100.0, np.full(count - 1, 2.0))


def hokuyo():
    from mesa_deploy.physics.lidar import HOKUYO

    inc = HOKUYO.angle_increment_rad
    return _wire(
        HOKUYO.angle_min_rad,
        HOKUYO.angle_min_rad + (HOKUYO.beams - 1) * inc,
        inc,
        HOKUYO.range_min_m,
        HOKUYO.range_max_m,
        np.full(HOKUYO.beams, 2.0),
    )


@pytest.mark.parametrize(
    "make",
    [lds01, lambda: lds02(2160.0, 0.42, 359.61), lambda: lds03(460), hokuyo],
    ids=["LDS-01", "LDS-02", "LDS-03", "hokuyo"],
)
def test_each_tb3_driver_header_is_accepted(make):
    s = make()
    _, st = classify_beams(s)
    assert st.rejected == "" and st.n_valid > 0


def test_lds02_every_motor_speed_and_first_angle_is_accepted():
    """ld08's ceil count: the former round(k) + 1 rule rejected the scans whose k has a fraction < 0.5."""
    from mesa_deploy.nav.scan import implied_beams

    rng = np.random.default_rng(0)
    old_rule_rejects = 0
    for _ in range(400):
        s = lds02(rng.uniform(1800.0, 2500.0), rng.uniform(0.0, 1.5), rng.uniform(358.0, 359.99))
        assert classify_beams(s)[1].rejected == ""
        old_rule_rejects += len(s.ranges) != implied_beams(s)
    assert old_rule_rejects > 100  # the case this rule exists for is really exercised


def test_lds02_zero_ranges_are_not_returns():
    s = lds02(2160.0, 0.42, 359.61)
    valid, st = classify_beams(s)
    r = np.asarray(s.ranges)
    assert not valid[r == 0.0].any() and st.n_below_min == int((r == 0.0).sum())
    assert st.n_nan == int(np.isnan(r).sum()) and st.n_valid == int((r == 1.5).sum())


@pytest.mark.parametrize("count", [300, 359, 360, 450, 512])
def test_lds03_count_minus_one_over_a_full_turn(count):
    assert classify_beams(lds03(count))[1].rejected == ""


@pytest.mark.parametrize(
    "n,ok",
    [
        (360, True),
        (359, True),
        (358, True),
        (361, True),
        (357, False),
        (362, False),
        (180, False),
        (720, False),
    ],
)
def test_counts_more_than_a_beam_off_the_header_are_rejected(n, ok):
    inc = 2.0 * math.pi / 360.0
    s = _wire(0.0, 2.0 * math.pi - inc, inc, 0.12, 3.5, np.full(n, 1.0))  # LDS-01 header, k = 359
    assert (classify_beams(s)[1].rejected == "") is ok


def test_rejection_reason_is_logged_once_and_counted_always(caplog):
    import logging

    from mesa_deploy.nav.scan import ScanGuard

    g = ScanGuard()
    inc = 2.0 * math.pi / 360.0
    bad = _wire(0.0, 2.0 * math.pi - inc, inc, 0.12, 3.5, np.full(180, 1.0))
    with caplog.at_level(logging.WARNING, logger="mesa_deploy.nav.scan"):
        for _ in range(50):
            assert g.check(bad) == "rejected"
        assert g.check(lds01()) == ""
    warnings = [r for r in caplog.records if "scan rejected" in r.getMessage()]
    assert len(warnings) == 1 and "beam count 180" in warnings[0].getMessage()
    assert g.counts["rejected"] == 50 and g.counts["accepted"] == 1
