"""Statistics of the benchmark: MeSA vs each baseline (paper Table III) and paired tests on identical seeds.

* :func:`mann_whitney` — two-sided Mann-Whitney U (``scipy.stats.mannwhitneyu``) with the rank-biserial
  correlation ``r = 2·U/(n₁n₂) − 1`` and the common-language effect size ``CLES = U/(n₁n₂)``
  (= P(X > Y) + ½ P(X = Y)), U being the statistic of the *reference* sample (Kerby 2014's simple
  difference formula; McGraw & Wong 1992). The paper's Table III reports the same four quantities.
* :func:`paired_test` — on the episodes both methods ran with the same seed: Wilcoxon signed-rank
  (``scipy.stats.wilcoxon``) for continuous metrics, exact McNemar for 0/1 outcomes (the exact McNemar
  test is the two-sided binomial test of the discordant pairs, ``scipy.stats.binomtest(b, b + c, ½)``).
* :func:`holm` — Holm-Bonferroni step-down adjustment of a family of p-values (scipy has no Holm; this is
  the textbook procedure, tested against hand-computed values).

Metrics that only exist for successful episodes (NT, PL, deviation) are compared on the successful
episodes (unpaired) and on the seeds where both methods succeeded (paired).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats

# metric column -> (label, kind, episodes it is defined on); the paper's Table III rows come first
STAT_METRICS: dict[str, tuple[str, str, str]] = {
    "success": ("Success", "binary", "all"),
    "collision": ("Collision", "binary", "all"),
    "time_s": ("Navigation time", "continuous", "successes"),
    "timeout": ("Timeout", "binary", "all"),
    "discounted_return": ("Total reward", "continuous", "all"),
    "path_length_m": ("Path length", "continuous", "successes"),
    "min_gap_m": ("Min gap", "continuous", "all"),
    "deviation_m": ("Deviation", "continuous", "successes"),
}


@dataclass(frozen=True)
class MannWhitney:
    u: float  # U statistic of the reference sample
    p: float  # two-sided p-value
    rbc: float  # rank-biserial correlation 2U/(n1 n2) − 1, in [−1, 1]; > 0: reference tends larger
    cles: float  # common-language effect size U/(n1 n2), in [0, 1]
    n_ref: int
    n_other: int


@dataclass(frozen=True)
class Paired:
    test: str  # "wilcoxon" | "mcnemar-exact"
    statistic: float  # Wilcoxon W (smaller rank sum) or the discordant count b (ref 1, other 0)
    p: float  # two-sided
    n_pairs: int  # pairs used (Wilcoxon: non-NaN pairs; McNemar: all pairs)
    effect: float  # Wilcoxon: median of ref − other; McNemar: (b − c) / n_pairs
    discordant: tuple[int, int] | None  # McNemar (b, c); None for Wilcoxon


def _finite(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return x[np.isfinite(x)]


def mann_whitney(ref: np.ndarray, other: np.ndarray) -> MannWhitney:
    """Two-sided Mann-Whitney U of ``ref`` against ``other`` (NaNs dropped).

    Returns NaN statistics when either sample is empty; p = 1 when every value of both samples is equal
    (scipy would divide by a zero variance).
    """
    x, y = _finite(ref), _finite(other)
    n1, n2 = int(x.size), int(y.size)
    if n1 == 0 or n2 == 0:
        nan = float("nan")
        return MannWhitney(nan, nan, nan, nan, n1, n2)
    if np.all(x == x[0]) and np.all(y == x[0]):
        u = 0.5 * n1 * n2
        return MannWhitney(u, 1.0, 0.0, 0.5, n1, n2)
    res = stats.mannwhitneyu(x, y, alternative="two-sided")
    u = float(res.statistic)
    return MannWhitney(u, float(res.pvalue), 2.0 * u / (n1 * n2) - 1.0, u / (n1 * n2), n1, n2)


def paired_test(ref: np.ndarray, other: np.ndarray, kind: str) -> Paired:
    """Paired two-sided test of per-seed values ``ref[i]`` vs ``other[i]`` (same seeds, same order).

    Args:
        ref, other: (n,) values; NaN marks a seed where the metric is undefined (dropped pairwise).
        kind: ``"binary"`` (0/1 → exact McNemar) or ``"continuous"`` (Wilcoxon signed-rank).

    Raises:
        ValueError: different lengths or an unknown kind.
    """
    a, b = np.asarray(ref, dtype=float), np.asarray(other, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"paired samples differ in shape: {a.shape} vs {b.shape}")
    keep = np.isfinite(a) & np.isfinite(b)
    a, b = a[keep], b[keep]
    n = int(a.size)
    if kind == "binary":
        n10 = int(np.sum((a == 1) & (b == 0)))
        n01 = int(np.sum((a == 0) & (b == 1)))
        p = float(stats.binomtest(n10, n10 + n01, 0.5).pvalue) if n10 + n01 > 0 else 1.0
        return Paired("mcnemar-exact", float(n10), p, n, (n10 - n01) / n if n else float("nan"), (n10, n01))
    if kind != "continuous":
        raise ValueError(f"kind must be 'binary' or 'continuous', got {kind!r}")
    d = a - b
    if n == 0:
        return Paired("wilcoxon", float("nan"), float("nan"), 0, float("nan"), None)
    if np.all(d == 0):
        return Paired("wilcoxon", 0.0, 1.0, n, 0.0, None)
    res = stats.wilcoxon(a, b, alternative="two-sided")
    return Paired("wilcoxon", float(res.statistic), float(res.pvalue), n, float(np.median(d)), None)


def holm(pvalues: list[float] | np.ndarray) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values (NaNs kept as NaN and left out of the family).

    Sorted ascending p₍₁₎ ≤ … ≤ p₍ₘ₎: ``p̃₍ᵢ₎ = max_{j ≤ i} min(1, (m − j + 1)·p₍ⱼ₎)`` (Holm 1979).
    """
    p = np.asarray(pvalues, dtype=float)
    out = np.full(p.shape, np.nan)
    idx = np.flatnonzero(np.isfinite(p))
    m = idx.size
    if m == 0:
        return out
    order = idx[np.argsort(p[idx], kind="stable")]
    adjusted = np.minimum(1.0, (m - np.arange(m)) * p[order])
    out[order] = np.maximum.accumulate(adjusted)
    return out


def _values(cols: dict[str, np.ndarray], metric: str, on: str) -> np.ndarray:
    v = np.asarray(cols[metric], dtype=float).copy()
    if on == "successes":
        v[~np.asarray(cols["success"], dtype=bool)] = np.nan
    return v


def compare(
    ref_name: str, ref_cols: dict[str, np.ndarray], others: dict[str, dict[str, np.ndarray]]
) -> list[dict]:
    """Rows ``{metric, label, baseline, mwu: {...}, paired: {...}, p_holm, mwu_p_holm}`` for the reference
    method against every other method and every :data:`STAT_METRICS` metric.

    Paired tests align episodes by seed (only seeds present in both). Holm's correction runs over the
    whole family of paired tests (every baseline × metric), and separately over the Mann-Whitney family.
    """
    rows = []
    ref_seed = np.asarray(ref_cols["seed"])
    for name, cols in others.items():
        seed = np.asarray(cols["seed"])
        _, ia, ib = np.intersect1d(ref_seed, seed, return_indices=True)
        for metric, (label, kind, on) in STAT_METRICS.items():
            ra, ob = _values(ref_cols, metric, on), _values(cols, metric, on)
            mwu = mann_whitney(ra, ob)
            paired = paired_test(ra[ia], ob[ib], kind)
            rows.append(
                {
                    "metric": metric,
                    "label": label,
                    "kind": kind,
                    "on": on,
                    "reference": ref_name,
                    "baseline": name,
                    "mwu": asdict(mwu),
                    "paired": asdict(paired),
                }
            )
    p_adj = holm([r["paired"]["p"] for r in rows])
    m_adj = holm([r["mwu"]["p"] for r in rows])
    for r, pa, ma in zip(rows, p_adj, m_adj):
        r["p_holm"] = float(pa)
        r["mwu_p_holm"] = float(ma)
    return rows


def fmt_p(p: float) -> str:
    """p-value for tables: 4 significant digits, scientific below 1e-3."""
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return "–"
    return f"{p:.3e}" if p < 1e-3 else f"{p:.4f}"
