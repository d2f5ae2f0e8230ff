"""Particle filter: closed-form checks of the models, resampling, KLD, clustering, end-to-end tracking."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mesa_deploy.errors import ConfigError
from mesa_deploy.nav.amcl import AmclConfig, ParticleFilter, kld_bound, low_variance_resample
from mesa_deploy.nav.laser_model import LaserModelConfig, LikelihoodField
from mesa_deploy.nav.loc_recovery import RecoveryConfig
from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.nav.motion_model import MotionModelConfig, decompose, sample
from mesa_deploy.nav.raycast import synthetic_scan
from mesa_deploy.se2 import compose, inverse, wrap

OFFSET = (-0.032, 0.0, 0.0)
NO_NOISE = MotionModelConfig(alpha1=0.0, alpha2=0.0, alpha3=0.0, alpha4=0.0)


# ------------------------------------------------------------------ motion model
def test_noise_free_motion_applies_the_odometry_increment_in_each_particle_frame():
    rng = np.random.default_rng(0)
    particles = np.array([[1.0, 2.0, math.pi / 2], [0.0, 0.0, 0.0]])
    out = sample(particles, np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.3]), NO_NOISE, rng)
    assert np.allclose(out[0], [1.0, 3.0, math.pi / 2 + 0.3])
    assert np.allclose(out[1], [1.0, 0.0, 0.3])
    # general case equals pose composition with the odometry delta
    o0, o1 = np.array([0.3, -1.0, 2.0]), np.array([0.8, -0.4, -2.9])
    delta = compose(inverse(o0), o1)
    p = np.array([[4.0, 1.0, -1.0]])
    assert np.allclose(sample(p, o0, o1, NO_NOISE, rng)[0], compose(p[0], delta))


def test_motion_model_mean_matches_odometry_and_translation_variance_is_closed_form():
    rng = np.random.default_rng(1)
    n = 40000
    cfg = MotionModelConfig(alpha1=0.0, alpha2=0.0, alpha3=0.2, alpha4=0.0)
    out = sample(np.zeros((n, 3)), np.zeros(3), np.array([0.5, 0.0, 0.0]), cfg, rng)
    sd = math.sqrt(0.2) * 0.5
    assert abs(out[:, 0].mean() - 0.5) < 4 * sd / math.sqrt(n)
    assert out[:, 0].std() == pytest.approx(sd, rel=0.03)
    assert np.allclose(out[:, 1:], 0.0)
    # all alphas on: the mean pose is still the odometry pose (to first order, small noise)
    cfg = MotionModelConfig(alpha1=0.02, alpha2=0.02, alpha3=0.02, alpha4=0.02)
    out = sample(np.zeros((n, 3)), np.zeros(3), np.array([0.3, 0.1, 0.2]), cfg, rng)
    assert np.allclose(out[:, :2].mean(axis=0), [0.3, 0.1], atol=3e-3)
    assert abs(math.atan2(np.sin(out[:, 2]).mean(), np.cos(out[:, 2]).mean()) - 0.2) < 3e-3


def test_backward_motion_is_not_a_half_turn():
    rot1, trans, _ = decompose(np.zeros(3), np.array([-0.2, 0.0, 0.0]))
    assert abs(abs(rot1) - math.pi) < 1e-9 and trans == pytest.approx(0.2)
    rng = np.random.default_rng(2)
    cfg = MotionModelConfig(alpha1=0.2, alpha2=0.0, alpha3=0.0, alpha4=0.0)
    out = sample(np.zeros((2000, 3)), np.zeros(3), np.array([-0.2, 0.0, 0.0]), cfg, rng)
    # the rotation noise would be sqrt(0.2)·π ≈ 1.4 rad if backwards were a half-turn
    assert np.allclose(out[:, 0], -0.2) and np.abs(wrap(out[:, 2])).max() < 1e-9


# ------------------------------------------------------------------ laser model
def test_particle_at_true_pose_scores_highest(room):
    field = LikelihoodField(room)
    true = np.array([3.0, 2.0, 0.3])
    s = synthetic_scan(room, true, sensor_offset=OFFSET)
    rng = np.random.default_rng(3)
    others = true + rng.normal(0.0, [0.15, 0.15, 0.1], size=(200, 3))
    ll = field.log_likelihood(np.vstack([true, others]), s, OFFSET)
    assert int(np.argmax(ll)) == 0
    # closed form: every endpoint of a perfect scan lies within half a cell of an obstacle centre
    expected = len(field.select_beams(s)[1]) * math.log(
        0.5 * math.exp(-(0.025**2) / (2 * 0.2**2)) + 0.5 / 3.5
    )
    assert ll[0] >= expected - 1e-9
    amcl = LikelihoodField(room, LaserModelConfig(combine="amcl"))
    assert int(np.argmax(amcl.log_likelihood(np.vstack([true, others]), s, OFFSET))) == 0


def _direct_score(field: LikelihoodField, particles: np.ndarray, s, offset) -> tuple[np.ndarray, np.ndarray]:
    """The likelihood field written out per (particle, beam): endpoint by the beam's own heading,
    distance looked up where it lands, p_z by the formula (Probabilistic Robotics, Table 6.3).
    Returns (N, B) log p_z and (N, B) distances [m]."""
    cfg = field.config
    angles, ranges = field.select_beams(s)
    ox, oy, oyaw = offset
    ll = np.zeros((len(particles), len(ranges)))
    dist = np.zeros_like(ll)
    for i, (x, y, th) in enumerate(particles):
        sx, sy = x + math.cos(th) * ox - math.sin(th) * oy, y + math.sin(th) * ox + math.cos(th) * oy
        for j, (a, r) in enumerate(zip(angles, ranges)):
            e = np.array([[sx + r * math.cos(th + oyaw + a), sy + r * math.sin(th + oyaw + a)]])
            d = dist[i, j] = float(field.distance_at(e)[0])
            ll[i, j] = math.log(
                cfg.z_hit * math.exp(-d * d / (2 * cfg.sigma_hit_m**2)) + cfg.z_rand / s.range_max_m
            )
    return ll, dist


@pytest.mark.parametrize(("yaw_offset", "map_origin"), [(0.0, (0.0, 0.0, 0.0)), (0.4, (0.5, -0.3, 0.6))])
def test_vectorised_score_equals_the_per_beam_formula(room, yaw_offset, map_origin):
    """The fast path (endpoints affine in the beam, p_z per cell) against the direct form, with
    particles partly off the map (those endpoints get the clip distance), a rotated sensor and a
    rotated map origin."""
    grid = OccupancyMap(room.data, room.resolution_m, map_origin)
    field = LikelihoodField(grid, LaserModelConfig(max_beams=24))
    true = compose(np.array(map_origin), np.array([3.0, 2.0, 0.3]))
    offset = (-0.032, 0.01, yaw_offset)
    s = synthetic_scan(grid, true, sensor_offset=offset)
    rng = np.random.default_rng(8)
    parts = np.vstack([true + rng.normal(0.0, [0.5, 0.5, 1.0], size=(40, 3)),
                       [[-3.0, -3.0, 1.0], [0.2, 0.2, -2.5]]])  # fmt: skip
    ref, dist = _direct_score(field, parts, s, offset)
    got = field.score(parts, s, offset, allow_skip=False)
    assert got.n_used == got.n_all == ref.shape[1]
    np.testing.assert_allclose(got.loglik, ref.sum(axis=1), rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.loglik_all, ref.sum(axis=1), rtol=0, atol=1e-9)
    # beam skipping keeps the beams most particles explain: same decision from the direct distances
    cfg = field.config
    explained = (dist < cfg.beam_skip_distance_m).mean(axis=0) >= cfg.beam_skip_threshold
    skip = field.score(parts, s, offset, allow_skip=True)
    kept = explained if explained.mean() >= 1.0 - cfg.beam_skip_error_threshold else np.ones_like(explained)
    assert skip.n_used == int(kept.sum())
    np.testing.assert_allclose(skip.loglik, ref[:, kept].sum(axis=1), rtol=0, atol=1e-9)
    # the per-cell table follows the scan's range_max (z_rand / range_max), here a longer-range sensor
    s5 = type(s)(s.angle_min_rad, s.angle_increment_rad, s.range_min_m, 5.0, s.ranges)
    ref5, _ = _direct_score(field, parts, s5, offset)
    np.testing.assert_allclose(
        field.score(parts, s5, offset, allow_skip=False).loglik, ref5.sum(axis=1), rtol=0, atol=1e-9
    )


def test_beam_selection_uses_at_most_max_beams_valid_returns(room):
    field = LikelihoodField(room, LaserModelConfig(max_beams=60))
    s = synthetic_scan(room, np.array([5.0, 2.0, 0.0]), range_max_m=3.5)
    r = s.ranges.copy()
    r[::3] = np.nan
    s = type(s)(s.angle_min_rad, s.angle_increment_rad, s.range_min_m, s.range_max_m, r)
    _, ranges = field.select_beams(s)
    assert len(ranges) == 60 and np.isfinite(ranges).all()
    with pytest.raises(ConfigError, match="combine"):
        LaserModelConfig(combine="beam")  # type: ignore[arg-type]


# ------------------------------------------------------------------ resampling and KLD
def test_low_variance_resampling_counts_are_floor_or_ceil():
    rng = np.random.default_rng(4)
    w = rng.random(50) ** 3
    n = 333
    idx = low_variance_resample(w, n, rng)
    counts = np.bincount(idx, minlength=50)
    expected = n * w / w.sum()
    assert counts.sum() == n
    assert (counts >= np.floor(expected) - 1e-9).all() and (counts <= np.ceil(expected) + 1e-9).all()


def test_kld_bound_closed_form():
    k, err, z = 10, 0.05, 0.99
    b = 2 / (9 * (k - 1))
    expected = math.ceil((k - 1) / (2 * err) * (1 - b + math.sqrt(b) * z) ** 3)
    assert kld_bound(np.array([k]), err, z)[0] == expected
    assert kld_bound(np.array([1]), err, z)[0] == 0
    assert (np.diff(kld_bound(np.arange(2, 200), err, z)) >= 0).all()


def test_particle_count_adapts_to_spread(room):
    s = synthetic_scan(room, np.array([3.0, 2.0, 0.0]), sensor_offset=OFFSET)
    pf = ParticleFilter(room, AmclConfig(), seed=0)
    pf.set_pose(np.array([3.0, 2.0, 0.0]), np.diag([1e-4, 1e-4, 1e-4]))
    pf.update(np.zeros(3), s)
    assert len(pf.particles) == 500  # one or two bins: min_particles
    flat = ParticleFilter(
        room,
        AmclConfig(
            global_max_particles=2000, global_init="uniform", laser=LaserModelConfig(z_hit=0.0, z_rand=1.0)
        ),
        seed=0,
    )
    flat.global_localise()
    flat.update(np.zeros(3), s)  # uninformative model: the spread stays → the bound hits max
    assert len(flat.particles) == 2000


def test_global_phase_keeps_its_larger_budget_until_annealing_ends(room):
    s = synthetic_scan(room, np.array([3.0, 2.0, 0.0]), sensor_offset=OFFSET)
    cfg = AmclConfig(
        global_max_particles=6000,
        global_anneal_start=0.25,
        global_anneal_growth=2.0,
        global_init="uniform",
        laser=LaserModelConfig(z_hit=0.0, z_rand=1.0),
    )  # flat model: the bound stays at its cap
    pf = ParticleFilter(room, cfg, seed=0)
    pf.global_localise()
    assert len(pf.particles) == 6000
    counts = []
    for k in range(4):  # anneal 0.25 → 0.5 → 1 (phase ends at the update that reaches 1)
        pf.update(np.array([0.3 * (k + 1), 0.0, 0.0]), s)
        counts.append(len(pf.particles))
    assert counts[:2] == [6000, 6000] and max(counts[2:]) <= cfg.max_particles


def test_particles_outside_free_space_lose_their_weight(room):
    true = np.array([3.0, 2.0, 0.0])
    s = synthetic_scan(room, true, sensor_offset=OFFSET)
    inside_wall = np.array([3.0, 0.02, 0.0])  # row 0 is wall
    flat = LaserModelConfig(z_hit=0.0, z_rand=1.0)  # both poses explain the scan equally
    for w in (1e-3, 1.0):
        pf = ParticleFilter(room, AmclConfig(non_free_weight=w, laser=flat), seed=0)
        pf.particles = np.vstack([true, inside_wall])
        pf.weights = np.array([0.5, 0.5])
        assert list(pf.in_free_space(pf.particles)) == [True, False]
        pf._sensor_update(s)
        assert pf.weights[1] / pf.weights[0] == pytest.approx(w, rel=1e-9)
    with pytest.raises(ConfigError, match="non_free_weight"):
        AmclConfig(non_free_weight=0.0)


# ------------------------------------------------------------------ clustering and estimate
def test_two_hypotheses_give_two_clusters_and_the_heavier_wins(room):
    pf = ParticleFilter(room, AmclConfig(), seed=0)
    rng = np.random.default_rng(5)
    a = np.array([2.0, 2.0, 0.0]) + rng.normal(0, 0.03, (300, 3))
    b = np.array([7.0, 2.0, 1.0]) + rng.normal(0, 0.03, (200, 3))
    pf.particles = np.vstack([a, b])
    pf.weights = np.r_[np.full(300, 0.4 / 300), np.full(200, 0.6 / 200)]
    label, n = pf.clusters()
    assert n == 2 and len(set(label[:300])) == 1 and label[0] != label[-1]
    est = pf._compute_estimate(np.zeros(3))
    assert np.allclose(est.pose_xy_yaw, [7.0, 2.0, 1.0], atol=0.02)
    assert np.allclose(np.diag(est.covariance), 0.03**2, rtol=0.35)


def _bfs_clusters(bins: np.ndarray, n_yaw: int) -> list[set[int]]:
    """Connected groups of particles whose bins touch (26-neighbourhood, yaw cyclic), by breadth-first search."""
    occupied: dict[tuple[int, int, int], list[int]] = {}
    for i, b in enumerate(map(tuple, bins.tolist())):
        occupied.setdefault(b, []).append(i)
    seen: set[tuple[int, int, int]] = set()
    groups = []
    for start in occupied:
        if start in seen:
            continue
        seen.add(start)
        todo, members = [start], set()
        while todo:
            x, y, t = todo.pop()
            members.update(occupied[(x, y, t)])
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for dt in (-1, 0, 1):
                        nb = (x + dx, y + dy, (t + dt) % n_yaw)
                        if nb in occupied and nb not in seen:
                            seen.add(nb)
                            todo.append(nb)
        groups.append(members)
    return groups


@pytest.mark.parametrize("seed", range(4))
def test_clusters_equal_a_breadth_first_search_over_bins(room, seed):
    rng = np.random.default_rng(seed)
    pf = ParticleFilter(room, AmclConfig(), seed=0)
    centres = rng.uniform([1.0, 1.0, -math.pi], [8.0, 3.0, math.pi], size=(6, 3))
    pf.particles = np.vstack([c + rng.normal(0.0, [0.15, 0.15, 0.3], size=(80, 3)) for c in centres])
    label, n = pf.clusters()
    cfg = pf.config
    n_yaw = max(1, round(2 * math.pi / cfg.bin_yaw_rad))
    bins, _ = pf._bin_keys(pf.particles)
    ref = _bfs_clusters(bins, n_yaw)
    assert n == len(ref) > 1
    assert sorted(map(sorted, ref)) == sorted(sorted(np.flatnonzero(label == k).tolist()) for k in range(n))


def test_yaw_wraps_in_clusters_and_mean(room):
    pf = ParticleFilter(room, AmclConfig(), seed=0)
    pf.particles = np.array([[2.0, 2.0, math.pi - 0.01], [2.0, 2.0, -math.pi + 0.01]])
    pf.weights = np.array([0.5, 0.5])
    assert pf.clusters()[1] == 1
    est = pf._compute_estimate(np.zeros(3))
    assert abs(abs(est.pose_xy_yaw[2]) - math.pi) < 1e-9
    assert est.covariance[2, 2] == pytest.approx(0.01**2)


def test_initial_pose_covariance_is_sampled(room):
    pf = ParticleFilter(room, AmclConfig(), seed=1)
    cov = np.array([[0.04, 0.01, 0.0], [0.01, 0.09, 0.0], [0.0, 0.0, 0.02]])
    pf.set_pose(np.array([3.0, 2.0, 0.5]), cov)
    assert len(pf.particles) == 2000
    assert np.allclose(np.cov(pf.particles.T), cov, atol=0.008)
    with pytest.raises(ConfigError, match="semi-definite"):
        pf.set_pose(np.zeros(3), -np.eye(3))


# ------------------------------------------------------------------ the filter loop
def drive(room, pf, true, odom, steps, rng, odom_noise=0.02):
    """Weave along the room at 0.22 m/s with noisy odometry; returns per-step (pos err, yaw err)."""
    errs = []
    for k in range(steps):
        dt = 0.1
        w = (0.4 * math.sin((k + 1) / 20) - 0.4 * math.sin(k / 20)) / dt
        true = compose(true, np.array([0.22 * dt, 0.0, w * dt]))
        odom = compose(
            odom, np.array([0.22 * dt * (1 + rng.normal(0, odom_noise)), 0.0, w * dt + rng.normal(0, 0.005)])
        )
        pf.update(odom, synthetic_scan(room, true, sensor_offset=OFFSET, noise_std_m=0.01, rng=rng))
        est = pf.pose_at(odom)
        errs.append([np.linalg.norm(est[:2] - true[:2]), abs(float(wrap(est[2] - true[2])))])
    return np.array(errs)


def test_gating_skips_small_motion(room):
    pf = ParticleFilter(room, AmclConfig(), seed=0)
    pf.set_pose(np.array([3.0, 2.0, 0.0]), np.diag([0.01, 0.01, 0.01]))
    s = synthetic_scan(room, np.array([3.0, 2.0, 0.0]), sensor_offset=OFFSET)
    assert pf.update(np.zeros(3), s)  # first scan always updates
    before = pf.particles.copy()
    assert not pf.update(np.array([0.1, 0.0, 0.1]), s)
    assert np.array_equal(before, pf.particles)
    assert pf.update(np.array([0.26, 0.0, 0.0]), s)
    assert np.allclose(pf.pose_at(np.array([0.26, 0.0, 0.0])), pf.estimate.pose_xy_yaw)
    with pytest.raises(ConfigError, match="not initialised"):
        ParticleFilter(room).update(np.zeros(3), s)


@pytest.mark.slow
def test_tracking_from_a_perturbed_initial_pose(room):
    rng = np.random.default_rng(6)
    true = np.array([1.0, 2.0, 0.0])
    pf = ParticleFilter(room, AmclConfig(), seed=0)
    pf.set_pose(true + [0.15, -0.1, 0.05], np.diag([0.25, 0.25, (math.pi / 12) ** 2]))
    errs = drive(room, pf, true, true.copy(), 200, rng)
    settled = errs[50:]
    assert math.sqrt((settled[:, 0] ** 2).mean()) < 0.05
    assert math.degrees(math.sqrt((settled[:, 1] ** 2).mean())) < 2.0
    assert pf.random_fraction == 0.0


@pytest.mark.slow
def test_global_localisation_converges_within_10_s_of_motion(room):
    rng = np.random.default_rng(7)
    true = np.array([1.0, 2.0, 0.0])
    pf = ParticleFilter(room, AmclConfig(), seed=1)
    pf.global_localise()
    errs = drive(room, pf, true, np.zeros(3), 100, rng)  # 10 s at 0.22 m/s
    assert errs[-1, 0] < 0.1 and errs[-1, 1] < math.radians(5)


def test_kidnapping_triggers_random_particles(room):
    """A kidnapped filter starts injecting random particles (with w_avg over all beams; relocalising
    is likely, not certain: docs/navigation.md). Coasting and the window hold off: the mechanism alone."""
    true = np.array([2.0, 2.0, 0.0])
    cfg = AmclConfig(recovery_on_all_beams=True, recovery=RecoveryConfig(coast_score=0.0, hold_window=False))
    pf = ParticleFilter(room, cfg, seed=2)
    pf.set_pose(true, np.diag([0.01, 0.01, 0.01]))
    for k in range(4):  # track while turning in place
        odom = np.array([0.0, 0.0, 0.25 * k])
        pf.update(odom, synthetic_scan(room, compose(true, odom), sensor_offset=OFFSET))
    assert pf.random_fraction == 0.0
    kidnapped = np.array([8.0, 3.0, 2.5])
    fractions = []
    for k in range(4, 12):
        odom = np.array([0.0, 0.0, 0.25 * k])
        pf.update(odom, synthetic_scan(room, compose(kidnapped, odom), sensor_offset=OFFSET))
        fractions.append(pf.random_fraction)
    assert max(fractions) > 0.15


def _numpy_endpoint_cells(field: LikelihoodField, particles, angles, ranges, offset) -> np.ndarray:
    """The endpoint cells as the numpy expression the kernel replaced (the earlier code, kept as reference)."""
    ox, oy, oyaw = offset
    cp, sp = np.cos(particles[:, 2]), np.sin(particles[:, 2])
    bx, by = ox + ranges * np.cos(angles + oyaw), oy + ranges * np.sin(angles + oyaw)
    c, s = field._cs
    k = field._inv_res
    dx, dy = particles[:, 0] - field._origin[0], particles[:, 1] - field._origin[1]
    cc, cs_ = (c * cp + s * sp) * k, (s * cp - c * sp) * k
    rc, rs = (c * sp - s * cp) * k, (c * cp + s * sp) * k
    gx = ((c * dx + s * dy) * k)[:, None] + cc[:, None] * bx + cs_[:, None] * by
    gy = ((c * dy - s * dx) * k)[:, None] + rc[:, None] * bx + rs[:, None] * by
    return field._flat_index(gx, gy)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 400), beams=st.integers(1, 60), seed=st.integers(0, 2**31), spread=st.sampled_from([0.5, 5.0, 1e6]),
       origin=st.sampled_from([(0.0, 0.0, 0.0), (0.5, -0.3, 0.6)]), bad=st.booleans())  # fmt: skip
def test_endpoint_kernel_is_bit_identical_to_the_numpy_form(room, n, beams, seed, spread, origin, bad):
    """The numba endpoint kernel gives exactly the cells of the numpy expression, for particles on,
    near and far off the map (spread 1e6 m), a rotated map, and NaN / inf poses (off the map)."""
    grid = OccupancyMap(room.data, room.resolution_m, origin)
    field = LikelihoodField(grid)
    rng = np.random.default_rng(seed)
    parts = np.column_stack([rng.normal(3.0, spread, n), rng.normal(2.0, spread, n), rng.uniform(-7, 7, n)])
    if bad:
        parts[rng.integers(0, n, 3)] = [np.nan, np.inf, -np.inf]
    angles, ranges = rng.uniform(-math.pi, math.pi, beams), rng.uniform(0.0, 4.0, beams)
    offset = (-0.032, 0.01, 0.2)
    with np.errstate(invalid="ignore"):  # cos(inf)
        got = field._endpoint_cells(parts, angles, ranges, np.array(offset))
        want = _numpy_endpoint_cells(field, parts, angles, ranges, offset)
    assert got.dtype == np.int64 and got.shape == (n, beams)
    np.testing.assert_array_equal(got, want)


def test_endpoint_kernel_puts_the_map_edges_where_the_numpy_form_does(room):
    """Endpoints exactly on cell borders, the map's first and last rows and columns, and one cell
    beyond: an exact grid (resolution 0.25 m, no rotation, beams of length 0) makes every grid
    coordinate an exact integer, so a border test off by one comparison would show."""
    grid = OccupancyMap(room.data, 0.25, (0.0, 0.0, 0.0))
    field = LikelihoodField(grid)
    h, w = field.distance_m.shape
    xs = 0.25 * np.array([-1, 0, 1, w - 1, w, w + 1], dtype=float)
    ys = 0.25 * np.array([-1, 0, 1, h - 1, h, h + 1], dtype=float)
    parts = np.array([[x, y, 0.0] for x in xs for y in ys])
    got = field._endpoint_cells(parts, np.zeros(1), np.zeros(1), np.zeros(3))
    np.testing.assert_array_equal(
        got, _numpy_endpoint_cells(field, parts, np.zeros(1), np.zeros(1), (0.0, 0.0, 0.0))
    )
    inside = (parts[:, 0] >= 0) & (parts[:, 0] < 0.25 * w) & (parts[:, 1] >= 0) & (parts[:, 1] < 0.25 * h)
    assert inside.sum() == 9 and np.all((got[:, 0] == h * w) == ~inside)
