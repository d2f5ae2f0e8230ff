"""Segmentation, splitting and circle fitting on synthetic scans; tracker on constant-velocity targets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mesa_deploy.errors import ConfigError
from mesa_deploy.nav.detection import (
    Detections,
    DetectorConfig,
    HumanDetector,
    _split,
    fit_circle,
    fit_circles,
    merge_overlapping,
)
from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.nav.raycast import synthetic_scan
from mesa_deploy.nav.tracking import MultiTracker, TrackerConfig


def box_map() -> OccupancyMap:
    d = np.zeros((200, 200), np.int8)  # 10 m x 10 m
    d[:2, :] = d[-2:, :] = 100
    d[:, :2] = d[:, -2:] = 100
    return OccupancyMap(data=d, resolution_m=0.05, source="box")


ROBOT = np.array([5.0, 5.0, 0.3])


def test_circle_fit_exact_on_arc_points():
    c, r = np.array([2.0, 1.0]), 0.3
    a = np.linspace(math.pi - 0.8, math.pi + 0.8, 7)  # the side facing a sensor at the origin
    pts = c + r * np.column_stack([np.cos(a), np.sin(a)])
    cc, rr, algebraic = fit_circle(pts, np.zeros(2), 0.1, 0.6)
    assert algebraic and np.allclose(cc, c) and rr == pytest.approx(r)
    # two points: fallback puts the centre behind the points at half the chord
    cc, rr, algebraic = fit_circle(pts[[0, -1]], np.zeros(2), 0.1, 0.6)
    assert not algebraic and rr == pytest.approx(0.5 * np.linalg.norm(pts[-1] - pts[0]))
    assert np.linalg.norm(cc) > np.linalg.norm(pts[[0, -1]].mean(axis=0))


def _reference_fit(points, sensor_xy, min_radius_m, max_radius_m):
    """One group, written with scalar sums and early returns (the detector's original fit)."""
    mean = points.mean(axis=0)
    if len(points) >= 3:
        u, v = (points - mean).T
        z = u * u + v * v
        suu, suv, svv, suz, svz = float(u @ u), float(u @ v), float(v @ v), float(u @ z), float(v @ z)
        det = suu * svv - suv * suv
        if det > 1e-12 * max(suu * svv, 1e-300):
            d, e = -(suz * svv - svz * suv) / det, -(svz * suu - suz * suv) / det
            c = mean - 0.5 * np.array([d, e])
            r = math.sqrt(0.25 * (d * d + e * e) + float(z.mean()))
            if math.dist(c, sensor_xy) > math.dist(mean, sensor_xy) and min_radius_m <= r <= max_radius_m:
                return c, r, True
    r = float(np.clip(0.5 * np.linalg.norm(points[-1] - points[0]), min_radius_m, max_radius_m))
    away = mean - sensor_xy
    norm = np.linalg.norm(away)
    return mean + r * (away / norm if norm > 0 else np.array([1.0, 0.0])), r, False


def test_batched_circle_fit_equals_the_per_group_reference():
    """fit_circles over many groups = the scalar per-group fit, through every branch: arcs (algebraic
    fit), two-point groups and straight lines (fallback), arcs facing away (centre not behind) and radii
    out of bounds (fallback), and a group whose mean is the sensor (fallback direction +x)."""
    rng = np.random.default_rng(5)
    sensor = np.array([0.3, -0.2])
    groups_pts = []
    for k in range(60):
        kind = k % 6
        c = sensor + rng.uniform(1.0, 4.0) * np.array([math.cos(k), math.sin(k)])
        r = rng.uniform(0.05, 0.9)
        face = math.atan2(*(sensor - c)[::-1]) + (math.pi if kind == 2 else 0.0)  # kind 2: far side
        a = face + np.linspace(-0.7, 0.7, int(rng.integers(3, 12)))
        pts = c + r * np.column_stack([np.cos(a), np.sin(a)]) + rng.normal(0, 0.005, (len(a), 2))
        if kind == 3:
            pts = pts[[0, -1]]
        elif kind == 4:
            pts = c + np.outer(np.linspace(-0.3, 0.3, 6), [math.cos(k), -math.sin(k)])  # collinear
        elif kind == 5 and k == 5:
            pts = sensor + np.array([[0.1, 0.0], [-0.1, 0.0]])  # mean exactly at the sensor
        groups_pts.append(pts)
    allpts = np.concatenate(groups_pts)
    ends = np.cumsum([len(g) for g in groups_pts])
    groups = [np.arange(e - len(g), e) for g, e in zip(groups_pts, ends)]
    centres, radii, algebraic = fit_circles(allpts, groups, sensor, 0.1, 0.6)
    kinds = set()
    for g, cc, rr, alg in zip(groups, centres, radii, algebraic):
        want_c, want_r, want_alg = _reference_fit(allpts[g], sensor, 0.1, 0.6)
        kinds.add(want_alg)
        assert alg == want_alg
        np.testing.assert_allclose(cc, want_c, rtol=0, atol=1e-9)
        assert rr == pytest.approx(want_r, abs=1e-9)
        one = fit_circle(allpts[g], sensor, 0.1, 0.6)  # the one-group form
        np.testing.assert_array_equal(one[0], cc)
        assert one[1:] == (rr, alg)
    assert kinds == {True, False}
    assert fit_circles(allpts, [], sensor, 0.1, 0.6)[0].shape == (0, 2)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 3), st.floats(0, 3), st.floats(0.1, 0.8)), min_size=0, max_size=9))
def test_merging_pools_the_first_overlapping_pair_until_none_overlaps(discs):
    """merge_overlapping = the plain double loop over pairs (restart after each merge), with a refit that
    puts the pooled circle at the mean of its members' centres."""
    centre_of = {k: np.array(d[:2]) for k, d in enumerate(discs)}
    radius_of = {k: d[2] for k, d in enumerate(discs)}

    def refit(g):
        return np.mean([centre_of[k] for k in g], axis=0), max(radius_of[k] for k in g), np.sort(g)

    circles = [(centre_of[k], radius_of[k], np.array([k])) for k in range(len(discs))]
    want = list(circles)
    merged = True
    while merged and len(want) > 1:
        merged = False
        for i in range(len(want)):
            for j in range(i + 1, len(want)):
                if np.linalg.norm(want[i][0] - want[j][0]) < max(want[i][1], want[j][1]):
                    want[i] = refit(np.r_[want[i][2], want[j][2]])
                    want.pop(j)
                    merged = True
                    break
            if merged:
                break
    got = merge_overlapping(circles, refit)
    assert [list(c[2]) for c in got] == [list(c[2]) for c in want]
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a[0], b[0])


def test_split_only_at_concave_points():
    arc = 2.0 + 0.3 * (1 - np.cos(np.linspace(-1, 1, 9)))  # one convex arc (valley)
    assert _split(arc, 0.05) == [(0, 9)]
    w = np.r_[arc, arc + 0.01]  # two arcs side by side: a W
    parts = _split(w, 0.05)
    assert len(parts) == 2 and parts[0][0] == 0 and parts[-1][1] == len(w)


def test_detects_discs_and_ignores_walls():
    m = box_map()
    humans = np.array([[7.0, 5.0, 0.25], [5.0, 8.0, 0.3], [3.0, 3.0, 0.2], [5.5, 2.0, 0.4]])
    s = synthetic_scan(m, ROBOT, range_max_m=5.6, circles_xyr=humans)
    d = HumanDetector(m).detect(s, ROBOT)
    assert len(d.centers_xy) == 4
    for h in humans:
        j = np.argmin(np.linalg.norm(d.centers_xy - h[:2], axis=1))
        assert np.linalg.norm(d.centers_xy[j] - h[:2]) < 0.03
        assert d.radii_m[j] == pytest.approx(h[2], abs=0.03)
    # without the map, the walls are not humans either: too long, rejected
    d = HumanDetector(None).detect(synthetic_scan(m, ROBOT, range_max_m=5.6), ROBOT)
    assert len(d.centers_xy) == 0


def test_two_people_side_by_side_are_two_detections():
    m = box_map()
    humans = np.array([[7.0, 4.74, 0.25], [7.0, 5.26, 0.25]])  # 2 cm apart
    robot = np.array([4.0, 5.0, 0.0])
    d = HumanDetector(m).detect(
        synthetic_scan(m, robot, n_beams=720, range_max_m=5.6, circles_xyr=humans), robot
    )
    assert len(d.centers_xy) == 2
    assert np.allclose(np.sort(d.centers_xy[:, 1]), [4.74, 5.26], atol=0.05)


def test_size_rejection_and_person_near_wall():
    m = box_map()
    robot = np.array([5.0, 5.0, 0.0])
    pole = np.array([[5.0, 4.0, 0.03]])  # table leg: too small / too few points
    big = np.array([[5.0, 8.0, 1.2]])  # a round pillar not in the map: too big
    near_wall = np.array([[9.3, 5.0, 0.25]])  # its back is 0.25 m from the wall
    s = synthetic_scan(m, robot, range_max_m=5.6, circles_xyr=np.vstack([pole, big, near_wall]))
    d = HumanDetector(m).detect(s, robot)
    assert len(d.centers_xy) == 1 and np.linalg.norm(d.centers_xy[0] - near_wall[0, :2]) < 0.05


def test_wrap_around_cluster_is_joined():
    robot = np.array([0.0, 0.0, 0.0])
    human = np.array([[2.0, 0.0, 0.3]])  # straddles beam 0 of a scan starting at angle 0
    s = synthetic_scan(None, robot, range_max_m=5.6, circles_xyr=human)
    assert np.isfinite(s.ranges[0]) and np.isfinite(s.ranges[-1])
    d = HumanDetector(None).detect(s, robot)
    assert len(d.centers_xy) == 1 and np.linalg.norm(d.centers_xy[0] - human[0, :2]) < 0.03


def test_detector_config_validation():
    with pytest.raises(ConfigError, match="min_radius_m"):
        DetectorConfig(min_radius_m=0.7, max_radius_m=0.6)


# ------------------------------------------------------------------ tracking
def dets(xy, stamp_ns, r=0.25):
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return Detections(
        centers_xy=xy, radii_m=np.full(len(xy), r), n_points=np.full(len(xy), 5), stamp_ns=stamp_ns
    )


def test_tracker_recovers_constant_velocity_targets():
    rng = np.random.default_rng(0)
    p0 = np.array([[0.0, 0.0], [5.0, 5.0], [0.0, 5.0]])
    v = np.array([[1.0, 0.0], [-0.5, -0.5], [0.3, -1.2]])
    trk = MultiTracker()
    dt = 0.1
    ids_of_target: dict[int, set[int]] = {0: set(), 1: set(), 2: set()}
    pos_err, vel_err = [], []
    for k in range(60):
        t = k * dt
        truth = p0 + v * t
        z = truth + rng.normal(0, 0.03, p0.shape)
        out = trk.update(dets(z[rng.permutation(3)], round(t * 1e9)))
        for h in out:
            i = int(np.argmin(np.linalg.norm(truth - h.position_xy, axis=1)))
            ids_of_target[i].add(h.id)
            if k >= 30:
                pos_err.append(np.linalg.norm(h.position_xy - truth[i]))
                vel_err.append(np.linalg.norm(h.velocity_xy - v[i]))
    assert len(out) == 3 and sorted(h.id for h in out) == [1, 2, 3]  # born once each
    assert all(len(s) == 1 for s in ids_of_target.values())  # never swapped
    assert math.sqrt(np.mean(np.square(vel_err))) < 0.1
    assert math.sqrt(np.mean(np.square(pos_err))) < 0.03
    assert all(h.radius_m == pytest.approx(0.25) for h in out)


def test_track_confirmation_coasting_and_death():
    trk = MultiTracker(TrackerConfig(confirm_hits=3, max_coast_s=0.3))
    assert trk.update(dets([[1.0, 1.0]], 0)) == []
    assert trk.update(dets([[1.1, 1.0]], 100_000_000)) == []
    out = trk.update(dets([[1.2, 1.0]], 200_000_000))
    assert len(out) == 1 and out[0].id == 1
    # missed scans: the track coasts (predicted forward) until max_coast_s, then dies
    out = trk.update(dets(np.zeros((0, 2)), 300_000_000))
    assert len(out) == 1 and out[0].position_xy[0] > 1.2
    assert trk.update(dets(np.zeros((0, 2)), 450_000_000)) != []
    assert trk.update(dets(np.zeros((0, 2)), 600_000_000)) == []
    # a one-off clutter detection never becomes a track
    trk.update(dets([[4.0, 4.0]], 700_000_000))
    trk.update(dets(np.zeros((0, 2)), 800_000_000))
    assert len(trk.x) == 0
    # a new target gets a fresh id
    for k in range(3):
        out = trk.update(dets([[2.0, 2.0]], 900_000_000 + k * 100_000_000))
    assert [h.id for h in out] == [3]


def test_gating_keeps_far_detections_apart():
    trk = MultiTracker(TrackerConfig(confirm_hits=1))
    trk.update(dets([[0.0, 0.0]], 0))
    out = trk.update(dets([[3.0, 0.0]], 100_000_000))  # 30 m/s jump: outside the gate → a new track
    assert sorted(h.id for h in out) == [1, 2]


def test_crossing_targets_keep_their_ids():
    trk = MultiTracker()
    dt = 0.1
    for k in range(50):
        t = k * dt
        a = np.array([-2.5 + 1.0 * t, 0.0])
        b = np.array([2.5 - 1.0 * t, 0.3])
        out = trk.update(dets([b, a] if k % 2 else [a, b], round(t * 1e9)))
    by_id = {h.id: h for h in out}
    assert by_id[1].velocity_xy[0] == pytest.approx(1.0, abs=0.1)
    assert by_id[2].velocity_xy[0] == pytest.approx(-1.0, abs=0.1)


def test_pose_refinement_removes_wall_remnants_of_a_yaw_error():
    m = box_map()
    humans = np.array([[7.0, 5.5, 0.25], [4.0, 7.0, 0.25]])
    s = synthetic_scan(
        m, ROBOT, range_max_m=5.6, circles_xyr=humans, noise_std_m=0.005, rng=np.random.default_rng(2)
    )
    skewed = ROBOT + np.array([0.05, -0.03, math.radians(3.0)])  # odometry drift between filter updates
    raw = HumanDetector(m, DetectorConfig(refine_pose=False, centre_clearance_m=0.0)).detect(s, skewed)
    fixed = HumanDetector(m).detect(s, skewed)
    spurious = lambda d: sum(np.linalg.norm(humans[:, :2] - c, axis=1).min() > 0.3 for c in d.centers_xy)
    assert spurious(raw) > 0  # the walls 4-5 m away moved by ~0.25 m: "humans"
    # the centre-clearance rule alone also rejects those remnants (their circles are centred at the walls)
    assert spurious(HumanDetector(m, DetectorConfig(refine_pose=False)).detect(s, skewed)) == 0
    assert spurious(fixed) == 0 and len(fixed.centers_xy) == 2
    assert fixed.pose_refined and abs(fixed.pose_xy_yaw[2] - ROBOT[2]) < math.radians(0.3)


def test_a_see_through_beam_separates_two_people_in_front_of_a_wall():
    m = box_map()
    robot = np.array([5.0, 5.0, 0.0])
    # two people at 4 m, shoulder to shoulder with a 0.12 m gap through which beams reach the wall
    humans = np.array([[9.0, 5.0, 0.25], [9.0, 5.62, 0.25]])
    s = synthetic_scan(m, robot, range_max_m=5.6, circles_xyr=humans)
    loose = {
        "group_distance_m": 0.3,
        "group_beam_factor": 3.0,
        "split_depth_m": 10.0,
    }  # no distance / concavity cut
    d = HumanDetector(m, DetectorConfig(max_beam_gap=1, **loose)).detect(s, robot)
    assert len(d.centers_xy) == 2
    for h in humans:
        assert np.linalg.norm(d.centers_xy - h[:2], axis=1).min() < 0.05
    merged = HumanDetector(m, DetectorConfig(max_beam_gap=0, **loose)).detect(s, robot)
    assert len(merged.centers_xy) == 1  # without the gap rule: one circle between the two
    with pytest.raises(ConfigError, match="max_beam_gap"):
        DetectorConfig(max_beam_gap=-1)


# ------------------------------------------------------------------ pillars, static memory, occlusion
PILLARS = np.array([[3.0, 3.0, 0.15], [7.0, 3.0, 0.25], [3.0, 7.0, 0.3], [7.0, 7.5, 0.2], [5.0, 2.0, 0.1]])


def pillar_map(with_pillars: bool) -> OccupancyMap:
    """The 10 m box with the round pillars rasterised as a map_server map would draw them (cells whose
    centre lies inside the disc); the scans below see the exact discs."""
    m = box_map()
    if not with_pillars:
        return m
    d = m.data.copy()
    cells = m.cell_to_world(np.stack(np.mgrid[0 : d.shape[0], 0 : d.shape[1]], axis=-1))
    for x, y, r in PILLARS:
        d[np.hypot(cells[..., 0] - x, cells[..., 1] - y) <= r] = 100
    return OccupancyMap(data=d, resolution_m=m.resolution_m, source="pillars")


def walk_past_pillars(
    grid: OccupancyMap, n_scans: int = 80, seed: int = 0, tracker: TrackerConfig | None = None
) -> tuple[list, np.ndarray]:
    """The robot drives along y = 5 while one person walks across; scans of the exact pillar discs and
    the person (with the walls of an empty box), placed with a pose off by ~3 cm / 0.5° (a localiser's
    error). Returns the tracks of every scan and the person's (n_scans, 2) positions."""
    rng = np.random.default_rng(seed)
    det, trk = HumanDetector(grid), MultiTracker(tracker)
    out, person = [], []
    for k in range(n_scans):
        t = 0.1 * k
        robot = np.array([1.5 + 0.2 * t, 5.0, 0.0])
        p = np.array([6.5 - 0.6 * t, 4.0 - 0.05 * t])
        person.append(p)
        s = synthetic_scan(
            box_map(),
            robot,
            range_max_m=5.6,
            noise_std_m=0.01,
            rng=rng,
            stamp_ns=round(t * 1e9),
            circles_xyr=np.vstack([PILLARS, [[*p, 0.25]]]),
        )
        pose = robot + np.r_[rng.normal(0, 0.03, 2), rng.normal(0, math.radians(0.5))]
        out.append(trk.update(det.detect(s, pose, pose_std_m=0.03)))
    return out, np.array(person)


def _on_pillar(xy: np.ndarray) -> bool:
    return bool((np.hypot(*(PILLARS[:, :2] - xy).T) < PILLARS[:, 2] + 0.3).any())


def test_mapped_round_pillars_are_never_tracked_and_the_walking_person_is():
    tracks, person = walk_past_pillars(pillar_map(with_pillars=True))
    reported = [(k, h) for k, hs in enumerate(tracks) for h in hs]
    assert reported and not any(_on_pillar(h.position_xy) for _, h in reported)  # precision 1 on the pillars
    on_person = [k for k, h in reported if np.linalg.norm(h.position_xy - person[k]) < 0.3]
    assert len(on_person) == len(reported)  # every track is the person
    assert len(set(on_person)) >= 0.85 * len(tracks)  # and it is tracked in nearly every scan


def test_unmapped_pillars_become_static_memory_and_the_person_stays_tracked():
    cfg = TrackerConfig(static_after_s=3.0)  # the default 8 s, shortened to keep the test short
    tracks, person = walk_past_pillars(pillar_map(with_pillars=False), n_scans=90, tracker=cfg)
    # a track on a pillar is reported (the price, documented) only until it has stood still for
    # static_after_s (a pillar hidden by the person for longer than max_coast_s gets a second track)
    on: dict[int, list[int]] = {}
    for k, hs in enumerate(tracks):
        for h in hs:
            if _on_pillar(h.position_xy):
                on.setdefault(h.id, []).append(k)
    assert len(on) >= len(PILLARS)
    for ks in on.values():
        assert 0.1 * (ks[-1] - ks[0]) <= cfg.static_after_s
    assert sum(len(ks) for ks in on.values()) < 0.6 * len(PILLARS) * len(tracks)
    seen = sum(
        any(np.linalg.norm(h.position_xy - person[k]) < 0.3 for h in hs) for k, hs in enumerate(tracks)
    )
    assert seen >= 0.85 * len(tracks)


def test_a_person_who_stops_after_walking_stays_a_track():
    trk = MultiTracker()
    for k in range(140):  # walks 2 s at 1 m/s, then stands for 12 s (longer than static_after_s)
        t = 0.1 * k
        out = trk.update(dets([[min(t, 2.0), 0.0]], round(t * 1e9)))
    assert [h.id for h in out] == [1] and len(trk.static_xyr) == 0


def test_static_memory_forgets_a_disc_nothing_confirms():
    cfg = TrackerConfig(static_after_s=1.0, static_forget_s=2.0)
    trk = MultiTracker(cfg)
    for k in range(15):
        trk.update(dets([[1.0, 1.0]], k * 100_000_000))
    assert len(trk.static_xyr) == 1 and trk.humans() == []
    for k in range(15, 40):
        trk.update(dets(np.zeros((0, 2)), k * 100_000_000))
    assert len(trk.static_xyr) == 0


def test_track_identity_kept_through_a_three_step_occlusion():
    trk = MultiTracker()
    v = np.array([1.0, 0.3])
    ids = []
    for k in range(30):
        t = 0.1 * k
        hidden = 12 <= k < 15  # three scans without a detection (walked behind someone)
        out = trk.update(dets(np.zeros((0, 2)) if hidden else [v * t], round(t * 1e9)))
        if k >= 3:
            assert len(out) == 1
            ids.append(out[0].id)
            assert np.linalg.norm(out[0].position_xy - v * t) < 0.1  # coasting on the prediction
    assert set(ids) == {1}


def test_localisation_margin_widens_the_static_tolerance():
    m = box_map()
    robot = np.array([5.0, 5.0, 0.0])
    s = synthetic_scan(m, robot, range_max_m=5.6)
    off = robot + np.array([0.0, 0.0, math.radians(4.0)])  # walls 4.9 m away move by up to ~0.3 m
    cfg = DetectorConfig(refine_pose=False, centre_clearance_m=0.0)
    sure = HumanDetector(m, cfg).detect(s, off, pose_std_m=0.0)
    unsure = HumanDetector(m, cfg).detect(s, off, pose_std_m=0.05)
    assert unsure.n_dynamic_points < sure.n_dynamic_points


def test_unknown_cells_explain_points_like_walls():
    d = np.full((200, 200), -1, np.int8)  # a SLAM map: unknown outside a free room, no occupied border
    d[20:180, 20:180] = 0
    m = OccupancyMap(data=d, resolution_m=0.05, source="slam-like")
    robot = np.array([5.0, 5.0, 0.0])
    # the world's walls stand where the map's unknown region begins
    inner = np.zeros((200, 200), np.int8)
    inner[:21, :] = inner[179:, :] = 100
    inner[:, :21] = inner[:, 179:] = 100
    s = synthetic_scan(OccupancyMap(data=inner, resolution_m=0.05, source="inner"), robot, range_max_m=5.6)
    cfg = DetectorConfig(refine_pose=False)
    assert HumanDetector(m, cfg).detect(s, robot).n_dynamic_points == 0
    assert (
        HumanDetector(m, DetectorConfig(refine_pose=False, unknown_is_static=False))
        .detect(s, robot)
        .n_dynamic_points
        > 0
    )
