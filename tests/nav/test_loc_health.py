"""Localisation health, recovery and beam rejection (mesa_deploy.nav.loc_health with the particle filter).

Maps: the shared 4 m x 10 m ``room`` (asymmetric features) and a point-symmetric 8 m x 4 m room whose
layout is its own 180° rotation about the centre (4, 2): the pose (x, y, θ) and its twin
(8 - x, 4 - y, θ + π) see exactly the same scan.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mesa_deploy.errors import ConfigError
from mesa_deploy.nav.amcl import AmclConfig, ParticleFilter
from mesa_deploy.nav.laser_model import LikelihoodField
from mesa_deploy.nav.loc_health import (
    Health,
    HealthConfig,
    HealthMonitor,
    HealthSample,
    people_xy_r,
    reject_beams,
)
from mesa_deploy.nav.loc_recovery import RecoveryConfig, local_candidates
from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.nav.raycast import raycast, synthetic_scan
from mesa_deploy.se2 import compose, wrap

OFFSET = (-0.032, 0.0, 0.0)
GOOD = HealthSample(score=1.0, through=0.0, std_xy_m=0.05)
BAD = HealthSample(score=0.4, through=0.0, std_xy_m=0.05)  # below degraded_score, above lost_score
LOST = HealthSample(score=0.1, through=0.5, std_xy_m=0.05)


def symmetric_room() -> OccupancyMap:
    d = np.zeros((80, 160), np.int8)  # rows: y 0..4 m, columns: x 0..8 m at 5 cm
    d[:2] = d[-2:] = 100
    d[:, :2] = d[:, -2:] = 100
    d[14:24, 24:36] = 100  # box
    d[52:78, 56:59] = 100  # stub from the upper wall
    d[36:40, 100:104] = 100  # post
    d = np.maximum(d, d[::-1, ::-1])  # point symmetry about the centre
    return OccupancyMap(data=d, resolution_m=0.05, source="point-symmetric")


def twin(pose: np.ndarray) -> np.ndarray:
    return np.array([8.0 - pose[0], 4.0 - pose[1], float(wrap(pose[2] + math.pi))])


@pytest.fixture(scope="module")
def sym() -> OccupancyMap:
    return symmetric_room()


# ------------------------------------------------------------------ state machine and helpers
def test_health_states_follow_the_counts_with_hysteresis():
    c = HealthConfig()
    m = HealthMonitor(c)
    assert m.update(GOOD) == Health.OK
    states = [m.update(BAD) for _ in range(c.degraded_updates)]
    assert states[:-1] == [Health.OK] * (c.degraded_updates - 1) and states[-1] == Health.DEGRADED
    states = [m.update(LOST) for _ in range(c.lost_updates)]
    assert states[:-1] == [Health.DEGRADED] * (c.lost_updates - 1) and states[-1] == Health.LOST
    assert m.update(BAD) == Health.DEGRADED  # lost evidence gone, still bad
    states = [m.update(GOOD) for _ in range(c.recover_updates)]
    assert states[:-1] == [Health.DEGRADED] * (c.recover_updates - 1) and states[-1] == Health.OK
    nan = HealthSample(float("nan"), float("nan"), float("nan"))
    assert not m.bad(nan) and not m.lost_evidence(nan)  # no number, no verdict


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match="lost_updates"):
        HealthConfig(lost_updates=0)
    with pytest.raises(ConfigError, match="hit_m"):
        HealthConfig(hit_m=-1.0)
    with pytest.raises(ConfigError, match="unmapped_max_fraction"):
        HealthConfig(unmapped_max_fraction=1.5)
    with pytest.raises(ConfigError, match="RecoveryConfig: field 'local_step_m'"):
        RecoveryConfig(local_step_m=0.0)
    with pytest.raises(ConfigError, match="RecoveryConfig: field 'confirm_updates'"):
        RecoveryConfig(confirm_updates=0)


def test_people_are_predicted_to_the_scan_time_and_old_tracks_dropped():
    c = HealthConfig()
    p = people_xy_r(np.array([[1.0, 2.0]]), np.array([[0.5, -1.0]]), np.array([0.0]), 0.2, c)
    assert np.allclose(p, [[1.1, 1.8, c.person_radius_m]])  # radius 0 → the default radius
    assert len(people_xy_r(np.array([[1.0, 2.0]]), None, None, c.max_track_age_s + 0.1, c)) == 0


def test_local_candidates_cover_the_window_and_nothing_outside():
    c = RecoveryConfig()
    cand = local_candidates(np.array([1.0, 2.0, 3.0]), 0.5, 0.2, c)
    assert np.hypot(cand[:, 0] - 1.0, cand[:, 1] - 2.0).max() <= 0.5 + 1e-9
    assert np.abs(wrap(cand[:, 2] - 3.0)).max() <= 0.2 + 1e-9
    n_xy = sum(1 for i in range(-5, 6) for j in range(-5, 6) if i * i + j * j <= 25)
    assert len(cand) == n_xy * c.local_yaw_n


def test_beams_on_people_and_on_unknown_cells_are_not_scored():
    d = np.zeros((60, 60), np.int8)  # 3 m x 3 m
    d[:, :2] = 100  # wall x 0..0.1
    d[:, 40:] = -1  # unknown x ≥ 2.0
    grid = OccupancyMap(data=d, resolution_m=0.05, source="t")
    field = LikelihoodField(grid)
    pose = np.array([1.0, 1.5, 0.0])
    person = np.array([[1.0, 2.2, 0.2]])
    thing = np.array([[2.6, 0.8, 0.3]])  # an object in the unknown region (no map explains it)
    s = synthetic_scan(grid, pose, range_max_m=3.5, circles_xyr=np.vstack([person, thing]))
    c = HealthConfig()
    out, n_people, n_unknown, n_far = reject_beams(grid, field.distance_m, s, pose, np.zeros(3), person, c)
    r = np.asarray(s.ranges, float)
    a = s.angle_min_rad + s.angle_increment_rad * np.arange(len(r))
    fin = np.isfinite(r) & (r <= s.range_max_m)
    ends = pose[:2] + np.where(fin, r, 0.0)[:, None] * np.column_stack([np.cos(a), np.sin(a)])
    on_person = fin & (np.hypot(*(ends - person[0, :2]).T) <= 0.2 + c.person_margin_m)
    rc = grid.world_to_cell(ends[fin])
    ok = grid.in_bounds(rc)
    unk = np.zeros(len(r), bool)
    idx = np.flatnonzero(fin)[ok]
    unk[idx] = (d[rc[ok, 0], rc[ok, 1]] < 0) & (field.distance_m[rc[ok, 0], rc[ok, 1]] > c.unknown_margin_m)
    unk &= ~on_person
    assert n_people == on_person.sum() > 10 and n_unknown == unk.sum() > 10 and n_far == 0
    assert np.all(np.isnan(np.asarray(out.ranges)[on_person | unk]))
    keep = fin & ~on_person & ~unk
    assert np.array_equal(np.asarray(out.ranges)[keep], np.asarray(s.ranges)[keep])  # the wall beams stay


def test_too_few_beams_left_means_an_odometry_only_update(room):
    pf = ParticleFilter(
        room, AmclConfig(sensor_offset_xy_yaw=OFFSET, max_particles=500, min_particles=100), seed=0
    )
    true = np.array([3.0, 2.0, 0.0])
    pf.set_pose(true, np.diag([0.05**2, 0.05**2, 0.02**2]))
    pf.update(np.zeros(3), synthetic_scan(room, true, sensor_offset=OFFSET))
    ring = np.array(
        [
            [true[0] + 0.6 * math.cos(t), true[1] + 0.6 * math.sin(t), 0.25]
            for t in np.linspace(0, 2 * math.pi, 9)[:-1]
        ]
    )  # people all around: every beam on one
    w_before = pf.weights.copy()
    odom = np.array([0.3, 0.0, 0.0])
    assert pf.update(
        odom, synthetic_scan(room, compose(true, odom), sensor_offset=OFFSET, circles_xyr=ring), ring
    )
    assert pf.n_skipped == 1
    assert np.array_equal(pf.weights, w_before)  # no measurement, no resampling
    assert np.linalg.norm(pf.estimate.pose_xy_yaw[:2] - compose(true, odom)[:2]) < 0.1  # moved by odometry


# ------------------------------------------------------------------ the filter
def _filter(grid, seed=0, **kw):
    pf = ParticleFilter(grid, AmclConfig(sensor_offset_xy_yaw=OFFSET, **kw), seed=seed)
    return pf


def test_scans_from_another_pose_are_flagged_within_three_updates(room):
    rng = np.random.default_rng(1)
    true = np.array([2.0, 2.0, 0.0])
    pf = _filter(room)
    pf.set_pose(true, np.diag([0.05**2, 0.05**2, 0.02**2]))
    odom = np.zeros(3)
    for _ in range(4):  # tracking: OK
        pf.update(
            odom, synthetic_scan(room, compose(true, odom), sensor_offset=OFFSET, noise_std_m=0.01, rng=rng)
        )
        odom = compose(odom, np.array([0.0, 0.0, 0.25]))
        assert pf.health == Health.OK
    elsewhere = np.array([7.5, 1.0, 2.0])  # the scans now come from here; the odometry keeps turning in place
    states = []
    for _ in range(3):
        pf.update(
            odom,
            synthetic_scan(room, compose(elsewhere, odom), sensor_offset=OFFSET, noise_std_m=0.01, rng=rng),
        )
        odom = compose(odom, np.array([0.0, 0.0, 0.25]))
        states.append(pf.health)
    assert states[-1] in (Health.DEGRADED, Health.LOST)
    assert pf.monitor.last.score < HealthConfig().degraded_score or pf.monitor.last.through > 0.08


def test_kidnapped_robot_relocalises_within_twelve_updates(room):
    """Teleported 5.5 m (odometry unaware), the robot drives on: the filter is DEGRADED, finds no local
    candidate, relocalises globally after 1 m of driving and is within 0.1 m / 5° again in ≤ 12 updates."""
    rng = np.random.default_rng(2)
    true = np.array([2.0, 2.0, 0.0])
    pf = _filter(room)
    pf.set_pose(true, np.diag([0.05**2, 0.05**2, 0.02**2]))
    odom = np.zeros(3)
    step = np.array([0.26, 0.0, 0.0])
    for _ in range(4):
        pf.update(odom, synthetic_scan(room, true, sensor_offset=OFFSET, noise_std_m=0.01, rng=rng))
        true, odom = compose(true, step), compose(odom, step)
    assert pf.health == Health.OK
    true = np.array([8.5, 2.2, math.pi])  # kidnapped
    flagged, back = None, None
    for k in range(1, 21):
        pf.update(odom, synthetic_scan(room, true, sensor_offset=OFFSET, noise_std_m=0.01, rng=rng))
        est = pf.pose_at(odom)
        if flagged is None and pf.health != Health.OK:
            flagged = k
        if (
            back is None
            and np.hypot(*(est[:2] - true[:2])) < 0.1
            and abs(wrap(est[2] - true[2])) < math.radians(5)
        ):
            back = k
        true, odom = compose(true, step), compose(odom, step)
    assert flagged is not None and flagged <= 3
    assert pf.n_relocalisations >= 1
    assert back is not None and back <= 12, back


def _crowd(pose: np.ndarray, k: int) -> np.ndarray:
    """Six people on a 0.7–1.1 m ring around the robot, slowly circling it (≈ 40 % of the beams)."""
    ang = np.linspace(0, 2 * math.pi, 7)[:-1] + 0.15 * k
    rad = 0.7 + 0.4 * (np.arange(6) % 2)
    return np.column_stack([pose[0] + rad * np.cos(ang), pose[1] + rad * np.sin(ang), np.full(6, 0.21)])


def test_symmetric_room_with_a_crowd_never_jumps_to_the_twin(sym):
    rng = np.random.default_rng(3)
    true = np.array([1.0, 1.6, 0.0])
    pf = _filter(sym)
    pf.set_pose(true, np.diag([0.05**2, 0.05**2, 0.02**2]))
    odom = np.zeros(3)
    errs, occluded = [], []
    for k in range(36):  # spin in place and creep along, the detector seeing nobody
        crowd = _crowd(true, k)
        s = synthetic_scan(sym, true, sensor_offset=OFFSET, circles_xyr=crowd, noise_std_m=0.01, rng=rng)
        clear = synthetic_scan(sym, true, sensor_offset=OFFSET)
        occluded.append(np.mean(np.asarray(s.ranges) < np.asarray(clear.ranges) - 0.05))
        pf.update(odom, s)
        est = pf.pose_at(odom)
        errs.append(np.hypot(*(est[:2] - true[:2])))
        assert np.hypot(*(est[:2] - twin(true)[:2])) > 1.0
        move = np.array([0.05, 0.0, 0.3 if (k // 6) % 2 == 0 else -0.3])
        true, odom = compose(true, move), compose(odom, move)
    assert 0.35 < np.mean(occluded) < 0.5
    assert max(errs) < 0.3


def test_global_relocalisation_keeps_the_track_against_its_exact_twin(sym):
    rng = np.random.default_rng(4)
    true = np.array([2.4, 1.2, 0.3])
    pf = _filter(sym)
    pf.set_pose(true, np.diag([0.05**2, 0.05**2, 0.02**2]))
    odom = np.zeros(3)
    step = np.array([0.26, 0.0, 0.05])
    for _ in range(3):
        pf.update(odom, synthetic_scan(sym, true, sensor_offset=OFFSET, noise_std_m=0.01, rng=rng))
        true, odom = compose(true, step), compose(odom, step)
    pf.relocalise_globally(keep_track=True)
    for _ in range(8):
        pf.update(odom, synthetic_scan(sym, true, sensor_offset=OFFSET, noise_std_m=0.01, rng=rng))
        est = pf.pose_at(odom)
        assert np.hypot(*(est[:2] - true[:2])) < 0.2
        true, odom = compose(true, step), compose(odom, step)
    assert pf.n_relocalisations == 1
    assert pf.hypotheses is not None and np.any(
        np.hypot(*(pf.hypotheses.poses_xy_yaw[:, :2] - twin(true)[:2]).T) < 3.0
    )  # the twin was a hypothesis


def _wall_crowd(pose: np.ndarray) -> np.ndarray:
    """Three people side by side against the lower wall (y 0.1 m) beside the robot."""
    return np.array([[pose[0] - 0.45, 0.38, 0.22], [pose[0], 0.38, 0.22], [pose[0] + 0.45, 0.38, 0.22]])


@pytest.mark.parametrize("seed", [5])
def test_beams_on_detected_people_are_rejected_and_the_error_stays_small(room, seed):
    """People lined up against a wall look like the wall 0.2–0.5 m closer: scored, they pull the estimate
    toward them; rejected (the detector's tracks passed in), the estimate stays on the truth."""
    errs = {}
    for use in (True, False):
        rng = np.random.default_rng(seed)
        true = np.array([2.0, 0.75, 0.0])
        pf = _filter(room, seed=seed, health=HealthConfig(unmapped_m=0.0))
        pf.set_pose(true, np.diag([0.05**2, 0.05**2, 0.02**2]))
        odom = np.zeros(3)
        e = []
        for k in range(30):
            crowd = _wall_crowd(true)
            s = synthetic_scan(room, true, sensor_offset=OFFSET, circles_xyr=crowd, noise_std_m=0.01, rng=rng)
            pf.update(odom, s, crowd if use else None)
            est = pf.pose_at(odom)
            e.append(np.hypot(*(est[:2] - true[:2])))
            move = np.array([0.1, 0.0, 0.25 * (-1) ** k])
            true, odom = compose(true, move), compose(odom, move)
        errs[use] = np.array(e[5:])
    assert errs[True].max() < 0.08
    assert errs[False].mean() > 2.0 * errs[True].mean()


def test_reseeding_gives_the_same_draws(room):
    a, b = _filter(room, seed=1), _filter(room, seed=2)
    for pf in (a, b):
        pf.reseed(7)
        pf.set_pose(np.array([2.0, 2.0, 0.0]), np.diag([0.1, 0.1, 0.05]))
    assert np.array_equal(a.particles, b.particles)


def test_raycast_unaffected_by_symmetry_helper(sym):
    # the two twins really see the same scan (the premise of the symmetric-room tests)
    p = np.array([1.6, 2.6, 0.4])
    angles = np.linspace(0, 2 * math.pi, 90, endpoint=False)
    r1 = raycast(sym, p, angles, 3.5)
    r2 = raycast(sym, twin(p), angles, 3.5)
    assert np.allclose(np.nan_to_num(r1, posinf=9), np.nan_to_num(r2, posinf=9), atol=0.06)


def test_a_robot_pushed_while_standing_still_is_relocalised_without_moving(room):
    """Pushed 0.2 m sideways while waiting (the odometry sees nothing, no filter update passes the
    gate): the idle checks flag it and the local search moves the cloud back within 30 scans."""
    rng = np.random.default_rng(9)
    true = np.array([3.0, 2.0, 0.0])
    pf = _filter(room)
    pf.set_pose(true, np.diag([0.05**2, 0.05**2, 0.02**2]))
    odom = np.zeros(3)
    step = np.array([0.26, 0.0, 0.0])
    for _ in range(3):
        pf.update(odom, synthetic_scan(room, true, sensor_offset=OFFSET, noise_std_m=0.01, rng=rng))
        true, odom = compose(true, step), compose(odom, step)
    pf.update(odom, synthetic_scan(room, true, sensor_offset=OFFSET, noise_std_m=0.01, rng=rng))
    pushed = true + np.array([0.05, 0.2, 0.03])
    errs = []
    for _ in range(30):
        assert (
            not pf.update(odom, synthetic_scan(room, pushed, sensor_offset=OFFSET, noise_std_m=0.01, rng=rng))
            or pf.n_local_relocalisations >= 1
        )
        errs.append(np.hypot(*(pf.pose_at(odom)[:2] - pushed[:2])))
    assert errs[0] > 0.15 and pf.n_local_relocalisations >= 1
    assert errs[-1] < 0.05 and pf.n_relocalisations == 0


def _ring(pose: np.ndarray, k: int, n: int) -> np.ndarray:
    """``n`` people on a 0.55–0.8 m ring around the robot, circling it (76–88 % of the beams on them)."""
    ang = np.linspace(0, 2 * math.pi, n + 1)[:-1] + 0.1 * k
    rad = 0.55 + 0.25 * (np.arange(n) % 2)
    return np.column_stack([pose[0] + rad * np.cos(ang), pose[1] + rad * np.sin(ang), np.full(n, 0.22)])


@pytest.mark.parametrize("which,n,seed", [("room", 8, 0), ("sym", 7, 1)])
def test_a_crowd_the_detector_misses_does_not_drag_the_filter(room, sym, which, n, seed):
    """Tracked OK, then a ring of people nobody detects hides most of the map while the robot spins in
    place: unhealthy, the filter coasts on odometry (scans explaining < half their beams are not scored,
    and a low hit share alone does not trigger a global re-seeding), so the estimate stays within 0.25 m;
    scoring those scans (coasting off) drags it > 0.4 m away."""
    grid = room if which == "room" else sym
    start = np.array([2.5, 1.8, 0.0]) if which == "room" else np.array([1.0, 1.6, 0.0])
    worst = {}
    for coast in (0.5, 0.0):
        rng = np.random.default_rng(seed)
        true = start.copy()
        pf = _filter(grid, seed=seed, recovery=RecoveryConfig(coast_score=coast))
        pf.set_pose(true, np.diag([0.05**2, 0.05**2, 0.02**2]))
        odom, errs = np.zeros(3), []
        for k in range(40):
            crowd = _ring(true, k, n) if k >= 4 else None
            pf.update(
                odom,
                synthetic_scan(
                    grid, true, sensor_offset=OFFSET, circles_xyr=crowd, noise_std_m=0.01, rng=rng
                ),
            )
            errs.append(np.hypot(*(pf.pose_at(odom)[:2] - true[:2])))
            move = np.array([0.0, 0.0, 0.3 if (k // 8) % 2 == 0 else -0.3])
            true, odom = compose(true, move), compose(odom, move)
        worst[coast] = max(errs)
        if coast:
            assert pf.n_coasted > 25 and pf.n_relocalisations == 0
    assert worst[0.5] < 0.25 and worst[0.0] > 0.4, worst


def test_the_estimate_is_held_in_the_window_around_the_track_while_unhealthy():
    """While not OK, an estimate that leaves the window around the track (last OK pose + odometry) is
    redrawn at the track; only a global relocalisation may take it farther."""
    from mesa_deploy.nav.global_loc import GlobalLocConfig
    from mesa_deploy.nav.loc_health import HealthMonitor
    from mesa_deploy.nav.loc_recovery import DivergenceRecovery

    rec = DivergenceRecovery(RecoveryConfig(), HealthConfig(), GlobalLocConfig(), OFFSET)
    mon = HealthMonitor()
    good = HealthSample(0.9, 0.0, 0.05)
    rec.after_sample(good, mon, True, np.array([1.0, 1.0, 0.0]), np.zeros(3), lambda: None)
    rec.moved(1.0, 0.5)  # 1 m driven, 0.5 rad turned: window 0.6 m, ±(20° + 5° + 0.025 rad)
    odom = np.array([1.0, 0.0, 0.0])
    bad = HealthSample(0.3, 0.0, 0.05)
    radius, yaw_half = rec.window()
    assert radius == pytest.approx(0.6) and yaw_half == pytest.approx(math.radians(25) + 0.025)
    inside = rec.after_sample(bad, mon, False, np.array([2.5, 1.0, 0.3]), odom, lambda: None)
    assert inside.relocalise_to is None  # 0.5 m off the track (2, 1, 0): inside
    out = rec.after_sample(bad, mon, False, np.array([2.7, 1.0, 0.0]), odom, lambda: None)
    assert np.allclose(out.relocalise_to, [2.0, 1.0, 0.0]) and rec.n_track_resets == 1
    turned = rec.after_sample(bad, mon, False, np.array([2.0, 1.0, 0.6]), odom, lambda: None)
    assert turned.relocalise_to is not None and rec.n_track_resets == 2  # yaw outside ±0.46 rad
    found = np.array([2.1, 1.0, 0.0])
    local = rec.after_sample(bad, mon, False, np.array([2.7, 1.0, 0.0]), odom, lambda: found)
    assert local.relocalise_to is found and rec.n_track_resets == 2  # a confirmed local candidate wins
