"""Beam scoring of the particle cloud (nav/beam_model.py): closed-form likelihoods and recovery averages."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mesa_deploy.nav.beam_model import recovery_average, score_cloud, track_averages
from mesa_deploy.nav.laser_model import BeamScore, LaserModelConfig, LikelihoodField
from mesa_deploy.nav.map_file import OccupancyMap
from mesa_deploy.nav.scan import ScanData

RES = 0.1  # [m]
RANGE_MAX = 3.5  # [m]


def _wall_field(cfg: LaserModelConfig | None = None) -> LikelihoodField:
    """A 2 m × 2 m map whose only obstacle is the cell column x ∈ [1.5, 1.6) m."""
    data = np.zeros((20, 20), np.int8)
    data[:, 15] = 100
    return LikelihoodField(OccupancyMap(data, RES), cfg)


def _one_beam(range_m: float) -> ScanData:
    return ScanData(0.0, 0.1, 0.12, RANGE_MAX, np.array([range_m], np.float32))


def _p_z(d: float, cfg: LaserModelConfig) -> float:
    """Thrun et al. Table 6.3: z_hit · exp(−d²/2σ²) + z_rand / range_max."""
    return cfg.z_hit * math.exp(-(d * d) / (2 * cfg.sigma_hit_m**2)) + cfg.z_rand / RANGE_MAX


def test_a_beam_ending_on_the_wall_and_one_half_a_metre_off_score_the_closed_form():
    cfg = LaserModelConfig()
    field = _wall_field(cfg)
    # one beam of 1.0 m along +x: from x = 0.55 it ends inside the wall cell (d = 0), from x = 0.05 it
    # ends at x = 1.05, five cells (0.5 m) from the wall
    parts = np.array([[0.55, 1.05, 0.0], [0.05, 1.05, 0.0]])
    cloud = score_cloud(field, parts, _one_beam(1.0), np.zeros(3), allow_skip=False)
    assert cloud.hyp_loglik is None and cloud.hyp_pose is None
    want = np.log([_p_z(0.0, cfg), _p_z(0.5, cfg)])
    np.testing.assert_allclose(cloud.particles.loglik, want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cloud.particles.loglik_all, want, rtol=0, atol=1e-12)
    assert cloud.particles.n_used == cloud.particles.n_all == 1
    # the sensor offset moves the beam origin: 0.5 m forward from x = 0.05 also reaches the wall
    shifted = score_cloud(field, parts[1:], _one_beam(1.0), np.array([0.5, 0.0, 0.0]), allow_skip=False)
    assert shifted.particles.loglik[0] == pytest.approx(math.log(_p_z(0.0, cfg)), abs=1e-12)


def test_mixture_hypotheses_are_scored_with_the_particles_and_indexed_by_label():
    field = _wall_field()
    scan = _one_beam(1.0)
    parts = np.array([[0.55, 1.05, 0.0], [0.45, 1.05, 0.0], [0.05, 1.05, 0.0]])
    labels = np.array([0, 1, 3])  # particle labels: the table spans 0..3
    hyp_pose = np.array([[0.55, 1.0, 0.0], [0.05, 1.0, 0.0]])
    hyp_label = np.array([1, 0])  # refined poses of labels 1 and 0 only
    cloud = score_cloud(field, parts, scan, np.zeros(3), False, labels, hyp_pose, hyp_label)
    alone = field.score(parts, scan, np.zeros(3), allow_skip=False)
    np.testing.assert_array_equal(cloud.particles.loglik, alone.loglik)
    np.testing.assert_array_equal(cloud.particles.loglik_all, alone.loglik_all)
    assert cloud.hyp_loglik.shape == (4,) and np.all(cloud.hyp_loglik[2:] == -np.inf)  # no refined pose
    want = field.score(hyp_pose, scan, np.zeros(3), allow_skip=False).loglik
    np.testing.assert_array_equal(cloud.hyp_loglik[[1, 0]], want)
    assert cloud.hyp_loglik[1] > cloud.hyp_loglik[0]  # label 1's pose ends its beam on the wall
    np.testing.assert_array_equal(cloud.hyp_pose, [[0.05, 1.0, 0.0], [0.55, 1.0, 0.0], [0, 0, 0], [0, 0, 0]])


def _score(loglik, n_used, loglik_all=None, n_all=None) -> BeamScore:
    loglik = np.asarray(loglik, float)
    return BeamScore(
        loglik, n_used, loglik if loglik_all is None else np.asarray(loglik_all, float), n_all or n_used
    )


UNIFORM2 = np.log([0.5, 0.5])


def test_product_recovery_average_is_the_per_beam_geometric_mean():
    a, b, beams = 0.8, 0.2, 4
    sc = _score([beams * math.log(a), beams * math.log(b)], beams)
    want = ((a**beams + b**beams) / 2) ** (1 / beams)
    assert recovery_average(UNIFORM2, sc, LaserModelConfig()) == pytest.approx(want, rel=1e-12)
    # a tempered score (beam_exponent) is untempered first: the same statistic
    half = LaserModelConfig(beam_exponent=0.5)
    tempered = _score([0.5 * beams * math.log(a), 0.5 * beams * math.log(b)], beams)
    assert recovery_average(UNIFORM2, tempered, half) == pytest.approx(want, rel=1e-12)
    # unequal prior weights weigh the particles
    prior = np.log([0.9, 0.1])
    want_w = (0.9 * a**beams + 0.1 * b**beams) ** (1 / beams)
    assert recovery_average(prior, sc, LaserModelConfig()) == pytest.approx(want_w, rel=1e-12)


def test_recovery_average_stays_in_range_for_hundreds_of_beams():
    beams, p = 600, 0.05  # Π p_z = 0.05^600 ≈ 1e-781: underflows as a float
    sc = _score([beams * math.log(p)] * 2, beams)
    assert recovery_average(UNIFORM2, sc, LaserModelConfig()) == pytest.approx(p, rel=1e-12)


def test_all_beams_option_uses_the_unskipped_score_and_count():
    kept = [2 * math.log(0.9), 2 * math.log(0.7)]
    every = [5 * math.log(0.3), 5 * math.log(0.1)]
    sc = _score(kept, 2, every, 5)
    want = ((0.3**5 + 0.1**5) / 2) ** (1 / 5)
    assert recovery_average(UNIFORM2, sc, LaserModelConfig(), all_beams=True) == pytest.approx(
        want, rel=1e-12
    )
    want_kept = ((0.9**2 + 0.7**2) / 2) ** (1 / 2)
    assert recovery_average(UNIFORM2, sc, LaserModelConfig()) == pytest.approx(want_kept, rel=1e-12)


def test_amcl_combination_is_the_plain_weighted_mean_and_no_beams_is_no_power():
    amcl = LaserModelConfig(combine="amcl")
    sc = _score([math.log(3.0), math.log(5.0)], 7)  # "amcl" scores are 1 + Σ p_z³ already
    assert recovery_average(UNIFORM2, sc, amcl) == pytest.approx(4.0, rel=1e-12)
    none = _score([0.0, 0.0], 0)  # no beam scored: p = 1 for every particle
    assert recovery_average(UNIFORM2, none, LaserModelConfig()) == pytest.approx(1.0, rel=1e-12)


def test_slow_and_fast_averages_start_at_the_first_scan_then_follow_exponentially():
    assert track_averages(0.0, 0.0, 0.4, 0.001, 0.1) == (0.4, 0.4)
    slow, fast = track_averages(0.4, 0.4, 0.2, 0.001, 0.1)
    assert slow == pytest.approx(0.4 - 0.001 * 0.2, abs=1e-15)
    assert fast == pytest.approx(0.4 - 0.1 * 0.2, abs=1e-15)
    # n scans of a constant w: the gap to it shrinks by (1 − α) per scan
    s, f = 1.0, 1.0
    for _ in range(50):
        s, f = track_averages(s, f, 0.5, 0.001, 0.1)
    assert f - 0.5 == pytest.approx(0.5 * 0.9**50, rel=1e-9)
    assert s - 0.5 == pytest.approx(0.5 * 0.999**50, rel=1e-9)
