"""Global localisation: scan-matched hypotheses, mixture phase, see-through evidence, wrong-convergence check.

Synthetic "twin rooms": two identical 8 m x 3 m rooms (same inner layout: a box and a wall stub
near the left end, neither room self-symmetric), side by side with unknown space between. Room A
has one extra pillar near its right end; without it the rooms are exact look-alikes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mesa_deploy.errors import ConfigError
from mesa_deploy.nav.amcl import AmclConfig, ParticleFilter
from mesa_deploy.nav.global_loc import (
    GlobalLocConfig,
    cast_rays,
    scan_hypotheses,
    see_through,
    see_through_fraction,
    suppress,
)
from mesa_deploy.nav.laser_model import LaserModelConfig, LikelihoodField
from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.nav.mixture import mixture_allocation
from mesa_deploy.nav.raycast import raycast, synthetic_scan
from mesa_deploy.se2 import compose, wrap

OFFSET = (-0.032, 0.0, 0.0)
RANGE = 3.5  # [m] synthetic LiDAR range: the pillar is out of view from the left end
ROOM_B_DY = 4.0  # room B is room A shifted by this in y [m]


def twin_rooms(pillar: bool = True) -> OccupancyMap:
    m = 10  # unknown margin [cells] so that no wall lies on the grid border
    d = np.full((160 + 2 * m, 170 + 2 * m), -1, np.int8)  # unknown outside the rooms
    for r0 in (m, m + 80):  # room A y 0..3.2 m, room B y 4..7.2 m (0.05 m cells)
        d[r0 : r0 + 64, m : m + 164] = 100
        d[r0 + 2 : r0 + 62, m + 2 : m + 162] = 0  # 8 m x 3 m free inside 10 cm walls
        d[r0 + 12 : r0 + 20, m + 30 : m + 40] = 100  # box
        d[r0 + 40 : r0 + 62, m + 60 : m + 63] = 100  # stub from the upper wall
    if pillar:
        d[m + 30 : m + 40, m + 140 : m + 150] = 100  # room A only: pillar at x 7.0–7.5 m, y 1.5–2.0 m
    return OccupancyMap(data=d, resolution_m=0.05, origin_xy_yaw=(-0.5, -0.5, 0.0), source="twin-rooms")


@pytest.fixture(scope="module")
def twins() -> OccupancyMap:
    return twin_rooms()


def near(poses: np.ndarray, pose: np.ndarray, xy_m: float = 0.15, yaw_rad: float = 0.08) -> np.ndarray:
    poses = np.asarray(poses).reshape(-1, 3)
    return (np.hypot(*(poses[:, :2] - pose[:2]).T) < xy_m) & (np.abs(wrap(poses[:, 2] - pose[2])) < yaw_rad)


def scan_at(grid: OccupancyMap, pose: np.ndarray, rng: np.random.Generator, people: np.ndarray | None = None):
    return synthetic_scan(
        grid, pose, range_max_m=RANGE, sensor_offset=OFFSET, circles_xyr=people, noise_std_m=0.01, rng=rng
    )


# ------------------------------------------------------------------ hypotheses from one scan
def test_asymmetric_feature_in_view_picks_the_right_twin(twins):
    true_a = np.array([6.0, 1.4, 0.2])  # room A, the pillar 1.1 m ahead
    s = scan_at(twins, true_a, np.random.default_rng(0))
    h = scan_hypotheses(LikelihoodField(twins), s, np.array(OFFSET))
    assert near(h.poses_xy_yaw[:1], true_a).all()  # best hypothesis = truth
    # without the pillar the other room is as good: the method sees the look-alike
    flat = twin_rooms(pillar=False)
    s2 = scan_at(flat, true_a, np.random.default_rng(0))
    h2 = scan_hypotheses(LikelihoodField(flat), s2, np.array(OFFSET))
    twin_b = true_a + [0.0, ROOM_B_DY, 0.0]
    ia, ib = np.flatnonzero(near(h2.poses_xy_yaw, true_a)), np.flatnonzero(near(h2.poses_xy_yaw, twin_b))
    assert len(ia) and len(ib)
    assert abs(h2.loglik[ia[0]] - h2.loglik[ib[0]]) < 2.0
    assert min(ia[0], ib[0]) == 0


def test_filter_converges_on_the_first_update_with_the_feature_and_people_in_view(twins):
    rng = np.random.default_rng(1)
    true_a = np.array([6.0, 1.4, 0.2])
    people = np.array([[5.2, 0.7, 0.25], [6.6, 2.1, 0.22]])
    pf = ParticleFilter(twins, AmclConfig(sensor_offset_xy_yaw=OFFSET), seed=0)
    pf.global_localise()
    pf.update(np.zeros(3), scan_at(twins, true_a, rng, people))
    est = pf.estimate.pose_xy_yaw
    assert np.linalg.norm(est[:2] - true_a[:2]) < 0.1 and abs(float(wrap(est[2] - true_a[2]))) < math.radians(
        5
    )
    assert pf.hypotheses is not None and len(pf.hypotheses.loglik) >= 1


def test_look_alikes_stay_alive_until_the_feature_comes_into_view(twins):
    """Start at the left end (pillar 5.6 m away, out of range): rooms A and B look the same. Both
    hypotheses must survive until the pillar shows, then room A must win."""
    rng = np.random.default_rng(2)
    true = np.array([1.5, 1.5, 0.0])
    pf = ParticleFilter(twins, AmclConfig(sensor_offset_xy_yaw=OFFSET), seed=3)
    pf.global_localise()
    odom = np.zeros(3)
    pf.update(odom, scan_at(twins, true, rng))
    poses, mass = pf.hypothesis_poses()
    a = near(poses, true, 0.3, 0.15) & (mass > 0)
    b = near(poses, true + [0.0, ROOM_B_DY, 0.0], 0.3, 0.15) & (mass > 0)
    assert a.any() and b.any()
    assert 0.2 < mass[a].sum() / (mass[a].sum() + mass[b].sum()) < 0.8  # undecided
    for _ in range(16):  # 16 x 0.25 m along the room
        true = compose(true, np.array([0.25, 0.0, 0.0]))
        odom = compose(odom, np.array([0.25 * (1 + rng.normal(0, 0.02)), 0.0, rng.normal(0, 0.005)]))
        pf.update(odom, scan_at(twins, true, rng))
    est = pf.estimate.pose_xy_yaw
    assert np.linalg.norm(est[:2] - true[:2]) < 0.1 and abs(float(wrap(est[2] - true[2]))) < math.radians(5)


def test_suppress_keeps_the_best_of_each_neighbourhood():
    poses = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.05], [2.0, 0.0, 0.0], [0.0, 0.0, 3.0]])
    assert list(suppress(poses, np.arange(4), 10, 0.4, 0.3)) == [0, 2, 3]
    assert list(suppress(poses, np.array([1, 0, 2, 3]), 2, 0.4, 0.3)) == [1, 2]


# ------------------------------------------------------------------ mixture phase
def test_mixture_allocation_floors_and_drops_closed_form():
    cfg = GlobalLocConfig(min_particles_per_hypothesis=100, mixture_budget=1000, kill_nats=25.0)
    labels = np.repeat(np.arange(3), 10)
    mass = np.array([1.0, math.exp(-10.0), math.exp(-30.0)])
    w = np.repeat(mass / mass.sum() / 10, 10)
    m, counts = mixture_allocation(w, labels, cfg)
    assert m == pytest.approx(mass / mass.sum())
    share = mass[:2] / mass[:2].sum()
    assert list(counts) == [100 + round(1000 * share[0]), 100 + round(1000 * share[1]), 0]


def test_per_hypothesis_beam_skipping_keeps_a_beam_only_the_minority_explains(twins):
    """A beam explained by a small group of particles is skipped by plain beam skipping (< 30 % of
    all particles explain it) but kept when the groups are the hypotheses."""
    field = LikelihoodField(twins, LaserModelConfig(max_beams=360))
    true_a = np.array([6.0, 1.4, 0.2])
    s = scan_at(twins, true_a, np.random.default_rng(4))
    poses = np.vstack(
        [np.repeat(true_a[None], 20, 0), np.repeat((true_a + [0.0, ROOM_B_DY, 0.0])[None], 80, 0)]
    )
    groups = np.repeat([0, 1], [20, 80])
    plain = field.score(poses, s, np.array(OFFSET))
    grouped = field.score(poses, s, np.array(OFFSET), groups=groups)
    assert grouped.n_used > plain.n_used  # the pillar beams stay
    assert grouped.loglik[0] > grouped.loglik[-1]  # ... and favour room A
    assert plain.loglik[0] == pytest.approx(plain.loglik[-1])  # skipped: both rooms score the same


# ------------------------------------------------------------------ see-through evidence
def test_cast_rays_agrees_with_the_reference_ray_caster(twins):
    field = LikelihoodField(twins)
    rng = np.random.default_rng(5)
    free = np.argwhere(twins.data == 0)
    xy = twins.cell_to_world(free[rng.integers(0, len(free), 40)].astype(np.float64))
    sensors = np.column_stack([xy, rng.uniform(-math.pi, math.pi, 40)])
    angles = np.linspace(-math.pi, math.pi, 60, endpoint=False)
    fast = cast_rays(field, sensors, angles, RANGE)  # numba loop, stops at the hit
    ref = np.array([raycast(twins, p, angles, RANGE) for p in sensors])  # vectorised numpy march
    assert np.isfinite(ref).mean() > 0.5  # mostly walls within range: a real comparison
    edge = (np.abs(fast - RANGE) < 0.02) | (np.abs(ref - RANGE) < 0.02)  # last step: float rounding of t
    assert edge.mean() < 0.01
    assert np.array_equal(np.isinf(fast[~edge]), np.isinf(ref[~edge]))
    fin = ~edge & np.isfinite(ref)
    assert np.allclose(fast[fin], ref[fin], atol=1e-9)


def test_see_through_is_zero_at_the_truth_with_people_and_large_at_a_look_alike(twins):
    true_b = np.array([6.0, 1.4 + ROOM_B_DY, 0.2])  # room B: no pillar
    people = np.array([[5.3, 0.8 + ROOM_B_DY, 0.25], [6.8, 2.2 + ROOM_B_DY, 0.22]])
    s = scan_at(twins, true_b, np.random.default_rng(6), people)
    field = LikelihoodField(twins)
    frac = see_through_fraction(
        field, np.vstack([true_b, true_b - [0.0, ROOM_B_DY, 0.0]]), s, np.array(OFFSET)
    )
    assert frac[0] == 0.0  # people only shorten beams
    through, checked = see_through(field, true_b - [0.0, ROOM_B_DY, 0.0], s, np.array(OFFSET))
    assert through[0] >= 3 and frac[1] == pytest.approx(
        through[0] / checked[0]
    )  # the beams through the pillar


def test_wrong_convergence_is_detected_and_recovered(twins):
    """The filter is told it is in room A (tight covariance) but drives in room B past where A's
    pillar is: beams pass through the pillar → re-seeding → the estimate ends in room B."""
    rng = np.random.default_rng(7)
    true = np.array([4.5, 2.6 + ROOM_B_DY, 0.0])  # 0.6 m beside where A's pillar would be
    pf = ParticleFilter(twins, AmclConfig(sensor_offset_xy_yaw=OFFSET), seed=4)
    pf.set_pose(true - [0.0, ROOM_B_DY, 0.0], np.diag([0.05**2, 0.05**2, 0.03**2]))
    odom = np.zeros(3)
    for _ in range(16):  # to x = 7.7 m, past A's pillar
        true = compose(true, np.array([0.2, 0.0, 0.0]))
        odom = compose(odom, np.array([0.2, 0.0, 0.0]))
        pf.update(odom, scan_at(twins, true, rng))
    assert pf.n_relocalisations >= 1
    est = pf.estimate.pose_xy_yaw
    assert np.linalg.norm(est[:2] - true[:2]) < 0.1


def test_no_relocalisation_while_tracking_correctly_with_people(twins):
    rng = np.random.default_rng(8)
    true = np.array([1.5, 1.5, 0.0])
    pf = ParticleFilter(twins, AmclConfig(sensor_offset_xy_yaw=OFFSET), seed=5)
    pf.set_pose(true, np.diag([0.05**2, 0.05**2, 0.03**2]))
    odom = np.zeros(3)
    fractions = []
    for k in range(20):
        true = compose(true, np.array([0.26, 0.0, 0.0]))
        odom = compose(odom, np.array([0.26 * (1 + rng.normal(0, 0.02)), 0.0, rng.normal(0, 0.005)]))
        people = np.array([[true[0] + 1.0, 1.0, 0.25], [true[0] + 2.0, 2.0, 0.25]])
        pf.update(odom, scan_at(twins, true, rng, people))
        fractions.append(pf.see_through_fraction)
    assert pf.n_relocalisations == 0
    assert np.nanmax(fractions) < AmclConfig().health.degraded_through


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match="candidate_xy_m"):
        GlobalLocConfig(candidate_xy_m=0.0)
    with pytest.raises(ConfigError, match="max_hypotheses"):
        GlobalLocConfig(max_hypotheses=0)
    with pytest.raises(ConfigError, match="see_through_loglik"):
        GlobalLocConfig(see_through_loglik=1.0)
    with pytest.raises(ConfigError, match="global_init"):
        AmclConfig(global_init="magic")  # type: ignore[arg-type]
