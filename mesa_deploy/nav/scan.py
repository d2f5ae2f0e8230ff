"""LaserScan-like input and its conversion to points, with guards that drop and count bad beams.

A :class:`ScanData` mirrors ``sensor_msgs/msg/LaserScan``: beam ``i`` points at
``angle_min_rad + i · angle_increment_rad`` in the sensor frame (``base_scan``, x forward, y left),
``ranges[i]`` is the distance [m] along it; ``inf`` (or > ``range_max_m``) means no return.

Guards (never raise on data, only count): NaN, negative, below ``range_min`` (REP 117's ``-inf``
included), and a range of exactly 0 (the "no measurement" value of drivers whose ``range_min`` is 0,
ld08_driver) → invalid beam; ``inf`` or above ``range_max`` → no return. Neither kind is used as a
return anywhere (the proximity stop, detection and the laser model see only valid returns), i.e. a bad
beam is treated like ROS treats ``inf``/``> range_max``: nothing seen along it. A scan is rejected as
a whole (``rejected`` says why, nothing of it is used) when its header is not finite (``angle_min``,
``angle_increment``, ``range_max`` ≤ 0, or ``angle_increment`` = 0 with more than one beam), when its
beam count differs from ``expected_beams``, or — if ``angle_max_rad`` is known — when the count is
not one the header allows (:func:`beam_count_bounds`).

Beam count vs header. With ``k = (angle_max - angle_min) / angle_increment`` the TurtleBot3 drivers
write (checked in their sources):

=========================  ==============================================================  ==========
LiDAR (driver)             header                                                          count
=========================  ==============================================================  ==========
LDS-01 (hls_lfcd_lds_      angle_min 0, angle_max 2π − inc, inc 2π/360, range 0.12–3.5 m   360 = k + 1
driver)
LDS-02 (ld08_driver)       angle_min / angle_max = first / last point's angle, inc from    ceil(k)
                           the motor speed, range 0–100 m, missing beams NaN, filtered 0
LDS-03 (coin_d4_driver)    angle_min 0, angle_max 2π, inc 2π / count, range 0.10–100 m     count − 1 = k − 1
sim ``hokuyo`` / ``lds01``  angle_max = last beam (physics/lidar.py)                        k + 1
=========================  ==============================================================  ==========

sensor_msgs/LaserScan puts the last beam at ``angle_max`` (k + 1); a full turn written as
``angle_max = angle_min + 2π`` has k beams. A scan is accepted when its count is within one beam of
that range, ``k - 1 ≤ n ≤ k + 2`` (plus 0.01 beam for the float32 header), which covers every driver
above; a count outside it (half a scan, a header of another sensor) is inconsistent and rejected. Beam
``i`` is always at ``angle_min + i · angle_increment``, the only angle every driver gets right.
:class:`ScanGuard` adds the per-stream rule: a stamp older than the last accepted one is dropped, and
counts every outcome for the node's diagnostics; it logs the reason of the first rejection of each
kind once (the counts carry the rest).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from ..se2 import compose

log = logging.getLogger(__name__)

#: slack of the beam-count rule for a float32 header [beams] (see module doc)
COUNT_EPS_BEAMS = 0.01


@dataclass(frozen=True)
class ScanData:
    """One LiDAR sweep (see module doc). ``ranges``: (n,) float32 [m]; ``stamp_ns``: acquisition time [ns]."""

    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    ranges: np.ndarray
    stamp_ns: int = 0
    angle_max_rad: float | None = None  # last beam's angle [rad]; None: not known (no beam-count check)

    def angles(self) -> np.ndarray:
        """(n,) beam angles [rad] in the sensor frame."""
        return self.angle_min_rad + self.angle_increment_rad * np.arange(len(self.ranges))


@dataclass(frozen=True)
class ScanStats:
    """Beam accounting for one scan (every beam lands in exactly one of the counters)."""

    n_beams: int = 0
    n_valid: int = 0  # returns inside [range_min, range_max]
    n_no_return: int = 0  # inf or > range_max
    n_nan: int = 0
    n_negative: int = 0  # finite r < 0
    n_below_min: int = 0  # -inf or 0 ≤ r < range_min
    rejected: str = ""  # non-empty when the whole scan was rejected


@dataclass(frozen=True)
class ScanPoints:
    """Valid returns of a scan in a target frame.

    Attributes:
        points_xy: (M, 2) float64 endpoints [m] in the target frame (map frame when given the map pose).
        beam_index: (M,) int64 index of each point's beam in ``scan.ranges`` (increasing).
        range_m: (M,) float64 measured ranges [m].
        origin_xy: (2,) sensor position in the target frame [m].
        stats: beam accounting.
    """

    points_xy: np.ndarray
    beam_index: np.ndarray
    range_m: np.ndarray
    origin_xy: np.ndarray
    stats: ScanStats = field(default_factory=ScanStats)


def classify_beams(scan: ScanData, expected_beams: int | None = None) -> tuple[np.ndarray, ScanStats]:
    """(n,) bool mask of valid returns and the beam accounting (see module doc)."""
    r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
    n = len(r)
    if expected_beams is not None and n != expected_beams:
        return np.zeros(n, bool), ScanStats(
            n_beams=n, rejected=f"beam count {n} != expected {expected_beams}"
        )
    if not (
        math.isfinite(scan.angle_min_rad)
        and math.isfinite(scan.angle_increment_rad)
        and math.isfinite(scan.range_max_m)
        and scan.range_max_m > 0
        and not math.isnan(scan.range_min_m)
        and (n <= 1 or scan.angle_increment_rad != 0.0)
    ):
        return np.zeros(n, bool), ScanStats(
            n_beams=n,
            rejected=f"bad scan header angle_min={scan.angle_min_rad} "
            f"angle_increment={scan.angle_increment_rad} range_min={scan.range_min_m} range_max={scan.range_max_m}",
        )
    bounds = beam_count_bounds(scan)
    if bounds is not None and not bounds[0] <= n <= bounds[1]:
        return np.zeros(n, bool), ScanStats(
            n_beams=n,
            rejected=f"beam count {n} != {implied_beams(scan)} implied by angle_min={scan.angle_min_rad} "
            f"angle_max={scan.angle_max_rad} angle_increment={scan.angle_increment_rad} "
            f"(accepted: {bounds[0]}..{bounds[1]} beams)",
        )
    nan = np.isnan(r)
    with np.errstate(invalid="ignore"):
        neg = ~nan & (r < 0) & np.isfinite(r)
        # includes -inf (REP 117: closer than range_min) and 0 (ld08_driver's filtered point, range_min 0)
        below = ~nan & ~neg & ((r < scan.range_min_m) | (r == 0.0))
        no_ret = ~nan & (r > scan.range_max_m)  # includes +inf
    valid = ~(nan | neg | below | no_ret)
    stats = ScanStats(
        n_beams=n,
        n_valid=int(valid.sum()),
        n_no_return=int(no_ret.sum()),
        n_nan=int(nan.sum()),
        n_negative=int(neg.sum()),
        n_below_min=int(below.sum()),
    )
    return valid, stats


def implied_beams(scan: ScanData) -> int | None:
    """Beam count the header implies, ``round((angle_max - angle_min) / angle_increment) + 1``.

    None when ``angle_max_rad`` is unknown (no check); -1, which matches no scan, when the header cannot
    imply a count (non-finite values, zero increment, more than 1e6 beams)."""
    if scan.angle_max_rad is None:
        return None
    amax, amin, inc = float(scan.angle_max_rad), float(scan.angle_min_rad), float(scan.angle_increment_rad)
    if not (math.isfinite(amax) and math.isfinite(amin) and math.isfinite(inc)) or inc == 0.0:
        return -1  # never matches: the header is broken
    k = (amax - amin) / inc
    if not math.isfinite(k) or abs(k) > 1e6:
        return -1
    return round(k) + 1


def beam_count_bounds(scan: ScanData) -> tuple[int, int] | None:
    """``(lo, hi)``: the beam counts the header allows, ``k - 1 ≤ n ≤ k + 2`` for ``k = (angle_max -
    angle_min) / angle_increment`` (module doc: every TurtleBot3 driver's convention, within one beam).

    None when ``angle_max_rad`` is unknown (no check); ``(1, 0)``, which no count meets, when the header
    cannot imply a count (non-finite, zero increment, a span against the increment's sign, > 1e6 beams)."""
    if scan.angle_max_rad is None:
        return None
    amax, amin, inc = float(scan.angle_max_rad), float(scan.angle_min_rad), float(scan.angle_increment_rad)
    if not (math.isfinite(amax) and math.isfinite(amin) and math.isfinite(inc)) or inc == 0.0:
        return (1, 0)
    k = (amax - amin) / inc
    if not math.isfinite(k) or k < -COUNT_EPS_BEAMS or k > 1e6:
        return (1, 0)
    return max(math.ceil(k - 1 - COUNT_EPS_BEAMS), 0), math.floor(k + 2 + COUNT_EPS_BEAMS)


def scan_to_points(
    scan: ScanData,
    pose_xy_yaw: np.ndarray = (0.0, 0.0, 0.0),
    sensor_offset: np.ndarray = (0.0, 0.0, 0.0),
    expected_beams: int | None = None,
) -> ScanPoints:
    """Valid scan returns → (M, 2) points in the frame in which ``pose_xy_yaw`` is the robot pose.

    Args:
        scan: the sweep.
        pose_xy_yaw: (3,) robot (``base_footprint``) pose in the target frame (x, y [m], yaw [rad]).
        sensor_offset: (3,) ``base_scan`` pose in the robot frame.
        expected_beams: reject scans with another beam count (None: accept any).
    """
    valid, stats = classify_beams(scan, expected_beams)
    sensor = compose(np.asarray(pose_xy_yaw, dtype=np.float64), np.asarray(sensor_offset, dtype=np.float64))
    idx = np.flatnonzero(valid)
    r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)[idx]
    a = sensor[2] + scan.angle_min_rad + scan.angle_increment_rad * idx
    pts = np.stack([sensor[0] + r * np.cos(a), sensor[1] + r * np.sin(a)], axis=1)
    return ScanPoints(points_xy=pts, beam_index=idx, range_m=r, origin_xy=sensor[:2].copy(), stats=stats)


class ScanGuard:
    """Per-stream scan gate for a node: :func:`classify_beams` plus the stamp rule, with counters.

    :meth:`check` returns ``""`` for a scan to use, else the reason it is dropped: ``"rejected"`` (bad
    header or beam count, see :func:`classify_beams`) or ``"stamp_backwards"`` (older than the last
    accepted scan; an *equal* stamp passes, because lockstep retries re-send a step and the node's
    answer cache replays it). :attr:`counts` accumulates ``accepted``, ``rejected``,
    ``stamp_backwards`` and the beam counters (``beams_nan``, ``beams_negative``, ``beams_below_min``,
    ``beams_no_return``) for the node's diagnostics; :attr:`last_reason` keeps the last rejection text.
    """

    COUNTERS = ("accepted", "rejected", "stamp_backwards", "beams_nan", "beams_negative", "beams_below_min",
                "beams_no_return")  # fmt: skip

    def __init__(self, expected_beams: int | None = None) -> None:
        self.expected_beams = expected_beams
        self.last_stamp_ns: int | None = None
        self.counts: dict[str, int] = dict.fromkeys(self.COUNTERS, 0)
        self.last_reason = ""
        self._logged: set[str] = set()

    def reset(self) -> None:
        """Forget the last stamp (a new episode, or the clock was reset on purpose)."""
        self.last_stamp_ns = None

    def check(self, scan: ScanData) -> str:
        stamp = int(scan.stamp_ns)
        if self.last_stamp_ns is not None and stamp < self.last_stamp_ns:
            self.counts["stamp_backwards"] += 1
            self.last_reason = f"scan stamp {stamp} ns is before the last accepted {self.last_stamp_ns} ns"
            return "stamp_backwards"
        _, st = classify_beams(scan, self.expected_beams)
        if st.rejected:
            self.counts["rejected"] += 1
            self.last_reason = st.rejected
            kind = st.rejected.split(" ", 2)[1]  # "count" / "scan" (header) / ...
            if kind not in self._logged:
                self._logged.add(kind)
                log.warning(
                    "scan rejected: %s (further rejections are counted in diagnostics, not logged)",
                    st.rejected,
                )
            return "rejected"
        c = self.counts
        c["accepted"] += 1
        c["beams_nan"] += st.n_nan
        c["beams_negative"] += st.n_negative
        c["beams_below_min"] += st.n_below_min
        c["beams_no_return"] += st.n_no_return
        self.last_stamp_ns = stamp
        return ""
