"""Statistics against hand-checked values: U, RBC, CLES, exact p by enumeration, McNemar, Holm, pairing."""

import itertools
import math

import numpy as np
import pytest
from scipy import stats as sps

from mesa_deploy.evaluate.stats import compare, holm, mann_whitney, paired_test


def test_mann_whitney_hand_counted_u_and_effect_sizes():
    x, y = [1, 4, 6, 8], [2, 3, 5, 7]
    # pairs with x > y: 1 -> 0, 4 -> 2, 6 -> 3, 8 -> 4
    r = mann_whitney(np.array(x), np.array(y))
    assert r.u == 9.0 and (r.n_ref, r.n_other) == (4, 4)
    assert r.cles == pytest.approx(9 / 16)
    assert r.rbc == pytest.approx(2 * 9 / 16 - 1)
    # exact two-sided p by enumerating all 70 splits of the pooled ranks
    pooled = x + y
    us = []
    for idx in itertools.combinations(range(8), 4):
        a = [pooled[i] for i in idx]
        b = [pooled[i] for i in range(8) if i not in idx]
        us.append(sum(ai > bi for ai in a for bi in b))
    us = np.array(us)
    p_exact = np.mean(np.abs(us - 8) >= abs(9 - 8))
    assert r.p == pytest.approx(p_exact)
    assert r.p == pytest.approx(sps.mannwhitneyu(x, y, alternative="two-sided", method="exact").pvalue)


def test_mann_whitney_separated_samples_and_ties_and_degenerate_cases():
    r = mann_whitney(np.array([1.0, 2, 3]), np.array([4.0, 5, 6]))
    assert (r.u, r.rbc, r.cles) == (0.0, -1.0, 0.0) and r.p == pytest.approx(0.1)  # 2 / C(6,3)
    # ties count one half: 0/1 outcomes
    r = mann_whitney(np.array([1, 1, 0, 1.0]), np.array([0, 0, 1, 0.0]))
    assert r.u == pytest.approx(3 * 3 + 0.5 * (3 * 1 + 1 * 3))  # 9 wins + 6 ties / 2
    assert mann_whitney(np.array([1.0, 1.0]), np.array([1.0])).p == 1.0
    assert math.isnan(mann_whitney(np.array([np.nan]), np.array([1.0])).p)


def test_wilcoxon_exact_p_by_sign_flips():
    a = np.array([3.1, 2.0, 5.5, 4.2, 6.0, 1.3])
    b = np.array([2.0, 2.9, 2.5, 1.1, 0.6, 1.0])
    d = a - b  # ranks of |d| are distinct
    r = paired_test(a, b, "continuous")
    ranks = sps.rankdata(np.abs(d))
    w_obs = min(ranks[d > 0].sum(), ranks[d < 0].sum())
    flips = [
        min(ranks[np.array(s) > 0].sum(), ranks[np.array(s) < 0].sum())
        for s in itertools.product([1, -1], repeat=len(d))
    ]
    assert r.statistic == w_obs
    assert r.p == pytest.approx(np.mean(np.array(flips) <= w_obs))
    assert r.test == "wilcoxon" and r.n_pairs == 6 and r.effect == pytest.approx(np.median(d))


def test_wilcoxon_drops_nan_pairs_and_identical_samples_give_p_one():
    r = paired_test(np.array([1.0, np.nan, 3.0, 5.0]), np.array([0.0, 2.0, np.nan, 4.0]), "continuous")
    assert r.n_pairs == 2
    assert paired_test(np.ones(5), np.ones(5), "continuous").p == 1.0


def test_mcnemar_exact_is_the_binomial_test_of_discordant_pairs():
    # 8 seeds only the reference solved, 2 only the baseline solved, 5 both, 3 neither
    ref = np.array([1] * 8 + [0] * 2 + [1] * 5 + [0] * 3)
    other = np.array([0] * 8 + [1] * 2 + [1] * 5 + [0] * 3)
    r = paired_test(ref, other, "binary")
    assert r.discordant == (8, 2) and r.n_pairs == 18
    assert r.p == pytest.approx(2 * (1 + 10 + 45) / 1024)  # 2·P(X ≤ 2), X ~ Bin(10, ½)
    assert r.effect == pytest.approx(6 / 18)
    assert paired_test(np.ones(4), np.ones(4), "binary").p == 1.0
    with pytest.raises(ValueError, match="shape"):
        paired_test(np.ones(3), np.ones(4), "binary")
    with pytest.raises(ValueError, match="kind"):
        paired_test(np.ones(3), np.ones(3), "ordinal")


def test_holm_hand_computed():
    # sorted 0.005, 0.01, 0.03, 0.04 -> ×4, ×3, ×2, ×1 = 0.02, 0.03, 0.06, 0.04 -> monotone 0.02, 0.03, 0.06, 0.06
    got = holm([0.01, 0.04, 0.03, 0.005, np.nan])
    np.testing.assert_allclose(got[:4], [0.03, 0.06, 0.06, 0.02])
    assert math.isnan(got[4])
    np.testing.assert_allclose(holm([0.5, 0.9]), [1.0, 1.0])  # capped at 1
    assert holm([]).shape == (0,)


def _cols(seed, success, time_s):
    n = len(seed)
    z = np.zeros(n)
    return {
        "seed": np.array(seed),
        "success": np.array(success),
        "collision": 1 - np.array(success),
        "timeout": z.astype(int),
        "time_s": np.array(time_s, float),
        "discounted_return": np.array(time_s, float),
        "path_length_m": np.array(time_s, float),
        "min_gap_m": np.array(time_s, float),
        "deviation_m": np.array(time_s, float),
    }


def test_compare_pairs_by_seed_and_restricts_success_metrics():
    ref = _cols([0, 1, 2, 3, 4, 5], [1, 1, 1, 1, 0, 1], [10, 11, 12, 13, 99, 15])
    other = _cols([0, 1, 2, 3, 4, 5], [1, 0, 1, 1, 1, 1], [12, 99, 13, 16, 14, 17])
    perm = [5, 3, 1, 0, 4, 2]
    shuffled = {k: v[perm] for k, v in other.items()}
    a = compare("mesa", ref, {"orca": other})
    b = compare("mesa", ref, {"orca": shuffled})
    assert [r["paired"] for r in a] == [r["paired"] for r in b]  # order of seeds does not matter
    time_row = next(r for r in a if r["metric"] == "time_s")
    assert time_row["paired"]["n_pairs"] == 4  # seeds 0, 2, 3, 5 solved by both
    assert time_row["mwu"]["n_ref"] == 5 and time_row["mwu"]["n_other"] == 5
    assert time_row["paired"]["effect"] == pytest.approx(np.median([-2, -1, -3, -2]))
    ps = [r["paired"]["p"] for r in a]
    np.testing.assert_allclose([r["p_holm"] for r in a], holm(ps))
